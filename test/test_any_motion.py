"""Inverted and tracked: payload, gravity, waypoints and sampled trajectories on the
10-element plant (issue "Any arm, any motion"). Bounds are the measured figures with a
small margin (README "Any arm, any motion")."""
from __future__ import annotations

import numpy as np
import pytest

from stableinv_ros.inversion.evaluate import simulate_feedforward
from stableinv_ros.inversion.solve import problem_from_params, solve
from stableinv_ros.models.factory import make_model
from stableinv_ros.trajectories import RestToRest, SampledTrajectory

BEAM_MASS = 910.0 * 0.09 * 0.09 * 1.0


def _track(values, plant_values=None, samples=None):
    res = solve(problem_from_params(values, samples=samples))
    plant = make_model({**values, **(plant_values or {}), 'elements': 10})
    return res, simulate_feedforward(res, plant)[1]


def _eigenvalues(res):
    zd = res.meta['zero_dynamics']
    return np.sort_complex(np.array(zd['eigenvalues_real']) + 1j * np.array(zd['eigenvalues_imag']))


@pytest.mark.parametrize('ratio, bound', [(0.0, 0.12), (0.5, 0.29), (1.0, 0.38)])
def test_payload_zero_dynamics_and_tracking(ratio, bound):
    """With the output held the tip moves only along its ray: a tip mass enters the zero
    dynamics through its axial motion alone, so the slowest (bending) pair stays, the
    axial eigenvalues move; a tip inertia (the tip cross-section turns) moves the pair."""
    res, tr = _track({'elements': 4, 'tip_mass': ratio * BEAM_MASS})
    ev = _eigenvalues(res)
    assert res.meta['zero_dynamics']['slowest_hyperbolic_rate'] == pytest.approx(32.6032,
                                                                                  abs=1e-3)
    if ratio:
        ev0 = _eigenvalues(solve(problem_from_params({'elements': 4})))
        moved = np.abs(ev - ev0) > 1e-2 * np.abs(ev0)
        assert moved.sum() >= 10
    turned = solve(problem_from_params({'elements': 4, 'tip_mass': ratio * BEAM_MASS,
                                        'tip_inertia': 0.05}))
    assert abs(turned.meta['zero_dynamics']['slowest_hyperbolic_rate'] - 32.6032) > 0.05
    assert tr.max_abs_error_deg < bound


def test_payload_tracked_within_0p01_deg_when_model_and_plant_agree():
    res, tr = _track({'elements': 10, 'tip_mass': 0.5 * BEAM_MASS})
    assert tr.max_abs_error_deg < 0.01


@pytest.mark.parametrize('bc', ['approx', 'original'])
def test_vertical_plane_paper_case_on_the_10_element_plant(bc):
    """g = 9.81 m/s^2 along -y: rests are the sagged static equilibria at z_start/z_end."""
    v = {'elements': 4, 'gravity': 9.81, 'bc': bc}
    res, tr = _track(v)
    zd0, zdf = res.meta['zero_dynamics'], res.meta['zero_dynamics_end']
    assert zd0['slowest_hyperbolic_rate'] != zdf['slowest_hyperbolic_rate']
    # the arm starts and ends at rest in its sagged equilibria
    model = make_model(v)
    for k, z in ((0, 0.0), (-1, np.radians(30.0))):
        assert np.abs(res.q[k] - model.equilibrium(z)).max() < (1e-12 if bc == 'approx'
                                                                 else 1e-4)
        # the undamped centre modes leave ~1e-3 m/s at the ends, as without gravity
        assert np.abs(res.v[k]).max() < 1e-2
    # N = 4 -> 10: measured 0.214 deg, above the aim of 0.2 deg (README)
    assert tr.max_abs_error_deg < 0.23


def test_vertical_plane_10_elements_within_0p05_deg():
    res, tr = _track({'elements': 10, 'gravity': 9.81})
    assert tr.max_abs_error_deg < 0.005


