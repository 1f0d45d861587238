"""The ANCF manipulator: assembly, interface Jacobians, modes, statics, parameters, CLI."""
import json

import numpy as np
import pytest

from stableinv_ros.cli import main
from stableinv_ros.errors import ParameterError
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.models.ancf.modes import first_of_kind, held_modes
from stableinv_ros.models.ancf.statics import tip_deflection

F1_TIMOSHENKO = 1.66174          # Hz, numerics.md Sec. 3
F_AXIAL = np.sqrt(1.2e7 / 910.0) / 4.0
DEFL_TIMOSHENKO = 5.1011e-3      # m under 1 N


def random_state(model, seed=0, angle=0.4):
    rng = np.random.default_rng(seed)
    q = model.straight(angle) + 0.03 * rng.standard_normal(model.n)
    q[:2] = 0.0
    v = rng.standard_normal(model.n)
    return q[None], v[None]


def fd_jacobian(fun, x, d=1e-6):
    cols = []
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = d
        cols.append((fun(x + dx) - fun(x - dx)) / (2 * d))
    return np.stack(cols, axis=-1)


def test_counts_match_the_paper():
    m = AncfManipulator(4)
    assert m.n == 30 and m.nc == 2 and m.m == 1
    assert m.n - m.nc - m.m == 27
    assert m.input_kind == 'velocity' and m.constant_mass
    assert len(m.coordinate_names()) == m.n


def test_mesh_mass_matrix_reproduces_hermite_blocks():
    """Assembled M of a 3-element mesh vs the Hermite beam blocks built by hand (catches
    the s5 typo, which only a mesh with L_e != 1 can show)."""
    N = 3
    m = AncfManipulator(N)
    L, rho, A = m.Le, m.rho, m.area
    I = m.second_moment
    herm = rho * A * L / 420 * np.array([[156, 22 * L, 54, -13 * L],
                                         [22 * L, 4 * L**2, 13 * L, -3 * L**2],
                                         [54, 13 * L, 156, -22 * L],
                                         [-13 * L, -3 * L**2, -22 * L, 4 * L**2]])
    ref = np.zeros((3 * (N + 1), 3 * (N + 1)))   # scalar dofs (node, [r, r_x, r_y])
    for k in range(N):
        idx = [3 * k, 3 * k + 1, 3 * k + 3, 3 * k + 4]
        ref[np.ix_(idx, idx)] += herm
        a, b = 3 * k + 2, 3 * k + 5
        ref[a, a] += rho * I * L / 3
        ref[b, b] += rho * I * L / 3
        ref[a, b] += rho * I * L / 6
        ref[b, a] += rho * I * L / 6
    assert np.allclose(m.M, np.kron(ref, np.eye(2)), rtol=1e-12, atol=1e-14)


def test_total_mass_and_rigid_translation():
    m = AncfManipulator(5)
    u = np.zeros(m.n)
    u[0::6] = 1.0                     # translate every position in x
    assert np.isclose(u @ m.M @ u, m.rho * m.area * m.length, rtol=1e-12)


def test_equilibrium_is_force_free_and_has_output_z():
    m = AncfManipulator(6)
    for z in (0.0, 0.5, -2.0):
        q = m.equilibrium(np.array([z]))[None]
        assert np.isclose(m.output(q)[0, 0], z, atol=1e-14)
        assert np.isclose(m.actuated_coordinate(q)[0][0, 0], z, atol=1e-14)
        assert np.abs(m.constraints(q)).max() == 0.0
        assert np.abs(m.forces(q, np.zeros_like(q), np.zeros(1))).max() < 1e-8


def test_forces_jacobian_with_damping_and_gravity():
    m = AncfManipulator(3, alpha_M=0.3, beta_K=2e-3, gravity=9.81)
    q, v = random_state(m, 1)
    t = np.zeros(1)
    fq, fv = m.forces_jacobian(q, v, t)
    Jq = fd_jacobian(lambda x: m.forces(x[None], v, t)[0], q[0])
    Jv = fd_jacobian(lambda x: m.forces(q, x[None], t)[0], v[0])
    assert np.allclose(fq[0], Jq, rtol=1e-6, atol=1e-7 * np.abs(Jq).max())
    assert np.allclose(fv[0], Jv, rtol=1e-6, atol=1e-7 * np.abs(Jv).max())
    sp = m.sparsity()
    for J, pat in ((fq[0], sp.forces_q), (fv[0], sp.forces_v), (m.M, sp.mass)):
        assert not np.any((np.abs(J) > 0) & ~pat)
    assert sp.forces_q.sum() == (3 * m.N + 1) * 36      # block-tridiagonal 6 x 6 blocks


