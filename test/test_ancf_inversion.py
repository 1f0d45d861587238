"""Stable inversion of the ANCF arm (paper Sec. 4) against independent references.

References used here, none of them sharing code with the path under test:

* central differences of ``Discretisation.residual`` for the analytic sparse
  Jacobian (N = 1, coarse grid, both boundary-condition kinds);
* a dense SVD of the equilibrated (Ruiz row/column scaled) Jacobian for rank and
  condition of the discrete system;
* the transmission zeros of the linearised arm computed by a different route than
  ``zero_dynamics``: stiffness by central differences of the elastic forces, the
  second-order zero pencil det[[s^2 M + K, -B], [H, 0]] = 0 reduced (C, B and H are
  coordinate selections at the straight beam) to a square (f-1) x (f-1) pencil
  (K~, M~) in s^2 with a single infinite eigenvalue, solved by QZ; plus the
  residual of every computed eigenpair in the linearised inverse-model DAE;
* a plain Newton loop written here (full steps, fresh LU every step) for the
  convergence order;
* forward simulations of a finer (10-element) arm for the tracking figures.

Figures (printed with ``pytest -s``) are those of numerics.md Sec. 4.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from stableinv_ros.cli import main as cli_main
from stableinv_ros.errors import ConvergenceError, ParameterError, StableInvError
from stableinv_ros.inversion.collocation import Discretisation
from stableinv_ros.inversion.evaluate import simulate_feedforward, simulate_rigid
from stableinv_ros.inversion.inverse_model import InverseModel
from stableinv_ros.inversion.newton import newton
from stableinv_ros.inversion.solve import Problem, prepare, solve, step_weights
from stableinv_ros.inversion.zero_dynamics import zero_dynamics
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.trajectories import RestToRest

Z_D = RestToRest.from_degrees(0.0, 30.0, 1.0)
#: the coarse N = 1 problem of the Jacobian and rank checks
COARSE = dict(pre=0.1, post=0.1, step=0.1)


def stack(res):
    """The point unknowns (2K+1, nx) = [q, v, w, lam, tau] of a solver Result."""
    return np.concatenate([res.q, res.v, res.extras['w'], res.extras['lam'],
                           res.extras['effort']], axis=1)


def ruiz(J, sweeps=40):
    """Ruiz equilibration: alternate sqrt row/column max-norm scaling -> D_r J D_c."""
    A = np.array(J, dtype=float)
    for _ in range(sweeps):
        A = A / np.sqrt(np.abs(A).max(axis=1))[:, None]
        A = A / np.sqrt(np.abs(A).max(axis=0))[None, :]
    return A


def coarse_discretisation(bc):
    problem = Problem(model=AncfManipulator(elements=1), z_d=Z_D, bc=bc, **COARSE)
    inv, zd, grid, bcs, info = prepare(problem)
    return inv, grid, Discretisation(inv, grid, bcs)


@pytest.fixture(scope='module')
def n4():
    """N = 4, paper defaults (bc='approx', automatic dT, h = 0.01 s)."""
    return solve(Problem(model=AncfManipulator(elements=4), z_d=Z_D))


@pytest.fixture(scope='module')
def plant10():
    return AncfManipulator(elements=10)


# -- the discrete system ----------------------------------------------------------
@pytest.mark.parametrize('bc', ['approx', 'original'])
def test_discrete_jacobian_matches_central_differences(bc):
    inv, grid, disc = coarse_discretisation(bc)
    n, p = inv.n, inv.p
    assert disc.size == grid.npts * inv.nx == 975
    # a generic point: the rigid motion, deformed, moving, with non-zero reactions
    rng = np.random.default_rng(7)
    scale = np.r_[np.full(n, 1e-3), np.full(n, 1e-2), np.full(n, 1e-1), np.ones(p)]
    X = (inv.rigid_guess(grid.t) + scale * rng.normal(size=(grid.npts, inv.nx))).ravel()
    J = disc.jacobian(X).toarray()
    J_fd = np.empty_like(J)
    for j in range(X.size):
        eps = 1e-6 * max(1.0, abs(X[j]))
        xp, xm = X.copy(), X.copy()
        xp[j] += eps
        xm[j] -= eps
        J_fd[:, j] = (disc.residual(xp) - disc.residual(xm)) / (2 * eps)
    col_max = np.abs(J_fd).max(axis=0)
    row_max = np.abs(J_fd).max(axis=1)
    assert col_max.min() > 0 and row_max.min() > 0
    col_err = (np.abs(J - J_fd).max(axis=0) / col_max).max()
    row_err = (np.abs(J - J_fd).max(axis=1) / row_max).max()
    print(f'\n[{bc}] N=1 Jacobian {J.shape}, |entries| {np.abs(J[J != 0]).min():.1e}..'
          f'{np.abs(J).max():.1e}; FD error column-relative {col_err:.2e}, '
          f'row-relative {row_err:.2e}')
    assert col_err < 1e-6
    assert row_err < 1e-6


@pytest.mark.parametrize('bc', ['approx', 'original'])
def test_discrete_system_square_and_regular(bc):
    """Square, full rank at the discrete solution; the equilibrated condition is moderate."""
    inv, grid, disc = coarse_discretisation(bc)
    # Newton on the discrete system itself (solve() adds checks meant for fine grids)
    X, rep, lu, D = newton(disc.residual, disc.jacobian, inv.rigid_guess(grid.t).ravel(),
                           weights=step_weights(inv, grid))
    J = disc.jacobian(X).toarray()
    assert J.shape == (disc.size, disc.size)
    s_raw = np.linalg.svd(J, compute_uv=False)
    s_row = np.linalg.svd(D[:, None] * J, compute_uv=False)     # Newton's row scaling
    A = ruiz(J)
    s = np.linalg.svd(A, compute_uv=False)
    rank = int(np.sum(s > s[0] * A.shape[0] * np.finfo(float).eps))
    cond = s[0] / s[-1]
    print(f'\n[{bc}] N=1 h=0.1: {disc.size} unknowns, Newton {rep.iterations} it '
          f'(res {rep.residual[-1]:.1e}); cond raw {s_raw[0] / s_raw[-1]:.2e}, '
          f'row-scaled {s_row[0] / s_row[-1]:.2e}, equilibrated {cond:.2e}; rank {rank}')
    assert rank == disc.size
    assert cond < 1e8            # measured 3.5e6 (approx), 2.9e6 (original)
    assert s_raw[0] / s_raw[-1] > 1e3 * cond     # scaling matters: raw ~1e13


# -- zero dynamics ---------------------------------------------------------------
def reference_zeros(model):
    """Transmission zeros of the linearised arm at the straight beam, independently.

    M q'' = -K q + C^T lam + B tau, C q = 0, H q = 0 with K = -dQ/dq by central
    differences. At the straight beam along x, C selects e1, e2, B = -d/de5 (gamma =
    atan2(-e5, e6), e6 = 1) and H = d/dr2(tip): a zero s has (s^2 M + K) dq in
    span(C^T, B) with dq free of e1, e2 and r2(tip). Dropping those columns and the
    rows e1, e2, e5 gives the square pencil K~ x = mu M~ x, s^2 = -mu.
    """
    n = model.n
    q0 = model.straight(0.0)
    K = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1e-6
        K[:, j] = -(model.elastic_forces((q0 + e)[None])[0]
                    - model.elastic_forces((q0 - e)[None])[0]) / 2e-6
    tip_r2 = model.tip[1]
    rows = [i for i in range(2, n) if i != 4]
    cols = [i for i in range(2, n) if i != tip_r2]
    Mt, Kt = model.M[np.ix_(rows, cols)], K[np.ix_(rows, cols)]
    a, b = sla.eig(Kt, Mt, right=False, homogeneous_eigvals=True)
    finite = np.abs(b) > 1e-10 * np.abs(a)
    s = np.sqrt(-(a[finite] / b[finite]).astype(complex))
    return np.concatenate([s, -s]), int((~finite).sum()), K


def test_zero_dynamics_n4_counts_and_independent_zeros():
    model = AncfManipulator(elements=4)
    inv = InverseModel(model, Z_D)
    zd = zero_dynamics(inv, 0.0)
    ev = zd.eigenvalues
    s = zd.summary()
    f = model.n - model.nc
    print(f"\nN=4 zero dynamics: {ev.size} finite, {s['n_stable']} stable / "
          f"{s['n_unstable']} unstable / {s['n_centre']} centre, r = {zd.relative_degree}, "
          f"slowest hyperbolic {zd.slowest_hyperbolic_rate:.4f} 1/s")
    assert ev.size == 2 * f - 4 == 52
    assert (s['n_stable'], s['n_unstable'], s['n_centre']) == (10, 10, 32)
    assert zd.relative_degree == 4
    assert zd.slowest_hyperbolic_rate == pytest.approx(32.60, abs=0.01)
    centre = ev[zd.centre]
    assert np.abs(centre.real).max() < 1e-6 * np.abs(centre).max()
    assert np.abs(centre.imag).min() == pytest.approx(180.38, abs=0.01)

    ref, n_inf, K = reference_zeros(model)
    reference_zeros_K = K
    assert n_inf == 1 and ref.size == 52
    hyp = np.abs(ref.real) > 1e-6 * np.abs(ref).max()
    assert (int((ref.real[hyp] < 0).sum()), int((ref.real[hyp] > 0).sum()),
            int((~hyp).sum())) == (10, 10, 32)
    slow = np.abs(ref.real[hyp]).min()
    print(f'reference (second-order zero pencil, QZ): slowest hyperbolic {slow:.6f} 1/s, '
          f'smallest centre {np.abs(ref.imag[~hyp]).min():.5f} i, '
          f'largest |s| {np.abs(ref).max():.1f}')
    assert slow == pytest.approx(zd.slowest_hyperbolic_rate, rel=1e-7)
    # every eigenvalue has a partner in the reference set (nearest, relative)
    dist = np.abs(ev[:, None] - ref[None, :]).min(axis=1) / np.abs(ev)
    assert dist.max() < 1e-6
    # the slowest real pairs of numerics.md Sec. 4: +-32.6, +-165, +-380, +-672
    real = np.sort(np.abs(ev[np.abs(ev.imag) < 1e-6 * np.abs(ev)].real))[::2]
    np.testing.assert_allclose(real, [32.603, 165.18, 379.92, 671.81], rtol=1e-4)

    # relative degree 4 on the constrained system: H M^-1 B = 0, H M^-1 K M^-1 B != 0
    q0 = model.straight(0.0)[None]
    C, B, H = model.constraint_jacobian(q0)[0], model.input_matrix(q0)[0], \
        model.output_jacobian(q0)[0]
    N = sla.null_space(C)
    Mr, Kr, br, hr = N.T @ model.M @ N, N.T @ K @ N, N.T @ B[:, 0], H[0] @ N
    x1 = np.linalg.solve(Mr, br)
    x2 = np.linalg.solve(Mr, Kr @ x1)
    assert abs(hr @ x1) <= 1e-14 * np.linalg.norm(hr) * np.linalg.norm(x1)
    assert abs(hr @ x2) > 1e-6 * np.linalg.norm(hr) * np.linalg.norm(x2)

    # each eigenpair solves the linearised inverse-model DAE with some multipliers:
    # (lam^2 M + K) dq = C^T dlam + B dtau, C dq = 0, H dq = 0, dv = lam dq
    G = np.hstack([C.T, B])
    _, fq = model.elastic_forces_jacobian(q0)
    K = -fq[0]          # analytic here: the FD stiffness is good to ~2e-10 of its max only
    assert np.abs(K - reference_zeros_K).max() < 1e-8 * np.abs(K).max()
    worst = 0.0
    for k, lam in enumerate(ev):
        dq, dv = zd.vectors[:model.n, k], zd.vectors[model.n:, k]
        assert np.linalg.norm(dv - lam * dq) <= 1e-8 * np.linalg.norm(zd.vectors[:, k])
        lhs = (lam * lam * model.M + K) @ dq
        mult = np.linalg.lstsq(G.astype(complex), lhs, rcond=None)[0]
        size = np.linalg.norm(lam * lam * model.M @ dq) + np.linalg.norm(K @ dq)
        worst = max(worst, np.linalg.norm(lhs - G @ mult) / size,
                    (np.linalg.norm(C @ dq) + np.linalg.norm(H @ dq)) / np.linalg.norm(dq))
    print(f'worst eigenpair residual in the DAE: {worst:.1e}')
    assert worst < 1e-8


def test_zero_dynamics_n10_counts():
    inv = InverseModel(AncfManipulator(elements=10), Z_D)
    zd = zero_dynamics(inv, 0.0)
    s = zd.summary()
    print(f"\nN=10 zero dynamics: {zd.eigenvalues.size} finite, {s['n_stable']}/"
          f"{s['n_unstable']}/{s['n_centre']}, slowest {zd.slowest_hyperbolic_rate:.4f} 1/s")
    assert zd.eigenvalues.size == 124
    assert (s['n_stable'], s['n_unstable'], s['n_centre']) == (22, 22, 80)
    assert zd.relative_degree == 4
    assert zd.slowest_hyperbolic_rate == pytest.approx(33.685, abs=0.01)
    ref, n_inf, _ = reference_zeros(AncfManipulator(elements=10))
    hyp = np.abs(ref.real) > 1e-6 * np.abs(ref).max()
    assert np.abs(ref.real[hyp]).min() == pytest.approx(zd.slowest_hyperbolic_rate, rel=1e-7)


# -- Newton -------------------------------------------------------------------------
def test_newton_quadratic_from_rigid_motion_and_servo_at_nodes(n4):
    newton_meta = n4.meta['newton']
    r = newton_meta['residual']
    print(f"\nN=4 solve: {newton_meta['iterations']} iterations, "
          f"{newton_meta['factorisations']} factorisations, residuals "
          + ' '.join(f'{x:.2e}' for x in r) + f"; {n4.meta['solve_time_s']:.2f} s, "
          f"{n4.meta['unknowns']} unknowns, dT = {n4.meta['pre']:.2f} s")
    assert n4.meta['unknowns'] == n4.t.size * (3 * 30 + 3)
    assert r[-1] < 1e-10 and newton_meta['error_estimate'] <= 1e-9
    # 6 or 7: the error estimate after the 6th step is 0.7-1.3e-9 against xtol = 1e-9,
    # which side of it is the BLAS kernels' rounding (OpenBLAS Sandybridge 6.8e-10: 6
    # steps; Haswell/Zen on an AMD EPYC 1.28e-9: 7)
    assert newton_meta['iterations'] <= 7 and newton_meta['factorisations'] <= 2
    # after the second factor the chord steps contract fast (measured 2e-3 .. 1e-2
    # per step in the residual): that is why the factor is kept (Newton order: below)
    chord = newton_meta['chord']
    assert chord[-1] and chord[-2]
    # the last two steps whose residual is above the round-off floor (~3e-14 here;
    # a 7th step, see above, lands on it)
    above = [(a, b) for a, b in zip(r[:-1], r[1:]) if b > 1e-12][-2:]
    assert len(above) == 2
    for a, b in above:
        assert b <= 0.05 * a
    # servo and joint constraints at the nodes (position level is imposed there)
    node_servo = np.abs(n4.z[0::2] - n4.z_d[0::2]).max()
    print(f'servo error at nodes {node_servo:.1e} rad, at midpoints '
          f"{n4.meta['midpoint_servo_error_deg']:.1e} deg")
    assert node_servo < 1e-12
    assert np.abs(n4.q[0::2, :2]).max() < 1e-12
    assert n4.meta['midpoint_servo_error_deg'] < 1e-3     # O(h^4): measured 1.5e-5 deg

    # Independently: plain full-step Newton with a fresh LU from the rigid motion;
    # errors in q against its own limit show order 2 (v carries an unresolved
    # stiff-mode noise of ~2e-9 that hides the last step).
    problem = Problem(model=AncfManipulator(elements=4), z_d=Z_D, pre=n4.meta['pre'],
                      post=n4.meta['post'])
    inv, _, grid, bcs, _ = prepare(problem)
    disc = Discretisation(inv, grid, bcs)
    X = inv.rigid_guess(grid.t).ravel()
    iterates = [X]
    for _ in range(6):
        lu = spla.splu(disc.jacobian(X).tocsc(), permc_spec='NATURAL')
        X = X + lu.solve(-disc.residual(X))
        iterates.append(X)
    nq = 2 * inv.n
    err = [np.abs((Y - X).reshape(grid.npts, inv.nx)[:, :inv.n]).max() for Y in iterates[:4]]
    print('plain Newton errors in q: ' + ' '.join(f'{e:.2e}' for e in err)
          + '; e_k+1 / e_k^2: ' + ' '.join(f'{b / a ** 2:.2f}' for a, b in zip(err, err[1:])))
    diff = np.abs(X.reshape(grid.npts, inv.nx) - stack(n4))
    print(f'plain Newton limit vs solve(): |dq| {diff[:, :inv.n].max():.1e}, '
          f'|dv| {diff[:, inv.n:nq].max():.1e}, |dw, dmu| {diff[:, nq:].max():.1e}')
    assert diff[:, :nq].max() < 1e-8
    assert diff[:, :inv.n].max() < 1e-9 * (1.0 + np.abs(X).max())
    for a, b in zip(err, err[1:]):
        assert b <= 10.0 * a * a
    order = np.log(err[3] / err[2]) / np.log(err[2] / err[1])
    print(f'observed order {order:.2f}')
    assert order > 1.6                 # measured 1.87


# -- the paper's evaluation --------------------------------------------------------
def test_paper_case_n4_feedforward_on_10_element_arm(n4, plant10):
    sim, tr = simulate_feedforward(n4, plant10)
    assert sim.t[0] == pytest.approx(n4.t[0]) and sim.t[-1] == pytest.approx(Z_D.tf + 2.0)
    _, zoh = simulate_feedforward(n4, plant10, interpolation='zoh')
    _, lin = simulate_feedforward(n4, plant10, interpolation='linear')
    _, rig = simulate_rigid(Z_D, plant10, t_start=n4.t[0])
    print(f'\nu_ffw(N=4) on N=10: simpson max {tr.max_abs_error_deg:.4f} deg, rms '
          f'{tr.rms_error_deg:.4f}, residual after tf {tr.residual_oscillation_deg:.4f}; '
          f'linear max {lin.max_abs_error_deg:.4f}; zoh max {zoh.max_abs_error_deg:.4f}; '
          f'rigid max {rig.max_abs_error_deg:.3f}, residual {rig.residual_oscillation_deg:.3f}')
    assert tr.max_abs_error_deg <= 0.2
    assert zoh.max_abs_error_deg > tr.max_abs_error_deg
    assert 4.0 <= rig.residual_oscillation_deg <= 7.0
    assert rig.max_abs_error_deg > 20 * tr.max_abs_error_deg
    assert np.all(np.isfinite(sim.z))


def test_n10_inverse_on_10_and_20_element_arms(n4, plant10):
    res = solve(Problem(model=AncfManipulator(elements=10), z_d=Z_D))
    _, on10 = simulate_feedforward(res, plant10)
    _, on20 = simulate_feedforward(res, AncfManipulator(elements=20))
    _, n4on10 = simulate_feedforward(n4, plant10)
    print(f"\nN=10 inverse: {res.meta['unknowns']} unknowns, "
          f"{res.meta['newton']['iterations']} it, {res.meta['solve_time_s']:.2f} s; "
          f'on N=10 max {on10.max_abs_error_deg:.4f} deg, on N=20 max '
          f'{on20.max_abs_error_deg:.4f} deg')
    assert on10.max_abs_error_deg < 0.01
    # at the default 5 ms simulator step that figure is the simulator's own error
    # (default_step: ~3e-3 deg); at 1 ms the inverse of the plant itself tracks to
    # ~5e-4 deg (measured 4.7e-4 at 1 ms, 4.9e-4 at 0.25 ms)
    _, fine = simulate_feedforward(res, plant10, step=1e-3)
    print(f'on N=10 with a 1 ms simulator step: max {fine.max_abs_error_deg:.5f} deg')
    assert fine.max_abs_error_deg < 1e-3
    assert on20.max_abs_error_deg < 0.05
    assert on10.max_abs_error_deg < 0.2 * n4on10.max_abs_error_deg


def test_tracking_on_the_inverted_arm_itself_converges_with_the_step(n4):
    """The inversion's step h against the simulator (generalized-alpha, no code shared
    with the collocation): u_ffw of N = 4 on a 4-element plant, simulated at 0.25 ms
    and 0.125 ms and Richardson-extrapolated. Halving h from 20 ms to the default 10 ms
    cuts the tracking error ~50-fold (measured 3.4e-3 -> 6.9e-5 deg,
    benchmarks/step_refinement.py): the default step leaves < 3e-4 deg, far below
    the 0.116 deg of the paper's N = 4 -> N = 10 model error."""
    from stableinv_ros.simulation import simulate

    pre = n4.meta['pre']
    coarse = solve(Problem(model=AncfManipulator(elements=4), z_d=Z_D, pre=pre, post=pre,
                           step=0.02))
    track, sim_error = {}, {}
    for h, res in ((0.02, coarse), (0.01, n4)):
        sim = simulate(AncfManipulator(elements=4), res.t, res.u, Z_D.tf + 0.5, step=2.5e-4,
                       z_d=Z_D, extrapolate=True)
        track[h] = float(np.degrees(np.abs(sim.tracking_error).max()))
        sim_error[h] = float(np.degrees(sim.meta['simulation']['output_error_estimate']))
    print(f'\nN=4 on N=4: h 20 ms {track[0.02]:.2e} deg, 10 ms {track[0.01]:.2e} deg '
          f'(simulator error <= {max(sim_error.values()):.1e} deg)')
    # the simulator resolves the figures (its estimate is of the half-step run; the
    # extrapolated one is better still)
    assert all(sim_error[h] < 0.25 * track[h] for h in track)
    assert track[0.01] < 3e-4
    assert track[0.02] > 10 * track[0.01]


