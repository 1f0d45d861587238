"""The arm as a parameter set: range checks, make_model, payload and gravity against
independent references (issue "Any arm, any motion")."""
from __future__ import annotations

import math

import numpy as np
import pytest

from stableinv_ros import params as P
from stableinv_ros.cli import main as cli_main
from stableinv_ros.errors import ParameterError
from stableinv_ros.models.factory import make_model, params_of
from stableinv_ros.reference import cantilever as ref

NEW = [n for n in P.ARM_NAMES if n != 'elements']
BEAM = dict(EI=1.2e7 * 0.09 ** 4 / 12, rho_A=910 * 0.09 ** 2, L=1.0)


def _bad_values(p):
    """(value, expected words) per kind of bad value: out of range, wrong type, NaN."""
    hi = p.max * 10 + 1 if p.max is not None else None
    lo = p.min - 1 if p.min is not None else None
    out = [('abc', 'must be of type float'), (float('nan'), 'must be')]
    if hi is not None:
        out.append((hi, 'must be'))
    if lo is not None:
        out.append((lo, 'must be'))
    return out


@pytest.mark.parametrize('name', NEW)
def test_every_arm_parameter_refuses_out_of_range_wrong_type_and_nan(name):
    p = P.get(name)
    assert p.unit and p.help and p.min is not None and p.max is not None
    for value, words in _bad_values(p):
        with pytest.raises(ParameterError) as exc:
            P.validate({name: value})
        assert name in str(exc.value) and words in str(exc.value), (value, str(exc.value))
    assert P.validate({name: p.default})[name] == p.default


@pytest.mark.parametrize('name', ['tip_mass', 'youngs_modulus', 'gravity_angle_deg',
                                  'joint_stiffness', 'length'])
def test_cli_flags_name_the_parameter_and_its_range(name, tmp_path, capsys):
    p = P.get(name)
    model = 'two-arm' if p.group == 'two_arm' else 'ancf'
    for value in (str(p.max * 10 + 1), 'nan'):
        rc = cli_main(['solve', model, p.flag, value, '--out', str(tmp_path / 'r.npz')])
        err = capsys.readouterr().err
        assert rc != 0 and name in err and p.range_text() in err, err
    with pytest.raises(SystemExit) as exc:        # wrong type: argparse names the flag
        cli_main(['solve', model, p.flag, 'abc', '--out', str(tmp_path / 'r.npz')])
    assert exc.value.code == 2 and p.flag in capsys.readouterr().err


def test_list_parameters_check_each_item_and_the_length():
    with pytest.raises(ParameterError, match=r'waypoints_deg\[1\].*<= 180'):
        P.validate({'waypoints_deg': [0.0, 200.0]})
    with pytest.raises(ParameterError, match='waypoints_deg must have 2 to 100 items'):
        P.validate({'waypoints_deg': [0.0]})
    with pytest.raises(ParameterError, match=r'segment_durations\[0\]'):
        P.validate({'segment_durations': [float('nan')]})
    with pytest.raises(ParameterError, match='segment_durations must be a list'):
        P.validate({'segment_durations': 'fast'})
    with pytest.raises(ParameterError, match='one value per segment'):
        from stableinv_ros.inversion.solve import problem_from_params
        problem_from_params({'trajectory': 'waypoints', 'waypoints_deg': [0, 10, 20],
                             'segment_durations': [1.0]})