def test_sparsity_without_damping_has_no_velocity_coupling():
    m = AncfManipulator(4)
    sp = m.sparsity()
    assert not sp.forces_v.any()
    q, v = random_state(m, 2)
    fq, _ = m.forces_jacobian(q, v, np.zeros(1))
    assert not np.any((np.abs(fq[0]) > 0) & ~sp.forces_q)
    R = m.input_matrix_dq(q, np.array([1.3]))[0]
    assert not np.any((np.abs(R) > 0) & ~sp.reaction_q)


def test_linear_constraints_as_declared():
    """linear_constraints = True lets the simulator keep C and drop d(C^T lam)/dq: C is
    the same at any q, c(q) = C q, and the reaction has no q-derivative."""
    model = AncfManipulator(elements=3)
    assert model.linear_constraints
    C0 = model.constraint_jacobian(np.zeros((1, model.n)))[0]
    for seed in range(3):
        q, _ = random_state(model, seed)
        q = q + np.random.default_rng(seed).standard_normal(q.shape)
        np.testing.assert_array_equal(model.constraint_jacobian(q)[0], C0)
        np.testing.assert_allclose(model.constraints(q)[0], C0 @ q[0], rtol=0, atol=1e-15)
        lam = np.random.default_rng(seed).standard_normal((1, model.nc))
        assert not np.any(model.constraint_reaction_dq(q, lam))


def test_actuator_and_output_derivatives():
    m = AncfManipulator(3)
    q, v = random_state(m, 3)
    # gamma = atan2(-e5, e6) (paper eq. 37)
    gam, dG = m.actuated_coordinate(q)
    assert np.isclose(gam[0, 0], np.arctan2(-q[0, 4], q[0, 5]))
    assert np.allclose(dG[0, 0], fd_jacobian(lambda x: m.actuated_coordinate(x[None])[0][0, 0],
                                             q[0]), atol=1e-9)
    assert np.allclose(m.input_matrix(q)[0, :, 0], dG[0, 0])
    tau = np.array([0.7])
    Bq = fd_jacobian(lambda x: m.input_matrix(x[None])[0, :, 0] * tau[0], q[0])
    assert np.allclose(m.input_matrix_dq(q, tau)[0], Bq, atol=1e-8)
    # gamma' = dGamma v equals the paper's -(e6 e5' - e5 e6')/|r_y|^2
    f56 = q[0, 4]**2 + q[0, 5]**2
    assert np.isclose(dG[0, 0] @ v[0], -(q[0, 5] * v[0, 4] - q[0, 4] * v[0, 5]) / f56)
    assert np.isclose(m.actuated_curvature(q, v)[0, 0],
                      v[0] @ m.input_matrix_dq(q, np.ones(1))[0] @ v[0])
    # z = atan2(r2(tip), r1(tip)) (paper eq. 38)
    i, j = m.tip
    assert np.isclose(m.output(q)[0, 0], np.arctan2(q[0, j], q[0, i]))
    H = m.output_jacobian(q)
    assert np.allclose(H[0, 0], fd_jacobian(lambda x: m.output(x[None])[0, 0], q[0]), atol=1e-9)
    # curvature (dH/dq v) v and its Jacobians
    val, dq, dv = m.output_curvature(q, v)
    dHv = fd_jacobian(lambda x: m.output_jacobian(x[None])[0, 0] @ v[0], q[0])
    assert np.isclose(val[0, 0], dHv @ v[0], rtol=1e-7)
    curv = lambda x, w: m.output_curvature(x[None], w[None])[0][0, 0]   # noqa: E731
    assert np.allclose(dq[0, 0], fd_jacobian(lambda x: curv(x, v[0]), q[0]), rtol=1e-6,
                       atol=1e-8)
    assert np.allclose(dv[0, 0], fd_jacobian(lambda w: curv(q[0], w), v[0]), rtol=1e-6,
                       atol=1e-8)
    # constraint Jacobian of the joint
    C = m.constraint_jacobian(q)
    assert np.allclose(C[0], fd_jacobian(lambda x: m.constraints(x[None])[0], q[0]))


def test_vectorised_over_points():
    m = AncfManipulator(4)
    qs = np.vstack([random_state(m, s)[0] for s in range(3)])
    vs = np.vstack([random_state(m, s)[1] for s in range(3)])
    t = np.zeros(3)
    F = m.forces(qs, vs, t)
    fq, _ = m.forces_jacobian(qs, vs, t)
    for k in range(3):
        assert np.allclose(F[k], m.forces(qs[k:k + 1], vs[k:k + 1], t[:1])[0], rtol=1e-13)
        assert np.allclose(fq[k], m.forces_jacobian(qs[k:k + 1], vs[k:k + 1], t[:1])[0][0],
                           rtol=1e-13)