def test_a_feedforward_for_another_plant_or_window_is_refused(n4):
    """simulate_feedforward of the ANCF u_ffw (a joint velocity) on the torque-driven
    two-link arm ran and reported 180 deg errors; t_after < 0 reported a residual of
    0.0 over no samples."""
    from stableinv_ros.models.two_arm import TwoArm
    for call, text in (
            (lambda: simulate_feedforward(n4, TwoArm()),
             "the result's u is a velocity input, the plant two_arm takes a torque input"),
            (lambda: simulate_feedforward(n4, AncfManipulator(2), t_after=-0.2),
             r't_after must be in \[0.1, 60\] s'),
            (lambda: simulate_rigid(Z_D, TwoArm()), "u_rigid = z_d' is a joint velocity"),
            (lambda: simulate_rigid(Z_D, AncfManipulator(2), t_start=float('nan')),
             't_start must be finite')):
        with pytest.raises(ParameterError, match=text):
            call()


# -- horizon and boundary conditions -----------------------------------------------
def on_transition(res):
    """u_ffw on [t0, tf] keyed by the time in half steps (grids of equal h line up)."""
    keep = (res.t >= Z_D.t0 - 1e-9) & (res.t <= Z_D.tf + 1e-9)
    h2 = 0.5 * res.meta['step']
    return dict(zip(np.round(res.t[keep] / h2).astype(int), res.u[keep, 0]))


