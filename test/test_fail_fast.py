"""Hopeless requests fail fast, with the reason (README "Hopeless requests").

Three requests the method cannot meet -- too fast for the ANCF arm, beyond the
actuator limit, into the two-link singularity -- must end with the right error
class and a message that names the cause and what to change. No wall-clock times
are asserted (the machine is shared); the counts on the errors prove the early
recognition instead: Newton iterations and LU factorisations of the report, the
initial guesses tried, Newton calls made.

Feasible solves must not be touched: a hard but feasible request whose damped
Newton passes through a long strongly damped phase still converges, in the same
number of iterations as before the early tests existed.
"""
from __future__ import annotations

import numpy as np
import pytest

import stableinv_ros.inversion.solve as solve_module
from stableinv_ros.cli import main as cli_main
from stableinv_ros.errors import (ActuatorLimitError, ConvergenceError, DivergenceError,
                                  SingularInverseError)
from stableinv_ros.inversion import newton as newton_module
from stableinv_ros.inversion.newton import EARLY_STOP_CORRECTION
from stableinv_ros.inversion.solve import Problem, solve
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.models.two_arm import TwoArm
from stableinv_ros.trajectories import RestToRest

Z_D = RestToRest.from_degrees(0.0, 30.0, 1.0)


@pytest.fixture
def newton_calls(monkeypatch):
    """Count the Newton runs ``solve`` starts."""
    calls = []
    original = solve_module.newton

    def counting(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(solve_module, 'newton', counting)
    return calls


# -- (a) too fast for the arm ------------------------------------------------------------
def test_too_fast_ancf_request_diverges_early_and_tries_no_other_guess(newton_calls):
    fast = RestToRest.from_degrees(0.0, 30.0, 0.05)
    with pytest.raises(DivergenceError) as info:
        solve(Problem(model=AncfManipulator(elements=4), z_d=fast))
    exc = info.value
    assert isinstance(exc, ConvergenceError) and exc.exit_code == 4
    text = str(exc)
    assert 'did not converge, it diverges' in text
    assert 'too fast or too large for the arm' in text
    assert 'longer duration or a smaller motion' in text
    assert '0 -> 30 deg in 0.05 s' in text
    # early: a handful of iterations instead of 30, from the rigid motion only
    # (before: 30 iterations from the rigid motion, then 30 from the paper's guess)
    assert exc.infeasible and exc.reason in ('stall', 'damping')
    assert exc.report.iterations <= 8 and exc.report.factorisations <= 9
    assert exc.report.correction[0] > 10 * EARLY_STOP_CORRECTION
    assert len(exc.attempts) == 1 and exc.attempts[0].startswith('rigid:')
    assert "guess='paper'" in text            # how to try the skipped guess anyway
    assert len(newton_calls) == 1


def test_too_fast_ancf_request_on_the_cli(tmp_path, capsys):
    out = tmp_path / 'r.npz'
    rc = cli_main(['solve', 'ancf', '--duration', '0.05', '--out', str(out)])
    err = capsys.readouterr().err
    assert rc == 4
    assert 'too fast or too large for the arm' in err and 'Traceback' not in err
    assert not out.exists()


# -- (b) beyond the actuator limit ---------------------------------------------------------
def test_actuator_limit_below_the_mean_joint_rate_is_refused_before_newton(newton_calls):
    with pytest.raises(ActuatorLimitError) as info:
        solve(Problem(model=AncfManipulator(elements=4), z_d=Z_D, u_max=0.1))
    text = str(info.value)
    assert 'too fast for the actuator' in text and 'u_max = 0.1 rad/s' in text
    assert 'found before solving' in text and 'longer duration or a smaller motion' in text
    assert len(newton_calls) == 0


def test_the_mean_joint_rate_is_a_lower_bound_and_limits_above_it_are_checked_after():
    from stableinv_ros.inversion.solve import prepare

    model = AncfManipulator(elements=2)
    res = solve(Problem(model=model, z_d=Z_D))
    inv, _, grid, _, _ = prepare(Problem(model=model, z_d=Z_D))
    bound = np.radians(30.0) / (grid.Tf - grid.T0)
    peak = float(np.abs(res.u).max())
    # the bound holds; the rigid input's peak |z_d'| would not be one
    assert bound <= peak < float(np.abs(Z_D(grid.t, 1)).max())
    # between the bound and the peak: found on the solution, as before
    with pytest.raises(ActuatorLimitError, match='u_ffw reaches'):
        solve(Problem(model=model, z_d=Z_D, u_max=0.5 * (bound + peak)))


# -- (c) into the singularity ---------------------------------------------------------------
def test_singular_two_link_request_ends_early_with_the_singularity():
    fast = RestToRest.from_degrees(0.0, 30.0, 0.2)   # drives |beta| towards 48.2 deg
    with pytest.raises(SingularInverseError, match='48.2 deg') as info:
        solve(Problem(TwoArm(), fast, step=0.01))
    exc = info.value
    assert 'slower or smaller motion' in str(exc)
    assert exc.exit_code == 3
    # before: 30 iterations with the damping at its minimum from the 4th on
    assert exc.report is not None and exc.report.iterations <= 6
    assert exc.report.reason == 'damping'


# -- feasible solves are not touched -------------------------------------------------------------
def test_default_solve_converges_as_before():
    res = solve(Problem(model=AncfManipulator(elements=4), z_d=Z_D))
    newton = res.meta['newton']
    # from the quasi-static guess (the default below 8 elements): 1 factorisation and
    # 6 steps (5 of them chord steps) to the error-based stop, or 7 where the BLAS
    # kernels round the 6th error estimate (0.7-1.3e-9) above xtol = 1e-9
    assert newton['factorisations'] == 1 and newton['iterations'] in (6, 7)
    assert newton['reason'] == 'converged' and newton['error_estimate'] <= 1e-9
    assert newton['correction'][0] < EARLY_STOP_CORRECTION
    assert res.meta['attempts'] == ['quasi-static: converged']
    # from the rigid motion: 2 factorisations and 6 steps (4 of them chord steps); the
    # residual-only stop took 3 steps, each with a new factor
    rigid = solve(Problem(model=AncfManipulator(elements=4), z_d=Z_D, guess='rigid'))
    assert rigid.meta['newton']['factorisations'] == 2
    assert rigid.meta['newton']['iterations'] == 6
    assert np.abs(res.u - rigid.u).max() <= 1e-9 * np.abs(rigid.u).max()


def test_hard_feasible_request_still_converges_after_a_long_damped_phase():
    """90 deg in 0.4 s: 13 damped steps, the Newton correction growing to 1e5 times
    its first size, then quadratic convergence in 23 iterations (22 with the
    residual-only stop, one more step for the error estimate; 24 with OpenBLAS's
    Nehalem kernels, whose rounding takes another path through the damped phase). Its
    first correction is moderate, so the early tests do not apply."""
    z_d = RestToRest.from_degrees(0.0, 90.0, 0.4)
    res = solve(Problem(model=AncfManipulator(elements=4), z_d=z_d))
    newton = res.meta['newton']
    assert 22 <= newton['iterations'] <= 25 and newton['reason'] == 'converged'
    assert newton['error_estimate'] <= 1e-9
    assert newton['correction'][0] < EARLY_STOP_CORRECTION
    assert sum(1 for a in newton['damping'] if a <= 0.25) >= 8


def test_a_newton_that_creeps_on_a_soft_arm_ends_before_max_iter():
    """An arm 12x softer than the paper's (E = 1e6 Pa), 30 deg in 0.3 s, from the rigid
    motion: the first correction is moderate, so neither the damping collapse nor the
    stall applies; Newton is damped to <= 1/256 step after step and the creep test
    ends it (before it, all 30 iterations ran). The message says what to change."""
    soft = AncfManipulator(elements=2).replace(E=1e6)
    with pytest.raises(DivergenceError) as info:
        solve(Problem(model=soft, z_d=RestToRest.from_degrees(0.0, 30.0, 0.3), guess='rigid'))
    exc, w = info.value, newton_module.CREEP_WINDOW
    assert exc.reason == 'creep' and not exc.infeasible
    assert exc.report.correction[0] < EARLY_STOP_CORRECTION
    assert exc.report.iterations < 30
    assert max(exc.report.damping[-w:]) <= newton_module.CREEP_DAMPING
    text = str(exc)
    assert f'{w} steps in a row were damped' in text and 'creeps' in text
    assert "guess='paper'" in text and 'slower or smaller motion' in text


def test_the_advice_after_a_divergence_names_the_other_guesses_not_the_one_tried():
    from stableinv_ros.inversion.checks import explain_divergence
    from stableinv_ros.inversion.newton import NewtonReport

    problem = Problem(model=AncfManipulator(elements=2), z_d=Z_D)
    exc = DivergenceError('Newton creeps', reason='creep',
                          report=NewtonReport(correction=[0.3]))
    text = str(explain_divergence(exc, problem, 'paper'))
    assert "from the paper's stiff-arm guess Newton cannot reach a solution" in text
    assert "guess='quasi-static'" in text and "guess='coarse'" in text
    assert "guess='paper'" not in text
    assert "guess='paper'" in str(explain_divergence(exc, problem, 'rigid'))


def test_a_grid_beyond_the_free_memory_is_refused_before_it_is_built(monkeypatch, capsys):
    """A request whose factor would not fit in the free memory (here: 50 MiB free for the
    N = 4 arm's ~0.1 GiB) ends in MemoryLimitError with the estimate and what to change,
    before a grid is built; the CLI exits 2 with it, no traceback."""
    from stableinv_ros import resources
    from stableinv_ros.errors import MemoryLimitError

    monkeypatch.setattr(resources, 'available_memory', lambda: 50 << 20)

    def no_grid(*a, **k):
        raise AssertionError('a grid was built')

    monkeypatch.setattr(solve_module, 'Discretisation', no_grid)
    with pytest.raises(MemoryLimitError, match=r'needs about 0\.\d+ GiB \(172 intervals of step '
                                               r'0\.01 s.*93 unknowns a point, 4 elements\), '
                                               r'more than the 0\.0488 GiB free: give a larger '
                                               r'step'):
        solve(Problem(AncfManipulator(elements=4), Z_D, pre=0.36, post=0.36))
    # with the automatic horizon the grid without it is refused already, and says so
    with pytest.raises(MemoryLimitError, match=r'this request \(at least\) needs about 0\.\d+ '
                                               r'GiB \(100 intervals .* without the automatic '
                                               r'pre and post, 93 unknowns a point'):
        solve(Problem(AncfManipulator(elements=4), Z_D))
    rc = cli_main(['solve', 'ancf', '--elements', '4', '--out', '/dev/null'])
    err = capsys.readouterr().err
    assert rc == 2 and 'GiB free' in err and 'Traceback' not in err


def test_a_solve_that_runs_out_of_memory_says_so(monkeypatch):
    """A MemoryError inside a solve (what check_memory did not foresee) is a
    MemoryLimitError with the same advice, not a traceback."""
    from stableinv_ros.errors import MemoryLimitError, ParameterError
    from stableinv_ros.inversion.collocation import Discretisation

    def out_of_memory(self, X):
        raise MemoryError('Unable to allocate 1.1 GiB')

    monkeypatch.setattr(Discretisation, 'block_jacobian', out_of_memory)
    with pytest.raises(MemoryLimitError, match=r'ran out of memory \(Unable to allocate 1\.1 '
                                               r'GiB\): give a larger step') as info:
        solve(Problem(AncfManipulator(elements=2), Z_D))
    assert isinstance(info.value, ParameterError)
    # SuperLU's MemoryError carries no text: the message names the error, not "()"
    monkeypatch.setattr(Discretisation, 'block_jacobian',
                        lambda self, X: (_ for _ in ()).throw(MemoryError()))
    with pytest.raises(MemoryLimitError, match=r'ran out of memory \(MemoryError\)'):
        solve(Problem(AncfManipulator(elements=2), Z_D))


def test_a_grid_beyond_the_free_memory_is_refused_before_the_zero_dynamics(monkeypatch):
    """With pre and post given (or counted as 0 where automatic) the grid is known before
    the zero dynamics: 200 elements, pre = post = 1 s (149 GiB) were refused only after
    18 s of their eigenvalues."""
    import time

    from stableinv_ros.errors import MemoryLimitError

    def no_zero_dynamics(*a, **k):
        raise AssertionError('the zero dynamics were computed')

    monkeypatch.setattr(solve_module, 'zero_dynamics', no_zero_dynamics)
    t = time.perf_counter()
    for pre in (1.0, -1.0):
        with pytest.raises(MemoryLimitError, match='GiB free'):
            solve(Problem(AncfManipulator(elements=200), Z_D, pre=pre, post=pre))
    # SuperLU's 32-bit sizes: the two-link arm over 100 s at 0.1 ms printed "Not enough
    # memory" after 19 s; 75 s (1.35e8 entries) solved in 35 s
    with pytest.raises(MemoryLimitError, match=r'1\.8e\+08 LU entries in SuperLU .* more than '
                                               r'the 1\.5e\+08 its 32-bit sizes hold'):
        solve(Problem(TwoArm(), RestToRest.from_degrees(0.0, 30.0, 100.0), step=1e-4))
    assert time.perf_counter() - t < 5.0


def test_an_unwritable_out_is_refused_before_the_solve_and_npz_is_appended(tmp_path, capsys,
                                                                          monkeypatch):
    """--out that is a folder or lies under a file ends with exit 2 before anything is
    solved (it was an OSError traceback after the solve). Without the .npz suffix the
    result goes to NAME.npz, as numpy writes it, and the CLI and save_npz say so
    (save_npz returned the name without it, which load_npz could not find)."""
    from stableinv_ros.errors import ParameterError
    from stableinv_ros.results import Result

    def no_solve(*a, **k):
        raise AssertionError('solved before the output was checked')

    (tmp_path / 'afile').write_text('')
    with monkeypatch.context() as m:
        m.setattr(solve_module, 'solve', no_solve)
        for out, text in ((tmp_path, 'is a folder'),
                          (tmp_path / 'afile' / 'r.npz', 'is not a writable folder')):
            assert cli_main(['solve', 'two-arm', '--out', str(out)]) == 2
            err = capsys.readouterr().err
            assert text in err and 'Traceback' not in err
    assert cli_main(['solve', 'two-arm', '--out', str(tmp_path / 'plain')]) == 0
    assert f"wrote {tmp_path / 'plain.npz'}" in capsys.readouterr().out
    res = Result.load_npz(tmp_path / 'plain.npz')
    assert Result.load_npz(res.save_npz(tmp_path / 'again')).t.size == res.t.size
    with pytest.raises(ParameterError, match='cannot write'):
        res.save_npz(tmp_path / 'afile' / 'x.npz')


def test_a_write_that_fails_half_way_leaves_no_broken_file_and_the_old_one_intact(
        tmp_path, monkeypatch, capsys):
    """The disk fills while the .npz is written: save_npz raises ParameterError, no file
    is left at the path (a broken one was, BadZipFile), no temporary file beside it, and
    an older result there stays as it was. Also: --out under /proc is refused before the
    solve (os.access says yes to root there), and a --plot folder that cannot be made."""
    import errno

    from stableinv_ros.errors import ParameterError
    from stableinv_ros.results import Result
    res = solve(Problem(TwoArm(), RestToRest.from_degrees(0.0, 30.0, 1.0)))
    old = res.save_npz(tmp_path / 'old.npz')
    before = old.read_bytes()
    real = np.savez_compressed

    def full_disk(f, **arrays):
        real(f, **{k: arrays[k] for k in list(arrays)[:2]})    # part of it, then ENOSPC
        raise OSError(errno.ENOSPC, 'No space left on device')
    monkeypatch.setattr(np, 'savez_compressed', full_disk)
    for name in ('new.npz', 'old.npz'):
        with pytest.raises(ParameterError, match='No space left'):
            res.save_npz(tmp_path / name)
    monkeypatch.undo()
    assert not (tmp_path / 'new.npz').exists()
    assert old.read_bytes() == before and Result.load_npz(old).t.size == res.t.size
    assert sorted(p.name for p in tmp_path.iterdir()) == ['old.npz']

    def no_solve(*a, **k):
        raise AssertionError('solved before the output was checked')
    monkeypatch.setattr(solve_module, 'solve', no_solve)
    for args, text in ((['--out', '/proc/x.npz'], "--out '/proc/x.npz' cannot be written"),
                       (['--out', str(tmp_path / 'r.npz'), '--plot', '/proc/x'],
                        "--plot '/proc/x' cannot be written"),
                       (['--out', str(tmp_path / 'r.npz'), '--plot', str(old)], 'is a file')):
        assert cli_main(['solve', 'two-arm', *args]) == 2
        err = capsys.readouterr().err
        assert text in err and 'Traceback' not in err, err
