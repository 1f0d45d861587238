"""The servo-constraint inverse model (paper eqs. 5-8) as point equations.

At every collocation point the unknowns are

    x = [q (n), v (n), w (n), mu (p)],   mu = [lam (nc), tau (m)],   p = nc + m,

with w = v' the accelerations and tau the actuator effort (u = tau for a torque
input; for a velocity-controlled actuator tau is the reaction of u = Gamma' and u
follows from the solution). The point equations are the equations of motion (6)

    M(q) w - f(q, v, t) - C(q)^T lam - B(q) tau = 0                     (n rows)

and the algebraic equations (7)-(8), the geometric constraints and the servo
constraint s = h(q) - z_d(t), at one of two levels:

* ``'position'``: c(q) = 0, h(q) - z_d(t) = 0 (index 3; the form that works for
  the ANCF arm, whose relative degree is 4);
* ``'acceleration'``: c'' = 0, h'' - z_d''(t) = 0 (index 1; the position and
  velocity levels are then imposed as boundary conditions at T0).

The kinematic equations q' = v, v' = w are the collocation's business.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..models.base import MultibodyModel
from ..trajectories import Trajectory

LEVELS = ('position', 'acceleration')


@dataclass
class PointJacobian:
    """Dense per-point Jacobian blocks of the point equations, leading axis K.

    Rows: dyn (n) = equations of motion, alg (p) = algebraic equations.
    ``dyn_q`` (K, n, n), ``dyn_v`` (K, n, n), ``dyn_w`` (K, n, n), ``dyn_mu`` (K, n, p),
    ``alg_q`` (K, p, n), ``alg_v`` (K, p, n), ``alg_w`` (K, p, n).
    (The algebraic equations never depend on mu.)
    """

    dyn_q: np.ndarray
    dyn_v: np.ndarray
    dyn_w: np.ndarray
    dyn_mu: np.ndarray
    alg_q: np.ndarray
    alg_v: np.ndarray
    alg_w: np.ndarray


#: what the inverse model uses of a desired output (the trajectories' common interface)
_TRAJECTORY_INTERFACE = ('m', 't0', 'tf', 'z0', 'zf', 'describe')


def check_model_and_output(model, z_d):
    """ParameterError unless ``model`` is a MultibodyModel and ``z_d`` a desired output
    (the trajectories' interface) with one entry per output of the model."""
    if not isinstance(model, MultibodyModel):
        raise ParameterError(f'model must be a MultibodyModel (e.g. AncfManipulator(...), '
                             f'TwoArm()), got {model!r}')
    if not all(hasattr(z_d, a) for a in _TRAJECTORY_INTERFACE) or not callable(z_d):
        raise ParameterError(f'z_d must be a trajectory (RestToRest, Waypoints or '
                             f'SampledTrajectory of stableinv_ros.trajectories), got {z_d!r}')
    if z_d.m != model.m:
        raise ParameterError(f'z_d has {z_d.m} outputs, the model {model.name} has '
                             f'{model.m}: give one desired output per output')


class InverseModel:
    """Servo-constraint DAE of ``model`` for the desired output ``z_d``."""

    def __init__(self, model: MultibodyModel, z_d: Trajectory, level: str = 'position'):
        if level not in LEVELS:
            raise ParameterError(f"level must be one of {', '.join(LEVELS)}, got {level!r}")
        check_model_and_output(model, z_d)
        self.model = model
        self.z_d = z_d
        self.level = level
        self.n, self.nc, self.m = model.n, model.nc, model.m
        self.p = self.nc + self.m
        self.nx = 3 * self.n + self.p

    # -- unknown layout ----------------------------------------------------
    def split(self, X: np.ndarray):
        """Views (q, v, w, lam, tau) of X of shape (K, nx)."""
        n, nc = self.n, self.nc
        return (X[:, :n], X[:, n:2 * n], X[:, 2 * n:3 * n],
                X[:, 3 * n:3 * n + nc], X[:, 3 * n + nc:])

    def reaction_matrix(self, q: np.ndarray) -> np.ndarray:
        """G(q)^T = [C(q)^T, B(q)], shape (K, n, p): how mu enters eq. (6)."""
        C = self.model.constraint_jacobian(q)
        B = self.model.input_matrix(q)
        return np.concatenate([np.swapaxes(C, 1, 2), B], axis=2)

    # -- residuals -----------------------------------------------------------
    def dynamics(self, t, X):
        """Residual of eq. (6) at each point, shape (K, n)."""
        q, v, w, lam, tau = self.split(X)
        model = self.model
        if model.constant_mass:   # one product, not M copied to every point (N = 10: 22 MB)
            Mw = w @ model.mass_matrix(q[:1])[0].T
        else:
            Mw = np.einsum('kij,kj->ki', model.mass_matrix(q), w)
        GT = self.reaction_matrix(q)
        mu = X[:, 3 * self.n:]
        return Mw - model.forces(q, v, t) - np.einsum('kij,kj->ki', GT, mu)

    def servo_reference(self, t) -> np.ndarray:
        """What the servo rows compare with: z_d(t) or z_d''(t) by level, (K, m)."""
        return self.z_d(t) if self.level == 'position' else self.z_d(t, 2)

    def algebraic(self, t, X, ref=None):
        """Residual of eqs. (7)-(8) at the chosen level, shape (K, p).

        ``ref``: ``servo_reference(t)`` if already computed (the grid is fixed).
        """
        q, v, w = X[:, :self.n], X[:, self.n:2 * self.n], X[:, 2 * self.n:3 * self.n]
        model = self.model
        ref = self.servo_reference(t) if ref is None else ref
        if self.level == 'position':
            return np.concatenate([model.constraints(q), model.output(q) - ref], axis=1)
        c2 = model.constraint_acceleration(q, v, w)[0]
        h2 = model.output_acceleration(q, v, w)[0]
        return np.concatenate([c2, h2 - ref], axis=1)

    # -- Jacobians -------------------------------------------------------------
    def jacobian(self, t, X) -> PointJacobian:
        """Analytic per-point Jacobian blocks of ``dynamics`` and ``algebraic``."""
        q, v, w, lam, tau = self.split(X)
        model = self.model
        K, n = q.shape
        fq, fv = model.forces_jacobian(q, v, t)
        # the terms a model declares zero are not formed (each is a dense (K, n, n))
        dyn_q = -fq
        if model.constant_mass:
            M = np.broadcast_to(model.mass_matrix(q[:1])[0], (K, n, n))
        else:
            M = model.mass_matrix(q)
            dyn_q += model.mass_matrix_dq(q, w)
        if type(model).constraint_reaction_dq is not MultibodyModel.constraint_reaction_dq:
            dyn_q -= model.constraint_reaction_dq(q, lam)
        dyn_q -= model.input_matrix_dq(q, tau)
        dyn_mu = -self.reaction_matrix(q)
        if self.level == 'position':
            alg_q = np.concatenate([model.constraint_jacobian(q), model.output_jacobian(q)], axis=1)
            alg_v = np.zeros((K, self.p, n))
            alg_w = np.zeros((K, self.p, n))
        else:
            _, cq, cv, cw = model.constraint_acceleration(q, v, w)
            _, hq, hv, hw = model.output_acceleration(q, v, w)
            alg_q = np.concatenate([cq, hq], axis=1)
            alg_v = np.concatenate([cv, hv], axis=1)
            alg_w = np.concatenate([cw, hw], axis=1)
        return PointJacobian(dyn_q=dyn_q, dyn_v=-fv, dyn_w=M, dyn_mu=dyn_mu,
                             alg_q=alg_q, alg_v=alg_v, alg_w=alg_w)

    # -- structure ---------------------------------------------------------------
    def patterns(self):
        """Boolean patterns of the PointJacobian blocks (per point), for sparse assembly."""
        sp = self.model.sparsity()
        n, p = self.n, self.p
        dyn_q = sp.mass | sp.forces_q | sp.reaction_q
        if not self.model.constant_mass:
            dyn_q = dyn_q | sp.mass
        dense_np = np.ones((n, p), dtype=bool)
        dense_pn = np.ones((p, n), dtype=bool)
        if self.level == 'position':
            alg_v = np.zeros((p, n), dtype=bool)
            alg_w = np.zeros((p, n), dtype=bool)
        else:
            alg_v = alg_w = dense_pn
        return PointJacobian(dyn_q=dyn_q, dyn_v=sp.forces_v, dyn_w=sp.mass, dyn_mu=dense_np,
                             alg_q=dense_pn, alg_v=alg_v, alg_w=alg_w)

    # -- reference states -------------------------------------------------------
    def equilibrium_point(self, z) -> np.ndarray:
        """x_eq (nx,) = [q_eq(z), 0, 0, mu_eq(z)]: rest at output z (paper's x_eq), with
        the reactions and the holding effort (non-zero under gravity)."""
        x = np.zeros(self.nx)
        q, mu = self.model.static_state(np.atleast_1d(z))
        x[:self.n] = q
        x[3 * self.n:] = mu
        return x

    def rigid_guess(self, t: np.ndarray) -> np.ndarray:
        """Initial guess X (K, nx): the equilibrium shape carried along z_d(t).

        q(t) = q_eq(z_d(t)) with v, w from the chain rule (dq_eq/dz by central
        differences: only a starting point for Newton).
        """
        z, zd1, zd2 = self.z_d(t), self.z_d(t, 1), self.z_d(t, 2)
        K = t.shape[0]
        X = np.zeros((K, self.nx))
        eps = 1e-6
        q = self.model.equilibria(z)
        dq = np.zeros((K, self.n, self.m))
        d2q = np.zeros((K, self.n, self.m))
        for j in range(self.m):
            e = np.zeros(self.m)
            e[j] = eps
            qp, qm = self.model.equilibria(z + e), self.model.equilibria(z - e)
            dq[:, :, j] = (qp - qm) / (2 * eps)
            d2q[:, :, j] = (qp - 2 * q + qm) / eps ** 2
        X[:, :self.n] = q
        X[:, self.n:2 * self.n] = np.einsum('kij,kj->ki', dq, zd1)
        X[:, 2 * self.n:3 * self.n] = (np.einsum('kij,kj->ki', dq, zd2)
                                       + np.einsum('kij,kj->ki', d2q, zd1 ** 2))
        return X