def relative_change(a, b):
    a, b = on_transition(a), on_transition(b)
    assert set(a) == set(b)
    k = sorted(a)
    ua, ub = np.array([a[i] for i in k]), np.array([b[i] for i in k])
    return np.abs(ua - ub).max() / np.abs(ua).max()


def test_horizon_doubling_and_original_bc(n4):
    dT = n4.meta['pre']
    assert dT == pytest.approx(0.36)   # ln(1e10) / (2 * 32.6) rounded up to 0.01 s
    long = solve(Problem(model=AncfManipulator(elements=4), z_d=Z_D, pre=2 * dT, post=2 * dT))
    orig = solve(Problem(model=AncfManipulator(elements=4), z_d=Z_D, bc='original'))
    d_long = relative_change(n4, long)
    d_orig = relative_change(n4, orig)
    print(f'\ndT {dT:.2f} -> {2 * dT:.2f} s: u_ffw on [t0, tf] changes by {d_long:.2e} of its '
          f'peak (target 1e-3); approx vs original {d_orig:.2e}')
    assert d_long < 1.5e-3
    assert d_orig < 1e-3


# -- requests the method cannot meet --------------------------------------------------
def rigid_start(problem):
    """The problem with the rigid motion as explicit initial guess (one Newton run,
    no fallback guesses)."""
    inv, _, grid, _, _ = prepare(problem)
    problem.initial_guess = inv.rigid_guess(grid.t)
    return problem


