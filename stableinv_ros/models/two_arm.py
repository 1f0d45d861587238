"""Two-link arm with one passive spring-damper joint (paper Sec. 3.3, Tab. 2).

Minimal coordinates q = [alpha, beta]: alpha the absolute angle of link 1, beta the
angle of link 2 relative to link 1; torque u on joint 1; output z = angle of the
end effector seen from joint 1. Homogeneous slender links in the horizontal plane
(no gravity: an assumption, so that beta = 0 is an equilibrium for every constant
output; gravity in the plane is an option). With I_i = m_i L_i^2 / 3 and
p = m2 L1 L2 / 2:

    M11 = I1 + I2 + m2 L1^2 + 2 p cos(beta),  M12 = I2 + p cos(beta),  M22 = I2
    M11 alpha'' + M12 beta'' - p sin(beta) (2 alpha' beta' + beta'^2) = u
    M12 alpha'' + M22 beta'' + p sin(beta) alpha'^2 + k beta + d beta' = 0
    z = alpha + atan2(L2 sin(beta), L1 + L2 cos(beta))

Gravity g (gx, gy) adds the generalised forces of the link weights at their
centres, with G(phi) = g . (-sin phi, cos phi):

    Q_alpha = (m1 L1 / 2 + m2 L1) G(alpha) + (m2 L2 / 2) G(alpha + beta)
    Q_beta  = (m2 L2 / 2) G(alpha + beta)

and the rest at output z has k beta = Q_beta (``static_state``).
"""
from __future__ import annotations

import functools

import numpy as np

from ..errors import ParameterError
from .base import MultibodyModel, Sparsity, arm_number, unit_vector


