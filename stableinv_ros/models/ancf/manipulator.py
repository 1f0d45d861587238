"""Flexible manipulator of N planar ANCF elements (paper Sec. 4.1, Fig. 8, Tab. 3).

Mesh of N equal elements; adjacent elements share the 6 nodal coordinates of their
common node, so q = e has n = 6 (N + 1) entries, node k at q[6k:6k+6] =
[r1, r2, r1_x, r2_x, r1_y, r2_y].

* Joint (paper eq. 36): r(0) pinned, c(q) = [e1, e2] = 0 (nc = 2).
* Actuator (paper eq. 37): a velocity source drives the direction of the root
  cross-section r_y(0) = (e5, e6): Gamma(q) = gamma = atan2(-e5, e6), u = gamma'.
  B(q) = dgamma/dq^T, so the actuator effort tau (the reaction of the velocity
  constraint) acts on gamma; r_x(0) and |r_y(0)| stay free.
* Output (paper eq. 38): z = atan2(r2(tip), r1(tip)), the angle of the tip node.

For N = 4 this leaves n - nc - m = 27 unactuated coordinates, as in the paper.
Forces f = Q(e) (elastic, eq. 35) + gravity - alpha_M M v - beta_K K_t(e) v; no
Coriolis terms (M is constant). Gravity and Rayleigh damping are *assumptions*
of ours (numerics.md Sec. 3), off by default. beta_K uses the tangent stiffness
K_t = -dQ/de, which is frame-invariant; note that alpha_M M v, in absolute
coordinates, also damps rigid-body motion.
"""
from __future__ import annotations

import math

import numpy as np

from ...errors import ParameterError
from ..base import MultibodyModel, Sparsity, arm_number, unit_vector
from . import element as el

#: static solves per tip-angle range for the rest shapes under gravity (initial guesses)
REST_SPLINE_NODES = 16
#: Largest mesh accepted: dense per-point Jacobians of n = 6(N+1) are stored (K, n, n).
MAX_ELEMENTS = 200


def _angle_derivatives(x, y):
    """Derivatives of phi = atan2(y, x) for arrays (K,).

    With rho^2 = x^2 + y^2: grad = (-y, x)/rho^2 and
    hess = [[2xy, y^2 - x^2], [y^2 - x^2, -2xy]]/rho^4.
    Returns (phi (K,), grad (K, 2), hess (K, 2, 2)).
    """
    r2 = x * x + y * y
    grad = np.empty(x.shape + (2,))
    grad[..., 0] = -y / r2
    grad[..., 1] = x / r2
    r4 = r2 * r2
    hess = np.empty(x.shape + (2, 2))
    hess[..., 0, 0] = 2.0 * x * y / r4
    hess[..., 1, 1] = -hess[..., 0, 0]
    hess[..., 0, 1] = hess[..., 1, 0] = (y * y - x * x) / r4
    return np.arctan2(y, x), grad, hess


