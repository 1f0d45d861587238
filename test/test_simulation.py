"""Forward simulation: input interpolation, integrator accuracy, energy, the rigid case."""
import functools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from stableinv_ros.cli import main
from stableinv_ros.errors import ParameterError, SimulationError
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.models.ancf.statics import static_tip_load
from stableinv_ros.models.rigid_beam import RigidBeamInverse
from stableinv_ros.models.two_arm import TwoArm
from stableinv_ros.results import Result
from stableinv_ros.simulation import InputSignal, Simulator, simulate, spectral_radius
from stableinv_ros.trajectories import RestToRest

TRAJ = RestToRest.from_degrees(0.0, 30.0, 1.0)


# -- input signals ------------------------------------------------------------------
def test_simpson_interpolation_is_exact_for_quadratics():
    t = np.linspace(0.0, 1.0, 11)                  # nodes and midpoints, h/2 = 0.1
    u = 1.0 + 2.0 * t - 3.0 * t**2
    s = InputSignal(t, u, 'simpson')
    assert s.kind == 'simpson'
    tt = np.linspace(0.0, 1.0, 37)
    assert np.allclose(s(tt)[:, 0], 1 + 2 * tt - 3 * tt**2, atol=1e-13)
    assert np.allclose(s.integral(tt)[:, 0], tt + tt**2 - tt**3, atol=1e-13)
    assert np.allclose(s(np.array([1.2, -0.1])), 0.0)          # zero outside the samples
    assert np.allclose(s.integral(np.array([2.0]))[0, 0], 1.0, atol=1e-13)


def test_linear_and_zoh_and_fallback():
    t = np.array([0.0, 0.1, 0.3, 0.4])
    u = np.array([1.0, 2.0, 0.0, 4.0])
    s = InputSignal(t, u, 'simpson')              # even count, non-uniform: falls back
    assert s.kind == 'linear'
    assert np.isclose(s(np.array([0.2]))[0, 0], 1.0)
    assert np.isclose(s.integral(np.array([0.4]))[0, 0], 0.15 + 0.2 + 0.2)
    z = InputSignal(t, u, 'zoh')
    assert np.allclose(z(np.array([0.05, 0.1, 0.35, 0.5]))[:, 0], [1.0, 2.0, 0.0, 0.0])
    assert np.isclose(z.integral(np.array([0.4]))[0, 0], 0.1 + 0.4 + 0.0)
    for kind in ('linear', 'zoh'):      # a held value after t_last: the last sample, or given
        for after, value in (('last', 4.0), ([0.25], 0.25)):
            h = InputSignal(t, u, kind, after=after)
            assert np.allclose(h(np.array([0.5, 2.0]))[:, 0], value)
            assert np.isclose(h.integral(np.array([1.4]))[0, 0],
                              InputSignal(t, u, kind).integral(np.array([0.4]))[0, 0] + value)
    for bad in ('yes', [1.0, 2.0], [np.nan]):
        with pytest.raises(ParameterError, match="after must be None, 'last' or 1"):
            InputSignal(t, u, 'linear', after=bad)
    with pytest.raises(ParameterError, match='interpolation'):
        InputSignal(t, u, 'cubic')
    with pytest.raises(ParameterError, match='increasing'):
        InputSignal(t[::-1], u, 'linear')


# -- integrator ---------------------------------------------------------------------------
def test_spectral_radius_limits():
    assert np.isclose(spectral_radius(0.9, 1e6), 0.9, atol=1e-4)
    assert np.isclose(spectral_radius(1.0, 10.0), 1.0, atol=1e-12)
    assert 1 - spectral_radius(0.9, 0.05) < 1e-8


