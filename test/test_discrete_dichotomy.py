"""The eigenspace conditions on the grid (``inversion/discrete_dichotomy.py``).

References, none sharing the code under test:
* the Jacobian of a 6-interval discretisation at rest, assembled by ``Discretisation``:
  every multiplier rho and eigenvector y of the interval map must make the node
  sequence y_i = rho^i y, with its midpoints solved from the interval rows, a solution
  of all interior rows;
* the continuous zero dynamics (``zero_dynamics``, another construction) for the
  slowest unstable rates the grid resolves;
* inverse iteration with SuperLU on the row-scaled Jacobian for its smallest singular
  value (the continuous-eigenspace rows make it singular to round-off);
* the approximated conditions for u_ffw and the 10-element plant for tracking.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from stableinv_ros.inversion.collocation import Discretisation
from stableinv_ros.inversion.discrete_dichotomy import (DISCRETE_CENTRE_BAND,
                                                         discrete_dichotomy, interval_pencil)
from stableinv_ros.inversion.inverse_model import InverseModel
from stableinv_ros.inversion.solve import Problem, prepare, solve
from stableinv_ros.inversion.zero_dynamics import zero_dynamics
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.trajectories import RestToRest

Z_D = RestToRest.from_degrees(0.0, 30.0, 1.0)


def inverse_model(N, **kw):
    return InverseModel(AncfManipulator(elements=N, **kw), Z_D, 'position')


def test_interval_map_modes_solve_the_discretised_model():
    """Each mode of E y_{i+1} + F y_i = 0 (growing, decaying, unit circle, zig-zag) is a
    solution of the interior rows of the assembled 6-interval Jacobian at rest."""
    inv, h = inverse_model(2), 0.01
    x_eq = inv.equilibrium_point(0.0)
    F, E, _ = interval_pencil(inv, h, x_eq)
    import scipy.linalg as sla
    rho, V = sla.eig(-F, E)
    from stableinv_ros.inversion.boundary import BoundaryConditions, LinearRows
    from stableinv_ros.inversion.collocation import SimpsonGrid
    n, p, nx, K = inv.n, inv.p, inv.nx, 6
    grid = SimpsonGrid(0.0, K * h, K)
    disc = Discretisation(inv, grid, BoundaryConditions(
        start=[LinearRows(np.zeros((2 * n, nx)), x_eq)]))
    J = disc.jacobian(np.tile(x_eq, grid.npts)).toarray()
    # interior rows: midpoint and node point rows and collocation rows of intervals 1..K-1
    rows = np.concatenate(
        [j * (n + p) + np.arange(n + p) for j in range(3, 2 * K + 1)]
        + [disc.n_point_rows + 4 * n * i + np.arange(4 * n) for i in range(1, K)])
    rows = disc._row_position[rows]
    node_cols = np.concatenate([np.arange(2 * i * nx, (2 * i + 1) * nx) for i in range(1, K + 1)])
    mid_cols = np.concatenate([np.arange((2 * i + 1) * nx, (2 * i + 2) * nx) for i in range(1, K)])
    Jn, Jm = J[np.ix_(rows, node_cols)], J[np.ix_(rows, mid_cols)]
    checked, worst = 0, 0.0
    for k in np.flatnonzero(np.abs(rho) > 1e-3):     # the superstable ones vanish at once
        y = np.concatenate([rho[k] ** i * V[:, k] for i in range(K)])
        # the midpoints from the rows themselves (least squares), then the residual
        m, *_ = np.linalg.lstsq(Jm, -Jn @ y, rcond=None)
        res = np.abs(Jn @ y + Jm @ m).max() / (np.abs(Jn).max() * np.abs(y).max())
        worst = max(worst, res)
        assert res < 1e-12, (rho[k], res)
        checked += 1
    print(f'\nworst relative residual of a mode in the 6-interval rows: {worst:.1e}')
    assert checked >= 36          # 6 growing, 6 decaying, 24 on the unit circle


def test_grid_modes_against_the_continuous_zero_dynamics():
    """N = 2, h = 0.01 s: the grid resolves the two unstable rates of the continuous
    zero dynamics (29.79 and 148.7 1/s) and adds spurious ones (among them zig-zags,
    rho < 0); the unit-circle multipliers stay well inside the centre band."""
    inv, h = inverse_model(2), 0.01
    dd = discrete_dichotomy(inv, h, 0.0)
    zd = zero_dynamics(inv, 0.0)
    rho = dd.multipliers
    grow = np.abs(rho) > 1 + DISCRETE_CENTRE_BAND
    rates = np.log(rho[grow].astype(complex)) / h
    for lam in zd.eigenvalues[zd.unstable].real:
        near = np.min(np.abs(rates - lam))
        assert near < 2e-3 * lam, (lam, rates)
    assert dd.growing == 6 > int(zd.unstable.sum()) == 2
    assert np.any(np.abs(rates.imag - np.pi / h) < 1e-6)          # a zig-zag, rho < 0
    on_circle = np.abs(np.abs(rho) - 1) < DISCRETE_CENTRE_BAND
    assert np.count_nonzero(on_circle) == int(zd.centre.sum()) == 24
    assert np.abs(np.abs(rho[on_circle]) - 1).max() < 1e-5
    assert dd.rows_start.shape == (2 * inv.n - 6, inv.nx) and dd.rows_end.shape == (6, inv.nx)


def test_rows_annihilate_the_other_side():
    """R0 is zero on the growing modes, Rf on every non-growing mode with |rho| > 1e-3."""
    import scipy.linalg as sla
    inv, h = inverse_model(3), 0.01
    dd = discrete_dichotomy(inv, h, 0.0)
    F, E, _ = interval_pencil(inv, h, dd.x_eq)
    rho, V = sla.eig(-F, E)
    V = V / np.linalg.norm(V, axis=0)
    grow = np.abs(rho) > 1 + DISCRETE_CENTRE_BAND
    assert np.abs(dd.rows_start @ V[:, grow]).max() < 1e-9
    rest = ~grow & (np.abs(rho) > 1e-3)
    # to 1e-8: the eigenvectors of the stiff modes carry round-off of that order (2.9e-10
    # with OpenBLAS's Haswell kernels, 1.25e-9 with its Sandybridge kernels)
    assert np.abs(dd.rows_end @ V[:, rest]).max() < 1e-8
    # and they see their own side: full rank there
    s = np.linalg.svd(dd.rows_end @ V[:, grow], compute_uv=False)
    assert s[-1] > 1e-6 * s[0]


def smallest_singular_value(disc, X):
    """Inverse iteration with SuperLU on the row-scaled Jacobian."""
    J = disc.jacobian(X).tocsr()
    D = 1.0 / np.asarray(abs(J).max(axis=1).todense()).ravel()
    lu = spla.splu(sp.csc_matrix(sp.diags(D) @ J), permc_spec='NATURAL')
    x = np.random.default_rng(0).standard_normal(J.shape[0])
    for _ in range(20):
        z = lu.solve(lu.solve(x), trans='T')
        nz = np.linalg.norm(z)
        x = z / nz
    return 1.0 / np.sqrt(nz)


def continuous_eigenspace_rows(inv, zd, grid):
    """The rows the position level had before the grid's: velocity consistency at both
    ends, the continuous eigenspace annihilators, and the linearised hidden servo rows
    (z'', z''') at Tf."""
    from stableinv_ros.inversion.boundary import (BoundaryConditions, LinearRows,
                                                 ServoConsistency)
    n, nx = inv.n, inv.nx

    def rows(R):
        out = np.zeros((R.shape[0], nx))
        out[:, :2 * n] = R
        return out
    x0, xf = (inv.equilibrium_point(Z_D(np.array([t]))[0]) for t in (grid.T0, grid.Tf))
    return BoundaryConditions(
        start=[ServoConsistency(inv, grid.T0, 'velocity'),
               LinearRows(rows(zd.annihilator('unstable')), x0)],
        end=[ServoConsistency(inv, grid.Tf, 'velocity'), LinearRows(rows(zd.hidden_rows), xf),
             LinearRows(rows(zd.annihilator('stable+centre')), xf)], kind='original')


def test_continuous_eigenspace_rows_are_singular_on_the_grid_and_the_grid_rows_are_not():
    """N = 2, h = 0.01 s at the solution: with the rows from the continuous eigenspaces
    (and the hidden rows) the Jacobian is singular to round-off (smallest singular value
    1e-16, the defect behind the N = 3 and tip-mass failures); with the grid's own rows
    it is regular, better than with the approximated conditions (6.8e-12)."""
    problem = Problem(AncfManipulator(elements=2), Z_D, bc='original')
    inv, zd, grid, bc, info = prepare(problem)
    r = solve(problem)
    X = np.concatenate([r.q, r.v, r.extras['w'], r.extras['lam'], r.extras['effort']],
                       axis=1).ravel()
    continuous = continuous_eigenspace_rows(inv, zd, grid)
    s_cont = smallest_singular_value(Discretisation(inv, grid, continuous), X)
    s_grid = smallest_singular_value(Discretisation(inv, grid, bc), X)
    print(f'\nsmallest singular value: continuous rows {s_cont:.1e}, grid rows {s_grid:.1e}')
    assert s_cont < 1e-14
    assert s_grid > 1e-11
    assert bc.description['growing_rows_Tf'] == 6


@pytest.mark.parametrize('N, kw', [(3, {}), (4, {'tip_mass': 0.05})])
def test_eigenspace_conditions_solve_where_they_failed(N, kw):
    """N = 3 and a 0.05 kg tip point mass on N = 4 failed from every guess with the
    continuous rows (Newton stalled at 6.7e-3 and 9.7e-4). Now one factorisation, the
    error estimate under xtol, and u_ffw within 1e-3 of the approximated conditions'."""
    model = AncfManipulator(elements=N, **kw)
    orig = solve(Problem(model, Z_D, bc='original', estimate_condition=True))
    approx = solve(Problem(AncfManipulator(elements=N, **kw), Z_D, bc='approx'))
    nw = orig.meta['newton']
    assert nw['reason'] == 'converged' and nw['factorisations'] == 1
    assert nw['error_estimate'] < nw['xtol']
    assert orig.meta['condition_estimate'] < 1e13     # 2.7e17 before at N = 4, bare arm
    inside = (orig.t >= 0.0) & (orig.t <= 1.0)
    ua = np.interp(orig.t[inside], approx.t, approx.u[:, 0])
    d = np.abs(orig.u[inside, 0] - ua).max() / np.abs(ua).max()
    print(f'\nN = {N} {kw}: u_ffw original vs approx {d:.1e}')
    assert d < 1e-3


def test_eigenspace_conditions_start_from_the_guesses_of_approx():
    """With the grid's rows the eigenspace problem needs no continuation from the
    approximated solution (which it had with the singular rows): N = 4 starts from the
    quasi-static guess and takes one factorisation (0.47 s and 2 before, 0.21 s now)."""
    res = solve(Problem(AncfManipulator(elements=4), Z_D, bc='original'))
    assert res.meta['continuation'] is None or res.meta['continuation'].get('from') != 'approx'
    assert res.meta['attempts'] == ['quasi-static: converged']
    assert res.meta['newton']['factorisations'] == 1


def test_stiffness_proportional_damping_inverts_with_the_eigenspace_conditions():
    """rayleigh_beta = 1e-4 s (relative degree 3): the approximated conditions end in
    zig-zag solutions (u_ffw up to 13 rad/s at T0) and the error says to try
    bc='original'; the eigenspace conditions invert it, and the u_ffw tracks on the
    inverse model's own mesh to 0.0023 deg (rigid input: 6.5 deg on 10 elements)."""
    from stableinv_ros.errors import ConvergenceError
    from stableinv_ros.inversion.evaluate import simulate_feedforward
    arm = lambda: AncfManipulator(elements=4, beta_K=1e-4)  # noqa: E731
    with pytest.raises(ConvergenceError, match="bc='original'"):
        solve(Problem(arm(), Z_D, bc='approx'))
    res = solve(Problem(arm(), Z_D, bc='original'))
    assert res.meta['newton']['reason'] == 'converged'
    assert np.abs(res.u).max() == pytest.approx(0.8813, abs=1e-3)
    _, tr = simulate_feedforward(res, arm())
    print(f'\nrayleigh_beta 1e-4, own mesh: max |z - z_d| {tr.max_abs_error_deg:.4f} deg')
    assert tr.max_abs_error_deg < 0.01


def test_eigenspace_conditions_make_u_ffw_independent_of_the_horizon():
    """With the grid's rows the pre- and post-actuation are exact up to e^(-2 lambda dT):
    N = 4, u_ffw on [t0, tf] with dT = 0.36 s (automatic) and 1.0 s agrees to 1e-11 of
    its peak. The approximated conditions pin the vibrations at both ends, and their
    u_ffw moves by 3e-3 between the same horizons (measured)."""
    def u_inside(bc, dT=-1.0):
        r = solve(Problem(AncfManipulator(elements=4), Z_D, bc=bc, pre=dT, post=dT))
        t = np.linspace(0.0, 1.0, 101)
        return np.interp(t, r.t, r.u[:, 0])
    changes = {}
    for bc in ('original', 'approx'):
        a, b = u_inside(bc), u_inside(bc, 1.0)
        changes[bc] = np.abs(a - b).max() / np.abs(a).max()
    print(f"\nu_ffw, dT 0.36 -> 1.0 s: original {changes['original']:.1e}, "
          f"approx {changes['approx']:.1e}")
    assert changes['original'] < 1e-9
    assert changes['approx'] > 1e-4


def test_dichotomy_is_kept_per_step_and_rest_jacobian():
    """Another model object of the same arm gets the kept rows (the solver node's later
    requests); another step or another stiffness its own, equal to a fresh computation."""
    from stableinv_ros.inversion import discrete_dichotomy as dd_module
    a = discrete_dichotomy(inverse_model(2), 0.01, 0.0)
    b = discrete_dichotomy(inverse_model(2), 0.01, 0.0)
    assert b is a
    other_step = discrete_dichotomy(inverse_model(2), 0.02, 0.0)
    stiffer = discrete_dichotomy(inverse_model(2, E=2.4e7), 0.01, 0.0)
    assert other_step is not a and stiffer is not a
    dd_module._DICHOTOMY_CACHE.clear()
    fresh = discrete_dichotomy(inverse_model(2), 0.01, 0.0)
    assert fresh is not a
    np.testing.assert_array_equal(fresh.rows_start, a.rows_start)
    np.testing.assert_array_equal(fresh.rows_end, a.rows_end)
    assert not a.rows_start.flags.writeable


def test_grid_rows_on_the_two_link_arm_against_solve_bvp(monkeypatch):
    """An independent check of the construction at the acceleration level: on the
    two-link arm (where solve uses the continuous rows) the grid's rows give the same
    error against solve_bvp on the hand-derived internal dynamics (7.2e-8 rad at
    h = 0.01 s) and u_ffw within 1e-6 of the continuous rows' (measured 1.5e-7)."""
    import stableinv_ros.inversion.solve as S
    from stableinv_ros.models.two_arm import TwoArm
    from stableinv_ros.reference.two_arm_internal import TwoArmInternalDynamics
    fine = TwoArmInternalDynamics(Z_D).solve(-0.5, 1.5, tol=1e-10, nodes=2001, max_nodes=10 ** 6)
    problem = Problem(TwoArm(), Z_D, pre=0.5, post=0.5, step=0.01, bc='original')
    cont = solve(problem)
    prepare_continuous = S.prepare

    def prepare_with_grid_rows(p):
        inv, zd, grid, bc, info = prepare_continuous(p)
        from stableinv_ros.inversion.boundary import _discrete_eigenspace_rows
        bc = _discrete_eigenspace_rows(
            discrete_dichotomy(inv, grid.h, Z_D(np.array([grid.T0]))[0]),
            discrete_dichotomy(inv, grid.h, Z_D(np.array([grid.Tf]))[0]), zd)
        return inv, zd, grid, bc, {**info, 'bc_rows': bc.description}
    monkeypatch.setattr(S, 'prepare', prepare_with_grid_rows)
    grid_rows = solve(problem)
    assert grid_rows.meta['bc_rows']['growing_rows_Tf'] == 1     # lambda_u = 21.9 1/s
    err = lambda r: np.abs(r.q[:, 1] - fine.sol(r.t)[0]).max()  # noqa: E731
    print(f'\ntwo-link vs solve_bvp: continuous rows {err(cont):.2e}, grid rows '
          f'{err(grid_rows):.2e} rad')
    assert err(grid_rows) < 8e-8 and abs(err(grid_rows) - err(cont)) < 1e-9
    assert np.abs(grid_rows.u - cont.u).max() < 1e-6 * np.abs(cont.u).max()


def test_cli_says_where_the_eigenspace_rows_come_from(tmp_path, capsys):
    from stableinv_ros.cli import main as cli_main
    rc = cli_main(['solve', 'ancf', '--elements', '2', '--bc', 'original',
                   '--out', str(tmp_path / 'r.npz')])
    out = capsys.readouterr().out
    assert rc == 0
    assert "eigenspace rows from the grid's modes: 6 growing fixed at Tf, 30 rows at T0" in out
