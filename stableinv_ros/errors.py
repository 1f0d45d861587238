"""Errors the user sees: each names its cause; the CLI maps them to exit codes."""


class StableInvError(Exception):
    """Base class: a request the package cannot meet, with a readable reason."""

    exit_code = 2


class ParameterError(StableInvError, ValueError):
    """A parameter is missing, of the wrong type, or outside its allowed range."""

    exit_code = 2


class MemoryLimitError(ParameterError):
    """The request's grid needs more memory than the machine has (or a solve ran out of
    it): a larger step, fewer elements or a shorter horizon fit."""


class SingularInverseError(StableInvError):
    """The inverse model is singular along the requested trajectory."""

    exit_code = 3


class UnresolvedZeroDynamicsError(SingularInverseError):
    """Double precision does not resolve the zero dynamics (the ANCF arm beyond ~20
    elements): the eigenspace boundary conditions and the automatic horizon need them,
    bc='approx' with pre and post given does not."""


class ConvergenceError(StableInvError):
    """Newton did not converge; ``history`` holds the residual norms per iteration."""

    exit_code = 4

    def __init__(self, message, history=None, last=None):
        super().__init__(message)
        self.history = list(history or [])
        #: the last Newton iterate (flat unknown vector), for diagnostics
        self.last = last


class SpuriousSolutionError(ConvergenceError):
    """Newton converged to a discrete solution whose u_ffw zig-zags between grid
    points (numerics notes Sec. 4); ``horizon`` = (pre, post) [s] of that attempt."""

    def __init__(self, message, history=None, last=None, horizon=None):
        super().__init__(message, history, last)
        self.horizon = horizon


class DivergenceError(ConvergenceError):
    """Newton was recognised early as diverging (README "Hopeless requests").

    ``reason`` names the test that fired ('damping', 'non-finite', 'stall' or 'creep'),
    ``report`` holds the Newton report (iterations, factorisations, history).
    ``infeasible`` is set by ``solve`` when the divergence says the request itself
    is beyond the arm (no other initial guess is tried then); ``attempts`` holds
    one line per initial guess ``solve`` tried ('rigid: ...').
    """

    def __init__(self, message, history=None, last=None, reason='', report=None,
                 infeasible=False, attempts=None):
        super().__init__(message, history, last)
        self.reason = reason
        self.report = report
        self.infeasible = infeasible
        self.attempts = list(attempts or [])


class SolveCancelled(StableInvError):
    """A running solve was cancelled (the solver node's ~/cancel, or its shutdown); it
    is raised from the solve's progress callback, between Newton iterations."""


class ActuatorLimitError(StableInvError):
    """The feedforward exists but needs more than the actuator can give."""

    exit_code = 6


class SimulationError(StableInvError):
    """A forward simulation failed (a step diverged, a non-finite state)."""

    exit_code = 5


class IncompleteRunError(StableInvError):
    """A recorded run has holes (lost samples, a cut file): its figures are no result."""

    exit_code = 8