@functools.lru_cache(maxsize=1)
def _two_arm_against_radau():
    """The torque-driven two-link arm of the ODE test, its Radau reference and z_ref(t)."""
    model = TwoArm()
    t_u = np.linspace(0.0, 1.0, 201)
    u = 0.05 * np.sin(2 * np.pi * t_u) * np.sin(np.pi * t_u)
    sig = InputSignal(t_u, u, 'simpson')

    def rhs(t, x):
        q, v = x[None, :2], x[None, 2:]
        f = model.forces(q, v, np.array([t]))[0] + model.input_matrix(q)[0] @ sig(t)[0]
        return np.concatenate([x[2:], np.linalg.solve(model.mass_matrix(q)[0], f)])

    ref = solve_ivp(rhs, (0.0, 1.0), np.zeros(4), method='Radau', rtol=1e-12, atol=1e-14,
                    dense_output=True)
    return model, t_u, u, lambda t: ref.sol(t)[0] + ref.sol(t)[1] / 2


def test_two_arm_torque_input_matches_an_ode_solver():
    """Generic path (torque input enters as B u) vs scipy's Radau on M(q) v' = f + B u."""
    model, t_u, u, z_ref = _two_arm_against_radau()
    res = simulate(model, t_u, u, 1.0, interpolation='simpson', step=1e-3)
    assert np.abs(res.z[::100, 0] - z_ref(res.t[::100])).max() < 1e-5
    assert np.abs(res.z[::100, 0]).max() > 1e-2          # it did move


def test_second_order_convergence():
    model = AncfManipulator(2)
    t_u, u = RigidBeamInverse(TRAJ).samples()
    z = {h: simulate(model, t_u, u, 1.0, step=h).z[-1, 0] for h in (1e-2, 5e-3, 1.25e-3)}
    e1, e2 = abs(z[1e-2] - z[1.25e-3]), abs(z[5e-3] - z[1.25e-3])
    assert 2.5 < e1 / e2 < 6.0                             # ~4 for a second-order method


def test_velocity_source_imposes_the_joint_angle_and_pin():
    model = AncfManipulator(3)
    sim = Simulator(model).reset(model.equilibrium(np.array([0.2])))
    sim.advance(0.1, [0.5])
    gam = model.actuated_coordinate(sim.q[None])[0][0, 0]
    assert np.isclose(gam, 0.2 + 0.5 * 0.1, atol=1e-9)
    assert np.abs(model.constraints(sim.q[None])).max() < 1e-12
    assert np.isclose(sim.t, 0.1) and sim.q.shape == (model.n,) and sim.z.shape == (1,)


def test_stepping_api_equals_batch_zoh():
    """advance(t_k+1, u_k) per sample is what 'zoh' means in the batch simulation."""
    model = AncfManipulator(2)
    t_u = np.arange(0.0, 0.5 + 1e-12, 0.01)
    u = RigidBeamInverse(TRAJ)(t_u)[:, 0] * 2.0
    res = simulate(model, t_u, u, 0.5, interpolation='zoh', step=2.5e-3)
    sim = Simulator(model, step=2.5e-3).reset(model.equilibrium(np.zeros(1)))
    for k in range(t_u.size - 1):
        sim.advance(t_u[k + 1], u[k])
    assert np.allclose(sim.q, res.q[-1], atol=1e-9)


def test_a_held_torque_acts_from_its_sample_on():
    """advance(t_k+1, u_k) with one 1 ms step per sample against the exact zero-order
    hold (DOP853 from sample to sample): the torque jumps at t_k. Before, the history's
    v' kept the old torque with weight alpha_f, a delay of 0.47 ms: 0.033 deg on the
    stable-inversion samples of the plant, here 0.025 deg (README "plant_node")."""
    model = TwoArm()
    t_u = np.arange(0.0, 0.4 + 1e-12, 1e-3)
    u = 0.1 * np.sin(2 * np.pi * 2.5 * t_u) + 0.05
    n = model.n

    def rhs(t, y, uk):
        q, v = y[None, :n], y[None, n:]
        F = model.forces(q, v, np.array([t]))[0] + model.input_matrix(q)[0] @ [uk]
        return np.concatenate([y[n:], np.linalg.solve(model.mass_matrix(q)[0], F)])

    y, z_ref = np.zeros(2 * n), []
    sim = Simulator(model, step=1e-3).reset(np.zeros(n), u0=u[:1])
    z = []
    for k in range(t_u.size - 1):
        y = solve_ivp(rhs, (t_u[k], t_u[k + 1]), y, args=(u[k],), method='DOP853',
                      rtol=1e-11, atol=1e-13).y[:, -1]
        z_ref.append(model.output(y[None, :n])[0, 0])
        z.append(sim.advance(t_u[k + 1], u[k]).z[0])
    err = np.degrees(np.abs(np.array(z) - np.array(z_ref)).max())
    assert err < 2e-3, err           # measured 4.9e-4 deg (0.025 deg before)
    # a call refused (t_next in the past) applies no jump
    tau, H = sim.tau.copy(), sim.state()[1]
    with pytest.raises(ParameterError, match='t_next must be >= the current time'):
        sim.advance(sim.t - 0.01, 0.3)
    assert np.array_equal(sim.tau, tau) and np.array_equal(sim.state()[1], H)