def test_too_fast_trajectory_is_a_clear_error():
    fast = RestToRest.from_degrees(0.0, 90.0, 0.05)
    with pytest.raises(StableInvError) as info:
        solve(rigid_start(Problem(model=AncfManipulator(elements=2), z_d=fast)))
    assert type(info.value) is not StableInvError
    assert 'converge' in str(info.value) or 'singular' in str(info.value)


def test_iteration_limit_is_a_convergence_error():
    with pytest.raises(ConvergenceError, match='did not converge in 1 iterations') as info:
        solve(rigid_start(Problem(model=AncfManipulator(elements=4), z_d=Z_D, max_iter=1)))
    assert len(info.value.history) == 2 and np.all(np.isfinite(info.value.history))


@pytest.mark.parametrize('make, name', [
    (lambda: AncfManipulator(elements=0), 'elements'),
    (lambda: AncfManipulator(elements=2.5), 'elements'),
    (lambda: AncfManipulator(elements=4, E=-1.0), 'E'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, step=0.5)), 'step'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, step=0.0)), 'step'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, step=1e-5)), 'step'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, bc='exact')), 'bc'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, pre=50.0)), 'pre'),
    # the Python API checks what the CLI and the nodes check (before: a negative tol ran
    # 5.6 s of Newton, an out-of-range selection ended in an IndexError traceback)
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, tol=-1.0)), 'tol'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, max_iter=0)), 'max_iter'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, u_max=-1.0)), 'u_max'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, level='jerk')), 'level'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D,
                           select_start=[1000])), 'select_start'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D,
                           select_end=[2, 2])), 'select_end'),
    (lambda: solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D,
                           select_end=[1.5])), 'select_end'),
])
def test_bad_parameters_name_the_parameter(make, name):
    with pytest.raises(ParameterError, match=rf'^{name} must'):
        make()


def test_a_selection_of_the_wrong_size_names_the_count_it_needs():
    """Two pinned states at T0 of the 1-element arm (9 by default) made a non-square
    discrete BVP, a ValueError that named neither select_start nor the count."""
    with pytest.raises(ParameterError, match=r'with select_start, 2 states are pinned at T0 '
                                             r'and 9 at Tf; .* need 18 in all \(9 at T0 and 9'):
        solve(Problem(model=AncfManipulator(elements=1), z_d=Z_D, select_start=[0, 1]))


@pytest.mark.parametrize('argv, code, text', [
    (['--elements', '0'], 2, 'elements must'),
    (['--elements', '1', '--step', '0.5'], 2, 'step must'),
    (['--elements', '4', '--max-iter', '1'], 4, 'did not converge'),
])
def test_cli_bad_requests_exit_non_zero(tmp_path, capsys, argv, code, text):
    out = tmp_path / 'r.npz'
    rc = cli_main(['solve', 'ancf', '--out', str(out)] + argv)
    err = capsys.readouterr().err
    assert rc == code
    assert text in err and 'Traceback' not in err
    assert not out.exists()


