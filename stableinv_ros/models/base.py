"""The model interface the inverse model, the simulator and the nodes rely on.

A model is a holonomic multibody system in the form of the paper's eqs. (1)-(4)
with Z = I (velocities are the time derivatives of the coordinates):

    q' = v                                                     (1)
    M(q) v' = f(q, v, t) + C(q)^T lam + B(q) tau               (2)
    c(q) = 0,   c in R^nc                                      (3)
    z = h(q),   z in R^m                                       (4)

``f`` collects applied minus Coriolis/centrifugal forces (the paper's q - k).
``tau`` is the generalised actuator effort. For a torque-driven model the input is
u = tau. For a *velocity-controlled* actuator (the ANCF arm, paper eq. 37) the
input is the velocity u = d/dt Gamma(q) of an actuated coordinate Gamma(q); tau
is then the reaction of that velocity constraint and B(q) = dGamma/dq^T.

Every method is vectorised over a set of K evaluation points (grid nodes and
midpoints): ``q`` and ``v`` have shape (K, n), ``t`` shape (K,), and the returned
arrays carry K as their leading axis. Jacobians are analytic and dense per point;
``sparsity()`` tells the discretisation which entries can be non-zero so that the
sparse BVP Jacobian is assembled from its block structure without explicit zeros.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .. import params as P
from ..params import real_array


def unit_vector(name: str, value) -> np.ndarray:
    """A non-zero finite 2-vector scaled to length 1 (e.g. the direction of gravity)."""
    try:
        v = real_array(name, value)
        ok = v.shape == (2,) and bool(np.all(np.isfinite(v))) and np.abs(v).max() > 0
    except ParameterError:
        ok = False
    if not ok:
        raise ParameterError(f'{name} must be a non-zero finite 2-vector of real numbers, '
                             f'got {value!r}')
    v = v / np.abs(v).max()          # first to max 1: the norm of (1e200, 1e200) overflows
    return v / np.linalg.norm(v)


def arm_number(name: str, value, table_name: str) -> float:
    """Constructor argument ``name`` as a float in the range of the ``params.py``
    parameter ``table_name`` (the range the CLI and the nodes take; a bool is no
    number); ParameterError naming both otherwise."""
    p = P.get(table_name)
    alias = '' if name == table_name else f' ({table_name} in params.py)'
    unit = f' {p.unit}' if p.unit else ''
    try:
        if isinstance(value, bool):
            raise TypeError
        v = float(value)
        p.check(v)
    except (TypeError, ValueError, ParameterError):
        raise ParameterError(f'{name} must be a number {p.range_text()}{unit}{alias}, '
                             f'got {value!r}') from None
    return v


@dataclass(frozen=True)
class Sparsity:
    """Boolean (n, n) patterns of the per-point Jacobian blocks.

    ``mass``: entries of M(q) (and of d(M w)/dq); ``forces_q``/``forces_v``:
    entries of df/dq, df/dv; ``reaction_q``: entries of d(C^T lam + B tau)/dq.
    """

    mass: np.ndarray
    forces_q: np.ndarray
    forces_v: np.ndarray
    reaction_q: np.ndarray


class MultibodyModel(ABC):
    """Abstract model; see the module docstring for the equations."""

    #: short machine name used on the command line and in result metadata
    name: str = 'model'
    #: number of coordinates q
    n: int
    #: number of geometric constraints c(q)
    nc: int
    #: number of inputs (= number of outputs)
    m: int
    #: 'torque' (u = tau) or 'velocity' (u = d/dt Gamma(q), paper eq. 37)
    input_kind: str = 'torque'
    #: True when M does not depend on q (then d(M w)/dq = 0)
    constant_mass: bool = False
    #: True when the joint constraints c(q) are linear: C = dc/dq is constant and
    #: d(C^T lam)/dq = 0 (the simulator then keeps C instead of asking for it)
    linear_constraints: bool = False
    #: Newton starting points this model offers (``inversion.solve.initial_guess``);
    #: 'auto' tries them in this order
    initial_guesses: tuple = ('rigid',)
    #: default step of the forward simulation [s]
    default_sim_step: float = 1e-3
    #: True where /joint_states reports q itself (minimal coordinates)
    joints_are_coordinates: bool = False

    @property
    def rest_depends_on_output(self) -> bool:
        """True where the rest shape (and the zero dynamics) depend on the output z,
        as under gravity; the inversion then linearises at both ends."""
        return bool(getattr(self, 'gravity', 0.0))

    # -- inertia -----------------------------------------------------------
    @abstractmethod
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), shape (K, n, n) for q of shape (K, n)."""

    def mass_matrix_dq(self, q: np.ndarray, w: np.ndarray) -> np.ndarray:
        """d(M(q) w)/dq, shape (K, n, n); zero for a constant mass matrix."""
        if self.constant_mass:
            return np.zeros((q.shape[0], self.n, self.n))
        raise NotImplementedError(f'{self.name}: mass_matrix_dq must be implemented '
                                  'for a configuration-dependent mass matrix')

    # -- forces --------------------------------------------------------------
    @abstractmethod
    def forces(self, q: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
        """f(q, v, t) = applied minus Coriolis/centrifugal forces, shape (K, n)."""

    @abstractmethod
    def forces_jacobian(self, q, v, t) -> tuple[np.ndarray, np.ndarray]:
        """(df/dq, df/dv), each of shape (K, n, n)."""

    # -- geometric constraints (paper eq. 3) ---------------------------------
    def constraints(self, q: np.ndarray) -> np.ndarray:
        """c(q), shape (K, nc)."""
        return np.zeros((q.shape[0], 0))

    def constraint_jacobian(self, q: np.ndarray) -> np.ndarray:
        """C(q) = dc/dq, shape (K, nc, n)."""
        return np.zeros((q.shape[0], 0, self.n))

    def constraint_reaction_dq(self, q: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """d(C(q)^T lam)/dq, shape (K, n, n); zero for linear constraints."""
        return np.zeros((q.shape[0], self.n, self.n))

    def constraint_curvature(self, q, v):
        """Acceleration-level term (dC/dq v) v of c, with its q and v Jacobians.

        Returns (value (K, nc), d/dq (K, nc, n), d/dv (K, nc, n)); zero for linear
        constraints. Needed only by the acceleration-level (index-1) formulation.
        """
        K = q.shape[0]
        return (np.zeros((K, self.nc)), np.zeros((K, self.nc, self.n)),
                np.zeros((K, self.nc, self.n)))

    # -- actuation -------------------------------------------------------------
    @abstractmethod
    def input_matrix(self, q: np.ndarray) -> np.ndarray:
        """B(q), shape (K, n, m)."""

    def input_matrix_dq(self, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """d(B(q) tau)/dq, shape (K, n, n); zero for a constant B."""
        return np.zeros((q.shape[0], self.n, self.n))

    def actuated_coordinate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Gamma(q) (K, m), dGamma/dq (K, m, n)): the coordinate the actuator drives.

        For a velocity-controlled actuator the input is u = d/dt Gamma(q).
        """
        raise NotImplementedError(f'{self.name} has no actuated coordinate')

    def joint_motion(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Gamma(q) (K, m), dGamma/dq v (K, m)): the actuated joints' angle and rate.

        Models without ``actuated_coordinate`` have a constant selection input
        matrix (the two-link arm), Gamma = B^T q.
        """
        try:
            gamma, dgamma = self.actuated_coordinate(q)
            rate = np.einsum('kmn,kn->km', dgamma, v)
        except NotImplementedError:
            B = self.input_matrix(q[:1])[0]
            gamma, rate = q @ B, v @ B
        return np.asarray(gamma).reshape(q.shape[0], -1), np.asarray(rate).reshape(q.shape[0], -1)

    # -- output (paper eq. 4) ------------------------------------------------
    @abstractmethod
    def output(self, q: np.ndarray) -> np.ndarray:
        """z = h(q), shape (K, m)."""

    @abstractmethod
    def output_jacobian(self, q: np.ndarray) -> np.ndarray:
        """H(q) = dh/dq, shape (K, m, n)."""

    def output_curvature(self, q, v):
        """(dH/dq v) v with its q and v Jacobians: ((K, m), (K, m, n), (K, m, n)).

        Needed only by the acceleration-level (index-1) formulation.
        """
        raise NotImplementedError(f'{self.name}: output curvature not available')

    def output_acceleration(self, q, v, w):
        """z'' = H(q) w + (dH/dq v) v, with its q, v and w Jacobians.

        Returns (value (K, m), d/dq (K, m, n), d/dv (K, m, n), d/dw (K, m, n)).
        Used by the acceleration-level servo constraint and the velocity-level
        consistency rows. The default builds it from ``output_jacobian`` and
        ``output_curvature``: with S(v) = v^T h'' v, dS/dv = 2 h'' v, so
        d(H w)/dq = h'' w = (dS/dv at v = w) / 2.
        """
        val, dq, dv = self.output_curvature(q, v)
        H = self.output_jacobian(q)
        Hw_q = 0.5 * self.output_curvature(q, w)[2]
        return val + np.einsum('kij,kj->ki', H, w), dq + Hw_q, dv, H

    def constraint_acceleration(self, q, v, w):
        """c'' = C(q) w + (dC/dq v) v with its q, v and w Jacobians (as output_acceleration)."""
        val, dq, dv = self.constraint_curvature(q, v)
        C = self.constraint_jacobian(q)
        Cw_q = 0.5 * self.constraint_curvature(q, w)[2]
        return val + np.einsum('kij,kj->ki', C, w), dq + Cw_q, dv, C

    # -- rest configurations -------------------------------------------------
    @abstractmethod
    def equilibrium(self, z: np.ndarray) -> np.ndarray:
        """Rest configuration q_eq (n,) whose output is z (m,), with v = 0, u = 0."""

    def output_value(self, z) -> np.ndarray:
        """z as the model's m finite output values (m,) [rad]; ParameterError otherwise
        (the rest states take one output value per output, not any array)."""
        try:
            a = np.atleast_1d(real_array('z', z, 'rad'))
            ok = a.shape == (self.m,) and bool(np.all(np.isfinite(a)))
        except ParameterError:
            ok = False
        if not ok:
            raise ParameterError(f'the output z must be {self.m} finite value(s) [rad], '
                                 f'got {z!r}')
        return a

    def _replaced(self, current: dict, changes: dict):
        """A model of this class from its constructor arguments ``current`` with
        ``changes``; ParameterError naming an argument it does not take."""
        unknown = sorted(set(changes) - set(current))
        if unknown:
            raise ParameterError(f'{unknown[0]!r} is no parameter of {type(self).__name__}; '
                                 f"it takes {', '.join(current)}")
        return type(self)(**{**current, **changes})

    def static_state(self, z) -> tuple[np.ndarray, np.ndarray]:
        """(q (n,), mu = [lam (nc), tau (m)]) at rest with output z: the equilibrium
        and the reactions and efforts that hold it (zero without external loads)."""
        return self.equilibrium(z), np.zeros(self.nc + self.m)

    def equilibria(self, z: np.ndarray) -> np.ndarray:
        """Rest configurations for outputs z (K, m), shape (K, n); override to vectorise."""
        return np.array([self.equilibrium(zk) for zk in np.atleast_2d(z)])

    # -- structure -------------------------------------------------------------
    def sparsity(self) -> Sparsity:
        """Structural non-zeros of the per-point Jacobian blocks (default: dense)."""
        full = np.ones((self.n, self.n), dtype=bool)
        return Sparsity(mass=full, forces_q=full, forces_v=full, reaction_q=full)

    def coordinate_names(self) -> list[str]:
        """Human-readable names of q, length n."""
        return [f'q{i}' for i in range(self.n)]

    def describe(self) -> dict:
        """Parameters for result metadata (JSON-serialisable)."""
        return {'name': self.name, 'n': self.n, 'nc': self.nc, 'm': self.m,
                'input_kind': self.input_kind}