def test_two_link_arm_in_a_vertical_plane_tracks_in_a_forward_simulation():
    from stableinv_ros.inversion.verify import forward_check
    v = {'model': 'two_arm', 'gravity': 9.81, 'pre': 0.5, 'post': 0.5}
    res = solve(problem_from_params(v))
    model = make_model(v)
    q0, mu0 = model.static_state(0.0)
    assert res.q[0] == pytest.approx(q0, abs=1e-7)
    assert res.u[0, 0] == pytest.approx(mu0[0], rel=1e-6)    # the holding torque
    z_sim = forward_check(model, res)
    assert np.degrees(np.abs(z_sim - res.z_d).max()) < 0.05


def test_two_link_arm_in_a_vertical_plane_is_held_after_its_input_ends():
    """After the last sample a torque input holds it (the holding torque of the final
    rest): simulated 2 s past Tf the arm stays at 30 deg. With u = 0 there, as for a
    velocity input, it fell: max |z - z_d| 179.9 deg (a README walkthrough found it).
    Nothing pulls the torque-driven joint back, so the state left at Tf drifts on: the
    automatic horizon (the CLI's default) leaves 0.009 deg after 2 s, pre = post = 0.5 s
    0.076 deg."""
    from stableinv_ros.simulation import simulate
    v = {'model': 'two_arm', 'gravity': 9.81}
    res = solve(problem_from_params(v))
    model = make_model(v)
    _, mu_end = model.static_state(np.radians(30.0))
    assert res.u[-1, 0] == pytest.approx(mu_end[0], rel=1e-6)
    sim = simulate(model, res.t, res.u, res.t[-1] + 2.0, z_d=(res.t, res.z_d))
    assert sim.t[-1] > res.t[-1] + 1.9
    assert np.degrees(np.abs(sim.z - sim.z_d).max()) < 0.05      # measured 0.009 deg


def test_three_waypoints_with_a_dwell_are_inverted_and_tracked():
    v = {'elements': 4, 'trajectory': 'waypoints', 'waypoints_deg': [0.0, 20.0, -10.0],
         'segment_durations': [1.0, 1.0], 'dwell_times': [0.3]}
    res, tr = _track(v)
    assert res.meta['trajectory']['kind'] == 'waypoints'
    k = np.argmin(np.abs(res.t - 1.15))               # in the dwell at 20 deg
    assert np.degrees(res.z_d[k, 0]) == pytest.approx(20.0, abs=1e-9)
    assert tr.max_abs_error_deg < 0.1                 # measured 0.089 deg


def test_a_trajectory_from_samples_is_inverted_and_tracked(tmp_path):
    t = np.linspace(0.0, 2.0, 201)
    s = t / 2.0
    z = (np.radians(20) * (35 * s ** 4 - 84 * s ** 5 + 70 * s ** 6 - 20 * s ** 7)
         + np.radians(8) * np.sin(np.pi * s) ** 4 * np.sin(2 * np.pi * s))
    path = tmp_path / 'motion.csv'
    np.savetxt(path, np.column_stack([t, np.degrees(z)]), delimiter=',', header='t,z_deg',
               comments='')
    samples = SampledTrajectory.from_file(path)
    res, tr = _track({'elements': 4, 'trajectory': 'samples'}, samples=samples)
    assert res.meta['trajectory']['kind'] == 'samples'
    assert tr.max_abs_error_deg < 0.08                # measured 0.065 deg


def test_inverse_model_and_plant_may_differ():
    """Invert the paper's arm, drive one 10 % stiffer: the mismatch shows in the error."""
    _, same = _track({'elements': 4})
    _, other = _track({'elements': 4}, plant_values={'youngs_modulus': 1.32e7})
    assert same.max_abs_error_deg < 0.12 < other.max_abs_error_deg


def test_rest_to_rest_samples_reproduce_the_polynomial_inversion():
    tr = RestToRest.from_degrees(0.0, 30.0, 1.0)
    t = np.linspace(-0.2, 1.2, 141)
    samples = SampledTrajectory(t, tr(t)[:, 0])
    a = solve(problem_from_params({'elements': 4}))
    b = solve(problem_from_params({'elements': 4, 'trajectory': 'samples'}, samples=samples))
    # same grid (the samples' t0 is 0.2 s earlier, so compare on common times)
    ua = np.interp(b.t, a.t, a.u[:, 0])
    inside = (b.t > a.t[0]) & (b.t < a.t[-1])
    assert np.abs(ua[inside] - b.u[inside, 0]).max() < 2e-3 * np.abs(a.u).max()


