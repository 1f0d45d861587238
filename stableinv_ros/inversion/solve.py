"""One entry point: Problem -> Result (the solve driver).

The concerns live in their own modules: the request and the parameter mapping in
``problem``, the boundary rows in ``boundary``, the initial guesses in ``guesses``,
the checks on a request and on a solution in ``checks``; here are the horizon, the
strategy driver of guess='auto' (``_strategies``) and one attempt (``_solve``; under
the process settings of ``runtime`` in ``_attempt``).

``solve`` builds the servo-constraint inverse model, computes its zero dynamics,
chooses the horizon and the boundary conditions, discretises with Simpson and
runs Newton. Defaults that the paper leaves open follow documented rules:

* pre-/post-actuation (``pre``/``post`` = -1 means automatic): the approximation
  error inside [t0, tf] decays like exp(-2 sigma dT) with sigma the slowest
  hyperbolic zero-dynamics rate (README "Horizon"), so dT = ln(1/eps) / (2 sigma)
  with eps = 1e-10, rounded up to whole steps;
* the servo-constraint level and the approximated selection come from the model
  (``inversion_defaults()``), e.g. beta(T0) = beta(Tf) = 0 for the two-link arm.

Hopeless requests end early (README "Hopeless requests"): an actuator limit below
the mean joint rate the motion needs is refused before Newton; Newton stops as
soon as it is recognised as diverging (``newton``), and when its first correction
shows the request to be far beyond the arm the 'auto' strategy tries no other
initial guess.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import replace

import numpy as np

from .. import params as P
from ..errors import (ActuatorLimitError, ConvergenceError, DivergenceError, MemoryLimitError,
                      ParameterError, SingularInverseError, SpuriousSolutionError,
                      UnresolvedZeroDynamicsError)
from ..models.base import MultibodyModel
from ..results import Result, jsonable, output_error
from .boundary import build_boundary_conditions
from .spline import knot_derivatives
from .runtime import keep_freed_memory, no_huge_pages, single_blas_thread
from .checks import (INPUT_FLOOR, check_memory, check_rate_bound,  # noqa: F401
                     check_regular, check_smooth, explain_divergence)
from .collocation import Discretisation, SimpsonGrid
from .guesses import (COARSE_ELEMENTS, GUESSES, GuessNotUsed, coarse_first,  # noqa: F401
                      initial_guess, quasi_static_first)
from .inverse_model import LEVELS, InverseModel, check_model_and_output
from .newton import newton
# the request and its parameter mapping, re-exported: solve.Problem, solve.problem_from_params
from .problem import Problem, problem_from_params, trajectory_from_params  # noqa: F401
from .zero_dynamics import unresolved_summary, zero_dynamics

#: target of the automatic horizon: exp(-2 sigma dT) <= AUTO_HORIZON_EPS
AUTO_HORIZON_EPS = 1e-10


def horizon_from_rate(sigma: float, h: float, eps: float = AUTO_HORIZON_EPS) -> float:
    """dT = ln(1/eps) / (2 sigma), rounded up to whole steps h (README "Horizon")."""
    if not np.isfinite(sigma) or sigma <= 0.0:
        raise SingularInverseError('the zero dynamics have no hyperbolic part: cannot choose '
                                   'pre/post-actuation automatically, give pre and post')
    return math.ceil(math.log(1.0 / eps) / (2.0 * sigma) / h - 1e-9) * h


def _automatic_horizon(name: str, sigma: float, h: float) -> float:
    """``horizon_from_rate``, refused (ParameterError, before any grid is built) above
    the range of the parameter ``name`` ('pre' or 'post') that it stands in for."""
    dt = horizon_from_rate(sigma, h)
    spec = P.get(name)
    if dt > spec.max:
        raise ParameterError(
            f'the automatic {name} would be {dt:.4g} s, above the {spec.max:g} s that {name} '
            f'allows: the slowest hyperbolic zero-dynamics rate that sets it is {sigma:.4g} 1/s '
            f'(dT = ln(1/{AUTO_HORIZON_EPS:g}) / (2 rate)); give pre and post (0 to '
            f'{spec.max:g} s)')
    return dt


def _round_to_steps(dt: float, h: float) -> float:
    """A given pre/post rounded up to whole steps h: at least the horizon asked for (the
    nearest step, half to even, made pre = 0.02 s at h = 0.04 s no pre-actuation at all,
    silently; a review). The value used is meta['pre'] / meta['post']."""
    return math.ceil(dt / h - 1e-9) * h


def _input_from_solution(inv: InverseModel, grid: SimpsonGrid, P: np.ndarray):
    """u on all grid points, and its time derivative.

    Torque input: u = tau. Velocity input: u = d/dt Gamma(q(t)), differentiated
    along all grid points with the not-a-knot cubic spline (``spline.py``; the
    velocities v may carry a Hermite-Simpson zig-zag that Gamma(q) does not see).
    """
    n, nc = inv.n, inv.nc
    if inv.model.input_kind == 'torque':
        u = P[:, 3 * n + nc:]
        return u, knot_derivatives(grid.t, u)[0]
    gamma = inv.model.actuated_coordinate(P[:, :n])[0]
    return knot_derivatives(grid.t, np.unwrap(gamma, axis=0))


#: meta keys the solver writes itself (``_attempt``, ``solve``): a Problem's own meta may
#: not name them (it used to overwrite the solver's, e.g. meta={'pre': ...})
SOLVER_META = ('model', 'trajectory', 'input_kind', 'solver', 'pre', 'post', 'T0', 'Tf',
               'step', 'intervals', 'level', 'bc', 'bc_rows', 'zero_dynamics',
               'zero_dynamics_end', 'unknowns', 'lu_nnz', 'newton', 'setup_time_s',
               'continuation', 'condition_estimate', 'solve_time_s',
               'midpoint_servo_error_deg', 'attempts', 'guesses_not_used')


def _check_problem(problem):
    """ParameterError unless ``problem`` is a Problem of a model and a desired output.
    Its scalar settings are checked against the ranges of params.py (the CLI's and the
    nodes') and set to the checked values: '0.5' given for pre is 0.5 from here on
    (the check used to pass it and the solve to fail on the string)."""
    if not isinstance(problem, Problem):
        raise ParameterError(f'solve takes a Problem(model, z_d, ...), got {problem!r}')
    check_model_and_output(problem.model, problem.z_d)
    for name in ('pre', 'post', 'step', 'bc', 'tol', 'max_iter', 'u_max'):
        setattr(problem, name, P.get(name).check(getattr(problem, name)))
    if not isinstance(problem.estimate_condition, (bool, np.bool_)):
        raise ParameterError(f'estimate_condition must be True or False, got '
                             f'{problem.estimate_condition!r}')
    if problem.level is not None and problem.level not in LEVELS:
        raise ParameterError(f"level must be None (the model's default) or one of "
                             f"{', '.join(LEVELS)}, got {problem.level!r}")
    if problem.bc == 'original' and (problem.select_start is not None
                                     or problem.select_end is not None):
        raise ParameterError("select_start and select_end choose the pinned states of "
                             "bc='approx'; bc='original' takes the eigenspace rows instead")
    P.check_progress(problem.progress)
    if not isinstance(problem.meta, dict):
        raise ParameterError(f'meta must be a dict, got {type(problem.meta).__name__}')
    taken = sorted(k for k in problem.meta if k in SOLVER_META)
    if taken:
        raise ParameterError(f'meta key {taken[0]!r} is written by the solver; name your '
                             f'entries otherwise (the solver writes {", ".join(SOLVER_META)})')
    try:        # as save_npz writes it (numpy scalars and arrays converted)
        json.dumps(jsonable(problem.meta))
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'meta must be JSON-serialisable (it is saved with the '
                             f'result): {exc}') from None


def prepare(problem: Problem):
    """Validated pieces of a problem: (inverse model, zero dynamics, grid, bc, info).

    The zero dynamics are None where double precision does not resolve them and the
    problem does not need them (bc='approx' with pre and post given); info then says
    so under 'zero_dynamics' ('resolved': False and the reason).
    """
    _check_problem(problem)
    model, z_d = problem.model, problem.z_d
    h = P.get('step').check(problem.step)
    for name in ('pre', 'post', 'bc', 'tol', 'max_iter', 'u_max'):   # as the CLI and nodes
        P.get(name).check(getattr(problem, name))
    # a move shorter than two steps is not resolved by the grid (1e-300 s overflowed
    # z_d's derivatives into a non-finite residual)
    moves = np.atleast_1d(getattr(z_d, 'segment_durations', z_d.tf - z_d.t0))
    if moves.min() < 2 * h:
        raise ParameterError(f'the motion {"has a segment of" if moves.size > 1 else "lasts"} '
                             f'{moves.min():.3g} s, less than two steps of {h:g} s: give a '
                             'longer duration or a smaller step')
    d = problem.defaults()
    level = problem.servo_level()
    inv = InverseModel(model, z_d, level)
    # the shortest grid the request can have (an automatic pre/post counted as 0) must
    # fit before the zero dynamics are computed (N = 200: 18 s of eig before the refusal)
    shortest = z_d.tf - z_d.t0 + max(problem.pre, 0.0) + max(problem.post, 0.0)
    check_memory(problem, inv, SimpsonGrid(z_d.t0 - max(problem.pre, 0.0),
                                           z_d.tf + max(problem.post, 0.0),
                                           max(int(math.ceil(shortest / h - 1e-9)), 1)),
                 shortest=True)
    try:
        zd = zero_dynamics(inv, z_d.z0)
        # under gravity the rest shape, and so the zero dynamics, depend on the output
        zd_end = (zero_dynamics(inv, z_d.zf)
                  if getattr(model, 'rest_depends_on_output', False)
                  and np.any(np.asarray(z_d.zf) != np.asarray(z_d.z0)) else zd)
    except UnresolvedZeroDynamicsError as exc:
        # the approximated conditions pin states to the rest and the horizon is given:
        # nothing below needs the zero dynamics (README "Zero dynamics", N = 40)
        if problem.bc != 'approx' or problem.pre < 0 or problem.post < 0:
            raise
        zd = zd_end = None
        zd_info = zd_end_info = unresolved_summary(str(exc))
    if zd is None:
        pre, post = _round_to_steps(problem.pre, h), _round_to_steps(problem.post, h)
    else:
        zd_info, zd_end_info = zd.summary(), zd_end.summary()
        sigma = min(zd.horizon_rate, zd_end.horizon_rate)
        pre = (_automatic_horizon('pre', sigma, h) if problem.pre < 0
               else _round_to_steps(problem.pre, h))
        post = (_automatic_horizon('post', sigma, h) if problem.post < 0
                else _round_to_steps(problem.post, h))
    T0, Tf = z_d.t0 - pre, z_d.tf + post
    K = int(round((Tf - T0) / h))
    if abs(K * h - (Tf - T0)) > 1e-9 * max(1.0, Tf - T0):
        # duration not a multiple of h: keep h, stretch the post-actuation to fit
        K = int(math.ceil((Tf - T0) / h - 1e-9))
        Tf = T0 + K * h
        post = Tf - z_d.tf
    grid = SimpsonGrid(T0, Tf, K)
    bc = build_boundary_conditions(inv, zd, problem.bc, T0, Tf,
                                   problem.select_start if problem.select_start is not None
                                   else d['select_start'],
                                   problem.select_end if problem.select_end is not None
                                   else d['select_end'], zd_end=zd_end, step=grid.h)
    info = {'pre': pre, 'post': post, 'T0': T0, 'Tf': Tf, 'step': grid.h, 'intervals': K,
            'level': level, 'bc': problem.bc, 'bc_rows': bc.description,
            'zero_dynamics': zd_info, 'zero_dynamics_end': zd_end_info}
    return inv, zd, grid, bc, info


#: after a spurious (zig-zag) solution, 'auto' retries from the rigid motion with the
#: horizon stretched by this factor, then with half the step (README "Initial guess")
SPURIOUS_HORIZON_FACTOR = 1.3


def _strategies(problem: Problem):
    """The attempts of guess='auto', in order: (label, problem) pairs, built lazily
    from the previous failure (a spurious solution adds the horizon and step retries)."""
    guesses = [k for k in getattr(problem.model, 'initial_guesses', ('rigid',))
               if not (k == 'coarse' and problem.model.N <= COARSE_ELEMENTS)]
    if coarse_first(problem.model):
        # fine ANCF meshes: the coarse-mesh solution first (one factorisation instead
        # of three); whatever stops it, the rigid motion comes next
        yield 'coarse', replace(problem, guess='coarse')
        guesses = [k for k in guesses if k != 'coarse']
    elif quasi_static_first(problem):
        # coarser ANCF meshes: the rigid motion with its quasi-static deflection first
        # (N = 4: 2 -> 1 factorisations for 0 -> 30 deg in 1 s); whatever stops it, or
        # too large a deflection (GuessNotUsed: not counted as an attempt), the rigid
        # motion comes next
        yield 'quasi-static', replace(problem, guess='quasi-static')
    guesses = [k for k in guesses if k != 'quasi-static']
    exc = yield 'rigid', replace(problem, guess='rigid')
    if isinstance(exc, SpuriousSolutionError) and exc.horizon is not None:
        pre, post = (SPURIOUS_HORIZON_FACTOR * x for x in exc.horizon)
        exc = yield (f'rigid, pre/post x{SPURIOUS_HORIZON_FACTOR:g}',
                     replace(problem, guess='rigid', pre=pre, post=post))
        if isinstance(exc, SpuriousSolutionError) and problem.step / 2 >= P.get('step').min:
            exc = yield 'rigid, step / 2', replace(problem, guess='rigid',
                                                     step=problem.step / 2)
    for kind in guesses[1:]:
        exc = yield kind, replace(problem, guess=kind)


def solve(problem: Problem) -> Result:
    """Stable inversion of ``problem``; see the module docstring.

    With ``guess='auto'`` one driver tries a list of strategies (``_strategies``):
    on ANCF meshes of COARSE_FIRST_MIN elements or more the coarse-mesh solution,
    below them (approximated conditions) the quasi-static guess where its deflection
    is small enough (else it is not used, ``GuessNotUsed``, and listed in
    meta['guesses_not_used']); the rigid motion; after a spurious zig-zag solution
    the same with a longer horizon and then a halved step; then the model's other
    guesses (ANCF: mesh continuation, the paper's stiff-arm guess; README "Initial
    guess"). The
    attempts are listed in meta['attempts']. A divergence that marks the request
    itself as beyond the arm (``DivergenceError.infeasible``, see
    ``explain_divergence``) ends the retries: the error lists the attempts made.
    """
    _check_problem(problem)
    guesses = getattr(problem.model, 'initial_guesses', ('rigid',))
    if problem.guess != 'auto' or problem.initial_guess is not None or len(guesses) < 2:
        return _solve(problem)
    errors, unused = [], []
    plan = _strategies(problem)
    label, attempt = next(plan)
    while True:
        try:
            res = _solve(attempt)
        except GuessNotUsed as exc:      # not tried: no attempt of the request
            unused.append(f'{label}: {exc}')
            failure = exc
        except DivergenceError as exc:
            errors.append(f'{label}: {exc}')
            # only a divergence from the rigid motion marks the request as beyond the arm
            # (the coarse guess diverges with its coarse sub-problem)
            if exc.infeasible and label.startswith('rigid'):
                # the request itself is beyond the arm: every guess near the rigid
                # motion meets the same deformation, so stop here
                rest = [k for k in guesses if k != 'rigid' and f'{k}:' not in ' '.join(errors)]
                note = (f" Not tried: guess {', '.join(repr(k) for k in rest)} (no guess near "
                        f"the rigid motion helps here; give guess='{rest[-1]}' to try anyway)."
                        if rest else '')
                msg = (f'{exc}.{note}' if len(errors) == 1 else
                       'stable inversion failed:\n  ' + '\n  '.join(errors) + '.' + note)
                msg += _zigzag_hint(problem, errors)
                raise DivergenceError(msg, exc.history, exc.last, reason=exc.reason,
                                      report=exc.report, infeasible=True,
                                      attempts=errors) from None
            failure = exc
        except ConvergenceError as exc:
            errors.append(f'{label}: {exc}')
            failure = exc
        else:
            res.meta['attempts'] = errors + [f'{label}: converged']
            if unused:
                res.meta['guesses_not_used'] = unused
            return res
        try:
            label, attempt = plan.send(failure)
        except StopIteration:
            break
    raise ConvergenceError('stable inversion failed from every initial guess:\n  '
                           + '\n  '.join(errors) + _zigzag_hint(problem, errors))


def _zigzag_hint(problem: Problem, errors) -> str:
    """Advice where the approximated conditions met spurious zig-zag solutions at the
    position level: the eigenspace conditions fix the grid's own modes (e.g. the ANCF
    arm with rayleigh_beta >= 1e-4, README "Boundary conditions on the grid")."""
    if problem.bc != 'approx' or problem.servo_level() != 'position' \
            or not any('spurious solution' in e for e in errors):
        return ''
    return ("\n  With bc='approx' (positions pinned) the grid's zig-zag modes are not all "
            "fixed for this arm; bc='original' takes the boundary rows from the grid's own "
            'modes and may solve it.')


def _solve(problem: Problem) -> Result:
    """One attempt with the initial guess the problem names (``_attempt``); a solve that
    runs out of memory ends in MemoryLimitError (check_memory refuses most before)."""
    try:
        return _attempt(problem)
    except MemoryError as exc:
        raise MemoryLimitError(
            f'the solve ran out of memory ({str(exc) or "MemoryError"}): give a larger step, '
            'fewer elements, or a shorter duration or pre/post') from None
    except np.linalg.LinAlgError as exc:
        # a dense point system of the model singular to working precision (e.g. a link
        # of 1e-300 m, whose mass matrix is 0): not a traceback from numpy
        raise SingularInverseError(
            f'the model is numerically singular for this request ({exc}): its mass matrix '
            'or point equations cannot be solved; check the arm parameters (lengths, '
            'masses, stiffness) for values far from a real arm') from None


# The process settings of an attempt, setup and coarse guess included (runtime.py):
# small dense blocks, so OpenBLAS threads only cost; freed blocks reused, not faulted
# in again; no transparent huge pages (their direct compaction costs more than they
# gain). Around Newton alone they left the setup's arrays (N = 10: 0.1 GB of grid
# index arrays, the coarse solve) to fault in page by page: N = 10 0.90-1.02 ->
# 0.84-0.89 s, N = 20 2.88-2.93 -> 2.67-2.71 s.
@single_blas_thread()
@keep_freed_memory()
@no_huge_pages()
def _attempt(problem: Problem) -> Result:
    """One attempt with the initial guess the problem names."""
    t_start = time.perf_counter()
    report = problem.progress or (lambda stage, frac: None)
    report('setup', 0.0)
    inv, zd, grid, bc, info = prepare(problem)
    check_rate_bound(problem, inv, grid)
    if problem.pre < 0 or problem.post < 0:   # else prepare checked this grid already
        check_memory(problem, inv, grid)
    disc = Discretisation(inv, grid, bc)
    continuation = None
    if problem.initial_guess is not None:
        try:
            X0 = P.real_array('initial_guess', problem.initial_guess).ravel()
        except (TypeError, ValueError):
            kind = type(problem.initial_guess).__name__
            raise ParameterError(f'initial_guess must be an array of {disc.size} real numbers '
                                 f"(the grid's unknowns), got {kind}") from None
        if not np.all(np.isfinite(X0)):
            raise ParameterError('initial_guess must be finite')
    else:
        X0, continuation = initial_guess(problem, inv, grid, info)
    if X0.size != disc.size:
        raise ParameterError(f'initial_guess has {X0.size} entries, the grid needs {disc.size}')
    t_setup = time.perf_counter() - t_start

    def progress(it, fnorm):
        report('newton', min(1.0, it / max(problem.max_iter, 1)))

    try:
        X, rep, lu, D = newton(disc.residual, disc.jacobian, X0, tol=problem.tol,
                               max_iter=problem.max_iter, progress=progress,
                               name=f'stable inversion of {problem.model.name}',
                               weights=step_weights(inv, grid),
                               error_of=newton_error(inv, grid),
                               structure=disc.block_structure(),
                               block_jacobian=disc.block_jacobian)
    except ConvergenceError as exc:
        # Best diagnostic: does the last iterate run into the singular inverse?
        if exc.last is not None and np.all(np.isfinite(exc.last)):
            try:
                check_regular(inv, grid.t, exc.last.reshape(grid.npts, inv.nx))
            except SingularInverseError as sing:
                err = SingularInverseError(f'{exc}; {sing}')
                err.report = getattr(exc, 'report', None)
                raise err from None
        if isinstance(exc, DivergenceError):
            raise explain_divergence(exc, problem,
                                     (continuation or {}).get('guess', 'initial guess')) from None
        raise
    Pts = X.reshape(grid.npts, inv.nx)
    if not np.all(np.isfinite(Pts)):
        raise SingularInverseError('the solution is not finite')
    check_regular(inv, grid.t, Pts)
    u, du = _input_from_solution(inv, grid, Pts)
    try:
        check_smooth(u, grid.t, problem.z_d)
    except SpuriousSolutionError as exc:
        exc.horizon = (info['pre'], info['post'])
        raise
    if problem.u_max > 0 and np.abs(u).max() > problem.u_max:
        k = int(np.argmax(np.abs(u).max(axis=1)))
        unit = 'rad/s' if problem.model.input_kind == 'velocity' else 'N m'
        raise ActuatorLimitError(
            f'the trajectory is too fast for the actuator: u_ffw reaches '
            f'{np.abs(u[k]).max():.4g} {unit} at t = {grid.t[k]:.3f} s, u_max = '
            f'{problem.u_max:g} {unit}; ask for a longer duration or a smaller motion')
    q, v = Pts[:, :inv.n], Pts[:, inv.n:2 * inv.n]
    report('done', 1.0)
    meta = {'model': problem.model.describe(), 'trajectory': problem.z_d.describe(),
            'input_kind': problem.model.input_kind, 'solver': 'simpson_bvp',
            **info, 'unknowns': disc.size, 'lu_nnz': factor_nnz(lu),
            'newton': rep.as_dict(), 'setup_time_s': t_setup, 'continuation': continuation,
            'condition_estimate': (condition_estimate(lu, D, disc, X)
                                   if problem.estimate_condition else None),
            'solve_time_s': time.perf_counter() - t_start, **problem.meta}
    # The servo constraint holds exactly at the nodes (position level) or along
    # the grid (acceleration level); its size at the midpoints measures the
    # discretisation error and flags a spurious discrete solution.
    meta['midpoint_servo_error_deg'] = float(np.degrees(np.abs(output_error(
        problem.model.output(q[1::2]), problem.z_d(grid.t[1::2]))).max()))
    gamma, gamma_rate = problem.model.joint_motion(q, v)
    extras = {'w': Pts[:, 2 * inv.n:3 * inv.n], 'effort': Pts[:, 3 * inv.n + inv.nc:],
              'lam': Pts[:, 3 * inv.n:3 * inv.n + inv.nc], 'u_dot': du,
              'joint_angle': gamma, 'joint_rate': gamma_rate}
    return Result(t=grid.t, u=u, q=q, v=v, z=problem.model.output(q), z_d=problem.z_d(grid.t),
                  meta=meta, extras=extras)


def step_weights(inv: InverseModel, grid: SimpsonGrid) -> np.ndarray:
    """Newton step norm weights: 1 on the differential unknowns (q, v), 1e-300 on w, mu.

    The algebraic unknowns follow from (q, v); their first corrections carry the
    unresolved stiff modes and would dominate an unweighted norm.
    """
    w = np.full((grid.npts, inv.nx), 1e-300)
    w[:, :2 * inv.n] = 1.0
    return w.ravel()


def newton_error(inv: InverseModel, grid: SimpsonGrid):
    """Newton's error measure of a correction dX at X: the larger of the change of
    u_ffw (max, relative to max |u_ffw|, at least INPUT_FLOOR) and of q (max, relative
    to 1 + |q|).

    What the result is for: u_ffw and the output h(q). u_ffw is a derivative of
    Gamma(q) (or the effort itself), so it is ~1/h more sensitive than q; the
    velocities carry the unresolved stiff modes of the ANCF arm, whose corrections
    level off at ~1e-8 while u_ffw is settled (README "Newton").
    """
    n, nx, npts = inv.n, inv.nx, grid.npts

    def error_of(X, dX):
        P0, dP = X.reshape(npts, nx), dX.reshape(npts, nx)
        if inv.model.input_kind == 'torque':
            u0, du = P0[:, 3 * n + inv.nc:], dP[:, 3 * n + inv.nc:]
        else:
            # the spline's derivative is linear in its values: one spline of the
            # change of Gamma gives the change of u_ffw
            g0 = np.unwrap(inv.model.actuated_coordinate(P0[:, :n])[0], axis=0)
            g1 = np.unwrap(inv.model.actuated_coordinate(P0[:, :n] + dP[:, :n])[0], axis=0)
            u0 = knot_derivatives(grid.t, g0)[0]
            du = knot_derivatives(grid.t, g1 - g0)[0]
        eu = np.abs(du).max() / max(np.abs(u0).max(), INPUT_FLOOR)
        eq = np.max(np.abs(dP[:, :n]) / (1.0 + np.abs(P0[:, :n])))
        return float(max(eu, eq))
    return error_of


def factor_nnz(lu) -> int:
    """Stored entries of the last factor: SuperLU's ``nnz`` (L and U in its supernodal
    storage) or the structured factor's ``nnz``. (Not ``L.nnz + U.nnz``: building the
    L and U matrices costs 0.4 s at N = 10.)"""
    return int(lu.nnz)


def condition_estimate(lu, D, disc, X) -> float:
    """1-norm condition estimate of the row-scaled Jacobian J at X: ||J||_1 exactly (the
    largest column sum; J is at hand) times Hager's estimate of ||J^-1||_1 through the
    LU (Higham's onenormest with one column, t = 1, as LAPACK's xGECON: 4 solves where
    t = 2 took 8 for the same estimate on the ANCF arm; a lower bound, in tests within
    a factor of 3 of the exact value)."""
    import scipy.sparse.linalg as spla

    from .newton import _row_scaled
    from .structured import StructuredLU

    if isinstance(lu, StructuredLU):     # ||J||_1 from the blocks: no CSC layout needed
        buf, _ = disc.block_jacobian(X).scaled_blocks(D)
        norm1 = float(disc.block_structure().column_abs_sums(buf).max())
    else:
        norm1 = float(abs(_row_scaled(disc.jacobian(X), D)).sum(axis=0).max())
    inv = spla.LinearOperator((disc.size, disc.size), matvec=lu.solve,
                              rmatvec=lambda b: lu.solve(b, 'T'), dtype=float)
    return norm1 * float(spla.onenormest(inv, t=1))