@pytest.mark.parametrize('arm', [{}, {'gravity': 9.81}, {'tip_mass': 3.0, 'tip_inertia': 0.05}])
def test_mechanical_zero_dynamics_equal_the_state_space_route(arm, monkeypatch):
    """Relative degree 4: the zero dynamics from M, K directly (no division by the small
    input gain) have the eigenvalues of the closed-loop state-space route."""
    from stableinv_ros.inversion import zero_dynamics as Z
    from stableinv_ros.inversion.inverse_model import InverseModel
    from stableinv_ros.models.factory import make_model
    from stableinv_ros.trajectories import RestToRest
    inv = InverseModel(make_model({'elements': 4, **arm}), RestToRest.from_degrees(0, 30, 1))
    mech = Z.zero_dynamics(inv, 0.0)
    monkeypatch.setattr(Z, 'mechanical_zero_dynamics', lambda lin: None)
    general = Z.zero_dynamics(inv, 0.0)
    a, b = np.sort_complex(mech.eigenvalues), np.sort_complex(general.eigenvalues)
    assert a.shape == b.shape == (52,)
    assert max(np.min(np.abs(b - x)) / max(1.0, abs(x)) for x in a) < 1e-9
    assert (mech.stable.sum(), mech.unstable.sum()) == (general.stable.sum(),
                                                        general.unstable.sum())
    # the eigenspace rows annihilate their own eigenvectors
    R = mech.annihilator('unstable')
    assert np.abs(R @ mech.vectors[:, mech.unstable]).max() < 1e-8 * np.abs(R).max()


def test_zero_dynamics_of_20_elements_resolved_and_40_refused_clearly():
    from stableinv_ros.errors import SingularInverseError
    from stableinv_ros.inversion.inverse_model import InverseModel
    from stableinv_ros.inversion.zero_dynamics import zero_dynamics
    from stableinv_ros.models.factory import make_model
    from stableinv_ros.trajectories import RestToRest
    from stableinv_ros.inversion.zero_dynamics import linearise, mechanical_zero_dynamics
    z_d = RestToRest.from_degrees(0, 30, 1)
    inv = InverseModel(make_model({'elements': 20}), z_d)
    zd = zero_dynamics(inv, 0.0)
    assert zd.relative_degree == 4 and zd.stable.sum() == zd.unstable.sum() == 38
    # Reference: the half-size eigenproblem of the undamped zero dynamics eta'' = S eta,
    # lambda = +-sqrt(mu(S)): 29.8645 (29.8677 with OpenBLAS's Haswell kernels on an AMD
    # EPYC, 29.892 with its Nehalem kernels). At N = 20 the rate is determined to ~1e-3
    # only (the full-size balanced eig gives 29.871 with 2 OpenBLAS threads, 29.884
    # with the 1 zero_dynamics now uses).
    A_z, _ = mechanical_zero_dynamics(linearise(inv, 0.0))
    k = A_z.shape[0] // 2
    lam = np.sqrt(np.linalg.eigvals(A_z[k:, :k]).astype(complex))
    ref = np.abs(lam.real[np.abs(lam.real) > 1e-3 * np.abs(lam)]).min()
    assert ref == pytest.approx(29.875, abs=0.04)
    assert zd.slowest_hyperbolic_rate == pytest.approx(ref, rel=2e-3)
    # the summary's slowest pair by the same classification (a fixed 1e-6 threshold
    # showed round-off centre modes as lambda_u = 0.0000)
    s = zd.summary()
    assert s['lambda_u'] == pytest.approx(ref, rel=2e-3)
    assert s['lambda_s'] == pytest.approx(-ref, rel=2e-3)
    from stableinv_ros.errors import UnresolvedZeroDynamicsError
    with pytest.raises(UnresolvedZeroDynamicsError,
                       match="not resolved in double precision.*bc='approx' with pre and post"):
        zero_dynamics(InverseModel(make_model({'elements': 40}), z_d), 0.0)
    assert issubclass(UnresolvedZeroDynamicsError, SingularInverseError)


def test_approx_bcs_with_a_given_horizon_need_no_zero_dynamics(monkeypatch, tmp_path, capsys):
    """Where the zero dynamics are not resolved (N = 40; here forced on N = 2), bc='approx'
    with pre and post given still solves, to the same u_ffw, and says the zero dynamics
    are missing; the eigenspace conditions and the automatic horizon still refuse."""
    from stableinv_ros.cli.solve import summary
    from stableinv_ros.errors import UnresolvedZeroDynamicsError
    from stableinv_ros.inversion import solve as solve_module

    problem = lambda **kw: Problem(AncfManipulator(elements=2),
                                   RestToRest.from_degrees(0, 30, 1.0), **kw)
    ref = solve(problem(bc='approx', pre=0.3, post=0.3))
    assert ref.meta['zero_dynamics']['resolved'] is True

    def unresolved(inv, z_eq):
        raise UnresolvedZeroDynamicsError('not resolved in double precision (forced)')
    monkeypatch.setattr(solve_module, 'zero_dynamics', unresolved)
    res = solve(problem(bc='approx', pre=0.3, post=0.3))
    np.testing.assert_array_equal(res.u, ref.u)
    zd = res.meta['zero_dynamics']
    assert zd['resolved'] is False and 'forced' in zd['reason']
    assert zd['n_unstable'] is None and zd['eigenvalues_real'] == []
    assert res.meta['pre'] == pytest.approx(0.3) and res.meta['post'] == pytest.approx(0.3)
    s = summary(res)
    assert s['zero_dynamics_resolved'] is False and s['lambda_u'] is None
    for kw in ({'bc': 'original', 'pre': 0.3, 'post': 0.3}, {'bc': 'approx'},
               {'bc': 'approx', 'pre': 0.3}):
        with pytest.raises(UnresolvedZeroDynamicsError, match='forced'):
            solve(problem(**kw))
    # the CLI prints the summary without the eigenvalues
    rc = cli_main(['solve', 'ancf', '--elements', '2', '--pre', '0.3', '--post', '0.3',
                   '--out', str(tmp_path / 'r.npz')])
    out = capsys.readouterr().out
    assert rc == 0 and 'zero dynamics: not resolved in double precision' in out


def test_cli_says_when_newton_stops_at_the_round_off_floor(tmp_path, capsys):
    """ANCF N = 2 asked for tol 1e-13 (xtol 1e-12): the error estimate levels off at
    4.6-5.4e-11 (measured with OpenBLAS's Haswell, Sandybridge and Nehalem kernels),
    above xtol, and the summary says u_ffw is settled only to about that. (At tol 1e-12
    the floor and xtol are too close: with the Sandybridge kernels the estimate reached
    9.1e-12 < xtol.)"""
    rc = cli_main(['solve', 'ancf', '--elements', '2', '--tol', '1e-13',
                   '--out', str(tmp_path / 'r.npz')])
    assert rc == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if 'Newton:' in ln)
    est = float(line.split('error estimate ')[1].split()[0].rstrip(';'))
    assert 1e-11 < est < 1e-8
    assert 'round-off floor' in line