@pytest.mark.parametrize('values', [{'elements': 4}, {'elements': 4, 'gravity': 9.81},
                                    {'elements': 4, 'bc': 'original'}])
def test_holding_still_is_a_zero_feedforward(values):
    """z_start = z_end: the arm is held at its rest, u_ffw = 0. Newton ends at round-off
    (|u_ffw| ~1e-12 rad/s), which the zig-zag test took for a spurious solution (its
    second differences relative to that peak are ~1): every guess was refused."""
    res, tr = _track({**values, 'z_start_deg': 10.0, 'z_end_deg': 10.0})
    print(f"\n{values}: max |u_ffw| {np.abs(res.u).max():.1e} rad/s, max |z - z_d| "
          f"{tr.max_abs_error_deg:.1e} deg, attempts {res.meta.get('attempts')}")
    assert np.abs(res.u).max() < 1e-9
    assert tr.max_abs_error_deg < 1e-6


def test_a_motion_to_180_deg_is_measured_across_the_wrap():
    """The outputs are atan2 angles in (-180, 180] deg: a motion to 180 deg read 360 deg
    of servo and tracking error where the measured tip angle had wrapped to -180.
    Errors are wrapped differences now (``results.output_error``)."""
    from stableinv_ros.results import output_error
    assert np.allclose(output_error(np.array([-np.pi + 1e-3, np.pi - 1e-3, 0.2]),
                                   np.array([np.pi - 1e-3, -np.pi + 1e-3, 0.1])),
                       [2e-3, -2e-3, 0.1])
    res, tr = _track({'elements': 2, 'z_end_deg': 180.0, 'duration': 4.0})
    z = np.degrees(res.z[:, 0])
    print(f"\nmidpoint servo error {res.meta['midpoint_servo_error_deg']:.1e} deg, tracking "
          f"{tr.max_abs_error_deg:.3f} deg; output spans {z.min():.1f} .. {z.max():.1f} deg")
    assert z.min() < -179.0 < 179.0 < z.max()       # the output did wrap
    assert res.meta['midpoint_servo_error_deg'] < 1e-2
    assert np.abs(np.degrees(res.tracking_error)).max() < 1e-2
    assert tr.max_abs_error_deg < 0.5
    # the CLI's summary and the robustness figures take the same wrapped difference
    from stableinv_ros.cli.solve import summary
    assert np.degrees(summary(res)['max_abs_servo_error_rad']) < 1e-2
    from stableinv_ros.robustness import Feedforward, figures
    z_d = RestToRest.from_degrees(0.0, 180.0, 4.0)
    ff = Feedforward('SI2', res.t, res.u, float(res.t[-1]))
    fig = figures(res, z_d, ff, f1_hz=1.0)
    assert fig['max_error_motion_deg'] < 1e-2 and fig['residual_deg'] < 1e-2


@pytest.mark.parametrize('gravity', [0.0, 9.81])
def test_after_its_input_a_torque_driven_arm_gets_the_holding_torque_of_the_final_rest(gravity):
    """Not its last sample: a cut post-actuation leaves u(Tf) off the rest torque (1.2e-5 N m
    without gravity), and holding it made the arm creep on (85.6 deg after 60 s against
    50.2 deg; a review)."""
    from stableinv_ros.simulation import simulate
    v = {'model': 'two_arm', 'gravity': gravity, 'post': 0.05}
    res = solve(problem_from_params(v))
    model = make_model(v)
    _, mu_end = model.static_state(np.radians(30.0))
    assert abs(res.u[-1, 0] - mu_end[0]) > 1e-6         # the cut horizon's last sample
    sim = simulate(model, res.t, res.u, res.t[-1] + 0.5, z_d=(res.t, res.z_d))
    after = sim.t > res.t[-1] + 1e-9
    assert after.sum() > 100
    assert np.allclose(sim.u[after, 0], mu_end[0], rtol=0, atol=1e-12)