def test_elastic_forces_vanish_for_rigid_rotations_of_the_mesh():
    m = AncfManipulator(8)
    for a in (0.3, 1.7, -3.0):
        q = m.straight(a)[None]
        assert np.abs(m.elastic_forces(q)).max() < 1e-8
        assert abs(m.strain_energy(q)[0]) < 1e-9


def test_centreline():
    m = AncfManipulator(4)
    q = m.straight(0.5)
    pts = m.centreline(q, points_per_element=5)
    assert pts.shape == (17, 2)
    assert np.allclose(pts[-1], [np.cos(0.5), np.sin(0.5)], atol=1e-14)
    assert np.allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), 1 / 16, atol=1e-14)
    assert m.centreline(np.stack([q, q]), 3).shape == (2, 9, 2)


def test_first_bending_and_axial_frequencies():
    f1 = {N: first_of_kind(held_modes(AncfManipulator(N), count=6), 'bending')
          for N in (2, 4, 10)}
    assert abs(f1[10] / F1_TIMOSHENKO - 1) < 5e-3
    assert abs(f1[2] - F1_TIMOSHENKO) > abs(f1[4] - F1_TIMOSHENKO) > abs(f1[10] - F1_TIMOSHENKO)
    modes = held_modes(AncfManipulator(10), count=6)
    assert abs(first_of_kind(modes, 'axial') / F_AXIAL - 1) < 1e-3
    # the axial mode sits after the third bending mode for N = 10, found by its shape
    assert modes.kinds[:4] == ['bending', 'bending', 'bending', 'axial']


def test_static_tip_load_matches_timoshenko():
    d = tip_deflection(AncfManipulator(10), [0.0, 1.0])
    assert abs(d[1] / DEFL_TIMOSHENKO - 1) < 1e-2
    # ratio 1 - 1/(4 N^2) of this element (numerics.md Sec. 3)
    d4 = tip_deflection(AncfManipulator(4), [0.0, 1.0])
    assert abs(d4[1] / DEFL_TIMOSHENKO - (1 - 1 / 64)) < 2e-3


@pytest.mark.parametrize('kw, name', [
    ({'elements': 0}, 'elements'), ({'elements': 201}, 'elements'),
    ({'elements': 2.5}, 'elements'), ({'elements': True}, 'elements'),
    ({'E': -1.0}, 'E'), ({'E': float('nan')}, 'E'), ({'rho': 0.0}, 'rho'),
    ({'height': 0.0}, 'height'), ({'thickness': -0.09}, 'thickness'),
    ({'length': 0.0}, 'length'), ({'alpha_M': -1.0}, 'alpha_M'), ({'beta_K': -1e-3}, 'beta_K'),
    ({'gravity': -9.81}, 'gravity'), ({'gravity_direction': (0.0, 0.0)}, 'gravity_direction'),
])
def test_bad_parameters(kw, name):
    with pytest.raises(ParameterError, match=name):
        AncfManipulator(**kw)


def test_cli_modes_json(capsys):
    assert main(['modes', 'ancf', '--elements', '10', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert abs(out['frequencies_hz'][0] / F1_TIMOSHENKO - 1) < 5e-3
    assert out['kinds'][3] == 'axial' and len(out['kinds']) == len(out['frequencies_hz'])


def test_cli_modes_bad_elements(capsys):
    assert main(['modes', 'ancf', '--elements', '0']) != 0
    assert 'elements' in capsys.readouterr().err


def test_held_modes_arguments_name_themselves():
    """count = 0 was scipy's ValueError, a two-link arm an AttributeError, index = -1
    gave the highest mode, too few modes a bare ValueError."""
    from stableinv_ros.errors import ParameterError
    from stableinv_ros.models.two_arm import TwoArm
    arm = AncfManipulator(2)
    for call, text in ((lambda: held_modes(arm, count=0), 'count must be an integer >= 1'),
                       (lambda: held_modes(arm, angle=float('nan')),
                        r'angle must be finite \[rad\]'),
                       (lambda: held_modes(TwoArm()), 'held_modes analyses the ANCF arm'),
                       (lambda: first_of_kind(held_modes(arm, count=3), 'bending', -1),
                        'index must be an integer >= 0'),
                       (lambda: first_of_kind(held_modes(arm, count=3), 'bending', 99),
                        'fewer than 100 bending modes computed')):
        with pytest.raises(ParameterError, match=text):
            call()
