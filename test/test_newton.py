"""Newton's error-based stop and factor reuse (``inversion/newton.py``).

References: the exact root of a small nonlinear system; and on the ANCF arm, the
same solve with every step a full Newton step (a fresh factor each time).
"""
import numpy as np
import pytest
import scipy.sparse as sp

from stableinv_ros.errors import ConvergenceError, DivergenceError
from stableinv_ros.inversion import newton as newton_module
from stableinv_ros.inversion.newton import newton
from stableinv_ros.inversion.solve import Problem, solve
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.trajectories import RestToRest


def cubic_system(n=40, seed=1):
    """F(x) = A x + x^3 - b with the root x* known by construction."""
    rng = np.random.default_rng(seed)
    A = sp.diags([np.full(n - 1, -1.0), np.full(n, 4.0), np.full(n - 1, -1.0)], [-1, 0, 1],
                 format='csc')
    x_star = rng.uniform(-2.0, 2.0, n)
    b = A @ x_star + x_star ** 3
    return (lambda x: A @ x + x ** 3 - b), (lambda x: (A + sp.diags(3.0 * x ** 2)).tocsc()), x_star


@pytest.mark.parametrize('tol', [1e-3, 1e-10])
def test_error_based_stop_reaches_xtol_whatever_the_residual_tolerance(tol):
    F, J, x_star = cubic_system()
    X, rep, _, _ = newton(F, J, np.zeros_like(x_star), tol=tol, xtol=1e-10)
    err = np.max(np.abs(X - x_star) / (1.0 + np.abs(X)))
    print(f'\ntol {tol:g}: {rep.iterations} steps, {rep.factorisations} factors, chord '
          f'{rep.chord}, estimate {rep.error_estimate:.1e}, true error {err:.1e}')
    assert rep.reason == 'converged'
    assert rep.error_estimate <= 1e-10
    assert err <= 1e-10            # the estimate was added: the error left is far below
    assert len(rep.chord) == rep.iterations and not rep.chord[0]


def test_a_loose_xtol_leaves_the_error_the_estimate_promised():
    F, J, x_star = cubic_system(seed=2)
    X, rep, _, _ = newton(F, J, np.zeros_like(x_star), tol=1e-3, xtol=1e-4)
    err = np.max(np.abs(X - x_star) / (1.0 + np.abs(X)))
    assert rep.error_estimate <= 1e-4
    assert err <= rep.error_estimate


def floor_system(n=40, ny=200, noise=1e-12, seed=3):
    """The cubic system for x (weighted) and y = c (weight 1e-300: out of the step
    norm) whose residual carries noise of ``noise`` on every call -- the round-off of
    a quantity the error is measured on (u_ffw on the ANCF arm), not the step norm."""
    rng = np.random.default_rng(seed)
    F0, J0, x_star = cubic_system(n, seed)
    c = rng.uniform(-1.0, 1.0, ny)

    def F(X):
        return np.concatenate([F0(X[:n]), X[n:] - c + noise * rng.standard_normal(ny)])

    def J(X):
        return sp.block_diag([J0(X[:n]), sp.identity(ny)], format='csc')
    weights = np.concatenate([np.ones(n), np.full(ny, 1e-300)])

    def error_of(X, dX):
        return float(np.max(np.abs(dX[n:]) / (1.0 + np.abs(X[n:]))))
    return F, J, weights, error_of, x_star, c


def test_chord_steps_stop_at_the_round_off_floor_without_a_new_factor():
    """When a chord step halves neither the error estimate nor the residual, both sit
    at the round-off floor: Newton stops there (one factor) instead of factorising
    again to find the same floor (two factors before; ANCF N = 20: 1.3 s). The error
    left is within the estimate it reports."""
    F, J, w, error_of, x_star, c = floor_system()
    X0 = np.concatenate([0.95 * x_star, np.zeros(c.size)])
    X, rep, _, _ = newton(F, J, X0, tol=1e-8, xtol=1e-14, weights=w, error_of=error_of)
    err_x = np.max(np.abs(X[:x_star.size] - x_star))
    err_y = np.max(np.abs(X[x_star.size:] - c) / (1.0 + np.abs(c)))
    print(f'\n{rep.iterations} steps, {rep.factorisations} factors, estimate '
          f'{rep.error_estimate:.1e}, error in x {err_x:.1e}, in y {err_y:.1e}')
    assert rep.reason == 'converged' and rep.factorisations == 1
    assert 1e-14 < rep.error_estimate < 1e-10          # the floor, reported as such
    assert err_x <= rep.error_estimate and err_y <= 10 * rep.error_estimate


def test_chord_steps_give_the_same_u_ffw_as_full_newton(monkeypatch):
    """ANCF N = 4 (32 085 unknowns): the default (2 factors, chord steps) against a
    fresh factor on every step. The residual-only stop left them 1e-9 apart at
    N = 10 (README "Newton"); the error-based stop ends both at the discrete solution."""
    problem = Problem(model=AncfManipulator(elements=4),
                      z_d=RestToRest.from_degrees(0.0, 30.0, 1.0), pre=0.36, post=0.36)
    res = solve(problem)
    monkeypatch.setattr(newton_module, 'CHORD_CONTRACTION', 0.0)
    monkeypatch.setattr(newton_module, 'CHORD_MAX_STEPS', 0)
    full = solve(problem)
    m, mf = res.meta['newton'], full.meta['newton']
    rel = np.abs(res.u - full.u).max() / np.abs(full.u).max()
    print(f"\ndefault: {m['iterations']} steps, {m['factorisations']} factors; full Newton: "
          f"{mf['iterations']} steps, {mf['factorisations']} factors; u_ffw {rel:.1e} apart")
    assert not any(mf['chord']) and mf['factorisations'] == mf['iterations']
    assert any(m['chord']) and m['factorisations'] < mf['factorisations']
    assert m['error_estimate'] <= 1e-9 and mf['error_estimate'] <= 1e-9
    assert rel < 1e-9