def test_restore_goes_back_to_a_state_and_a_failed_advance_leaves_none_behind():
    """state()/restore(): the same steps from a restored state give bitwise the same
    motion (its Newton matrix is restored too), and after an advance that fails (1e6
    rad/s) the simulator goes on from the state before it."""
    model = AncfManipulator(2)
    sim = Simulator(model, step=2.5e-3).reset(model.equilibrium(np.zeros(1)))
    sim.advance(0.2, [0.3])
    saved = sim.state()
    sim.advance(0.3, [0.3])
    q_ref, t_ref = sim.q, sim.t
    sim.restore(saved)
    assert sim.t == pytest.approx(0.2) and not np.array_equal(sim.q, q_ref)
    sim.advance(0.3, [0.3])
    assert sim.t == t_ref and np.array_equal(sim.q, q_ref)
    saved = sim.state()
    with pytest.raises(SimulationError):
        sim.advance(0.31, [1e6])
    sim.restore(saved)
    sim.advance(0.4, [0.3])
    plain = Simulator(model, step=2.5e-3).reset(model.equilibrium(np.zeros(1)))
    for t in (0.2, 0.3, 0.4):
        plain.advance(t, [0.3])
    assert np.array_equal(sim.q, plain.q)     # as if the failed advance had not been
    with pytest.raises(ParameterError, match='same model'):
        Simulator(AncfManipulator(3)).reset(AncfManipulator(3).equilibrium(np.zeros(1))
                                            ).restore(saved)


def test_corotated_reuse_does_not_change_the_solution():
    model = AncfManipulator(3)
    t_u, u = RigidBeamInverse(TRAJ).samples()
    out = []
    for corot in (True, False):
        sim = Simulator(model, step=5e-3, tol=1e-12).reset(model.equilibrium(np.zeros(1)))
        sim._corot = corot
        sim.run(1.0, lambda t: TRAJ(np.array([t]))[0])
        out.append(sim.q)
    assert np.allclose(out[0], out[1], atol=1e-8)


def test_energy_is_conserved_with_rho_inf_one():
    """Free vibration of the held arm (u = 0), released from a tip load, 10 s, h = 2.5 ms
    (at 5 ms the undamped stiff modes with rho_inf = 1 drift to ~1.4e-3)."""
    model = AncfManipulator(2)
    q0 = static_tip_load(model, [0.0, 50.0], load_steps=2)
    energy = lambda s: (model.kinetic_energy(s.v[None]) + model.strain_energy(s.q[None]))[0]  # noqa: E731,E501
    sim = Simulator(model, rho_inf=1.0, step=2.5e-3).reset(q0)
    E0 = energy(sim)
    assert E0 > 1.0
    drift = []
    for t in np.arange(0.5, 10.0 + 1e-9, 0.5):
        sim.advance(t, [0.0])
        drift.append(energy(sim) / E0 - 1)
    assert np.abs(drift).max() <= 1e-3
    # the dissipative default loses energy instead, but little
    sim = Simulator(model, rho_inf=0.9, step=2.5e-3).reset(q0)
    sim.advance(10.0, [0.0])
    assert -5e-2 < energy(sim) / E0 - 1 < 0.0