def test_make_model_maps_every_parameter_and_params_of_inverts_it():
    v = {'model': 'ancf', 'elements': 3, 'length': 1.5, 'height': 0.05, 'thickness': 0.07,
         'youngs_modulus': 2e9, 'density': 2700.0, 'rayleigh_alpha': 0.1,
         'rayleigh_beta': 1e-4, 'tip_mass': 0.3, 'tip_inertia': 0.02, 'gravity': 9.81,
         'gravity_angle_deg': -60.0}
    m = make_model(v)
    assert (m.N, m.length, m.E, m.rho, m.alpha_M, m.beta_K, m.tip_mass, m.tip_inertia) == \
        (3, 1.5, 2e9, 2700.0, 0.1, 1e-4, 0.3, 0.02)
    assert np.allclose(m.gravity_direction, [0.5, -math.sqrt(3) / 2])
    back = params_of(m)
    assert all(np.isclose(back[k], v[k]) for k in v if k != 'model')
    t = make_model({'model': 'two_arm', 'link1_length': 0.4, 'joint_damping': 0.0,
                    'gravity': 1.0})
    assert (t.L1, t.L2, t.d, t.gravity) == (0.4, 0.5, 0.0, 1.0)
    assert params_of(t)['link1_length'] == 0.4
    with pytest.raises(ParameterError, match='height must be <= length'):
        make_model({'model': 'ancf', 'length': 0.05, 'height': 0.09})
    # the other model's and the problem's names are ignored; a typo is refused (it was
    # ignored too, and the arm silently kept its default stiffness)
    assert make_model({'model': 'ancf', 'link1_length': 0.3, 'tol': 1e-9}).E == 1.2e7
    with pytest.raises(ParameterError, match="unknown parameter 'youngs_modulos'; known: "):
        make_model({'model': 'ancf', 'youngs_modulos': 1e6})


def test_tip_payload_adds_its_mass_and_inertia_to_the_tip_blocks_of_M():
    a, b = make_model({}), make_model({'tip_mass': 2.0, 'tip_inertia': 0.5})
    d = b.M - a.M
    tip = a.n - 6
    expect = np.zeros_like(d)
    expect[tip, tip] = expect[tip + 1, tip + 1] = 2.0
    expect[tip + 4, tip + 4] = expect[tip + 5, tip + 5] = 0.5
    assert np.array_equal(d, expect)
    # a rigid rotation at rate w: T = (J_beam + m_t L^2 + J_t) w^2 / 2 about the joint
    q, w = a.straight(0.3), 0.7
    v = w * np.kron(np.eye((a.N + 1) * 3), [[0, -1], [1, 0]]) @ q
    J_beam = a.rho * a.area * (a.length ** 3 / 3 + a.second_moment / a.area * a.length)
    T = b.kinetic_energy(v[None])[0]
    assert T == pytest.approx(0.5 * (J_beam + 2.0 * a.length ** 2 + 0.5) * w ** 2, rel=1e-12)


def _bending(model, count=3):
    from stableinv_ros.models.ancf.modes import held_modes
    md = held_modes(model, count=10)
    return np.array([f for f, k in zip(md.frequencies_hz, md.kinds) if k == 'bending'][:count])


@pytest.mark.parametrize('ratio', [0.0, 0.5, 1.0])
@pytest.mark.parametrize('inertia', [0.0, 0.05])
def test_payload_modal_frequencies_converge_to_the_timoshenko_beam_with_a_tip_body(ratio,
                                                                                   inertia):
    """ANCF bending frequencies (N = 10, 16) vs the exact Timoshenko cantilever (shear
    factor 1, rotary inertia) with a tip mass and inertia: O(1/N^2) convergence, and the
    Richardson extrapolation of the two meshes within 5e-4."""
    arm = {'tip_mass': ratio * 7.371, 'tip_inertia': inertia}
    f10, f16 = (_bending(make_model({'elements': n, **arm})) for n in (10, 16))
    h = 0.09
    exact = ref.timoshenko_tip_mass_frequencies(1.2e7, 0.6e7, 910.0, h * h, h ** 4 / 12, 1.0,
                                                kappa=1.0, count=3, **arm)
    e10, e16 = f10 / exact - 1, f16 / exact - 1
    assert np.all(e16 > 0) and np.all(e16 < [1e-3, 6e-3, 1.2e-2]), e16
    assert np.allclose(e10 / e16, (16 / 10) ** 2, rtol=0.1), e10 / e16
    f_ext = (16 ** 2 * f16 - 10 ** 2 * f10) / (16 ** 2 - 10 ** 2)
    assert np.allclose(f_ext, exact, rtol=5e-4), (f_ext, exact)


