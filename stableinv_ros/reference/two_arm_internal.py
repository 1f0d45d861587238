"""Independent reference: stable inversion of the two-link arm from its explicit
internal dynamics, solved with ``scipy.integrate.solve_bvp``.

This is the classical route (Chen & Paden; paper Sec. 3.1) that the servo-
constraint DAE avoids: for L1 = L2 = L and m1 = m2 = m the output is
z = alpha + beta/2, so alpha = z_d - beta/2 and the passive joint's equation
gives the internal dynamics eta = (beta, beta')

    m L^2 (2 - 3 cos beta)/12 beta'' = -M12 z_d'' - p sin(beta) (z_d' - beta'/2)^2
                                       - k beta - d beta',
    M12 = m L^2/3 + p cos(beta),  p = m L^2/2,

with the linearised zero dynamics m_eff lambda^2 + d lambda + k = 0,
m_eff = -m L^2/12 (a saddle). Original boundary conditions: eta(T0) on the
unstable eigenspace, beta'(T0) = lambda_u beta(T0); eta(Tf) on the stable one,
beta'(Tf) = lambda_s beta(Tf). The input follows from the first equation of motion.
It shares no code with ``stableinv_ros.inversion``.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_bvp


def zero_dynamics_eigenvalues(m=0.05, L=0.5, k=0.5, d=2.5e-5):
    """(lambda_u, lambda_s) of m_eff l^2 + d l + k = 0, m_eff = -m L^2/12."""
    m_eff = -m * L * L / 12.0
    roots = np.roots([m_eff, d, k])
    return float(roots.real.max()), float(roots.real.min())


class TwoArmInternalDynamics:
    """Explicit internal dynamics of the symmetric two-link arm (L1 = L2, m1 = m2)."""

    def __init__(self, z_d, m=0.05, L=0.5, k=0.5, d=2.5e-5):
        self.z_d, self.m, self.L, self.k, self.d = z_d, m, L, k, d
        self.I = m * L * L / 3.0
        self.p = m * L * L / 2.0
        self.lam_u, self.lam_s = zero_dynamics_eigenvalues(m, L, k, d)

    def rhs(self, t, y):
        """d/dt [beta, beta'] for y (2, K)."""
        b, bd = y
        zd1 = self.z_d(t, 1)[:, 0]
        zd2 = self.z_d(t, 2)[:, 0]
        c, s = np.cos(b), np.sin(b)
        M12 = self.I + self.p * c
        coef = self.m * self.L ** 2 * (2.0 - 3.0 * c) / 12.0
        rest = -M12 * zd2 - self.p * s * (zd1 - 0.5 * bd) ** 2 - self.k * b - self.d * bd
        return np.vstack([bd, rest / coef])

    def bc(self, ya, yb):
        return np.array([ya[1] - self.lam_u * ya[0], yb[1] - self.lam_s * yb[0]])

    def solve(self, T0, Tf, tol=1e-9, nodes=401, max_nodes=200000):
        t = np.linspace(T0, Tf, nodes)
        sol = solve_bvp(self.rhs, self.bc, t, np.zeros((2, t.size)), tol=tol,
                        max_nodes=max_nodes, bc_tol=tol)
        if sol.status != 0:
            raise RuntimeError(f'solve_bvp failed: {sol.message}')
        return sol

    def input_torque(self, t, beta, beta_dot, beta_ddot):
        """u from the first equation of motion with alpha = z_d - beta/2."""
        zd1, zd2 = self.z_d(t, 1)[:, 0], self.z_d(t, 2)[:, 0]
        a_d, a_dd = zd1 - 0.5 * beta_dot, zd2 - 0.5 * beta_ddot
        c, s = np.cos(beta), np.sin(beta)
        M11 = 2.0 * self.I + self.m * self.L ** 2 + 2.0 * self.p * c
        M12 = self.I + self.p * c
        return M11 * a_dd + M12 * beta_ddot - self.p * s * (2.0 * a_d * beta_dot + beta_dot ** 2)

    def evaluate(self, sol, t):
        """(beta, beta', u) of a solve_bvp solution at times t."""
        y = sol.sol(t)
        ydot = self.rhs(t, y)
        return y[0], y[1], self.input_torque(t, y[0], y[1], ydot[1])