def test_rigid_input_leaves_the_documented_residual_oscillation():
    """numerics.md Sec. 4: ~5.4 deg residual amplitude, ~6.5 deg max error (N = 10)."""
    model = AncfManipulator(10)
    t_u, u = RigidBeamInverse(TRAJ).samples()
    res = simulate(model, t_u, u, 3.0, z_d=TRAJ)
    e = np.degrees(res.tracking_error[:, 0])
    assert 6.2 < np.abs(e).max() < 6.9
    assert 5.0 < np.abs(e[res.t >= 1.0]).max() < 5.8
    assert res.q.shape == (res.t.size, model.n) and np.all(np.isfinite(res.q))
    assert res.extras['shapes'].shape[1:] == (41, 2)
    assert np.allclose(res.extras['gamma'][:, 0], TRAJ(res.t)[:, 0], atol=1e-8)


def test_divergence_raises_simulation_error():
    model = AncfManipulator(2)
    t_u = np.array([0.0, 0.01, 0.02])
    with pytest.raises(SimulationError):
        simulate(model, t_u, np.full(3, 5e4), 0.02, step=1e-2)


def test_bad_simulator_arguments():
    model = AncfManipulator(2)
    with pytest.raises(ParameterError, match='rho_inf'):
        Simulator(model, rho_inf=1.5)
    with pytest.raises(ParameterError, match='step'):
        Simulator(model, step=-1.0)
    with pytest.raises(SimulationError, match='reset'):
        Simulator(model).advance(0.1, [0.0])
    q = model.equilibrium(np.zeros(1))
    q[0] = 0.1
    with pytest.raises(ParameterError, match='constraints'):
        Simulator(model).reset(q)
    # a start state of the wrong size or kind names itself (it was a reshape ValueError)
    t, u = np.linspace(0.0, 1.0, 11), np.zeros((11, 1))
    for kw, text in (({'q0': np.zeros(3)}, 'q0 must have 18 entries'),
                     ({'v0': np.zeros(2)}, 'v0 must have 18 entries'),
                     ({'q0': 'abc'}, 'q0 must be 18 numbers'),
                     ({'v0': np.full(model.n, np.inf)}, 'v0 must be finite')):
        with pytest.raises(ParameterError, match=text):
            simulate(model, t, u, 2.0, **kw)
    # the Simulator's own arguments (raw TypeErrors, a ZeroDivisionError at step 1e-300,
    # and advance(1e6) ran for hours: now the run's steps are limited as simulate's)
    arm = TwoArm()
    for make, text in ((lambda: Simulator(arm, step='a'), 'step must be a number'),
                       (lambda: Simulator(arm, step=1e-300), 'step must be a finite number >='),
                       (lambda: Simulator(arm, tol=None), 'tol must be a number'),
                       (lambda: Simulator(arm, max_iter=0),
                        'max_iter must be an integer >= 1 and <= 100, got 0'),
                       (lambda: Simulator(arm).reset(np.zeros(2), t0=float('nan')), 't0 must'),
                       (lambda: Simulator(arm).reset(np.zeros(2), u0=[1, 2, 3]),
                        r'u0 must have 1 entries \(the model has m = 1 inputs\)'),
                       (lambda: Simulator(arm).reset(np.zeros(2)).advance(0.1, [0.0, 1.0]),
                        'u_hold must have 1 entries'),
                       (lambda: Simulator(arm).reset(np.zeros(2)).advance(1e6, [0.0]),
                        r'1e\+09 steps of 0\.001 s away, more than 1e\+06'),
                       (lambda: Simulator(arm).reset(np.zeros(2)).hold(float('nan')),
                        't_next must be finite'),
                       # no slope vector at the joint: a ZeroDivisionError before
                       (lambda: Simulator(model).reset(np.zeros(model.n)),
                        'q0 is no configuration of the ancf model')):
        with pytest.raises(ParameterError, match=text):
            make()
    # input samples and results of the wrong kind (ValueError, IndexError before)
    for make, text in ((lambda: InputSignal('abc', [0.0]), 'input samples must be real numbers'),
                       (lambda: InputSignal([0.0], 1.0), r'u must have shape \(K,\) or \(K, m\)'),
                       (lambda: Result(t=np.zeros(3), u=np.zeros(2), q=np.zeros(3),
                                       v=np.zeros(3), z=np.zeros(3), z_d=np.zeros(3)),
                        r'Result.u has shape \(2, 1\), it needs \(K, ...\) with K = 3'),
                       (lambda: Result(t=None, u=[], q=[], v=[], z=[], z_d=[]),
                        r'Result.t must have shape \(K,\)')):
        with pytest.raises(ParameterError, match=text):
            make()


