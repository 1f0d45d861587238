"""The not-a-knot cubic interpolating spline: its derivatives at the knots, and its values.

u_ffw of the velocity-controlled joint is d/dt Gamma(q(t)) along the grid
(``solve._input_from_solution``), and Newton's error measure evaluates it on every
step. This is the spline of ``scipy.interpolate.CubicSpline(t, y, bc_type='not-a-knot')``
(the same tridiagonal slope equations and end rows, solved with ``solve_banded``),
evaluated at its knots; ``resample`` evaluates it between them (the coarse initial
guess on a finer grid). Written out because importing scipy.interpolate costs ~0.3 s
of a CLI run that needs nothing else from it, and because the knots alone need no
piecewise-polynomial object.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded


def knot_derivatives(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y', y'') at the knots t (K,) of the not-a-knot cubic spline through y (K, ...).

    C2 continuity at the interior knots gives, per knot i (dx_i = t_{i+1} - t_i,
    m_i = (y_{i+1} - y_i) / dx_i, slopes s):
        dx_i s_{i-1} + 2 (dx_{i-1} + dx_i) s_i + dx_{i-1} s_{i+1}
            = 3 (dx_i m_{i-1} + dx_{i-1} m_i);
    not-a-knot (continuous third derivative at t_1 and t_{K-2}) closes the ends.
    On [t_i, t_{i+1}] the spline is y_i + s_i x + c1_i x^2 + c0_i x^3 with
    c0_i dx_i = (s_i + s_{i+1} - 2 m_i) / dx_i and c1_i = (m_i - s_i) / dx_i - c0_i dx_i,
    so y''(t_i) = 2 c1_i and, at the last knot, y'' = 2 c1 + 6 c0 dx of the last
    interval.
    Needs K >= 4 (the grids here have hundreds of points).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    K = t.size
    if K < 4 or y.shape[0] != K:
        raise ValueError(f'knot_derivatives needs >= 4 knots matching y, got {K} and {y.shape}')
    dx = np.diff(t)
    if np.any(dx <= 0):
        raise ValueError('knots must increase strictly')
    dxr = dx.reshape((K - 1,) + (1,) * (y.ndim - 1))
    m = np.diff(y, axis=0) / dxr
    A = np.zeros((3, K))
    b = np.empty_like(y)
    A[1, 1:-1] = 2.0 * (dx[:-1] + dx[1:])          # diagonal
    A[0, 2:] = dx[:-1]                               # upper
    A[-1, :-2] = dx[1:]                              # lower
    b[1:-1] = 3.0 * (dxr[1:] * m[:-1] + dxr[:-1] * m[1:])
    d = t[2] - t[0]
    A[1, 0], A[0, 1] = dx[1], d
    b[0] = ((dxr[0] + 2.0 * d) * dxr[1] * m[0] + dxr[0] ** 2 * m[1]) / d
    d = t[-1] - t[-3]
    A[1, -1], A[-1, -2] = dx[-2], d
    b[-1] = (dxr[-1] ** 2 * m[-2] + (2.0 * d + dxr[-1]) * dxr[-2] * m[-1]) / d
    s = solve_banded((1, 1), A, b, check_finite=False)
    c = (s[:-1] + s[1:] - 2.0 * m) / dxr            # dx * c0
    c1 = (m - s[:-1]) / dxr - c
    dd = np.empty_like(y)
    dd[:-1] = 2.0 * c1
    dd[-1] = 2.0 * c1[-1] + 6.0 * c[-1]
    return s, dd


def resample(t_c: np.ndarray, X: np.ndarray, t: np.ndarray) -> np.ndarray:
    """X (K, nx) given at the knots t_c, evaluated at t (J,) by the not-a-knot cubic
    spline of each column: piecewise cubic Hermite with the knot slopes of
    ``knot_derivatives``; t outside t_c takes the end values (the coarse guess: the
    rest states of its longer horizon)."""
    s, _ = knot_derivatives(t_c, X)
    tt = np.clip(t, t_c[0], t_c[-1])
    i = np.clip(np.searchsorted(t_c, tt, side='right') - 1, 0, t_c.size - 2)
    dx = (t_c[i + 1] - t_c[i])[:, None]
    x = (tt - t_c[i])[:, None] / dx
    h00, h10 = 2 * x ** 3 - 3 * x ** 2 + 1, x ** 3 - 2 * x ** 2 + x
    h01, h11 = -2 * x ** 3 + 3 * x ** 2, x ** 3 - x ** 2
    return h00 * X[i] + h10 * dx * s[i] + h01 * X[i + 1] + h11 * dx * s[i + 1]