# -- the coarse-mesh start of fine meshes ----------------------------------------------
def test_fine_meshes_start_from_the_coarse_mesh_solution():
    """From COARSE_FIRST_MIN elements on guess='auto' starts from the 2-element solution,
    interpolated with the shape functions: it carries the rotation of the deformed arm,
    so Newton needs one factorisation (from the rigid motion two here, three at N = 10)
    and reaches the same u_ffw, to the Newton tolerance."""
    from stableinv_ros.inversion.guesses import COARSE_ELEMENTS, COARSE_FIRST_MIN
    model = AncfManipulator(elements=COARSE_FIRST_MIN)
    auto = solve(Problem(model=model, z_d=Z_D, step=0.02))
    rigid = solve(Problem(model=model, z_d=Z_D, step=0.02, guess='rigid'))
    assert auto.meta['attempts'] == ['coarse: converged']
    assert auto.meta['continuation']['guess'] == 'coarse'
    assert auto.meta['continuation']['coarse_elements'] == COARSE_ELEMENTS == 2
    assert auto.meta['newton']['factorisations'] == 1
    assert rigid.meta['newton']['factorisations'] == 2
    rel = np.linalg.norm(auto.u - rigid.u) / np.linalg.norm(rigid.u)
    print(f'\nu_ffw from the coarse start vs from the rigid motion: {rel:.1e}')
    assert rel < 2e-9


def test_the_coarse_guess_is_solved_at_twice_the_step_and_resampled():
    """At h = 0.01 s the 2-element problem is solved at 0.02 s over a horizon that covers
    the fine one, and its not-a-knot spline gives the fine grid's points: the fine
    Newton still takes one factorisation."""
    res = solve(Problem(model=AncfManipulator(elements=8), z_d=Z_D, step=0.01))
    c = res.meta['continuation']
    assert c['guess'] == 'coarse' and abs(c['coarse_step'] - 0.02) < 1e-12
    assert res.meta['newton']['factorisations'] == 1


def test_the_quasi_static_sweep_brings_the_coarse_guess_to_the_fine_mesh(monkeypatch):
    """The interpolated 2-element solution lacks the fine mesh's own deflection; one
    quasi-static sweep under the coarse motion's loads (guesses.quasi_static, at every
    COARSE_SWEEP_STRIDE-th point) adds it: max |q0 - q*| against the converged fine
    solution falls ~20x (measured 3.1e-3 -> 1.4e-4 m at N = 8), and the strided
    correction is the full sweep's to ~1 % (measured 3.8e-5 of 3.1e-3 m)."""
    from stableinv_ros.inversion import guesses
    problem = Problem(model=AncfManipulator(elements=8), z_d=Z_D, step=0.02)
    res = solve(problem)
    inv, _, grid, _, info = prepare(problem)
    n = inv.n

    def guess_q():
        X0, note = guesses.initial_guess(problem, inv, grid, info)
        assert note['guess'] == 'coarse'
        return X0.reshape(grid.npts, inv.nx)[:, :n]
    strided = guess_q()
    monkeypatch.setattr(guesses, 'COARSE_SWEEP_STRIDE', 1)
    full = guess_q()
    monkeypatch.setattr(guesses, 'quasi_static', lambda inv, t, X, **kw: X)
    plain = guess_q()
    e_plain, e_swept = (float(np.abs(q - res.q).max()) for q in (plain, strided))
    corr = float(np.abs(full - plain).max())
    print(f'\nmax |q0 - q*|: interpolated {e_plain:.2e} m, swept {e_swept:.2e} m; strided '
          f'vs full sweep {np.abs(strided - full).max():.1e} of {corr:.1e} m')
    assert e_swept < e_plain / 10
    assert np.abs(strided - full).max() < 0.03 * corr


def test_resample_is_the_cubic_spline_with_end_values_outside():
    """spline.resample: fourth order on smooth data (error ratio ~16-21 per halving),
    exact on cubics, the end values outside the knots."""
    from stableinv_ros.inversion.spline import resample
    t = np.linspace(0.0, 1.0, 301)
    errs = []
    for k in (21, 41, 81):
        tc = np.linspace(0.0, 1.0, k)
        X = np.stack([np.sin(3 * tc), np.exp(tc)], axis=1)
        Y = resample(tc, X, t)
        errs.append(np.abs(Y - np.stack([np.sin(3 * t), np.exp(t)], axis=1)).max())
    # measured 21.5 and 20.5 (the not-a-knot ends approach 16 from above)
    assert 12 < errs[0] / errs[1] < 25 and 12 < errs[1] / errs[2] < 25
    tc = np.linspace(0.0, 1.0, 11)
    cubic = (2 * tc ** 3 - tc)[:, None]
    np.testing.assert_allclose(resample(tc, cubic, t)[:, 0], 2 * t ** 3 - t, atol=1e-13)
    out = resample(tc, cubic, np.array([-0.5, 1.5]))[:, 0]
    np.testing.assert_array_equal(out, [cubic[0, 0], cubic[-1, 0]])


def test_a_failed_coarse_start_falls_back_to_the_rigid_motion(monkeypatch):
    """Whatever stops the coarse start -- even a divergence its coarse sub-problem calls
    infeasible -- 'auto' goes on from the rigid motion."""
    from stableinv_ros.errors import DivergenceError
    from stableinv_ros.inversion import solve as solve_module
    real = solve_module.initial_guess

    def coarse_fails(problem, inv, grid, info):
        if problem.guess == 'coarse':
            raise DivergenceError('the coarse sub-problem diverges', infeasible=True)
        return real(problem, inv, grid, info)

    monkeypatch.setattr(solve_module, 'initial_guess', coarse_fails)
    res = solve(Problem(model=AncfManipulator(elements=8), z_d=Z_D, step=0.02))
    assert res.meta['attempts'] == ['coarse: the coarse sub-problem diverges',
                                    'rigid: converged']
    assert res.meta['continuation']['guess'] == 'rigid'


def test_the_actuator_limit_is_checked_on_the_fine_solution_only():
    """The coarse guess is solved without u_max: a limit between the coarse and the fine
    peak of u_ffw is decided on the fine solution."""
    model = AncfManipulator(elements=8)
    fine = solve(Problem(model=model, z_d=Z_D, step=0.02))
    coarse = solve(Problem(model=model.replace(elements=2), z_d=Z_D, step=0.02,
                           pre=fine.meta['pre'], post=fine.meta['post'], guess='rigid'))
    peak_f, peak_c = np.abs(fine.u).max(), np.abs(coarse.u).max()
    assert peak_f < peak_c - 0.01        # measured 0.877 and 0.897 rad/s
    res = solve(Problem(model=model, z_d=Z_D, step=0.02, u_max=0.5 * (peak_f + peak_c)))
    assert res.meta['attempts'] == ['coarse: converged']
    np.testing.assert_allclose(res.u, fine.u, rtol=0, atol=1e-12)