# -- CLI -----------------------------------------------------------------------------------
def test_cli_simulate_rigid_and_from_file(tmp_path, capsys):
    out = tmp_path / 'rigid.npz'
    assert main(['simulate', 'ancf', '--elements', '4', '--input', 'rigid', '--t-end', '1.5',
                 '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'max |z - z_d|' in text and 'residual oscillation' in text and 'wall time' in text
    rigid = Result.load_npz(out)
    # a solver-like file: nodes and midpoints, u = z_d', its tf in meta
    t = np.linspace(-0.3, 1.3, 161)
    res = Result(t=t, u=TRAJ(t, 1), q=np.zeros((t.size, 30)), v=np.zeros((t.size, 30)),
                 z=TRAJ(t), z_d=TRAJ(t), meta={'trajectory': {'tf': 1.0},
                                               'model': {'input_kind': 'velocity'}})
    path = res.save_npz(tmp_path / 'ffw.npz')
    out2 = tmp_path / 'sim.npz'
    assert main(['simulate', 'ancf', '--elements', '4', '--input', str(path), '--t-end', '1.5',
                 '--out', str(out2), '--plot', str(tmp_path / 'plots')]) == 0
    sim = Result.load_npz(out2)
    assert np.isclose(sim.t[0], -0.3)
    # same motion as the rigid run where both are defined (u = 0 before t0)
    zi = np.interp(rigid.t, sim.t, sim.z[:, 0])
    assert np.abs(zi - rigid.z[:, 0]).max() < 1e-5
    assert (tmp_path / 'plots' / 'simulation_xy.png').is_file()
    out3 = tmp_path / 'extrapolated.npz'
    assert main(['simulate', 'ancf', '--elements', '4', '--input', 'rigid', '--t-end', '1.5',
                 '--step', '0.01', '--extrapolate', '--out', str(out3)]) == 0
    assert 'Richardson-extrapolated' in capsys.readouterr().out
    extra = Result.load_npz(out3)
    assert extra.meta['simulation']['extrapolate'] and np.isclose(extra.t[1] - extra.t[0], 0.01)
    # the 2.5 ms default run is within 0.03 deg of it (its own error, ~h^2)
    zi = np.interp(extra.t, rigid.t, rigid.z[:, 0])
    assert np.degrees(np.abs(zi - extra.z[:, 0]).max()) < 0.03


@pytest.mark.parametrize('argv, word', [
    (['--input', 'rigid', '--elements', '0'], 'elements'),
    (['--input', 'missing.npz'], 'missing.npz'),
    (['--input', 'rigid', '--duration', '-1'], 'duration'),
    (['--input', 'rigid', '--interpolation', 'zoh', '--rho-inf', '2'], 'rho_inf'),
    (['--input', 'rigid', '--t-end', '-1'], 't_end'),
    (['--input', 'rigid', '--step', '1e-7'], 'give a step of at least 3e-06 s'),
    (['--input', 'rigid', '--step', '1e-6', '--extrapolate'], 'half-step run of extrapolate'),
])
def test_cli_simulate_errors(tmp_path, capsys, argv, word):
    code = main(['simulate', 'ancf', *argv, '--out', str(tmp_path / 'x.npz')])
    assert code != 0
    assert word in capsys.readouterr().err


def test_a_run_beyond_the_step_limit_or_the_free_memory_is_refused_before_it_starts(
        monkeypatch):
    import importlib
    import time

    from stableinv_ros.errors import MemoryLimitError
    from stableinv_ros import resources
    simulate_module = importlib.import_module('stableinv_ros.simulation.simulate')

    model, t_u = AncfManipulator(4), np.linspace(0.0, 1.0, 11)
    u = TRAJ(t_u, 1)
    t = time.perf_counter()
    with pytest.raises(ParameterError, match=r'needs 3e\+07 steps of 1e-07 s, more than 1e\+06'):
        simulate(model, t_u, u, 3.0, step=1e-7)     # before: hours
    assert time.perf_counter() - t < 5.0            # refused, not started
    # at the limit it would run (1e6 steps of 3e-6 s), one step more is refused
    simulate_module.check_steps(model, 10 ** 6, 3e-6, 0.0, 3.0, False)
    with pytest.raises(ParameterError, match='give a step of at least 3e-06 s'):
        simulate_module.check_steps(model, 10 ** 6 + 1, 3e-6, 0.0, 3.0, False)
    # 4 n doubles a step: 1000 steps of the 4-element arm need 32 n kB
    monkeypatch.setattr(resources, 'available_memory', lambda: 8 * 4 * model.n * 1000)
    with pytest.raises(MemoryLimitError, match='GiB free: give a larger step'):
        simulate(model, t_u, u, 3.0, step=3e-3)   # 1000 steps
    simulate_module.check_steps(model, 850, 1e-3, 0.0, 0.85, False)   # 850 steps fit


def test_cli_simulate_that_ends_before_tf_does_not_report_a_residual_oscillation(tmp_path,
                                                                                 capsys):
    out = tmp_path / 'short.npz'
    assert main(['simulate', 'ancf', '--elements', '2', '--input', 'rigid', '--t-end', '0.5',
                 '--out', str(out)]) == 0
    assert 'after tf = 1 s: not measured, the run ends at t_end = 0.5 s' in capsys.readouterr().out
    s = Result.load_npz(out).meta['summary']
    assert s['residual_amplitude_deg'] is None and s['residual_half_peak_to_peak_deg'] is None
    assert s['max_abs_error_deg'] > 0.0


def test_zoh_imposes_the_left_riemann_sum_and_lags():
    """A 100 Hz zero-order hold drives gamma(t_k) = sum_{j<k} u_j dt exactly; its half-sample
    lag costs a few tenths of a degree at the tip (numerics.md Sec. 4: ~0.3 deg)."""
    model = AncfManipulator(4)
    t_u = np.arange(0.0, 1.0 + 1e-9, 0.01)
    u = TRAJ(t_u, 1)
    zoh = simulate(model, t_u, u, 1.5, interpolation='zoh', z_d=TRAJ)
    smp = simulate(model, t_u, u, 1.5, interpolation='simpson', z_d=TRAJ)
    assert smp.meta['simulation']['interpolation'] == 'simpson'
    k = np.searchsorted(zoh.t, t_u[1:] - 1e-9)
    riemann = np.cumsum(u[:-1, 0]) * 0.01
    assert np.allclose(zoh.extras['gamma'][k, 0], riemann, atol=1e-10)
    assert np.allclose(smp.extras['gamma'][k, 0], TRAJ(t_u[1:])[:, 0], atol=1e-6)
    lag = np.degrees(np.abs(zoh.z - smp.z).max())
    assert 0.25 < lag < 0.8


@pytest.mark.parametrize('rho_inf', [1.0, 0.9])
def test_richardson_extrapolation_raises_the_order(rho_inf):
    """Grid refinement against Radau: the plain generalized-alpha error falls as h^2,
    the extrapolated one as h^4 (measured 3.95-3.98 for both rho_inf; the theory
    guarantees h^3 for rho_inf < 1); the error estimate is the h/2 run's error to
    10 % (measured 0.97-1.00)."""
    model, t_u, u, z_ref = _two_arm_against_radau()
    plain, extra = [], []
    for h in (0.02, 0.01, 0.005):
        a = simulate(model, t_u, u, 1.0, step=h, rho_inf=rho_inf, tol=1e-12)
        b = simulate(model, t_u, u, 1.0, step=h, rho_inf=rho_inf, tol=1e-12, extrapolate=True)
        assert np.array_equal(a.t, b.t) and b.meta['simulation']['extrapolate']
        plain.append(np.abs(a.z[:, 0] - z_ref(a.t)).max())
        extra.append(np.abs(b.z[:, 0] - z_ref(b.t)).max())
        half = simulate(model, t_u, u, 1.0, step=h / 2, rho_inf=rho_inf, tol=1e-12)
        e_half = np.abs(half.z[:, 0] - z_ref(half.t)).max()
        assert 0.9 < b.meta['simulation']['output_error_estimate'] / e_half < 1.1
    p_plain = np.log2(np.array(plain[:-1]) / plain[1:])
    p_extra = np.log2(np.array(extra[:-1]) / extra[1:])
    assert np.all(np.abs(p_plain - 2.0) < 0.3), p_plain
    assert np.all(p_extra > 3.7), p_extra
    assert extra[-1] < plain[-1] / 50


def test_richardson_on_the_ancf_arm_with_the_rigid_input():
    """The rigid-beam input's residual oscillation (the case the period error spoils):
    the extrapolated 20 ms run is within 0.02 deg of a 0.25 ms run, where the plain
    20 ms run is 0.4 deg off, and the plain 10 ms run that it also contains 0.1 deg."""
    model = AncfManipulator(4)
    t_u, u = RigidBeamInverse(TRAJ).samples()
    ref = simulate(model, t_u, u, 3.0, step=2.5e-4, tol=1e-10)
    res = simulate(model, t_u, u, 3.0, step=0.02, extrapolate=True)
    plain = simulate(model, t_u, u, 3.0, step=0.02)
    z_ref = np.interp(res.t, ref.t, ref.z[:, 0])
    err = np.degrees(np.abs(res.z[:, 0] - z_ref).max())
    err_plain = np.degrees(np.abs(plain.z[:, 0] - z_ref).max())
    assert err < 0.02 and err_plain > 0.3, (err, err_plain)
    assert 0.05 < np.degrees(res.meta['simulation']['output_error_estimate']) < 0.3
    # the joint angle is the input's exact integral in both runs: extrapolation keeps it
    g_exact = res.extras['gamma'][0] + np.interp(res.t, plain.t, plain.extras['gamma'][:, 0]
                                                 - plain.extras['gamma'][0, 0])
    assert np.abs(res.extras['gamma'][:, 0] - g_exact).max() < 1e-12


def test_extrapolate_must_be_a_bool():
    model = TwoArm()
    with pytest.raises(ParameterError, match='extrapolate'):
        simulate(model, np.array([0.0, 1.0]), np.zeros((2, 1)), 1.0, extrapolate='yes')


def test_fresh_matrix_runs_after_stale_failures(monkeypatch):
    """A vibrating stiff beam outdates the stored Newton matrix every step: the runs of
    fresh matrices after a failed stale one save iterations and give the same motion
    (to the Newton tolerance) as always trying the stored matrix first."""
    from stableinv_ros.models.rigid_beam import RigidBeamInverse
    from stableinv_ros.simulation import integrator
    tr = RestToRest.from_degrees(0.0, 30.0, 1.0)
    t_u, u = RigidBeamInverse(tr).samples()
    model = AncfManipulator(4)
    runs = {}
    for run in (64, 0):
        monkeypatch.setattr(integrator.Simulator, 'MAX_FRESH_RUN', run)
        runs[run] = simulate(model, t_u, u, 2.0, step=0.02, shape_samples=0)
    tight = simulate(model, t_u, u, 2.0, step=0.02, shape_samples=0, tol=1e-12)
    new, old = (runs[k].meta['simulation'] for k in (64, 0))
    err = {k: float(np.abs(r.z - tight.z).max()) for k, r in runs.items()}
    print(f"\niterations {new['newton_iterations']} / {old['newton_iterations']}, "
          f"matrices {new['jacobians']} / {old['jacobians']}, Newton error of z "
          f"{err[64]:.1e} / {err[0]:.1e} rad")
    assert new['newton_iterations'] < 0.9 * old['newton_iterations']
    assert new['steps'] == old['steps'] and new['step_halvings'] == 0
    # both stop at tol = 1e-8 (1 + |q|), whose iteration error adds up over the run to
    # ~2e-5 rad of z here (measured 2.0e-5 / 1.7e-5): the same motion to that level
    assert err[64] < 5e-5 and err[0] < 5e-5


@pytest.mark.parametrize('model', [AncfManipulator(3, alpha_M=0.3, beta_K=2e-3), TwoArm()],
                         ids=['ancf-damped', 'two-arm'])
def test_newton_matrix_is_the_derivative_of_the_newton_right_hand_side(model, monkeypatch):
    """The iteration matrix assembled in place (scaled mass kept per step, reactions at
    their structural non-zeros) against central differences of ``_newton_rhs`` along
    the generalized-alpha map d[q, v, v'] = (1, gamma', beta') dq, lam = beta' mu."""
    from stableinv_ros.simulation import integrator
    h = 0.01
    sim = Simulator(model, step=h).reset(model.equilibrium(np.zeros(model.m)))
    rng = np.random.default_rng(3)
    n, r = model.n, sim.r
    q = sim.q + 1e-2 * rng.standard_normal(n)
    v, vdot = rng.standard_normal(n), rng.standard_normal(n)
    # reactions and torques large enough that their q-derivatives count in A
    lam, tau = 1e3 * rng.standard_normal(r), 1e3 * rng.standard_normal(model.m)
    gref = np.zeros(model.m) if sim.velocity else sim._gref
    bp = (1 - sim.am) / (h * h * sim.beta * (1 - sim.af))
    gp = sim.gam / (h * sim.beta)
    seen = {}
    real_getrf = integrator._getrf

    def capture(a, overwrite_a=0):
        seen['A'] = a.T.copy()
        return real_getrf(a, overwrite_a=overwrite_a)
    monkeypatch.setattr(integrator, '_getrf', capture)
    sim._iteration_matrix(q, v, vdot, lam, 0.3, tau, h)

    def rhs(x):
        dq = x[:n]
        return sim._newton_rhs(np.empty(n + r), q + dq, v + gp * dq, vdot + bp * dq,
                               lam + bp * x[n:], 0.3, tau, gref, bp).copy()
    eps = 1e-6
    fd = np.column_stack([(rhs(eps * e) - rhs(-eps * e)) / (2 * eps)
                          for e in np.eye(n + r)])
    A = seen['A']
    assert np.abs(A - fd).max() <= 1e-7 * np.abs(A).max()


@pytest.mark.parametrize('extrapolate', [False, True])
def test_simulate_reports_its_progress_to_the_end(extrapolate):
    """progress(stage, fraction): about PROGRESS_CALLS calls, fractions rising to 1 (with
    extrapolate the half-step run is the last two thirds); the run itself is unchanged."""
    model, t_u = AncfManipulator(2), np.linspace(0.0, 1.0, 101)
    u = TRAJ(t_u, 1)
    calls = []
    res = simulate(model, t_u, u, 1.5, step=0.005, extrapolate=extrapolate,
                   progress=lambda stage, f: calls.append((stage, f)))
    fractions = np.array([f for _, f in calls])
    assert {stage for stage, _ in calls} == {'simulate'}
    assert np.all(np.diff(fractions) > 0) and fractions[-1] == pytest.approx(1.0)
    assert len(calls) >= 100
    if extrapolate:
        assert np.any(np.isclose(fractions, 1.0 / 3.0))     # the end of the first run
    plain = simulate(model, t_u, u, 1.5, step=0.005, extrapolate=extrapolate)
    np.testing.assert_array_equal(res.q, plain.q)
