"""Planar shear-deformable ANCF beam element (Omar & Shabana 2001; paper Sec. 4.1).

One element of length L has 12 absolute nodal coordinates (paper eqs. 30-31)

    e = [r(0), r_x(0), r_y(0), r(L), r_x(L), r_y(L)],   r = S(x, y) e,

with S = [s1 I2, ..., s6 I2] and, for xi = x/L, eta = y/L (paper eq. 33 with the
*corrected* s5, see numerics.md Sec. 3: the printed L(-xi^2 + L xi^3) is only right
for L = 1),

    s1 = 1 - 3 xi^2 + 2 xi^3,   s2 = L (xi - 2 xi^2 + xi^3),   s3 = L (eta - xi eta),
    s4 = 3 xi^2 - 2 xi^3,       s5 = L (-xi^2 + xi^3),         s6 = L xi eta.

Throughout, the 12 coordinates are handled as the 6 x 2 matrix ``E`` of nodal
vectors (row a = the vector multiplying s_a), so that r = E^T s.

Mass matrix (paper eq. 34): M = m (x) I2 with m_ab = rho t int s_a s_b dx dy,
constant; 4 x 2 Gauss points integrate it exactly.

Elastic forces (paper eq. 35, Garcia-Vallejo et al. 2004): St. Venant-Kirchhoff
with Green-Lagrange strains

    eps_xx = (r_x.r_x - 1)/2,  eps_yy = (r_y.r_y - 1)/2,  gam_xy = r_x.r_y,
    U = int (E eps_xx^2 + E eps_yy^2 + G gam_xy^2)/2 dV,  D = diag(E, E, G),

with nu = 0 (the paper's value; no Poisson coupling). Each strain is A:(E E^T) with
a constant symmetric 6 x 6 matrix A per material point, hence

    Q = -dU/dE = -K(E) E,   K(E) = k1 + C : (E E^T)                       (GV 2004)

    k1_ab   = -1/2 int E (Axx_ab + Ayy_ab) dV,
    C_abcd  =  int [E/2 (Axx_ab Axx_cd + Ayy_ab Ayy_cd) + 2 G Axy_ab Axy_cd] dV,

with Axx = s_x s_x^T, Ayy = s_y s_y^T, Axy = (s_x s_y^T + s_y s_x^T)/2. The
integrands of C are of degree 8 in xi and 4 in eta: 5 x 3 Gauss points are exact
(4 x 2 are not). The Jacobian is analytic and symmetric:

    dQ_a/dE_f = -K_af I2 - 2 sum_bd C_abfd E_b E_d^T.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# -- shape functions -----------------------------------------------------------


def shape_functions(xi, eta, L):
    """Shape functions s_a and their x and y derivatives at (xi, eta).

    ``xi``, ``eta``: arrays of the same shape (...); ``L``: element length.
    Returns (s, s_x, s_y), each of shape (..., 6). s5 is the corrected
    L(-xi^2 + xi^3) (numerics.md Sec. 3).
    """
    xi = np.asarray(xi, dtype=float)
    eta = np.asarray(eta, dtype=float)
    one = np.ones_like(xi)
    zero = np.zeros_like(xi)
    s = np.stack([1 - 3 * xi**2 + 2 * xi**3,
                  L * (xi - 2 * xi**2 + xi**3),
                  L * (eta - xi * eta),
                  3 * xi**2 - 2 * xi**3,
                  L * (-xi**2 + xi**3),
                  L * xi * eta], axis=-1)
    # d/dx = (1/L) d/dxi, d/dy = (1/L) d/deta
    s_x = np.stack([(-6 * xi + 6 * xi**2) / L,
                    1 - 4 * xi + 3 * xi**2,
                    -eta,
                    (6 * xi - 6 * xi**2) / L,
                    -2 * xi + 3 * xi**2,
                    eta], axis=-1)
    s_y = np.stack([zero, zero, one - xi, zero, zero, xi], axis=-1)
    return s, s_x, s_y


def gauss_grid(n_x, n_y, L, height):
    """Tensor Gauss-Legendre points on [0, L] x [-height/2, height/2].

    Returns (xi, eta, w) of shape (n_x * n_y,): xi = x/L, eta = y/L and the
    weights of int dx dy.
    """
    gx, wx = np.polynomial.legendre.leggauss(n_x)
    gy, wy = np.polynomial.legendre.leggauss(n_y)
    x = 0.5 * L * (gx + 1.0)
    y = 0.5 * height * gy
    X, Y = np.meshgrid(x, y, indexing='ij')
    W = np.outer(0.5 * L * wx, 0.5 * height * wy)
    return (X / L).ravel(), (Y / L).ravel(), W.ravel()


# -- element invariants ----------------------------------------------------------


@dataclass(frozen=True)
class ElementInvariants:
    """Constant matrices of one element (Garcia-Vallejo et al. 2004).

    ``m``: (6, 6) scalar mass block, M = m (x) I2 [kg];
    ``k1``: (6, 6) constant part of K [N/m];
    ``C``: (6, 6, 6, 6) quartic invariant tensor [N/m^3];
    ``Cmat``: C reshaped as (36, 36) with rows (a, b), columns (c, d), for K;
    ``Cjac``: C permuted to rows (a, f), columns (b, d), for the Jacobian;
    ``Wjac``: (144, 144) the Jacobian's quadratic part as one linear map of e e^T,
    dQ/de (flat, rows (a, i, f, j)) = ``Jconst`` + (e e^T)(flat, (b, k, d, l)) @ Wjac;
    ``Jconst``: (144,) -k1_af delta_ij, flat;
    ``CmatT``, ``k1flat``: Cmat^T (contiguous) and k1 (36,), for K; ``CmatT_neg``:
    -Cmat^T, for Q = -K E;
    ``g``: (6,) int rho s_a dV, the gravity load per unit acceleration [kg];
    ``U0``: int E/4 dV, the constant that makes U vanish when undeformed [J].
    """

    L: float
    m: np.ndarray
    k1: np.ndarray
    C: np.ndarray
    Cmat: np.ndarray
    Cjac: np.ndarray
    Wjac: np.ndarray
    Jconst: np.ndarray
    CmatT: np.ndarray
    k1flat: np.ndarray
    CmatT_neg: np.ndarray
    g: np.ndarray
    U0: float


def element_invariants(L, height, thickness, E, rho, G=None):
    """Build the constant element matrices for length L and a rectangular section.

    ``height``: cross-section extent in y [m]; ``thickness``: extent out of plane [m];
    ``E`` [Pa], ``rho`` [kg/m^3], ``G`` [Pa] (default E/2, i.e. nu = 0).
    Mass and gravity vector by 4 x 2 Gauss points, k1 and C by 5 x 3 (both exact).
    """
    G = 0.5 * E if G is None else G
    xi, eta, w = gauss_grid(4, 2, L, height)
    s, _, _ = shape_functions(xi, eta, L)
    m = rho * thickness * np.einsum('p,pa,pb->ab', w, s, s)
    g = rho * thickness * np.einsum('p,pa->a', w, s)

    xi, eta, w = gauss_grid(5, 3, L, height)
    _, sx, sy = shape_functions(xi, eta, L)
    wt = w * thickness
    Axx = np.einsum('pa,pb->pab', sx, sx)
    Ayy = np.einsum('pa,pb->pab', sy, sy)
    Axy = 0.5 * (np.einsum('pa,pb->pab', sx, sy) + np.einsum('pa,pb->pab', sy, sx))
    k1 = -0.5 * E * np.einsum('p,pab->ab', wt, Axx + Ayy)
    C = (0.5 * E * (np.einsum('p,pab,pcd->abcd', wt, Axx, Axx)
                    + np.einsum('p,pab,pcd->abcd', wt, Ayy, Ayy))
         + 2.0 * G * np.einsum('p,pab,pcd->abcd', wt, Axy, Axy))
    Cmat = C.reshape(36, 36)
    Cjac = np.ascontiguousarray(C.transpose(0, 2, 1, 3)).reshape(36, 36)
    U0 = 0.25 * E * L * height * thickness
    # dQ_{a,i}/dE_{f,j} = -k1_af d_ij - sum_cd C_afcd d_ij (E E^T)_cd - 2 sum_bd C_abfd E_bi E_dj
    # is linear in the products O_(b,k),(d,l) = E_bk E_dl: one matrix W maps them to it
    I2 = np.eye(2)
    W = (-np.einsum('afcd,ij,kl->aifjckdl', C, I2, I2)
         - 2.0 * np.einsum('abfd,ik,jl->aifjbkdl', C, I2, I2)).reshape(144, 144)
    Wjac = np.ascontiguousarray(W.T)
    Jconst = -np.einsum('af,ij->aifj', k1, I2).reshape(144)
    return ElementInvariants(L=float(L), m=m, k1=k1, C=C, Cmat=Cmat, Cjac=Cjac, Wjac=Wjac,
                             Jconst=Jconst, CmatT=np.ascontiguousarray(Cmat.T),
                             k1flat=k1.ravel().copy(), CmatT_neg=-Cmat.T.copy(), g=g,
                             U0=U0)


# -- elastic forces ---------------------------------------------------------------


def stiffness(inv: ElementInvariants, E_n):
    """K(E) = k1 + C:(E E^T) for nodal matrices E_n of shape (..., 6, 2) -> (..., 6, 6)."""
    shp = E_n.shape[:-2]
    E3 = E_n.reshape(-1, 6, 2)                 # 3-d matmuls: less overhead per call
    gram = np.matmul(E3, E3.transpose(0, 2, 1))
    return (gram.reshape(-1, 36) @ inv.CmatT + inv.k1flat).reshape(shp + (6, 6))


def elastic_forces(inv: ElementInvariants, E_n):
    """Q = -K(E) E (paper eq. 35) for E_n of shape (..., 6, 2) -> (..., 6, 2).

    ``stiffness`` inlined, its sign folded into -Cmat^T: no pass that negates K or Q."""
    E3 = E_n.reshape(-1, 6, 2)
    gram = np.matmul(E3, E3.transpose(0, 2, 1)).reshape(-1, 36)
    negK = gram @ inv.CmatT_neg
    negK -= inv.k1flat
    return np.matmul(negK.reshape(-1, 6, 6), E3).reshape(E_n.shape)


def elastic_forces_jacobian(inv: ElementInvariants, E_n):
    """Q and dQ/de for E_n of shape (..., 6, 2).

    Returns (Q (..., 6, 2), J (..., 12, 12)) with J[2a+i, 2f+j] = dQ_{a,i}/dE_{f,j}
    = -K_af delta_ij - 2 sum_bd C_abfd E_bi E_dj (symmetric); J from
    ``elastic_forces_dq``.
    """
    return elastic_forces(inv, E_n), elastic_forces_dq(inv, E_n)


def elastic_forces_dq(inv: ElementInvariants, E_n):
    """dQ/de (..., 12, 12) of ``elastic_forces_jacobian`` alone. J is linear in the
    products e e^T of the 12 coordinates (K_af is, through E E^T): one product with
    the constant ``Wjac`` for all elements and states at once."""
    e = E_n.reshape(-1, 12)
    O = (e[:, :, None] * e[:, None, :]).reshape(-1, 144)
    return (O @ inv.Wjac + inv.Jconst).reshape(E_n.shape[:-2] + (12, 12))


def tangent_stiffness_rate_dq(inv: ElementInvariants, E_n, V_n):
    """d(K_t(E) v)/de with K_t = -dQ/de, for Rayleigh damping -beta K_t v.

    ``E_n``, ``V_n``: (..., 6, 2) nodal coordinates and velocities. Returns
    (..., 12, 12). From K_t[a, f] = K_af I + 2 sum C_abfd E_b E_d^T:

        d(K_t v)_a/dE_g = 2 sum_fd C_afgd (V_f E_d^T + E_f V_d^T)
                          + 2 sum_fd C_agfd (E_d . V_f) I.
    """
    shp = E_n.shape[:-2]
    # term 1: rows (a, g), columns (f, d) of C_afgd = Cjac[(a,g),(f,d)] by pair symmetry
    P = (np.einsum('...fi,...dj->...fdij', V_n, E_n)
         + np.einsum('...fi,...dj->...fdij', E_n, V_n)).reshape(shp + (36, 4))
    T = 2.0 * (inv.Cjac @ P).reshape(shp + (6, 6, 2, 2))    # [a, g, i, j]
    # term 2: C_agfd (E_d . V_f) -> rows (a, g), columns (f, d) of Cmat
    ev = np.einsum('...fi,...di->...fd', V_n, E_n).reshape(shp + (36,))
    S = 2.0 * (ev @ inv.Cmat.T).reshape(shp + (6, 6))
    T[..., 0, 0] += S
    T[..., 1, 1] += S
    return np.swapaxes(T, -3, -2).reshape(shp + (12, 12))


def strain_energy(inv: ElementInvariants, E_n):
    """U(E) for E_n (..., 6, 2) -> (...), exact for the quartic energy.

    Expanding the squared strains: U = U0 + 1/2 k1:(E E^T) + 1/4 (E E^T):C:(E E^T),
    so that -dU/dE = -(k1 + C:(E E^T)) E = Q.
    """
    gram = E_n @ np.swapaxes(E_n, -1, -2)
    g = gram.reshape(gram.shape[:-2] + (36,))
    quad = 0.5 * (g @ inv.k1.ravel())
    quart = 0.25 * np.einsum('...a,...a->...', g @ inv.Cmat.T, g)
    return inv.U0 + quad + quart