class AncfManipulator(MultibodyModel):
    """The paper's flexible arm; defaults are Tab. 3 (L = 1 m, A = 0.09 m x 0.09 m).

    Parameters
    ----------
    elements : int, 1 <= N <= 200
    length : total beam length L [m]
    height, thickness : cross-section extents in and out of the plane [m]
        (A = height * thickness = 0.0081 m^2, I = thickness height^3 / 12)
    E : Young's modulus [Pa]; G = E / 2 (nu = 0, the paper's value)
    rho : density [kg/m^3]
    gravity : acceleration [m/s^2] >= 0 (default 0, horizontal plane: an assumption)
    gravity_direction : (2,) direction of gravity in the plane (default (0, -1))
    alpha_M [1/s], beta_K [s] : Rayleigh damping coefficients, >= 0 (default 0)
    tip_mass [kg], tip_inertia [kg m^2] : a payload rigidly attached at the tip, >= 0
        (default 0). Its kinetic energy m_t |r'(L)|^2 / 2 + J_t |r_y'(L)|^2 / 2 adds
        m_t I2 to the tip position block and J_t I2 to the tip r_y block of M, so M
        stays constant; the second term is J_t theta'^2 / 2 exactly while the tip
        cross-section keeps its length (|r_y| = 1; an assumption of ours, README
        "Payload"). Gravity acts on m_t at r(L).
    """

    name = 'ancf'
    nc = 2
    m = 1
    input_kind = 'velocity'
    constant_mass = True
    linear_constraints = True          # the root clamp r(0) = 0 (paper eq. 36)
    initial_guesses = ('rigid', 'quasi-static', 'coarse', 'paper')
    default_sim_step = 5e-3

    def __init__(self, elements=4, length=1.0, height=0.09, thickness=0.09, E=1.2e7,
                 rho=910.0, gravity=0.0, gravity_direction=(0.0, -1.0), alpha_M=0.0,
                 beta_K=0.0, tip_mass=0.0, tip_inertia=0.0):
        if isinstance(elements, bool) or not isinstance(elements, (int, np.integer)) \
                or not 1 <= elements <= MAX_ELEMENTS:
            raise ParameterError(f'elements must be an integer >= 1 and <= {MAX_ELEMENTS}, '
                                 f'got {elements!r}')
        self.N = int(elements)
        # the ranges of params.py (the CLI's and the nodes'): beyond them the element
        # integrals overflow (length 1e300 gave an inf/nan mass matrix)
        self.length = arm_number('length', length, 'length')
        self.height = arm_number('height', height, 'height')
        self.thickness = arm_number('thickness', thickness, 'thickness')
        self.E = arm_number('E', E, 'youngs_modulus')
        self.rho = arm_number('rho', rho, 'density')
        self.gravity = arm_number('gravity', gravity, 'gravity')
        self.gravity_direction = unit_vector('gravity_direction', gravity_direction)
        self.alpha_M = arm_number('alpha_M', alpha_M, 'rayleigh_alpha')
        self.beta_K = arm_number('beta_K', beta_K, 'rayleigh_beta')
        self.tip_mass = arm_number('tip_mass', tip_mass, 'tip_mass')
        self.tip_inertia = arm_number('tip_inertia', tip_inertia, 'tip_inertia')
        if self.height > self.length:
            raise ParameterError(f'height must be <= length ({self.length:g} m) for a beam '
                                 f'element, got {self.height!r} m')

        self.n = 6 * (self.N + 1)
        self.Le = self.length / self.N
        self.inv = el.element_invariants(self.Le, self.height, self.thickness, self.E,
                                         self.rho)
        self._M = self._assemble_constant(np.kron(self.inv.m, np.eye(2)))
        tip = self.n - 6
        self._M[tip:tip + 2, tip:tip + 2] += self.tip_mass * np.eye(2)
        self._M[tip + 4:tip + 6, tip + 4:tip + 6] += self.tip_inertia * np.eye(2)
        self._fg = self._gravity_vector()
        self._rest_cache = {}
        # element e uses q[6e : 6e + 12]
        self._elem_idx = 6 * np.arange(self.N)[:, None] + np.arange(12)[None, :]
        # element e's 6 nodal vectors are the node vectors 3e .. 3e + 5: where its E E^T
        # (6, 6) sits in the (3 (N + 1))^2 Gram matrix of all of them
        vec = 3 * np.arange(self.N)[:, None] + np.arange(6)[None, :]
        self._gram_index = (vec[:, :, None] * (3 * (self.N + 1)) + vec[:, None, :]).reshape(
            self.N, 36)
        self._gram_flat = self._gram_index.ravel()
        # flat index into (n, n) of every entry of the element matrices (N, 12, 12)
        self._matrix_index = (self._elem_idx[:, :, None] * self.n
                              + self._elem_idx[:, None, :]).ravel()

    def replace(self, **changes) -> 'AncfManipulator':
        """A copy with some constructor parameters changed (e.g. elements, E)."""
        kw = dict(elements=self.N, length=self.length, height=self.height,
                  thickness=self.thickness, E=self.E, rho=self.rho, gravity=self.gravity,
                  gravity_direction=tuple(self.gravity_direction), alpha_M=self.alpha_M,
                  beta_K=self.beta_K, tip_mass=self.tip_mass, tip_inertia=self.tip_inertia)
        return self._replaced(kw, changes)

    # -- mesh helpers ----------------------------------------------------------
    @property
    def area(self):
        return self.height * self.thickness

    @property
    def second_moment(self):
        return self.thickness * self.height ** 3 / 12.0

    @property
    def tip(self):
        """Indices of r1, r2 of the tip node in q."""
        return self.n - 6, self.n - 5

    def _assemble_constant(self, Ae):
        """Assemble one constant (12, 12) element matrix over the mesh -> (n, n)."""
        A = np.zeros((self.n, self.n))
        for k in range(self.N):   # once, at construction
            s = slice(6 * k, 6 * k + 12)
            A[s, s] += Ae
        return A

    @property
    def beam_mass(self):
        """rho A L [kg] (without the payload)."""
        return self.rho * self.area * self.length

    def _gravity_vector(self):
        """int rho S^T g dV assembled, plus m_t g at the tip position, (n,)."""
        g = self.gravity * self.gravity_direction
        fe = np.kron(self.inv.g, g)
        f = np.zeros(self.n)
        for k in range(self.N):
            f[6 * k:6 * k + 12] += fe
        f[self.n - 6:self.n - 4] += self.tip_mass * g
        return f

    def element_coordinates(self, q):
        """Nodal matrices of every element: q (K, n) -> (K, N, 6, 2); element e is
        q[:, 6e : 6e + 12]."""
        return q[:, self._elem_idx].reshape(q.shape[0], self.N, 6, 2)

    def _scatter_vector(self, Fe):
        """Element vectors (K, N, 12) -> global (K, n): one ``bincount`` over the flat
        global index of every entry (shared nodes sum there)."""
        K = Fe.shape[0]
        idx = self._elem_idx.ravel()
        if K > 1:
            idx = (idx[None] + self.n * np.arange(K)[:, None]).ravel()
        return np.bincount(idx, weights=Fe.ravel(), minlength=K * self.n).reshape(K, self.n)

    def _scatter_matrix(self, Je):
        """Element matrices (K, N, 12, 12) -> global block-tridiagonal (K, n, n).

        One ``bincount`` over the flat global index of every element entry (the
        overlapping node blocks of neighbouring elements sum there).
        """
        K = Je.shape[0]
        nn = self.n * self.n
        idx = self._matrix_index
        if K > 1:
            idx = (idx[None] + nn * np.arange(K)[:, None]).ravel()
        return np.bincount(idx, weights=Je.ravel(), minlength=K * nn).reshape(K, self.n, self.n)

    # -- inertia ---------------------------------------------------------------
    def mass_matrix(self, q):
        return np.broadcast_to(self._M, (q.shape[0], self.n, self.n)).copy()

    @property
    def M(self):
        """The constant mass matrix (n, n) (paper eq. 34)."""
        return self._M

    # -- forces ------------------------------------------------------------------
    def elastic_forces(self, q):
        """Q(e) assembled (paper eq. 35): (K, n) -> (K, n)."""
        if q.shape[0] == 1:          # the simulator's per-iteration call: fewer numpy calls
            return self._elastic_forces_one(q[0])[None]
        Qe = el.elastic_forces(self.inv, self.element_coordinates(q))
        return self._scatter_vector(Qe.reshape(q.shape[0], self.N, 12))

    def _elastic_forces_one(self, q):
        """Q(e) (n,) of one state by the node vectors r, r_x, r_y (3 (N + 1), 2): their
        Gram matrix in one product gives every element's E E^T, and -K(E) of all
        elements, summed into one node-by-node matrix, multiplies them back (eq. 35
        as Q = -K_global V: 7.6 against 10.1 us through the element stacks)."""
        V = q.reshape(-1, 2)
        gram = (V @ V.T).ravel()[self._gram_index]                # (N, 36) E E^T
        negK = gram @ self.inv.CmatT_neg
        negK -= self.inv.k1flat
        nv = V.shape[0]
        K = np.bincount(self._gram_flat, weights=negK.ravel(), minlength=nv * nv)
        return (K.reshape(nv, nv) @ V).ravel()

    def elastic_forces_jacobian(self, q):
        """(Q (K, n), dQ/dq (K, n, n)) assembled; dQ/dq is symmetric."""
        Qe, Je = el.elastic_forces_jacobian(self.inv, self.element_coordinates(q))
        K = q.shape[0]
        return self._scatter_vector(Qe.reshape(K, self.N, 12)), self._scatter_matrix(Je)

    def strain_energy(self, q):
        """U(q), shape (K,)."""
        return el.strain_energy(self.inv, self.element_coordinates(q)).sum(axis=-1)

    def kinetic_energy(self, v):
        """T = v.M v / 2, shape (K,)."""
        return 0.5 * np.einsum('ki,ij,kj->k', v, self._M, v)

    def potential_energy(self, q):
        """U(q) - f_g . q (gravity potential), shape (K,)."""
        return self.strain_energy(q) - q @ self._fg

    def forces(self, q, v, t):
        f = self.elastic_forces(q)
        f += self._fg
        if self.alpha_M:
            f -= self.alpha_M * v @ self._M
        if self.beta_K:
            Jq = self.elastic_forces_dq(q)
            f += self.beta_K * np.einsum('kij,kj->ki', Jq, v)
        return f

    def elastic_forces_dq(self, q):
        """dQ/dq (K, n, n) assembled, without Q."""
        return self._scatter_matrix(el.elastic_forces_dq(self.inv, self.element_coordinates(q)))

    def forces_jacobian(self, q, v, t):
        fq = self.elastic_forces_dq(q)
        K = q.shape[0]
        fv = np.zeros((K, self.n, self.n))
        if self.alpha_M:
            fv -= self.alpha_M * self._M
        if self.beta_K:
            fv += self.beta_K * fq
            De = el.tangent_stiffness_rate_dq(self.inv, self.element_coordinates(q),
                                              self.element_coordinates(v))
            fq = fq - self.beta_K * self._scatter_matrix(De)
        return fq, fv

    # -- joint constraint (paper eq. 36) ---------------------------------------
    def constraints(self, q):
        return q[:, :2].copy()

    def constraint_jacobian(self, q):
        C = np.zeros((q.shape[0], 2, self.n))
        C[:, 0, 0] = 1.0
        C[:, 1, 1] = 1.0
        return C

    # -- actuator (paper eq. 37) --------------------------------------------------
    def _gamma_derivatives(self, q):
        """gamma = atan2(-e5, e6) with gradient (K, 2) and Hessian (K, 2, 2) in (e5, e6).

        With rho^2 = e5^2 + e6^2: dgamma/d(e5, e6) = (-e6, e5)/rho^2, Hessian
        [[2 e5 e6, e6^2 - e5^2], [e6^2 - e5^2, -2 e5 e6]]/rho^4 -- the same form as
        for atan2(e6, e5) (gamma differs from it by a constant).
        """
        e5, e6 = q[:, 4], q[:, 5]
        _, g, h = _angle_derivatives(e5, e6)
        return np.arctan2(-e5, e6), g, h

    def actuated_coordinate(self, q):
        if q.shape[0] == 1:          # the simulator's per-iteration call: scalar math
            e5, e6 = float(q[0, 4]), float(q[0, 5])
            r2 = e5 * e5 + e6 * e6
            dG = np.zeros((1, 1, self.n))
            dG[0, 0, 4] = -e6 / r2
            dG[0, 0, 5] = e5 / r2
            return np.array([[math.atan2(-e5, e6)]]), dG
        e5, e6 = q[:, 4], q[:, 5]
        r2 = e5 * e5 + e6 * e6
        dG = np.zeros((q.shape[0], 1, self.n))
        dG[:, 0, 4] = -e6 / r2
        dG[:, 0, 5] = e5 / r2
        return np.arctan2(-e5, e6)[:, None], dG

    def frame_angle(self, q):
        """Angle of the root cross-section, gamma (K,).

        Declares to the simulator that q and c(q) are stacks of planar vectors:
        rotating the whole arm by delta about the joint maps q to (I (x) R) q, the
        tangent stiffness to R K_t R^T and leaves M = m (x) I2 unchanged, so a Newton
        matrix factorised at one angle can be reused, co-rotated, at another.
        """
        if q.shape[0] == 1:          # the simulator's per-iteration call: scalar math
            return np.array([math.atan2(-float(q[0, 4]), float(q[0, 5]))])
        return np.arctan2(-q[:, 4], q[:, 5])

    def input_matrix(self, q):
        return np.swapaxes(self.actuated_coordinate(q)[1], 1, 2)

    def input_matrix_dq(self, q, tau):
        """d(B tau)/dq = tau * Hessian(gamma), shape (K, n, n)."""
        out = np.zeros((q.shape[0], self.n, self.n))
        if q.shape[0] == 1:          # the simulator's Newton matrix: scalar math
            x, y = float(q[0, 4]), float(q[0, 5])     # _gamma_derivatives, as scalars
            r4 = (x * x + y * y) ** 2
            t = float(np.asarray(tau).reshape(-1)[0])
            out[0, 4, 4] = t * 2.0 * x * y / r4
            out[0, 5, 5] = -out[0, 4, 4]
            out[0, 4, 5] = out[0, 5, 4] = t * (y * y - x * x) / r4
            return out
        _, _, h = self._gamma_derivatives(q)
        out[:, 4:6, 4:6] = np.asarray(tau).reshape(-1, 1, 1) * h
        return out

    def actuated_curvature(self, q, v):
        """(d/dq(dGamma/dq) v) v, the acceleration-level term of gamma, (K, 1)."""
        _, _, h = self._gamma_derivatives(q)
        w = v[:, 4:6]
        return np.einsum('ki,kij,kj->k', w, h, w)[:, None]

    # -- output (paper eq. 38) ---------------------------------------------------
    def output(self, q):
        i, j = self.tip
        return np.arctan2(q[:, j], q[:, i])[:, None]

    def output_jacobian(self, q):
        i, j = self.tip
        _, g, _ = _angle_derivatives(q[:, i], q[:, j])
        H = np.zeros((q.shape[0], 1, self.n))
        H[:, 0, i:j + 1] = g
        return H

    def output_curvature(self, q, v):
        """(dH/dq v) v = D^2 z[v, v] with its q and v Jacobians.

        With w = r1 + i r2 and nu = v1 + i v2 of the tip: value = Im(-nu^2 / w^2),
        d/d(r1, r2) = Im(2 nu^2 / w^3 * (1, i)), d/d(v1, v2) = Im(-2 nu / w^2 * (1, i)).
        """
        i, j = self.tip
        w = q[:, i] + 1j * q[:, j]
        nu = v[:, i] + 1j * v[:, j]
        K = q.shape[0]
        val = (-(nu * nu) / (w * w)).imag[:, None]
        a = 2.0 * nu * nu / w ** 3
        b = -2.0 * nu / (w * w)
        dq = np.zeros((K, 1, self.n))
        dv = np.zeros((K, 1, self.n))
        dq[:, 0, i], dq[:, 0, j] = a.imag, (1j * a).imag
        dv[:, 0, i], dv[:, 0, j] = b.imag, (1j * b).imag
        return val, dq, dv

    # -- rest configurations -------------------------------------------------------
    def straight(self, angle, stretch=1.0):
        """Straight undeformed beam at ``angle`` [rad] from the pinned root, (n,)."""
        c, s = np.cos(angle), np.sin(angle)
        x = np.linspace(0.0, self.length, self.N + 1) * stretch
        q = np.zeros((self.N + 1, 6))
        q[:, 0], q[:, 1] = c * x, s * x
        q[:, 2], q[:, 3] = c * stretch, s * stretch
        q[:, 4], q[:, 5] = -s, c
        return q.ravel()

    def equilibria(self, z):
        """Rest shapes at the tip angles z (K, 1), shape (K, n).

        Without gravity: straight undeformed beams. With gravity: static equilibria
        (``statics.static_equilibrium``) solved at up to REST_SPLINE_NODES tip angles
        over the range of z and interpolated by a cubic spline in z (exact at the
        range's ends, z_start and z_end; used for initial guesses).
        """
        ang = np.atleast_2d(z)[:, 0]
        if self.gravity > 0.0:
            return self._sagged_equilibria(ang)
        c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
        x = np.linspace(0.0, self.length, self.N + 1)[None, :]
        q = np.zeros((ang.size, self.N + 1, 6))
        q[:, :, 0], q[:, :, 1] = c * x, s * x
        q[:, :, 2], q[:, :, 3] = c, s
        q[:, :, 4], q[:, :, 5] = -s, c
        return q.reshape(ang.size, self.n)

    def equilibrium(self, z):
        """Rest shape at tip angle z, (n,): straight (no gravity: Q = 0 there) or the
        static equilibrium under gravity."""
        return self.static_state(z)[0]

    def static_state(self, z):
        """(q (n,), mu = [lam (2), tau (1)]) at rest with tip angle z.

        Without gravity the straight beam with zero reactions; with gravity the
        static equilibrium Q + f_g + C^T lam + B tau = 0, c = 0, z(q) = z
        (``statics.static_equilibrium``), cached per angle.
        """
        z = float(self.output_value(z)[0])
        if self.gravity == 0.0:
            return self.straight(z), np.zeros(self.nc + self.m)
        key = round(z, 14)
        if key not in self._rest_cache:
            from .statics import static_equilibrium
            self._rest_cache[key] = static_equilibrium(self, z)
        q, mu = self._rest_cache[key]
        return q.copy(), mu.copy()

    def _sagged_equilibria(self, ang):
        from scipy.interpolate import CubicSpline

        lo, hi = float(ang.min()), float(ang.max())
        if hi - lo < 1e-12:
            return np.tile(self.equilibrium(lo), (ang.size, 1))
        nodes = np.linspace(lo, hi, int(min(REST_SPLINE_NODES,
                                            max(2, np.ceil((hi - lo) / np.radians(2.0)) + 1))))
        shapes = np.stack([self.equilibrium(a) for a in nodes])
        return CubicSpline(nodes, shapes, axis=0)(ang)   # exact at the nodes, lo and hi

    # -- structure ------------------------------------------------------------------
    def _node_band(self, block):
        """Block-tridiagonal (n, n) pattern with the (6, 6) node-coupling ``block``."""
        P = np.zeros((self.n, self.n), dtype=bool)
        for k in range(self.N):
            s = slice(6 * k, 6 * k + 12)
            P[s, s] |= block
        return P

    def sparsity(self):
        """True block-banded patterns: mass m (x) I2 on the element, elastic forces full
        12 x 12 per element, reactions only at the root (e5, e6 Hessian of gamma)."""
        me = np.abs(self.inv.m) > 1e-14 * np.abs(self.inv.m).max()
        mass = self._node_band(np.kron(me, np.eye(2, dtype=bool)))
        full = self._node_band(np.ones((12, 12), dtype=bool))
        reaction = np.zeros((self.n, self.n), dtype=bool)
        reaction[4:6, 4:6] = True
        if self.alpha_M or self.beta_K:
            fv = (mass if self.alpha_M else np.zeros_like(mass)) | (full if self.beta_K else False)
        else:
            fv = np.zeros((self.n, self.n), dtype=bool)
        return Sparsity(mass=mass, forces_q=full, forces_v=fv, reaction_q=reaction)

    def coordinate_names(self):
        names = []
        for k in range(self.N + 1):
            names += [f'r1[{k}]', f'r2[{k}]', f'r1_x[{k}]', f'r2_x[{k}]',
                      f'r1_y[{k}]', f'r2_y[{k}]']
        return names

    def describe(self):
        d = super().describe()
        d.update(elements=self.N, length=self.length, height=self.height,
                 thickness=self.thickness, area=self.area, E=self.E, G=0.5 * self.E,
                 nu=0.0, rho=self.rho, gravity=self.gravity,
                 gravity_direction=self.gravity_direction.tolist(), alpha_M=self.alpha_M,
                 beta_K=self.beta_K, tip_mass=self.tip_mass, tip_inertia=self.tip_inertia,
                 beam_mass=self.beam_mass, element='Omar-Shabana 2001 shear-deformable, '
                 's5 = L(-xi^2 + xi^3)')
        return d

    # -- shapes for plots and markers ----------------------------------------------
    def centreline(self, q, points_per_element=5):
        """Deformed centre line r(x, 0): q (K, n) or (n,) -> (K, P, 2) or (P, 2).

        P = N * (points_per_element - 1) + 1 points, equally spaced in x.
        """
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        p = int(points_per_element)
        if p < 2:
            raise ParameterError(f'points_per_element must be >= 2, got {points_per_element!r}')
        xi = np.linspace(0.0, 1.0, p)
        s, _, _ = el.shape_functions(xi, np.zeros_like(xi), self.Le)       # (p, 6)
        r = np.einsum('pa,kead->kepd', s, self.element_coordinates(q))   # (K, N, p, 2)
        pts = np.concatenate([r[:, :, :-1].reshape(q.shape[0], -1, 2), r[:, -1:, -1]], axis=1)
        return pts[0] if single else pts
