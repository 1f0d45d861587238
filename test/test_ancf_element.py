"""The Omar-Shabana element against direct quadrature of the continuum model."""
import numpy as np
import pytest

from stableinv_ros.models.ancf import element as el

E_MOD, RHO, G_MOD = 1.2e7, 910.0, 0.6e7
HEIGHT, THICK = 0.09, 0.09


def shape_matrix(x, y, L, typo=False):
    """S (2, 12) and its x, y derivatives written out from paper eq. 33 (corrected s5)."""
    xi, eta = x / L, y / L
    s5 = L * (-xi**2 + (L if typo else 1.0) * xi**3)
    s = [1 - 3 * xi**2 + 2 * xi**3, L * (xi - 2 * xi**2 + xi**3), L * (eta - xi * eta),
         3 * xi**2 - 2 * xi**3, s5, L * xi * eta]
    sx = [(-6 * xi + 6 * xi**2) / L, 1 - 4 * xi + 3 * xi**2, -eta, (6 * xi - 6 * xi**2) / L,
          (-2 * xi + (3 * L if typo else 3.0) * xi**2), eta]
    sy = [0.0, 0.0, 1 - xi, 0.0, 0.0, xi]
    I = np.eye(2)
    return tuple(np.hstack([v * I for v in vals]) for vals in (s, sx, sy))


def gauss(L, nx=8, ny=6):
    gx, wx = np.polynomial.legendre.leggauss(nx)
    gy, wy = np.polynomial.legendre.leggauss(ny)
    for a, wa in zip(gx, wx):
        for b, wb in zip(gy, wy):
            yield 0.5 * L * (a + 1), 0.5 * HEIGHT * b, 0.25 * L * HEIGHT * wa * wb * THICK


def direct_mass(L):
    M = np.zeros((12, 12))
    for x, y, w in gauss(L):
        S, _, _ = shape_matrix(x, y, L)
        M += RHO * w * S.T @ S
    return M


def direct_energy_and_gradient(e, L):
    """U and dU/de by quadrature of eps^T D eps / 2 with Green-Lagrange strains."""
    U, g = 0.0, np.zeros(12)
    for x, y, w in gauss(L):
        _, Sx, Sy = shape_matrix(x, y, L)
        rx, ry = Sx @ e, Sy @ e
        exx, eyy, gxy = 0.5 * (rx @ rx - 1), 0.5 * (ry @ ry - 1), rx @ ry
        U += w * 0.5 * (E_MOD * exx**2 + E_MOD * eyy**2 + G_MOD * gxy**2)
        g += w * (E_MOD * exx * Sx.T @ rx + E_MOD * eyy * Sy.T @ ry
                  + G_MOD * gxy * (Sx.T @ ry + Sy.T @ rx))
    return U, g


def straight(L, angle=0.0, offset=(0.0, 0.0)):
    c, s = np.cos(angle), np.sin(angle)
    o = np.asarray(offset)
    return np.concatenate([o, [c, s], [-s, c], o + L * np.array([c, s]), [c, s], [-s, c]])


def deformed(L, seed):
    rng = np.random.default_rng(seed)
    return straight(L, 0.3) + 0.05 * rng.standard_normal(12)


@pytest.fixture(params=[1.0, 0.25, 0.1])
def L(request):
    return request.param


