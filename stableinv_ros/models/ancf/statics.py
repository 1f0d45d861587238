"""Static equilibria of the held manipulator under a tip load (validation, benchmarks).

Solves Q(e) + f_g + F_tip + G(e)^T lam = 0 with g(e) = [e1, e2, gamma(e) - gamma0] = 0
(joint pinned, actuator locked) by Newton's method on the bordered system, with the
load applied in ``load_steps`` equal increments (continuation) for large loads.
"""
from __future__ import annotations

import numpy as np

from ...errors import ConvergenceError
from .manipulator import AncfManipulator
from .modes import held_constraint_jacobian


def _held_constraints(model, q, gamma0):
    c = model.constraints(q[None])[0]
    gam = model.actuated_coordinate(q[None])[0][0]
    return np.concatenate([c, gam - gamma0])


def static_tip_load(model: AncfManipulator, force, angle=0.0, load_steps=1, tol=1e-10,
                    max_iter=50):
    """Equilibrium under a tip force ``force`` (2,) [N] on the arm held at ``angle``.

    Returns q (n,). Raises ConvergenceError if Newton fails at some load step.
    """
    force = np.asarray(force, dtype=float)
    q = model.straight(angle)
    gamma0 = model.actuated_coordinate(q[None])[0][0]
    i, j = model.tip
    n, r = model.n, 3
    lam = np.zeros(r)
    scale = model.E * model.area
    for step in range(1, int(load_steps) + 1):
        F = np.zeros(n)
        F[[i, j]] = force * step / load_steps
        hist = []
        for _ in range(max_iter):
            Q, J = model.elastic_forces_jacobian(q[None])
            G = held_constraint_jacobian(model, q)
            R = np.concatenate([Q[0] + model._fg + F + G.T @ lam,
                                _held_constraints(model, q, gamma0)])
            A = np.zeros((n + r, n + r))
            A[:n, :n] = J[0] + model.input_matrix_dq(q[None], lam[2:])[0]
            A[:n, n:] = G.T
            A[n:, :n] = G
            dx = np.linalg.solve(A, -R)
            q = q + dx[:n]
            lam = lam + dx[n:]
            hist.append(np.linalg.norm(R[:n]) / scale + np.linalg.norm(R[n:]))
            if np.linalg.norm(dx[:n]) <= tol * (1.0 + np.linalg.norm(q)):
                break
        else:
            raise ConvergenceError(f'static tip load: Newton did not converge at load step '
                                   f'{step}/{load_steps}', hist)
    return q


def tip_deflection(model: AncfManipulator, force, **kw):
    """Tip displacement (2,) [m] of the held straight arm at angle 0 under ``force``."""
    q = static_tip_load(model, force, **kw)
    i, j = model.tip
    return q[[i, j]] - np.array([model.length, 0.0])
