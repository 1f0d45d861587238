"""Forward check of a feedforward: integrate the explicit ODE of an unconstrained
torque-driven model (nc = 0) under u_ffw and compare z with z_d.

Independent of the collocation: q'' = M(q)^-1 (f(q, q', t) + B(q) u(t)) by
``scipy.integrate.solve_ivp`` (DOP853, tight tolerances), u(t) the cubic spline
through the solver's node and midpoint values, started from the solution's state
at T0. The forward model itself is stable (the instability lives in the inverse).
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from ..errors import ParameterError
from ..results import Result


def forward_check(model, result: Result, rtol=1e-10, atol=1e-12) -> np.ndarray:
    """z(t) (K, m) of the forward simulation at ``result.t``."""
    if model.nc != 0 or model.input_kind != 'torque':
        raise ParameterError('forward_check handles unconstrained torque-driven models only; '
                             'use stableinv_ros.simulation for the others')
    n = model.n
    u_of_t = CubicSpline(result.t, result.u, axis=0)

    def rhs(t, y):
        q, v = y[None, :n], y[None, n:]
        tt = np.array([t])
        F = model.forces(q, v, tt) + np.einsum('kij,kj->ki', model.input_matrix(q),
                                               u_of_t(tt))
        return np.concatenate([y[n:], np.linalg.solve(model.mass_matrix(q)[0], F[0])])

    y0 = np.concatenate([result.q[0], result.v[0]])
    sol = solve_ivp(rhs, (result.t[0], result.t[-1]), y0, method='DOP853', t_eval=result.t,
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise ParameterError(f'forward check failed: {sol.message}')
    return model.output(sol.y[:n].T)