def test_a_too_fast_request_on_a_fine_mesh_says_which_attempt_said_what():
    """0 -> 30 deg in 0.05 s on N = 8: the coarse start fails in its 2-element problem
    (named so in the message), the rigid motion diverges as infeasible and ends the
    retries, with the reason for the user."""
    from stableinv_ros.errors import DivergenceError
    with pytest.raises(DivergenceError) as info:
        solve(Problem(model=AncfManipulator(elements=8),
                      z_d=RestToRest.from_degrees(0.0, 30.0, 0.05)))
    exc = info.value
    assert exc.infeasible and len(exc.attempts) == 2
    assert exc.attempts[0].startswith('coarse: the 2-element problem of the coarse guess '
                                      'failed: ')
    assert exc.attempts[1].startswith('rigid: ')
    assert 'too fast or too large for the arm' in str(exc)


# -- the quasi-static start of coarser meshes ------------------------------------------
def _rotating_frame_deflection(model, zd, sweeps):
    """(t, transverse nodal deflection (K, N + 1) of the quasi-static guess in the frame
    turning with z_d, z_d'' (K,)) on the grid of a 0.36 s horizon."""
    from stableinv_ros.inversion.guesses import quasi_static
    inv, _, grid, _, _ = prepare(Problem(model, zd, pre=0.36, post=0.36))
    X0 = inv.rigid_guess(grid.t)
    X = quasi_static(inv, grid.t, X0, sweeps)
    d = (X[:, :inv.n] - X0[:, :inv.n]).reshape(grid.t.size, model.N + 1, 6)
    z = zd(grid.t)[:, 0]
    trans = -np.sin(z)[:, None] * d[:, :, 0] + np.cos(z)[:, None] * d[:, :, 1]
    return grid.t, trans, zd(grid.t, 2)[:, 0]


def test_quasi_static_guess_is_the_inertia_loaded_euler_bernoulli_beam():
    """One sweep from the rigid motion is the static deflection under the rigid motion's
    inertia load q(x) = -rho A x z_d'' with the root pinned (hub torque free), the tip
    held on the line at z_d (the servo row) and free of moment and shear. Euler-Bernoulli:
    EI w'''' = q, w(0) = w(L) = 0, w''(L) = w'''(L) = 0 gives
    w = rho A z_d'' / EI (11 L^4 x / 120 - x^5 / 120 + L^2 x^3 / 12 - L^3 x^2 / 6).
    Measured 0.26 % (N = 8) and 2.0 % (N = 4) off at the nodes: the ANCF beam's shear and
    its mesh. The deflection scales as 1/T^2 (the quasi-static law)."""
    model = AncfManipulator(elements=8)
    L = model.length
    x = np.linspace(0.0, L, model.N + 1)
    shape = 11 * L ** 4 * x / 120 - x ** 5 / 120 + L ** 2 * x ** 3 / 12 - L ** 3 * x ** 2 / 6
    EI = model.E * model.area * model.height ** 2 / 12
    peaks = []
    for T in (2.0, 4.0):
        _, trans, zdd = _rotating_frame_deflection(model, RestToRest.from_degrees(0, 30, T), 1)
        eb = model.rho * model.area / EI * zdd[:, None] * shape[None, :]
        assert np.abs(trans - eb).max() <= 5e-3 * np.abs(eb).max()
        peaks.append(np.abs(trans).max())
    assert peaks[0] / peaks[1] == pytest.approx(4.0, rel=1e-4)


def test_coarser_meshes_start_from_the_quasi_static_guess_unless_it_deflects_too_far():
    from stableinv_ros.inversion.guesses import (QUASI_STATIC_MAX_DEFLECTION,
                                                 QUASI_STATIC_SCALE_LIMIT)
    res = solve(Problem(model=AncfManipulator(elements=6), z_d=Z_D))
    c = res.meta['continuation']
    assert res.meta['attempts'] == ['quasi-static: converged']
    assert c['guess'] == 'quasi-static' and 0.02 < c['deflection_m'] < 0.05
    assert 'scaled' not in c and c['sweeps'] == 2
    # 0 -> 30 deg in 0.3 s deflects the quasi-static arm by 0.44 m, beyond the 5 %: the
    # guess is the rigid motion plus the deflection scaled to 0.05 m (one sweep), and
    # Newton converges from it to the rigid start's solution
    fast = solve(Problem(model=AncfManipulator(elements=4),
                         z_d=RestToRest.from_degrees(0, 30, 0.3)))
    c = fast.meta['continuation']
    assert fast.meta['attempts'] == ['quasi-static: converged']
    assert 0.43 < c['deflection_m'] < 0.45 and c['sweeps'] == 1
    assert c['scaled'] == pytest.approx(QUASI_STATIC_MAX_DEFLECTION / c['deflection_m'])
    rigid = solve(Problem(model=AncfManipulator(elements=4),
                          z_d=RestToRest.from_degrees(0, 30, 0.3), guess='rigid'))
    assert np.abs(fast.u - rigid.u).max() <= 1e-9 * np.abs(rigid.u).max()
    # beyond half the length (0.25 s: 0.64 m) the guess is not used, and the skipped
    # guess is no attempt
    faster = solve(Problem(model=AncfManipulator(elements=4),
                           z_d=RestToRest.from_degrees(0, 30, 0.25)))
    assert faster.meta['attempts'] == ['rigid: converged']
    (note,) = faster.meta['guesses_not_used']
    assert 'deflects the arm by 0.64' in note
    assert f'more than {QUASI_STATIC_SCALE_LIMIT * 1.0:g} m' in note
    # the eigenspace conditions start there too (their rows come from the grid's modes,
    # no continuation from the approximated solution): N = 2 with one factorisation
    orig = solve(Problem(model=AncfManipulator(elements=2), z_d=Z_D, bc='original'))
    assert orig.meta['attempts'] == ['quasi-static: converged']
    assert orig.meta['newton']['factorisations'] == 1