def test_held_modes_under_gravity_along_the_beam_shift_as_its_axial_load_says():
    """Gravity along the beam at g: the hanging beam in tension N(x) = rho A g (L - x),
    the standing one in compression. First order in g (Rayleigh, Euler-Bernoulli mode
    phi of the cantilever): omega1^2 = omega0^2 +- g int (L - x) phi'^2 dx / int phi^2 dx,
    so (omega+^2 - omega-^2) / (2 g) is that ratio, 1.5709 1/m. Before, held_modes
    linearised at the straight beam whatever the gravity: the same f1 hanging, standing
    and without gravity (a README walkthrough)."""
    from scipy.integrate import quad
    b, L = 1.875104068711961, 1.0
    s = (math.cosh(b) + math.cos(b)) / (math.sinh(b) + math.sin(b))
    phi = lambda x: math.cosh(b * x) - math.cos(b * x) - s * (math.sinh(b * x) - math.sin(b * x))
    dphi = lambda x: b * (math.sinh(b * x) + math.sin(b * x)
                          - s * (math.cosh(b * x) - math.cos(b * x)))
    ratio = quad(lambda x: (L - x) * dphi(x) ** 2, 0, L)[0] / quad(lambda x: phi(x) ** 2, 0, L)[0]
    g = 2.0
    w0, hang, stand = (2 * math.pi * _bending(make_model(
        {'elements': 10, 'gravity': gg, 'gravity_angle_deg': ang}), 1)[0]
        for gg, ang in ((0.0, 0.0), (g, 0.0), (g, 180.0)))
    assert stand < w0 < hang
    assert (hang ** 2 - stand ** 2) / (2 * g) == pytest.approx(ratio, rel=0.01)   # 0.4 %
    # across the beam (gravity along -y) the arm sags: a second-order change only
    across = 2 * math.pi * _bending(make_model({'elements': 10, 'gravity': g}), 1)[0]
    assert abs(across / w0 - 1) < 1e-3


def test_static_sag_under_gravity_matches_the_elastica():
    """Joint angle that holds the tip at 0 deg: ANCF statics vs the elastica with EA, GA."""
    for ratio in (0.0, 0.5):
        m = make_model({'elements': 20, 'gravity': 9.81, 'tip_mass': ratio * 7.371})
        q, mu = m.static_state(0.0)
        gamma = m.actuated_coordinate(q[None])[0][0, 0]
        root = ref.root_angle_for_tip_angle(BEAM['EI'], BEAM['rho_A'], 1.0, 9.81, 0.0,
                                            tip_mass=ratio * 7.371, EA=97200.0,
                                            GA=97200.0 / 2)
        assert gamma == pytest.approx(root, rel=2e-3), (np.degrees(gamma), np.degrees(root))
        # the joint carries the whole weight, and holds its moment
        W = 9.81 * (7.371 + ratio * 7.371)
        assert mu[1] == pytest.approx(W, rel=1e-9)
        sag = ref.gravity_sag(BEAM['EI'], BEAM['rho_A'], 1.0, 9.81, root_angle=gamma,
                              tip_mass=ratio * 7.371, EA=97200.0, GA=97200.0 / 2)
        i, j = m.tip
        assert np.hypot(q[i] - sag['x'], q[j] - sag['y']) < 2e-3 * (1 + abs(sag['y']))


def test_rest_under_gravity_is_a_static_equilibrium_at_the_requested_output():
    for name, z in (('ancf', 0.4), ('two_arm', 0.4)):
        m = make_model({'model': name, 'gravity': 9.81, 'gravity_angle_deg': -75.0})
        q, mu = m.static_state(z)
        assert m.output(q[None])[0, 0] == pytest.approx(z, abs=1e-12)
        C = m.constraint_jacobian(q[None])[0]
        B = m.input_matrix(q[None])[0]
        f = m.forces(q[None], np.zeros((1, m.n)), np.zeros(1))[0]
        r = f + C.T @ mu[:m.nc] + B @ mu[m.nc:]
        assert np.abs(r).max() < 1e-8 * max(1.0, np.abs(f).max())