class TwoArm(MultibodyModel):
    """The paper's manipulator with one passive joint; defaults are Tab. 2."""

    name = 'two_arm'
    n = 2
    nc = 0
    m = 1
    input_kind = 'torque'
    constant_mass = False
    joints_are_coordinates = True

    def __init__(self, L1=0.5, L2=0.5, m1=0.05, m2=0.05, k=0.5, d=2.5e-5, gravity=0.0,
                 gravity_direction=(0.0, -1.0)):
        self.L1 = arm_number('L1', L1, 'link1_length')
        self.L2 = arm_number('L2', L2, 'link2_length')
        self.m1 = arm_number('m1', m1, 'link1_mass')
        self.m2 = arm_number('m2', m2, 'link2_mass')
        self.k = arm_number('k', k, 'joint_stiffness')
        self.d = arm_number('d', d, 'joint_damping')
        self.I1 = self.m1 * self.L1 ** 2 / 3.0
        self.I2 = self.m2 * self.L2 ** 2 / 3.0
        self.p = self.m2 * self.L1 * self.L2 / 2.0
        self.gravity = arm_number('gravity', gravity, 'gravity')
        self.gravity_direction = unit_vector('gravity_direction', gravity_direction)
        self._g = self.gravity * self.gravity_direction
        # lever arms of the weights: G(alpha) and G(alpha + beta) terms
        self._ga = (self.m1 * self.L1 / 2.0 + self.m2 * self.L1)
        self._gb = self.m2 * self.L2 / 2.0

    def replace(self, **changes) -> 'TwoArm':
        """A copy with some constructor parameters changed."""
        kw = dict(L1=self.L1, L2=self.L2, m1=self.m1, m2=self.m2, k=self.k, d=self.d,
                  gravity=self.gravity, gravity_direction=tuple(self.gravity_direction))
        return self._replaced(kw, changes)

    def _weight(self, phi):
        """G(phi) = g . (-sin phi, cos phi) and dG/dphi, arrays like phi."""
        gx, gy = self._g
        s, c = np.sin(phi), np.cos(phi)
        return -gx * s + gy * c, -gx * c - gy * s

    # -- inertia -----------------------------------------------------------
    def mass_matrix(self, q):
        c = np.cos(q[:, 1])
        M = np.empty((q.shape[0], 2, 2))
        M[:, 0, 0] = self.I1 + self.I2 + self.m2 * self.L1 ** 2 + 2.0 * self.p * c
        M[:, 0, 1] = M[:, 1, 0] = self.I2 + self.p * c
        M[:, 1, 1] = self.I2
        return M

    def mass_matrix_dq(self, q, w):
        s = np.sin(q[:, 1])
        J = np.zeros((q.shape[0], 2, 2))
        J[:, 0, 1] = -self.p * s * (2.0 * w[:, 0] + w[:, 1])
        J[:, 1, 1] = -self.p * s * w[:, 0]
        return J

    # -- forces --------------------------------------------------------------
    def forces(self, q, v, t):
        s = np.sin(q[:, 1])
        a, b = v[:, 0], v[:, 1]
        f = np.empty_like(q)
        f[:, 0] = self.p * s * (2.0 * a * b + b * b)
        f[:, 1] = -self.p * s * a * a - self.k * q[:, 1] - self.d * b
        if self.gravity:
            Ga, _ = self._weight(q[:, 0])
            Gb, _ = self._weight(q[:, 0] + q[:, 1])
            f[:, 0] += self._ga * Ga + self._gb * Gb
            f[:, 1] += self._gb * Gb
        return f

    def forces_jacobian(self, q, v, t):
        s, c = np.sin(q[:, 1]), np.cos(q[:, 1])
        a, b = v[:, 0], v[:, 1]
        K = q.shape[0]
        fq = np.zeros((K, 2, 2))
        fv = np.zeros((K, 2, 2))
        fq[:, 0, 1] = self.p * c * (2.0 * a * b + b * b)
        fq[:, 1, 1] = -self.p * c * a * a - self.k
        fv[:, 0, 0] = 2.0 * self.p * s * b
        fv[:, 0, 1] = 2.0 * self.p * s * (a + b)
        fv[:, 1, 0] = -2.0 * self.p * s * a
        fv[:, 1, 1] = -self.d
        if self.gravity:
            _, dGa = self._weight(q[:, 0])
            _, dGb = self._weight(q[:, 0] + q[:, 1])
            fq[:, 0, 0] += self._ga * dGa + self._gb * dGb
            fq[:, 0, 1] += self._gb * dGb
            fq[:, 1, 0] += self._gb * dGb
            fq[:, 1, 1] += self._gb * dGb
        return fq, fv

    # -- actuation -------------------------------------------------------------
    def input_matrix(self, q):
        B = np.zeros((q.shape[0], 2, 1))
        B[:, 0, 0] = 1.0
        return B

    # -- output ------------------------------------------------------------------
    def _phi_derivatives(self, beta):
        """phi(beta) = atan2(L2 sin b, L1 + L2 cos b) and its first three derivatives."""
        L1, L2 = self.L1, self.L2
        s, c = np.sin(beta), np.cos(beta)
        D = L1 * L1 + L2 * L2 + 2.0 * L1 * L2 * c
        phi = np.arctan2(L2 * s, L1 + L2 * c)
        d1 = (L2 * L2 + L1 * L2 * c) / D
        k = L1 * L2 * (L2 * L2 - L1 * L1)
        d2 = k * s / D ** 2
        d3 = k * (c * D + 4.0 * L1 * L2 * s * s) / D ** 3
        return phi, d1, d2, d3

    def output(self, q):
        phi = self._phi_derivatives(q[:, 1])[0]
        return (q[:, 0] + phi)[:, None]

    def output_jacobian(self, q):
        d1 = self._phi_derivatives(q[:, 1])[1]
        H = np.empty((q.shape[0], 1, 2))
        H[:, 0, 0] = 1.0
        H[:, 0, 1] = d1
        return H

    def output_curvature(self, q, v):
        _, _, d2, d3 = self._phi_derivatives(q[:, 1])
        b = v[:, 1]
        K = q.shape[0]
        val = (d2 * b * b)[:, None]
        dq = np.zeros((K, 1, 2))
        dv = np.zeros((K, 1, 2))
        dq[:, 0, 1] = d3 * b * b
        dv[:, 0, 1] = 2.0 * d2 * b
        return val, dq, dv

    def output_acceleration(self, q, v, w):
        _, d1, d2, d3 = self._phi_derivatives(q[:, 1])
        b = v[:, 1]
        K = q.shape[0]
        val = (w[:, 0] + d1 * w[:, 1] + d2 * b * b)[:, None]
        dq = np.zeros((K, 1, 2))
        dv = np.zeros((K, 1, 2))
        dw = np.zeros((K, 1, 2))
        dq[:, 0, 1] = d2 * w[:, 1] + d3 * b * b
        dv[:, 0, 1] = 2.0 * d2 * b
        dw[:, 0, 0] = 1.0
        dw[:, 0, 1] = d1
        return val, dq, dv, dw

    # -- rest ------------------------------------------------------------------
    def static_state(self, z):
        """(q (2,), mu = [tau] (1,)) at rest with output z.

        Without gravity beta = 0, tau = 0. With gravity: Newton on
        F(beta) = (m2 L2 / 2) G(alpha + beta) - k beta = 0 with alpha = z - phi(beta),
        and the holding torque tau = -Q_alpha.
        """
        z = float(self.output_value(z)[0])
        if not self.gravity:
            return np.array([z, 0.0]), np.zeros(1)
        beta = 0.0
        for _ in range(50):
            phi, d1, _, _ = self._phi_derivatives(np.array(beta))
            Gb, dGb = self._weight(z - phi + beta)
            F = self._gb * Gb - self.k * beta
            dF = self._gb * dGb * (1.0 - d1) - self.k
            step = -F / dF
            beta += step
            if abs(step) < 1e-15 * (1.0 + abs(beta)):
                break
        else:
            raise ParameterError(f'no rest state of the two-link arm under gravity '
                                 f'{self.gravity:g} m/s^2 at output {np.degrees(z):.4g} deg')
        if not abs(beta) < self.singular_beta:
            raise ParameterError(f'the two-link arm sags by {np.degrees(beta):.1f} deg under '
                                 f'gravity at output {np.degrees(z):.4g} deg: beyond the '
                                 f'invertible range |beta| < {np.degrees(self.singular_beta):.1f}'
                                 ' deg (stiffer joint_stiffness or lighter links)')
        q = np.array([z - float(self._phi_derivatives(np.array(beta))[0]), beta])
        tau = -self.forces(q[None], np.zeros((1, 2)), np.zeros(1))[0, 0]
        return q, np.array([tau])

    def equilibrium(self, z):
        return self.static_state(z)[0]

    def equilibria(self, z):
        z = np.atleast_2d(z)
        if not self.gravity:
            return np.stack([z[:, 0], np.zeros(z.shape[0])], axis=1)
        return np.stack([self.equilibrium(zk) for zk in z[:, 0]])

    def centreline(self, q, points_per_element=None):
        """Joint, elbow and tip positions: q (K, 2) -> (K, 3, 2) (straight links:
        ``points_per_element`` is accepted for the ANCF signature and not needed)."""
        q = np.atleast_2d(q)
        a, b = q[:, 0], q[:, 1]
        elbow = self.L1 * np.stack([np.cos(a), np.sin(a)], axis=1)
        tip = elbow + self.L2 * np.stack([np.cos(a + b), np.sin(a + b)], axis=1)
        return np.stack([np.zeros_like(elbow), elbow, tip], axis=1)

    def sparsity(self):
        mass = np.ones((2, 2), dtype=bool)
        fq = (np.ones((2, 2), dtype=bool) if self.gravity
              else np.array([[False, True], [False, True]]))
        fv = np.ones((2, 2), dtype=bool)
        return Sparsity(mass=mass | fq, forces_q=fq, forces_v=fv,
                        reaction_q=np.zeros((2, 2), dtype=bool))

    def inversion_defaults(self):
        """Index-1 servo constraint (numerics notes: the index-3 form has a near-free input mode)."""
        return {'level': 'acceleration'}

    def coordinate_names(self):
        return ['alpha', 'beta']

    def describe(self):
        d = super().describe()
        d.update(L1=self.L1, L2=self.L2, m1=self.m1, m2=self.m2, k=self.k, d=self.d,
                 gravity=self.gravity, gravity_direction=self.gravity_direction.tolist())
        return d

    # -- analysis helpers --------------------------------------------------------
    @functools.cached_property
    def singular_beta(self) -> float:
        """The smallest |beta| [rad] where the input gain H M^-1 B vanishes (the inverse
        model is singular there): the root of phi'(beta) (I2 + p cos beta) = I2
        (``decoupling``), arccos(2/3) = 48.19 deg for equal links, 41.6 deg for L1 / L2 =
        0.7 / 0.3 and 59.0 deg for 0.3 / 0.7; pi where it has none. (48.2 deg was taken
        for every arm: a rest at 51.8 deg of an arm with L1 / L2 = 0.3 / 0.7 was refused,
        one at -44.9 deg, past the singularity of 0.7 / 0.3, accepted.)"""
        from scipy.optimize import brentq

        def f(b):
            return self._phi_derivatives(np.array(b))[1] * (self.I2 + self.p * np.cos(b)) - self.I2

        grid = np.linspace(0.0, np.pi, 721)[:-1]    # the first sign change, 0.25 deg apart
        with np.errstate(divide='ignore', invalid='ignore'):
            vals = self._phi_derivatives(grid)[1] * (self.I2 + self.p * np.cos(grid)) - self.I2
        change = np.flatnonzero(np.sign(vals[1:]) != np.sign(vals[:-1]))
        if not change.size:
            return float(np.pi)
        i = int(change[0])
        return float(brentq(f, grid[i], grid[i + 1], xtol=1e-14))

    def decoupling(self, q):
        """H M^-1 B, shape (K,): the input gain in z''. Zero where the inverse is singular."""
        M = self.mass_matrix(q)
        H = self.output_jacobian(q)[:, 0, :]
        B = self.input_matrix(q)[:, :, 0]
        x = np.linalg.solve(M, B[..., None])[..., 0]
        return np.einsum('ki,ki->k', H, x)
