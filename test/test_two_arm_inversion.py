"""Stable inversion of the two-link arm against independent references.

References: finite differences for every analytic Jacobian, the analytic
zero-dynamics eigenvalues, and solve_bvp on the hand-derived explicit internal
dynamics (stableinv_ros.reference, no shared code with the collocation).
"""
import json

import numpy as np
import pytest

from stableinv_ros.cli import main as cli_main
from stableinv_ros.errors import ConvergenceError, ParameterError, SingularInverseError
from stableinv_ros.inversion.collocation import Discretisation
from stableinv_ros.inversion.inverse_model import InverseModel
from stableinv_ros.inversion.solve import Problem, prepare, solve
from stableinv_ros.inversion.studies import approximation_study
from stableinv_ros.inversion.verify import forward_check
from stableinv_ros.inversion.zero_dynamics import (linearise, pencil_eigenvalues,
                                                    zero_dynamics)
from stableinv_ros.models.two_arm import TwoArm
from stableinv_ros.reference.two_arm_internal import (TwoArmInternalDynamics,
                                                      zero_dynamics_eigenvalues)
from stableinv_ros.results import Result
from stableinv_ros.trajectories import RestToRest

Z_D = RestToRest.from_degrees(0.0, 30.0, 1.0)


def fd_jac(f, x, eps=1e-7):
    """Central-difference Jacobian of f: (K, a) -> (K, b), returns (K, b, a)."""
    cols = []
    for j in range(x.shape[1]):
        e = np.zeros_like(x)
        e[:, j] = eps
        cols.append((f(x + e) - f(x - e)) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.fixture(scope='module')
def reference():
    ref = TwoArmInternalDynamics(Z_D)
    return ref, ref.solve(-0.5, 1.5, tol=1e-9)


@pytest.fixture(scope='module')
def original():
    return solve(Problem(TwoArm(), Z_D, pre=0.5, post=0.5, step=0.01, bc='original'))


# -- model Jacobians ----------------------------------------------------------
def test_model_jacobians_match_finite_differences():
    m = TwoArm(L1=0.5, L2=0.7, m1=0.05, m2=0.08)   # L1 != L2 exercises phi''
    rng = np.random.default_rng(1)
    q, v, w = rng.normal(size=(3, 5, 2))
    t = np.zeros(5)
    fq, fv = m.forces_jacobian(q, v, t)
    np.testing.assert_allclose(fq, fd_jac(lambda x: m.forces(x, v, t), q), atol=1e-8)
    np.testing.assert_allclose(fv, fd_jac(lambda x: m.forces(q, x, t), v), atol=1e-8)
    Mw = lambda x: np.einsum('kij,kj->ki', m.mass_matrix(x), w)
    np.testing.assert_allclose(m.mass_matrix_dq(q, w), fd_jac(Mw, q), atol=1e-8)
    np.testing.assert_allclose(m.output_jacobian(q), fd_jac(m.output, q), atol=1e-8)
    _, dq, dv, dw = m.output_acceleration(q, v, w)
    acc = lambda qq, vv, ww: m.output_acceleration(qq, vv, ww)[0]
    np.testing.assert_allclose(dq, fd_jac(lambda x: acc(x, v, w), q), atol=1e-7)
    np.testing.assert_allclose(dv, fd_jac(lambda x: acc(q, x, w), v), atol=1e-7)
    np.testing.assert_allclose(dw, fd_jac(lambda x: acc(q, v, x), w), atol=1e-7)
    # z'' along a path equals the second time derivative of h(q(t))
    tt = np.linspace(0, 1, 2001)
    qpath = np.stack([np.sin(2 * tt), 0.4 * np.cos(3 * tt)], axis=1)
    vpath = np.stack([2 * np.cos(2 * tt), -1.2 * np.sin(3 * tt)], axis=1)
    apath = np.stack([-4 * np.sin(2 * tt), -3.6 * np.cos(3 * tt)], axis=1)
    z = m.output(qpath)[:, 0]
    z2_fd = np.gradient(np.gradient(z, tt), tt)
    z2 = m.output_acceleration(qpath, vpath, apath)[0][:, 0]
    np.testing.assert_allclose(z2[5:-5], z2_fd[5:-5], atol=1e-4)


def test_discrete_jacobian_matches_finite_differences():
    model = TwoArm()
    for bc in ('approx', 'original'):
        inv, zd, grid, bcs, _ = prepare(Problem(model, Z_D, pre=0.1, post=0.1, step=0.1, bc=bc))
        disc = Discretisation(inv, grid, bcs)
        X = np.random.default_rng(2).normal(scale=0.3, size=disc.size)
        J = disc.jacobian(X).toarray()
        eps = 1e-6
        Jfd = np.empty_like(J)
        for j in range(disc.size):
            e = np.zeros(disc.size)
            e[j] = eps
            Jfd[:, j] = (disc.residual(X + e) - disc.residual(X - e)) / (2 * eps)
        np.testing.assert_allclose(J, Jfd, atol=1e-6 * max(1.0, abs(J).max()))


# -- zero dynamics ------------------------------------------------------------
def test_zero_dynamics_eigenvalues_computed_from_the_dae():
    inv = InverseModel(TwoArm(), Z_D, 'acceleration')
    zd = zero_dynamics(inv, [0.0])
    lam_u, lam_s = zero_dynamics_eigenvalues()         # analytic m_eff l^2 + d l + k = 0
    assert zd.relative_degree == 2
    assert zd.eigenvalues.size == 2
    np.testing.assert_allclose(zd.eigenvalues.real.max(), lam_u, rtol=1e-10)
    np.testing.assert_allclose(zd.eigenvalues.real.min(), lam_s, rtol=1e-10)
    np.testing.assert_allclose([lam_u, lam_s], [21.9209, -21.8969], rtol=1e-4)
    # the finite eigenvalues of the DAE pencil itself (QZ) agree
    pe = pencil_eigenvalues(linearise(inv, [0.0]))
    np.testing.assert_allclose(np.sort(pe.real), np.sort(zd.eigenvalues.real), rtol=1e-8)
    # left rows are the coordinate functionals of the eigenvectors
    np.testing.assert_allclose(zd.left @ zd.vectors, np.eye(2), atol=1e-10)


def test_discrete_system_square_and_regular():
    inv, zd, grid, bcs, info = prepare(Problem(TwoArm(), Z_D, pre=0.5, post=0.5, step=0.05))
    disc = Discretisation(inv, grid, bcs)
    J = disc.jacobian(inv.rigid_guess(grid.t).ravel()).toarray()
    assert J.shape[0] == J.shape[1]
    assert np.linalg.matrix_rank(J) == J.shape[0]
    assert np.linalg.cond(J) < 1e8


# -- original boundary conditions vs solve_bvp --------------------------------
def test_original_bc_matches_solve_bvp_at_every_point(reference, original):
    ref, sol = reference
    beta, beta_dot, u = ref.evaluate(sol, original.t)
    res = original
    assert res.meta['newton']['iterations'] <= 6
    for sl in (slice(0, None, 2), slice(1, None, 2)):      # nodes, midpoints
        assert np.abs(res.q[sl, 1] - beta[sl]).max() <= 1e-5
        assert np.abs(res.u[sl, 0] - u[sl]).max() <= 1e-4
    # the paper's figures: max|beta| ~ 4.25 deg near 0.28 s, max|u| ~ 0.109 N m
    k = np.argmax(np.abs(res.q[:, 1]))
    assert abs(np.degrees(abs(res.q[k, 1])) - 4.25) < 0.01
    assert abs(res.t[k] - 0.28) < 0.02
    assert abs(np.abs(res.u).max() - 0.109) < 0.001
    # the servo constraint holds at the nodes
    assert np.abs(res.z - res.z_d).max() < 1e-6


def test_feedforward_tracks_in_forward_simulation(original):
    z = forward_check(TwoArm(), original)
    assert np.abs(z - original.z_d).max() < 1e-5


def test_grid_refinement_order_and_no_zigzag(reference):
    ref, sol = reference
    hs = [0.04, 0.02, 0.01, 0.005]
    eb, eu, node_mid = [], [], []
    for h in hs:
        r = solve(Problem(TwoArm(), Z_D, pre=0.5, post=0.5, step=h, bc='original'))
        beta, _, u = ref.evaluate(sol, r.t)
        eb.append(np.abs(r.q[:, 1] - beta).max())
        eu.append(np.abs(r.u[:, 0] - u).max())
        node_mid.append((np.abs(r.u[0::2, 0] - u[0::2]).max(),
                         np.abs(r.u[1::2, 0] - u[1::2]).max()))
    order_b = np.polyfit(np.log(hs), np.log(eb), 1)[0]
    order_u = np.polyfit(np.log(hs), np.log(eu), 1)[0]
    assert order_b > 3.5
    assert order_u > 3.5            # issue asks >= 2
    for en, em in node_mid:         # node and midpoint errors of the same size
        assert 0.1 < en / em < 10


# -- approximated boundary conditions -------------------------------------------
def test_approx_converges_to_original_like_the_eigenvalues():
    study = approximation_study(TwoArm(), Z_D, dTs=(0.05, 0.1, 0.2, 0.3, 0.5))
    rate = study.lambda_u + abs(study.lambda_s)
    assert abs(study.fitted_rate / rate - 1) < 0.05
    assert study.max_inside[-1] <= 1e-6                    # dT = 0.5 s
    ra = study.results_approx[-1]
    assert ra.meta['bc_rows']['pinned_T0'] == ['beta(T0)']
    assert abs(ra.q[0, 1]) < 1e-14 and abs(ra.q[-1, 1]) < 1e-14


def test_automatic_horizon_follows_the_eigenvalues():
    r = solve(Problem(TwoArm(), Z_D, step=0.01))
    lam = 21.8969
    # exp(-2 sigma dT) <= 1e-10 with sigma the slowest hyperbolic rate
    assert np.exp(-2 * lam * r.meta['pre']) <= 1e-10 < np.exp(-2 * lam * (r.meta['pre'] - 0.01))


# -- bad requests ------------------------------------------------------------------
def test_singular_trajectory_is_a_clear_error():
    fast = RestToRest.from_degrees(0.0, 30.0, 0.2)   # drives |beta| towards 48 deg
    with pytest.raises(SingularInverseError, match='48.2 deg'):
        solve(Problem(TwoArm(), fast, step=0.01))


def test_newton_failure_is_reported_with_history():
    with pytest.raises(ConvergenceError) as exc:
        solve(Problem(TwoArm(), Z_D, step=0.01, max_iter=1))
    assert len(exc.value.history) == 2


@pytest.mark.parametrize('kwargs, match', [
    (dict(step=-0.01), 'step'), (dict(step=float('nan')), 'step'),
    (dict(pre=float('nan')), 'pre'), (dict(bc='exact'), 'bc'), (dict(pre=-3.0), 'pre'),
    # -1 means automatic; other negative values were taken as automatic too
    (dict(pre=-0.5), r'pre must be -1 \(automatic\) or >= 0 and <= 20 s, got -0.5'),
    (dict(post=-0.3), r'post must be -1 \(automatic\) or >= 0'),
])
def test_bad_problem_parameters(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        solve(Problem(TwoArm(), Z_D, **kwargs))


def test_a_problem_of_the_wrong_pieces_is_a_parameter_error():
    """A model, desired output or Problem of the wrong kind (they were AttributeErrors)
    and a desired output with another number of outputs (a bare ValueError)."""
    from stableinv_ros.inversion.solve import problem_from_params, trajectory_from_params
    from stableinv_ros.trajectories import RestToRest
    # a partial dict takes the defaults (it was a KeyError)
    assert trajectory_from_params({}).describe()['tf'] == 1.0
    for call, text in ((lambda: solve(Problem('ancf', Z_D)), "model must be a MultibodyModel"),
                       (lambda: solve(Problem(TwoArm(), 'abc')), 'z_d must be a trajectory'),
                       (lambda: solve(None), r'solve takes a Problem\(model, z_d, ...\)'),
                       (lambda: solve(Problem(TwoArm(), RestToRest([0.0, 0.0], [0.5, 0.5]))),
                        'z_d has 2 outputs, the model two_arm has 1'),
                       (lambda: solve(Problem(TwoArm(), Z_D, initial_guess='abc')),
                        'initial_guess must be an array of 2891 real numbers'),
                       (lambda: solve(Problem(TwoArm(), Z_D, initial_guess=np.full(2891, np.nan))),
                        'initial_guess must be finite'),
                       (lambda: solve(Problem(TwoArm(), Z_D, progress=5)),
                        'progress must be a callable'),
                       (lambda: solve(Problem(TwoArm(), Z_D, meta=5)), 'meta must be a dict'),
                       (lambda: problem_from_params(None), 'the parameter values must be a dict'),
                       (lambda: trajectory_from_params({'trajectory': 'samples'}, 'abc'),
                        'samples must be a trajectory'),
                       # 1e-300 s overflowed z_d's derivatives into a non-finite residual:
                       # refused by the trajectory itself now, and a move shorter than two
                       # steps by the solve
                       (lambda: solve(Problem(TwoArm(), RestToRest.from_degrees(0, 30, 1e-300))),
                        'the duration is 1e-300 s, shorter than 1e-06 s'),
                       (lambda: solve(Problem(TwoArm(), RestToRest.from_degrees(0, 30, 1e-5))),
                        'the motion lasts 1e-05 s, less than two steps of 0.01 s')):
        with pytest.raises(ParameterError, match=text):
            call()


@pytest.mark.parametrize('kwargs, match', [(dict(k=-1.0), 'k'), (dict(L1=0.0), 'L1'),
                                           (dict(m2=float('nan')), 'm2')])
def test_bad_model_parameters(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        TwoArm(**kwargs)


def test_bad_trajectory():
    with pytest.raises(ParameterError, match='duration'):
        RestToRest.from_degrees(0.0, 30.0, 0.0)
    with pytest.raises(ParameterError, match='z_end_deg'):
        RestToRest.from_degrees(0.0, float('inf'), 1.0)


def test_short_horizon_is_an_error():
    # a motion of one step (its horizon then holds one step too) is not resolved
    with pytest.raises(ParameterError, match='lasts 0.01 s, less than two steps of 0.01 s'):
        solve(Problem(TwoArm(), RestToRest.from_degrees(0, 1, 0.01), pre=0.0, post=0.0,
                      step=0.01))


# -- command line ----------------------------------------------------------------------
def test_cli_solve_writes_the_contract(tmp_path, capsys):
    out = tmp_path / 'r.npz'
    rc = cli_main(['solve', 'two-arm', '--bc', 'original', '--pre', '0.5', '--post', '0.5',
                   '--step', '0.01', '--out', str(out), '--json'])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert abs(summary['lambda_u'] - 21.9209) < 1e-3
    with np.load(out) as d:
        assert set(['t', 'u', 'q', 'v', 'z', 'z_d', 'meta']) <= set(d.files)
        K = d['t'].shape[0]
        assert d['u'].shape == (K, 1) and d['q'].shape == (K, 2) and d['z_d'].shape == (K, 1)
        meta = json.loads(str(d['meta']))
    assert meta['model']['name'] == 'two_arm' and meta['newton']['iterations'] >= 1
    r = Result.load_npz(out)
    assert np.all(np.isfinite(r.u))


def test_cli_solve_prints_newtons_error_estimate(tmp_path, capsys):
    rc = cli_main(['solve', 'two-arm', '--out', str(tmp_path / 'r.npz')])
    assert rc == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if 'Newton:' in ln)
    est = float(line.split('error estimate ')[1].split(';')[0].split()[0])
    assert est <= 1e-9 and 'round-off floor' not in line      # settled below xtol
    rc = cli_main(['solve', 'two-arm', '--out', str(tmp_path / 'r.npz'), '--json'])
    summary = json.loads(capsys.readouterr().out)
    assert summary['newton_error_estimate'] == pytest.approx(est, rel=0.05)
    assert summary['newton_xtol'] == pytest.approx(1e-9)
    assert summary['newton_factorisations'] >= 1


def test_cli_plots(tmp_path):
    rc = cli_main(['solve', 'two-arm', '--out', str(tmp_path / 'r.npz'), '--plot',
                   str(tmp_path / 'p')])
    assert rc == 0
    names = sorted(p.name for p in (tmp_path / 'p').iterdir())
    assert names == ['two_arm_input.png', 'two_arm_output.png', 'two_arm_phase.png']


@pytest.mark.parametrize('argv, code, text', [
    (['--step', '0'], 2, 'step must be'),
    (['--duration', '-1'], 2, 'duration must be'),
    (['--z-end-deg', 'nan'], 2, 'z_end_deg'),
    (['--duration', '0.2'], 3, 'singular'),
    (['--max-iter', '1'], 4, 'did not converge'),
])
def test_cli_bad_requests_exit_non_zero(tmp_path, capsys, argv, code, text):
    out = tmp_path / 'r.npz'
    rc = cli_main(['solve', 'two-arm', '--out', str(out)] + argv)
    err = capsys.readouterr().err
    assert rc == code
    assert text in err and 'Traceback' not in err
    assert not out.exists()


def test_cli_study(tmp_path, capsys):
    rc = cli_main(['study', 'two-arm-convergence', '--dT', '0.05', '0.1', '0.2', '0.3',
                   '--plot', str(tmp_path)])
    assert rc == 0
    text = capsys.readouterr().out
    ratio = float(text.split('ratio')[-1])
    assert abs(ratio - 1) < 0.05
    assert (tmp_path / 'two_arm_convergence_error.png').exists()


def test_zigzag_solutions_are_rejected(original):
    from stableinv_ros.inversion.solve import check_smooth
    check_smooth(original.u, original.t, Z_D)                  # the real solution passes
    zig = original.u + 0.3 * np.abs(original.u).max() * (-1.0) ** np.arange(original.t.size)[:, None]
    with pytest.raises(ConvergenceError, match='zig-zags'):
        check_smooth(zig, original.t, Z_D)


def test_actuator_limit_is_a_clear_error(tmp_path, capsys):
    from stableinv_ros.errors import ActuatorLimitError
    with pytest.raises(ActuatorLimitError, match='too fast for the actuator'):
        solve(Problem(TwoArm(), Z_D, step=0.01, u_max=0.05))     # needs 0.109 N m
    assert solve(Problem(TwoArm(), Z_D, step=0.01, u_max=0.2)).u.max() < 0.2
    out = tmp_path / 'r.npz'
    assert cli_main(['solve', 'two-arm', '--u-max', '0.05', '--out', str(out)]) == 6
    assert 'u_max = 0.05 N m' in capsys.readouterr().err and not out.exists()


def test_approximation_study_arguments_are_checked_before_any_solve(monkeypatch):
    """dTs with fewer than two values in the fit range ran all solves and then failed in
    np.polyfit (TypeError); an ANCF model failed after solving ('beta' is not in list)."""
    import stableinv_ros.inversion.studies as studies
    from stableinv_ros.models.ancf.manipulator import AncfManipulator

    def no_solve(*a, **k):
        raise AssertionError('solved before the arguments were checked')

    monkeypatch.setattr(studies, 'solve', no_solve)
    for model, kw, text in (
            (TwoArm(), dict(dTs=np.linspace(0.0, 20.0, 50)), 'at least two values in fit_range'),
            (TwoArm(), dict(dTs=()), 'at least two values in fit_range'),
            (TwoArm(), dict(fit_range=(0.3, 0.05)), 'lo < hi'),
            (TwoArm(), dict(dTs=(-0.1, 0.1, 0.2)), 'dTs must be finite values >= 0 s'),
            (AncfManipulator(1), {}, "passive joint 'beta'")):
        with pytest.raises(ParameterError, match=text):
            approximation_study(model, Z_D, **kw)


def test_a_given_pre_and_post_are_rounded_up_to_whole_steps():
    """At least the horizon asked for: pre = 0.02 s at h = 0.04 s is one step, not none
    (the nearest step, half to even, gave 0 silently); 0.5 s is 0.52 s, not 0.48 s."""
    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    res = solve(Problem(TwoArm(), z_d, pre=0.02, post=0.5, step=0.04, bc='approx'))
    assert res.meta['pre'] == pytest.approx(0.04) and res.meta['post'] == pytest.approx(0.52)
    assert res.t[0] == pytest.approx(-0.04)