def test_two_arm_rest_under_gravity_balances_spring_and_weight():
    """k beta = (m2 L2 / 2) g cos(alpha + beta) for gravity along -y (hand derivation)."""
    m = make_model({'model': 'two_arm', 'gravity': 9.81})
    q, mu = m.static_state(math.radians(30))
    a, b = q
    assert 0.5 * b == pytest.approx(-0.05 * 0.25 * 9.81 * math.cos(a + b), rel=1e-12)
    tau = 9.81 * (0.05 * 0.25 + 0.05 * 0.5) * math.cos(a) + 9.81 * 0.05 * 0.25 * math.cos(a + b)
    assert mu[0] == pytest.approx(tau, rel=1e-12)
    with pytest.raises(ParameterError, match='beyond the invertible range'):
        make_model({'model': 'two_arm', 'gravity': 9.81, 'joint_stiffness': 0.05}
                   ).static_state(0.0)


def test_the_two_arm_singularity_moves_with_the_link_lengths():
    """Where H M^-1 B vanishes: arccos(2/3) for equal links (hand derivation: phi' = 1/2),
    elsewhere where the gain computed from M, B and H changes sign. 48.2 deg was taken for
    every arm: a rest at 51.8 deg of L1 / L2 = 0.3 / 0.7 (gain still -9.2) was refused,
    one at -44.9 deg of 0.7 / 0.3, past its singularity at 41.6 deg, accepted (a review)."""
    from stableinv_ros.models.two_arm import TwoArm
    assert TwoArm().singular_beta == pytest.approx(math.acos(2 / 3), abs=1e-12)
    for L1, L2, deg in ((0.7, 0.3, 41.57), (0.6, 0.4, 44.53), (0.4, 0.6, 52.85),
                        (0.3, 0.7, 58.97)):
        arm = TwoArm(L1=L1, L2=L2)
        b = arm.singular_beta
        assert math.degrees(b) == pytest.approx(deg, abs=0.01)
        gain = arm.decoupling(np.array([[0.0, b - 1e-3], [0.0, b + 1e-3], [0.0, 0.0]]))
        assert gain[0] * gain[1] < 0 and gain[0] * gain[2] > 0
    q, _ = TwoArm(L1=0.3, L2=0.7, m2=0.03, k=0.11, gravity=9.81).static_state(0.0)
    assert math.degrees(q[1]) == pytest.approx(-51.8, abs=0.1)
    with pytest.raises(ParameterError, match=r'invertible range \|beta\| < 41.6 deg'):
        TwoArm(L1=0.7, L2=0.3, m2=0.03, k=0.0478, gravity=9.81).static_state(0.0)


def test_forces_jacobian_with_gravity_matches_finite_differences():
    m = make_model({'model': 'two_arm', 'gravity': 9.81, 'gravity_angle_deg': -100.0})
    q, v = np.array([[0.3, -0.2]]), np.array([[0.5, 1.1]])
    fq, _ = m.forces_jacobian(q, v, np.zeros(1))
    e = 1e-6
    num = np.stack([(m.forces(q + e * d, v, 0) - m.forces(q - e * d, v, 0))[0] / (2 * e)
                    for d in np.eye(2)], axis=1)
    assert np.allclose(fq[0], num, atol=1e-8)


def test_readme_parameter_table_lists_every_parameter_with_its_range():
    from pathlib import Path
    text = (Path(__file__).resolve().parent.parent / 'README.md').read_text()
    section = text[text.index('## Any arm, any motion'):text.index('### The plant is its own')]
    rows = {line.split('|')[1].strip(' `'): line for line in section.splitlines()
            if line.startswith('| `')}
    for p in P.PARAMS:
        if p.group in ('ancf', 'two_arm', 'gravity', 'trajectory'):
            assert p.name in rows, p.name
            assert p.range_text() in rows[p.name], (p.name, p.range_text())