def test_the_quasi_static_guess_is_solved_at_the_nodes(monkeypatch):
    """guesses.QUASI_STATIC_STRIDE = 2: the point equations at the nodes, the midpoints
    from the nodes' spline. Solved at the midpoints too (stride 1) they impose the servo
    row there, which the discretisation does not: q zig-zags and its spline derivative
    v is twice as far from the converged solution (measured N = 4: 0.84 against 0.38
    m/s), and the 2-element arm took 3 factorisations instead of 1."""
    from dataclasses import replace
    from stableinv_ros.inversion import guesses
    assert guesses.QUASI_STATIC_STRIDE == 2
    problem = Problem(model=AncfManipulator(elements=4), z_d=Z_D)
    res = solve(problem)
    inv, _, grid, _, info = prepare(problem)
    n = inv.n

    def v_error():
        X0, note = guesses.initial_guess(replace(problem, guess='quasi-static'), inv,
                                         grid, info)
        assert note['guess'] == 'quasi-static'
        return float(np.abs(X0.reshape(grid.npts, inv.nx)[:, n:2 * n] - res.v).max())
    nodes = v_error()
    monkeypatch.setattr(guesses, 'QUASI_STATIC_STRIDE', 1)
    every = v_error()
    print(f'\nquasi-static guess, max |v0 - v*|: nodes {nodes:.3f}, every point {every:.3f} m/s')
    assert nodes < 0.6 * every
    two = Problem(model=AncfManipulator(elements=2), z_d=Z_D)
    assert solve(two).meta['newton']['factorisations'] == 3
    monkeypatch.setattr(guesses, 'QUASI_STATIC_STRIDE', 2)
    assert solve(two).meta['newton']['factorisations'] == 1


def test_a_failed_quasi_static_start_falls_back_to_the_rigid_motion(monkeypatch):
    from stableinv_ros.inversion import guesses

    def fails(*args, **kwargs):
        raise ConvergenceError('quasi-static guess: singular point equations')
    monkeypatch.setattr(guesses, 'quasi_static', fails)
    res = solve(Problem(model=AncfManipulator(elements=4), z_d=Z_D))
    first, second = res.meta['attempts']
    assert first.startswith('quasi-static: quasi-static guess: singular')
    assert second == 'rigid: converged'
    assert res.meta['newton']['factorisations'] == 2


def test_zero_dynamics_are_kept_by_their_linearisation(monkeypatch):
    """``zero_dynamics`` is a function of the linearisation: a later call with the same
    arm (another model object) gets the kept result, read-only; another stiffness gets
    its own; the kept result is bitwise a fresh computation, eigenspace rows included."""
    from stableinv_ros.inversion import zero_dynamics as zdm
    monkeypatch.setattr(zdm, '_ZERO_DYNAMICS_CACHE', {})
    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    inv = lambda **kw: InverseModel(AncfManipulator(elements=3, **kw), z_d, 'position')
    first = zero_dynamics(inv(), 0.0)
    rows = first.annihilator('unstable')
    again = zero_dynamics(inv(), 0.0)
    assert again is first and again.annihilator('unstable') is rows
    assert not first.eigenvalues.flags.writeable and not rows.flags.writeable
    stiffer = zero_dynamics(inv(E=2.4e7), 0.0)
    assert stiffer is not first
    assert np.allclose(np.sort(np.abs(stiffer.eigenvalues)),       # undamped, no gravity:
                       np.sqrt(2.0) * np.sort(np.abs(first.eigenvalues)), rtol=1e-6)  # ~ sqrt(E)
    monkeypatch.setattr(zdm, '_ZERO_DYNAMICS_CACHE', {})
    fresh = zero_dynamics(inv(), 0.0)
    assert fresh is not first
    assert np.array_equal(fresh.eigenvalues, first.eigenvalues)
    assert np.array_equal(fresh.annihilator('unstable'), rows)


def test_lightly_damped_vibrations_do_not_set_the_automatic_horizon():
    """Rayleigh damping moves the undamped arm's centre modes off the imaginary axis
    (alpha_M = 0.1: Re lambda = -alpha / 2 = -0.05 1/s). Those lightly damped vibrations
    do not set the automatic horizon (it took 230 s, 46 k intervals and 8.7 GB at N = 2):
    it is the undamped one, and u_ffw on [t0, tf] is as close to a 2 s horizon's as the
    undamped arm's is."""
    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    undamped = zero_dynamics(InverseModel(AncfManipulator(elements=2), z_d, 'position'), 0.0)
    damped = zero_dynamics(InverseModel(AncfManipulator(elements=2, alpha_M=0.1), z_d,
                                        'position'), 0.0)
    assert damped.slowest_hyperbolic_rate == pytest.approx(0.05, rel=1e-6)
    assert damped.horizon_rate == pytest.approx(undamped.slowest_hyperbolic_rate, rel=5e-3)
    assert damped.summary()['n_lightly_damped'] == undamped.summary()['n_centre']
    # a genuine hyperbolic quartet as flat as that (N = 8: +-26.12 +- 3113.94i, |Re| =
    # 0.0084 |lambda|) keeps its unstable pair and still sets the horizon
    quartet = zero_dynamics(InverseModel(AncfManipulator(elements=8), z_d, 'position'), 0.0)
    assert not quartet.lightly_damped.any()
    assert quartet.horizon_rate == quartet.slowest_hyperbolic_rate == pytest.approx(26.125,
                                                                                   abs=1e-3)
    # damped, the quartet moves by -alpha / 2 with its pair and still sets it; and a
    # vibration whose |Im| happens to match an unrelated unstable eigenvalue (gravity,
    # alpha = 1: -0.5 +- 1636.91i beside 619.6 - 1636.30i) is still a vibration
    damped8 = zero_dynamics(InverseModel(AncfManipulator(elements=8, alpha_M=0.1), z_d,
                                         'position'), 0.0)
    assert damped8.horizon_rate == pytest.approx(26.125 - 0.05, abs=1e-3)
    loaded = zero_dynamics(InverseModel(AncfManipulator(elements=4, alpha_M=1.0, gravity=9.81),
                                        z_d, 'position'), 0.0)
    assert loaded.horizon_rate == pytest.approx(32.387, abs=1e-3)

    def gap(**kw):
        auto = solve(Problem(AncfManipulator(elements=2, **kw), z_d))
        long = solve(Problem(AncfManipulator(elements=2, **kw), z_d, pre=2.0, post=2.0))
        on = lambda r: r.u[(r.t >= -1e-9) & (r.t <= 1.0 + 1e-9), 0]
        return auto.meta['pre'], float(np.abs(on(auto) - on(long)).max() / np.abs(on(long)).max())

    (pre, d), (pre0, d0) = gap(alpha_M=0.1), gap()
    print(f'\npre {pre} s (undamped {pre0} s), |du_ffw| against a 2 s horizon {d:.1e} '
          f'(undamped {d0:.1e})')
    assert pre == pytest.approx(pre0) and d <= 1.5 * d0 + 1e-12


def test_an_automatic_horizon_beyond_the_pre_range_is_refused_before_any_grid(monkeypatch):
    """A genuinely slow hyperbolic zero (a very soft arm, E = 1e3 Pa: 0.27 1/s) would need
    42 s of pre-actuation: refused at once, naming pre, its range and the rate, before a
    grid is built."""
    from stableinv_ros.inversion import solve as solve_module

    def no_grid(*a, **k):
        raise AssertionError('a grid was built')

    monkeypatch.setattr(solve_module, 'Discretisation', no_grid)
    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    with pytest.raises(ParameterError, match=r'automatic pre would be 4\d\.\d+ s, above the 20 s '
                                             r'that pre allows.*0\.27\d* 1/s.*give pre and post'):
        solve(Problem(AncfManipulator(elements=2, E=1e3), z_d))