def test_mass_matrix_matches_direct_quadrature(L):
    inv = el.element_invariants(L, HEIGHT, THICK, E_MOD, RHO)
    M = np.kron(inv.m, np.eye(2))
    ref = direct_mass(L)
    assert np.allclose(M, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


def test_mass_matrix_hermite_block(L):
    """numerics.md Sec. 3: Hermite block on (s1, s2, s4, s5), r_y slopes decoupled."""
    inv = el.element_invariants(L, HEIGHT, THICK, E_MOD, RHO)
    A, I = HEIGHT * THICK, THICK * HEIGHT**3 / 12
    herm = RHO * A * L / 420 * np.array([[156, 22 * L, 54, -13 * L],
                                         [22 * L, 4 * L**2, 13 * L, -3 * L**2],
                                         [54, 13 * L, 156, -22 * L],
                                         [-13 * L, -3 * L**2, -22 * L, 4 * L**2]])
    pos = [0, 1, 3, 4]
    assert np.allclose(inv.m[np.ix_(pos, pos)], herm, rtol=1e-13, atol=1e-16)
    assert np.isclose(inv.m[2, 2], RHO * I * L / 3, rtol=1e-13)
    assert np.isclose(inv.m[5, 5], RHO * I * L / 3, rtol=1e-13)
    assert np.isclose(inv.m[2, 5], RHO * I * L / 6, rtol=1e-13)
    assert np.allclose(inv.m[np.ix_(pos, [2, 5])], 0.0, atol=1e-15 * inv.m.max())


@pytest.mark.parametrize('seed', [0, 1])
def test_elastic_forces_match_strain_energy_gradient(L, seed):
    inv = el.element_invariants(L, HEIGHT, THICK, E_MOD, RHO)
    e = deformed(L, seed)
    U_ref, g_ref = direct_energy_and_gradient(e, L)
    Q = el.elastic_forces(inv, e.reshape(6, 2)).ravel()
    assert np.allclose(Q, -g_ref, rtol=1e-11, atol=1e-11 * np.abs(g_ref).max())
    assert np.isclose(el.strain_energy(inv, e.reshape(6, 2)), U_ref, rtol=1e-11)


def test_gauss_4x2_is_not_enough_for_invariants():
    """5 x 3 points are needed for C (numerics.md: 4 x 2 gives ~1 % error)."""
    L = 0.5
    e = deformed(L, 3)
    _, g_ref = direct_energy_and_gradient(e, L)
    inv = el.element_invariants(L, HEIGHT, THICK, E_MOD, RHO)
    assert np.allclose(el.elastic_forces(inv, e.reshape(6, 2)).ravel(), -g_ref, rtol=1e-11,
                       atol=1e-11 * np.abs(g_ref).max())
    # the tensor holds the documented number of structural non-zeros
    assert np.count_nonzero(np.abs(inv.C) > 1e-12 * np.abs(inv.C).max()) == 608


def test_jacobian_matches_finite_differences_and_is_symmetric(L):
    inv = el.element_invariants(L, HEIGHT, THICK, E_MOD, RHO)
    e = deformed(L, 5)
    _, J = el.elastic_forces_jacobian(inv, e.reshape(6, 2))
    d = 1e-6
    Jfd = np.empty((12, 12))
    for k in range(12):
        dp = np.zeros(12)
        dp[k] = d
        Jfd[:, k] = (el.elastic_forces(inv, (e + dp).reshape(6, 2))
                     - el.elastic_forces(inv, (e - dp).reshape(6, 2))).ravel() / (2 * d)
    assert np.allclose(J, Jfd, rtol=1e-6, atol=1e-8 * np.abs(J).max())
    assert np.allclose(J, J.T, atol=1e-12 * np.abs(J).max())


def test_damping_derivative_matches_finite_differences():
    L = 0.3
    inv = el.element_invariants(L, HEIGHT, THICK, E_MOD, RHO)
    e = deformed(L, 7)
    v = np.random.default_rng(8).standard_normal(12)
    D = el.tangent_stiffness_rate_dq(inv, e.reshape(6, 2), v.reshape(6, 2))
    d = 1e-6
    Dfd = np.empty((12, 12))
    for k in range(12):
        dp = np.zeros(12)
        dp[k] = d
        Jp = el.elastic_forces_jacobian(inv, (e + dp).reshape(6, 2))[1]
        Jm = el.elastic_forces_jacobian(inv, (e - dp).reshape(6, 2))[1]
        Dfd[:, k] = -(Jp - Jm) @ v / (2 * d)
    assert np.allclose(D, Dfd, rtol=1e-6, atol=1e-8 * np.abs(D).max())


@pytest.mark.parametrize('angle', [0.0, 0.4, 2.0, -2.9])
def test_rigid_motion_is_force_free(angle):
    L = 0.25
    inv = el.element_invariants(L, HEIGHT, THICK, E_MOD, RHO)
    e = straight(L, angle, offset=(0.3, -1.2))
    Q = el.elastic_forces(inv, e.reshape(6, 2))
    assert np.abs(Q).max() < 1e-9 * E_MOD * HEIGHT * THICK
    assert abs(el.strain_energy(inv, e.reshape(6, 2))) < 1e-9


def test_vectorised_over_leading_axes():
    L = 0.2
    inv = el.element_invariants(L, HEIGHT, THICK, E_MOD, RHO)
    E = np.stack([[deformed(L, s).reshape(6, 2) for s in range(3)] for _ in range(2)])
    Q, J = el.elastic_forces_jacobian(inv, E)
    assert Q.shape == (2, 3, 6, 2) and J.shape == (2, 3, 12, 12)
    for s in range(3):
        q1, j1 = el.elastic_forces_jacobian(inv, E[1, s])
        assert np.allclose(Q[1, s], q1, rtol=1e-14) and np.allclose(J[1, s], j1, rtol=1e-14)


def test_reference_shape_functions_detect_the_s5_typo():
    """The printed s5 is right only for L = 1: the reference here must differ elsewhere."""
    x, y = 0.13, 0.02
    for L in (1.0, 0.25):
        s_ok = shape_matrix(x, y, L)[0]
        s_typo = shape_matrix(x, y, L, typo=True)[0]
        s_el = el.shape_functions(np.array(x / L), np.array(y / L), L)[0]
        assert np.allclose(s_ok[0, ::2], s_el, rtol=1e-14)
        assert np.allclose(s_ok, s_typo) == (L == 1.0)