# -- the spline that turns Gamma(q) into u_ffw -------------------------------------------
@pytest.mark.parametrize('kind', ['uniform', 'random', 'short'])
def test_knot_derivatives_are_scipys_not_a_knot_cubic_spline(kind):
    from scipy.interpolate import CubicSpline

    from stableinv_ros.inversion.spline import knot_derivatives
    rng = np.random.default_rng(4)
    t = {'uniform': np.linspace(-0.36, 1.36, 345),
         'random': np.sort(rng.uniform(0.0, 1.0, 60)), 'short': np.linspace(0.0, 1.0, 4)}[kind]
    y = np.column_stack([np.sin(3.0 * t), t ** 3]) + 1e-3 * rng.normal(size=(t.size, 2))
    d1, d2 = knot_derivatives(t, y)
    ref = CubicSpline(t, y, axis=0)
    for got, nu in ((d1, 1), (d2, 2)):
        want = ref(t, nu)
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
    d1v, d2v = knot_derivatives(t, y[:, 0])          # a vector gives the same column
    assert np.array_equal(d1v, d1[:, 0]) and np.array_equal(d2v, d2[:, 0])
    with pytest.raises(ValueError, match='increase'):
        knot_derivatives(t[::-1], y)


def test_a_looser_tol_still_gives_a_faster_looser_solve():
    """xtol follows tol (10 tol): tol = 1e-6 stops earlier, within its own estimate."""
    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    tight = solve(Problem(model=AncfManipulator(elements=2), z_d=z_d))
    loose = solve(Problem(model=AncfManipulator(elements=2), z_d=z_d, tol=1e-6))
    mt, ml = tight.meta['newton'], loose.meta['newton']
    rel = np.abs(loose.u - tight.u).max() / np.abs(tight.u).max()
    print(f"\ntol 1e-10: {mt['iterations']} steps, estimate {mt['error_estimate']:.1e}; "
          f"tol 1e-6: {ml['iterations']} steps, estimate {ml['error_estimate']:.1e}; "
          f"u_ffw {rel:.1e} apart")
    assert ml['iterations'] < mt['iterations']
    assert mt['error_estimate'] <= 1e-9 and ml['error_estimate'] <= 1e-5
    assert rel <= 1e-5


def test_row_max_and_row_scaling_match_scipys_sparse_products():
    """``_row_max`` and ``_row_scaled`` (numpy on the stored entries) against scipy's
    abs(J).max(axis=1) and diags(D) @ J, for CSC, unsorted CSR and COO with duplicates
    (which add up before the max)."""
    rng = np.random.default_rng(3)
    A = (sp.random(60, 60, density=0.1, random_state=4) + sp.eye(60)).tocoo()
    dup = sp.coo_matrix((np.r_[A.data, -2.0 * A.data[:20]], (np.r_[A.row, A.row[:20]],
                                                              np.r_[A.col, A.col[:20]])),
                        shape=A.shape)
    for J in (A.tocsc(), A.tocsr(), dup):
        ref = abs(J.tocsc()).max(axis=1).toarray().ravel()
        np.testing.assert_array_equal(newton_module._row_max(J), ref)
        D = rng.uniform(0.5, 2.0, 60)
        np.testing.assert_array_equal(newton_module._row_scaled(J, D).toarray(),
                                      (sp.diags(D) @ J).toarray())



# -- creep: a strongly damped phase that does not end -------------------------------------
def no_root_system():
    """F(x) = x^2 + 1 per component: no real root. Damped Newton is drawn to x = 0, where
    the Jacobian vanishes; there every step must be damped below 1e-3 to pass the
    monotonicity test, and the first correction is moderate (< EARLY_STOP_CORRECTION),
    so only the creep test can stop it before max_iter."""
    return (lambda x: x ** 2 + 1.0), (lambda x: sp.diags(2.0 * x, format='csc'))


@pytest.mark.parametrize('x0', [0.7, 1.1, 1.5])
def test_a_newton_that_creeps_is_stopped_early_with_the_reason(x0):
    F, J = no_root_system()
    with pytest.raises(DivergenceError) as info:
        newton(F, J, np.array([x0, -0.93 * x0]), max_iter=60)
    rep = info.value.report
    w, lim = newton_module.CREEP_WINDOW, newton_module.CREEP_DAMPING
    assert info.value.reason == 'creep' and rep.reason == 'creep'
    assert rep.correction[0] < newton_module.EARLY_STOP_CORRECTION
    assert w <= rep.iterations < 30
    assert max(rep.damping[-w:]) <= lim           # the window that fired ...
    assert rep.iterations == w or rep.damping[-w - 1] > lim     # ... and no earlier one
    assert f'{w} steps in a row were damped' in str(info.value)


def test_without_the_creep_test_the_same_newton_runs_to_max_iter(monkeypatch):
    F, J = no_root_system()
    monkeypatch.setattr(newton_module, 'CREEP_WINDOW', 10 ** 6)
    with pytest.raises(ConvergenceError) as info:
        newton(F, J, np.array([1.1, -1.023]), max_iter=60)
    assert not isinstance(info.value, DivergenceError)
    assert 'did not converge in 60 iterations' in str(info.value)
