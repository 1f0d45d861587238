"""The structured (almost-block-diagonal) linear solver against SuperLU and dense references.

References: SuperLU in the natural order (the reference path, ``newton._factor``) on
the same row-scaled Jacobian; a manufactured solution of a random almost-block-diagonal
(ABD) matrix with growing and decaying modes, where marching (condensing onto y_0) and
Gaussian elimination without pivoting are shown to lose the solution.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from stableinv_ros.inversion import newton as newton_module
from stableinv_ros.inversion import structured
from stableinv_ros.inversion.collocation import Discretisation
from stableinv_ros.inversion.newton import newton
from stableinv_ros.errors import SingularInverseError
from stableinv_ros.inversion.solve import Problem, prepare, solve, step_weights
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.models.two_arm import TwoArm
from stableinv_ros.trajectories import RestToRest

Z_D = RestToRest.from_degrees(0.0, 30.0, 1.0)

CASES = {
    'two_arm-approx': lambda: Problem(TwoArm(), Z_D, pre=0.5, post=0.5, step=0.01, bc='approx'),
    'two_arm-original': lambda: Problem(TwoArm(), Z_D, pre=0.5, post=0.5, step=0.01,
                                        bc='original'),
    'ancf2-approx': lambda: Problem(AncfManipulator(elements=2), Z_D, pre=0.2, post=0.2,
                                    step=0.01, bc='approx'),
    'ancf2-original': lambda: Problem(AncfManipulator(elements=2), Z_D, pre=0.2, post=0.2,
                                      step=0.01, bc='original'),
    'ancf4-approx': lambda: Problem(AncfManipulator(elements=4), Z_D, pre=0.2, post=0.2,
                                    step=0.01, bc='approx'),
}


def scaled_system(problem, seed=0):
    """Discretisation, Jacobian at a perturbed rigid motion and Newton's row scale."""
    inv, _, grid, bc, _ = prepare(problem)
    disc = Discretisation(inv, grid, bc)
    rng = np.random.default_rng(seed)
    n, p = inv.n, inv.p
    scale = np.r_[np.full(n, 1e-3), np.full(n, 1e-2), np.full(n, 1e-1), np.full(p, 1e-2)]
    X = (inv.rigid_guess(grid.t) + scale * rng.normal(size=(grid.npts, inv.nx))).ravel()
    J = disc.jacobian(X)
    D = 1.0 / abs(J).max(axis=1).toarray().ravel()
    return disc, J, D


def scattered_blocks(st, J, D):
    """The block buffer ``structured.factor`` builds from diag(D) J (CSC), and max |DJ|."""
    _, total = st._layout()
    dest = st.destinations(J.indices, J.indptr)
    vals = J.data * D[J.indices]
    buf = np.zeros(max(total, int(dest.max()) + 1))
    buf[dest] = vals
    return buf, float(np.abs(vals).max())


@pytest.mark.parametrize('case', list(CASES))
def test_structured_factor_solves_like_superlu(case):
    disc, J, D = scaled_system(CASES[case]())
    A = (sp.diags(D) @ J).tocsc()
    ref = spla.splu(A, permc_spec='NATURAL')
    lu = structured.factor(J, D, disc.block_structure())
    rng = np.random.default_rng(1)
    b = rng.normal(size=(disc.size, 2))
    for trans in ('N', 'T'):
        x, x_ref = lu.solve(b, trans), ref.solve(b, trans)
        rel = np.linalg.norm(x - x_ref, axis=0) / np.linalg.norm(x_ref, axis=0)
        M = A if trans == 'N' else A.T
        back = np.linalg.norm(M @ x - b, axis=0) / (spla.norm(M, np.inf) * np.abs(x).max(0))
        print(f'\n[{case} {trans}] {disc.size} unknowns: |x - x_superlu|/|x| = '
              f'{rel.max():.1e}, backward error {back.max():.1e}, growth {lu.growth:.1f} '
              f'(condensing {lu.local_growth:.0f}), factor entries {lu.nnz}')
        assert rel.max() < 1e-10
        assert back.max() < 1e-14
    # a vector right-hand side gives the same as a column of a matrix one
    x1 = lu.solve(b[:, 0])
    assert np.linalg.norm(x1 - lu.solve(b)[:, 0]) <= 1e-10 * np.linalg.norm(x1)


def test_condensing_in_two_halves_is_the_same_factor(monkeypatch):
    """From CONDENSE_SPLIT_MIN entries on the condensing runs in two halves in two
    threads: interval by interval the same arithmetic, so the same solves bitwise."""
    disc, J, D = scaled_system(CASES['ancf4-approx']())
    st = disc.block_structure()
    b = np.random.default_rng(3).normal(size=(disc.size, 2))
    monkeypatch.setattr(structured, 'CONDENSE_SPLIT_MIN', 1)
    split = structured.factor(J, D, st)
    monkeypatch.setattr(structured, 'CONDENSE_SPLIT_MIN', 10 ** 12)
    whole = structured.factor(J, D, st)
    for trans in ('N', 'T'):
        assert np.array_equal(split.solve(b, trans), whole.solve(b, trans))
    assert split.growth == whole.growth and split.nnz == whole.nnz


def test_undetermined_midpoint_reactions_name_their_interval_in_either_half(monkeypatch):
    """A midpoint whose reactions no row determines: the condensing GEPP meets a zero
    pivot and the error names the interval, also in the second half's thread."""
    disc, J, D = scaled_system(CASES['ancf2-approx']())
    st = disc.block_structure()
    J = J.tocsc()
    off, total = st._layout()
    monkeypatch.setattr(structured, 'CONDENSE_SPLIT_MIN', 1)
    for k in (3, st.K - 5):                      # one interval in each half
        buf, _ = scattered_blocks(st, J, D)
        mid = buf[off['mid']:off['mid'] + st.K * (st.n + st.p) * st.nx].reshape(
            st.K, st.n + st.p, st.nx)
        mid[k, :, 3 * st.n:] = 0.0               # the reactions' columns of its rows
        with pytest.raises(SingularInverseError, match=f'midpoint of interval {k} '):
            structured.StructuredLU(st, buf[:total])


def spy_on_the_block_buffer(monkeypatch, buffer_of):
    """List that gets, at every staircase, whether the block buffer of the factor being
    built is still alive; ``buffer_of(buf)`` is the array to watch of the ``buf``
    argument of StructuredLU."""
    import weakref
    refs, alive = [], []
    init, stair = structured.StructuredLU.__init__, structured.Staircase.__init__

    def spy_init(self, st_, buf, amax=1.0):
        refs.append(weakref.ref(buffer_of(buf)))
        init(self, st_, buf, amax)

    def spy_stair(self, *a, **k):
        alive.append(refs[-1]() is not None)
        stair(self, *a, **k)

    monkeypatch.setattr(structured.StructuredLU, '__init__', spy_init)
    monkeypatch.setattr(structured.Staircase, '__init__', spy_stair)
    return alive


def test_the_block_buffer_is_freed_before_the_staircase(monkeypatch):
    """``factor`` hands the scattered Jacobian blocks to the factor, which drops them
    once the midpoints are condensed: the staircase's factor then reuses their pages
    (ANCF N = 10: peak RSS 463 -> 423 MiB, N = 20: 1400 -> 1284 MiB). The solves are
    those of a factor whose caller keeps the buffer alive."""
    disc, J, D = scaled_system(CASES['ancf4-approx']())
    st = disc.block_structure()
    J = J.tocsc()
    alive = spy_on_the_block_buffer(
        monkeypatch, lambda buf: buf[0].base if isinstance(buf, list) else buf.base)
    lu = structured.factor(J, D, st)
    assert alive == [False]
    # the same factor from a buffer the caller keeps (a plain array, not handed over)
    _, total = st._layout()
    buf, amax = scattered_blocks(st, J, D)
    kept = structured.StructuredLU(st, buf[:total], amax)
    assert alive == [False, True]
    b = np.random.default_rng(4).normal(size=(disc.size, 2))
    for trans in ('N', 'T'):
        assert np.array_equal(lu.solve(b, trans), kept.solve(b, trans))


#: u_ffw agreement of the two solvers. While the eigenspace ('original') rows on the
#: ANCF arm came from the continuous zero dynamics the row-scaled Jacobian had a
#: condition estimate ~9e15, its solution was determined only to ~1e-8 and this case
#: needed 1e-7 and one iteration of slack; with the grid's own rows
#: (discrete_dichotomy) it needs neither.
U_TOL: dict = {}
#: N = 4 by default: the error estimate after the 6th step is 0.7-1.3e-9 against xtol =
#: 1e-9, so round-off decides between 6 and 7 steps, for either solver (AMD EPYC with
#: OpenBLAS's Haswell kernels: structured 7, SuperLU 6)
ITERATION_SLACK: dict = {'ancf4-default': 1}


@pytest.mark.parametrize('case', ['two_arm-approx', 'two_arm-original', 'ancf2-approx',
                                  'ancf2-original', 'ancf4-default'])
def test_full_solve_same_as_superlu(case, monkeypatch):
    make = CASES.get(case) or (lambda: Problem(AncfManipulator(elements=4), Z_D))
    cond = case.startswith('two_arm')
    problem = make()
    problem.estimate_condition = cond
    monkeypatch.setattr(newton_module, 'DEFAULT_LINEAR_SOLVER', 'structured')
    res = solve(problem)
    monkeypatch.setattr(newton_module, 'DEFAULT_LINEAR_SOLVER', 'superlu')
    ref = solve(problem)
    m, mr = res.meta['newton'], ref.meta['newton']
    rel = np.linalg.norm(res.u - ref.u) / np.linalg.norm(ref.u)
    print(f"\n[{case}] u_ffw relative difference {rel:.1e}; iterations {m['iterations']} / "
          f"{mr['iterations']}, factorisations {m['factorisations']} / {mr['factorisations']}; "
          f"factor time {m['factor_time_s']:.3f} / {mr['factor_time_s']:.3f} s")
    assert m['linear_solver'] == 'structured' and mr['linear_solver'] == 'superlu'
    assert abs(m['iterations'] - mr['iterations']) <= ITERATION_SLACK.get(case, 0)
    assert m['factorisations'] == mr['factorisations']
    assert m['reason'] == mr['reason'] == 'converged'
    assert rel < U_TOL.get(case, 1e-9)
    np.testing.assert_allclose(res.q, ref.q, rtol=0,
                               atol=U_TOL.get(case, 1e-9) * np.abs(ref.q).max())
    if cond:   # the 1-norm estimate through the structured transpose solve
        ratio = res.meta['condition_estimate'] / ref.meta['condition_estimate']
        assert 0.5 < ratio < 2.0


@pytest.mark.parametrize('case', sorted(CASES))
def test_tiled_block_destinations_are_the_entry_by_entry_map(case, monkeypatch):
    """``BlockStructure.destinations`` tiles the map of one interior interval where the
    pattern repeats: it must be the entry-by-entry map exactly, and give way to it where
    an entry breaks the repetition (an extra entry in an interior interval, in or out
    of the layout)."""
    disc, J, _ = scaled_system(CASES[case]())
    st = disc.block_structure()

    def both(A):
        A = A.tocsc()
        st._cache = None
        structured._DEST_CACHE.clear()
        tiled = st.destinations(A.indices, A.indptr).copy()
        out_t = st._outside
        calls = []
        monkeypatch.setattr(structured.BlockStructure, '_periodic_destinations',
                            lambda self, *a: calls.append(1))
        st._cache = None
        structured._DEST_CACHE.clear()
        full = st.destinations(A.indices, A.indptr).copy()
        monkeypatch.undo()
        assert calls                          # the full map really ran
        np.testing.assert_array_equal(tiled, full)
        for a, b in zip(out_t, st._outside):
            np.testing.assert_array_equal(a, b)
        return tiled
    dest = both(J)
    assert st._periodic_destinations(J.indices, J.indptr, st._tables()) is not None
    assert np.unique(dest).size == dest.size
    # one entry more on a row of interval K // 2: within the layout (a zero of its
    # midpoint's point block) and outside it (a column two intervals on)
    mid = (2 * (st.K // 2) + 1) * st.nx
    row = st.row0 + (st.K // 2) * st.per
    tried = 0
    for col in (mid + st.nx - 1, mid + 4 * st.nx):
        if J[row, col] != 0.0:
            continue
        tried += 1
        extra = sp.csc_matrix(([1.0], ([row], [col])), shape=J.shape)
        A = (J + extra).tocsc()
        assert st._periodic_destinations(A.indices, A.indptr, st._tables()) is None
        both(A)
    assert tried >= 1


def test_jacobian_outside_the_layout_falls_back_to_superlu():
    problem = CASES['two_arm-approx']()
    inv, _, grid, bc, _ = prepare(problem)
    disc = Discretisation(inv, grid, bc)
    extra = sp.csc_matrix(([1e-30], ([0], [disc.size - 1])), shape=(disc.size, disc.size))
    X0 = inv.rigid_guess(grid.t).ravel()
    X, rep, lu, _ = newton(disc.residual, lambda X: (disc.jacobian(X) + extra).tocsc(), X0,
                           weights=step_weights(inv, grid), structure=disc.block_structure(),
                           linear_solver='structured')
    assert rep.linear_solver.startswith('superlu (fallback: ')
    assert 'outside the block layout' in rep.linear_solver
    X_ref, rep_ref, _, _ = newton(disc.residual, disc.jacobian, X0,
                                  weights=step_weights(inv, grid),
                                  structure=disc.block_structure(), linear_solver='structured')
    assert rep_ref.linear_solver == 'structured'
    assert rep.iterations == rep_ref.iterations
    np.testing.assert_allclose(X, X_ref, rtol=0, atol=1e-9 * np.abs(X_ref).max())
    with pytest.raises(ValueError, match='linear_solver'):
        newton(disc.residual, disc.jacobian, X0, linear_solver='structured')


@pytest.mark.parametrize('case', list(CASES))
def test_block_jacobian_is_the_sparse_jacobian_entry_by_entry(case):
    """``Discretisation.block_jacobian`` places the stored entries of ``jacobian`` in the
    blocks from the block structure alone (no CSC layout): its row maxima, its
    row-scaled block buffer and that buffer's largest entry are bitwise those of the
    CSC route (``newton._row_max``, ``BlockStructure.destinations``), its column sums
    those of abs(diag(D) J)."""
    disc, J, D = scaled_system(CASES[case]())
    problem = CASES[case]()
    inv, _, grid, _, _ = prepare(problem)
    rng = np.random.default_rng(0)        # the X of scaled_system
    n, p = inv.n, inv.p
    scale = np.r_[np.full(n, 1e-3), np.full(n, 1e-2), np.full(n, 1e-1), np.full(p, 1e-2)]
    X = (inv.rigid_guess(grid.t) + scale * rng.normal(size=(grid.npts, inv.nx))).ravel()
    fresh = Discretisation(inv, grid, disc.bc)
    st = fresh.block_structure()
    bj = fresh.block_jacobian(X)
    assert not fresh._laid_out                     # no CSC layout was built
    assert bj.vals.size + (st.k0 + st.kf) * st.nx == J.nnz
    assert np.array_equal(bj.row_max(), newton_module._row_max(J))
    buf, amax = bj.scaled_blocks(D)
    ref, amax_ref = scattered_blocks(st, J, D)
    _, total = st._layout()
    assert np.array_equal(buf, ref[:total]) and amax == amax_ref
    sums = st.column_abs_sums(buf)
    sums_ref = np.asarray(abs(sp.diags(D) @ J).sum(axis=0)).ravel()
    assert np.abs(sums - sums_ref).max() <= 1e-14 * sums_ref.max()


def test_a_solve_factors_the_block_jacobian_and_never_lays_out_the_csc(monkeypatch):
    """The default structured path: no CSC layout, and u_ffw bitwise that of the same
    solve through the sparse Jacobian (block_jacobian switched off)."""
    problem = CASES['ancf4-approx']()
    built = []
    lay_out = Discretisation._build_structure
    monkeypatch.setattr(Discretisation, '_build_structure',
                        lambda self: (built.append(self.grid.K), lay_out(self))[1])
    res = solve(problem)
    assert res.meta['newton']['linear_solver'] == 'structured' and built == []
    monkeypatch.setattr(Discretisation, 'block_jacobian', None)
    ref = solve(CASES['ancf4-approx']())
    assert built                                   # the sparse route lays it out
    assert np.array_equal(res.u, ref.u)
    assert res.meta['newton']['residual'] == ref.meta['newton']['residual']


def test_newton_hands_the_block_buffer_over_to_the_factor(monkeypatch):
    """In the block path Newton keeps no reference to the scaled blocks: the factor
    frees them once the midpoints are condensed, before the staircase (as
    ``factor`` does for the scattered CSC blocks)."""
    problem = CASES['ancf2-approx']()
    inv, _, grid, bc, _ = prepare(problem)
    disc = Discretisation(inv, grid, bc)
    alive = spy_on_the_block_buffer(monkeypatch, lambda buf: buf[0])
    newton(disc.residual, disc.jacobian, inv.rigid_guess(grid.t).ravel(),
           weights=step_weights(inv, grid), structure=disc.block_structure(),
           block_jacobian=disc.block_jacobian)
    assert alive and not any(alive)


def test_growth_above_the_limit_falls_back_from_the_block_jacobian_to_superlu(monkeypatch):
    """A refused structured factor (growth above GROWTH_LIMIT) in the block path: Newton
    forms the sparse Jacobian at the same iterate and goes on with SuperLU."""
    problem = CASES['ancf2-approx']()
    inv, _, grid, bc, _ = prepare(problem)
    disc = Discretisation(inv, grid, bc)
    X0 = inv.rigid_guess(grid.t).ravel()
    args = dict(weights=step_weights(inv, grid), structure=disc.block_structure())
    monkeypatch.setattr(structured, 'GROWTH_LIMIT', 1e-3)
    X, rep, lu, _ = newton(disc.residual, disc.jacobian, X0, block_jacobian=disc.block_jacobian,
                           **args)
    assert rep.linear_solver.startswith('superlu (fallback: growth factor')
    assert not isinstance(lu, structured.StructuredLU)
    X_ref, rep_ref, _, _ = newton(disc.residual, disc.jacobian, X0, linear_solver='superlu',
                                  **args)
    assert rep.iterations == rep_ref.iterations
    np.testing.assert_allclose(X, X_ref, rtol=0, atol=1e-9 * np.abs(X_ref).max())


# -- a random ABD matrix with a dichotomy ----------------------------------------------
def dichotomic_abd(K=40, d=3, h=0.1, lam=25.0, seed=3):
    """Trapezoidal rule for y' = A(t) y with d growing and d decaying modes (|lam| h = 2.5-3.75,
    each growing mode amplified 3-9x per step), boundary rows that pin y_0 and y_K in
    coordinates other than the first (so the natural first pivot is ~0)."""
    rng = np.random.default_rng(seed)
    m = 2 * d
    Q, _ = np.linalg.qr(rng.normal(size=(m, m)))
    rates = lam * np.r_[1.0 + 0.5 * rng.random(d), -(1.0 + 0.5 * rng.random(d))]
    cond = np.empty((K, m, 2 * m))
    for s in range(K):
        Qs, _ = np.linalg.qr(Q + 0.05 * rng.normal(size=(m, m)))
        A = Qs @ np.diag(rates) @ Qs.T
        cond[s, :, :m] = -(np.eye(m) + 0.5 * h * A)
        cond[s, :, m:] = np.eye(m) - 0.5 * h * A
    top = rng.normal(size=(d, m))
    bot = rng.normal(size=(d, m))
    top[:, 0] = 1e-13 * rng.normal(size=d)
    local = np.zeros((K + 1, 0, m))
    # dense matrix in the same row order
    N = (K + 1) * m
    Adense = np.zeros((N, N))
    Adense[:d, :m] = top
    for s in range(K):
        Adense[d + s * m:d + (s + 1) * m, s * m:(s + 2) * m] = cond[s]
    Adense[N - d:, N - m:] = bot
    return top, local, cond, bot, Adense


def lu_without_pivoting_solve(A, b):
    A, b = A.copy(), b.copy()
    n = A.shape[0]
    for j in range(n - 1):
        l = A[j + 1:, j] / A[j, j]
        A[j + 1:, j:] -= np.outer(l, A[j, j:])
        b[j + 1:] -= l * b[j]
    x = np.zeros(n)
    for j in range(n - 1, -1, -1):
        x[j] = (b[j] - A[j, j + 1:] @ x[j + 1:]) / A[j, j]
    return x


def marching_solve(top, cond, bot, b, K, m, d):
    """Condensing onto y_0 (single shooting): y_{s+1} = -B_s^-1 (A_s y_s - c_s)."""
    Phi, c = np.eye(m), np.zeros(m)       # y_s = Phi y_0 + c
    for s in range(K):
        A, B = cond[s, :, :m], cond[s, :, m:]
        rhs = b[d + s * m:d + (s + 1) * m]
        Phi, c = -np.linalg.solve(B, A @ Phi), np.linalg.solve(B, rhs - A @ c)
    M = np.vstack([top, bot @ Phi])
    y0 = np.linalg.solve(M, np.r_[b[:d], b[-d:] - bot @ c])
    ys = [y0]
    for s in range(K):
        A, B = cond[s, :, :m], cond[s, :, m:]
        ys.append(np.linalg.solve(B, b[d + s * m:d + (s + 1) * m] - A @ ys[-1]))
    return np.concatenate(ys)


def dichotomic_system(seed, K=40, d=3):
    """``dichotomic_abd`` with a known solution: (parts..., dense A, x_true, b, rng)."""
    top, local, cond, bot, Adense = dichotomic_abd(K=K, d=d)
    rng = np.random.default_rng(seed)
    x_true = rng.normal(size=Adense.shape[0])
    return top, local, cond, bot, Adense, x_true, Adense @ x_true, rng


def test_staircase_is_stable_where_unpivoted_elimination_is_not():
    K, d = 40, 3
    m = 2 * d
    top, local, cond, bot, Adense, x_true, b, rng = dichotomic_system(5, K, d)
    abd = structured.Staircase(top, local, cond, bot)
    rhs_cond = b[d:d + K * m].reshape(K, m, 1)
    Y = abd.solve(b[:d, None], np.zeros((K + 1, 0, 1)), rhs_cond, b[-d:, None])
    err = lambda x: np.linalg.norm(x - x_true) / np.linalg.norm(x_true)
    e_ours = err(Y.ravel())
    e_dense = err(np.linalg.solve(Adense, b))
    with np.errstate(all='ignore'):
        e_nopiv = err(lu_without_pivoting_solve(Adense, b))
        e_march = err(marching_solve(top, cond, bot, b, K, m, d))
    growth = abd.umax / abd.amax
    print(f'\nABD K={K}, m={m}: cond {np.linalg.cond(Adense):.1e}; relative error: staircase '
          f'{e_ours:.1e} (growth {growth:.1f}), dense GEPP {e_dense:.1e}, no pivoting '
          f'{e_nopiv:.1e}, marching {e_march:.1e}')
    assert e_ours < 1e-12 and e_ours < 100 * max(e_dense, 1e-16)
    assert growth < 100
    assert not e_nopiv < 1e-6           # lost (or NaN)
    assert not e_march < 1e-3           # the growing modes amplify round-off >= 3^K
    # the transpose solve against the dense transpose
    c = rng.normal(size=Adense.shape[0])
    ta, la, ca, ba = abd.solve_t(c.reshape(K + 1, m, 1))
    z = np.concatenate([ta.ravel(), ca.ravel(), ba.ravel()])
    np.testing.assert_allclose(z, np.linalg.solve(Adense.T, c), rtol=1e-10,
                               atol=1e-12 * np.abs(z).max())


@pytest.mark.parametrize('split', [None, 0, 7, 20, 40])
def test_two_sided_staircase_is_gepp_from_both_ends(split):
    """The sweeps from T0 and from Tf meet at node ``split`` (None: K // 2, in two
    threads; 40 = K: one sweep): each is GEPP in its column order, so all give the
    dense solution, and its transpose, to round-off on the dichotomic ABD matrix."""
    K, d = 40, 3
    m = 2 * d
    top, local, cond, bot, Adense, x_true, b, rng = dichotomic_system(8, K, d)
    abd = structured.Staircase(top, local, cond, bot, split=split)
    assert abd.split == (K // 2 if split is None else split)
    Y = abd.solve(b[:d, None], np.zeros((K + 1, 0, 1)), b[d:d + K * m].reshape(K, m, 1),
                  b[-d:, None])
    err = np.linalg.norm(Y.ravel() - x_true) / np.linalg.norm(x_true)
    assert err < 1e-12 and abd.umax / abd.amax < 100
    c = rng.normal(size=Adense.shape[0])
    ta, _, ca, ba = abd.solve_t(c.reshape(K + 1, m, 1))
    z = np.concatenate([ta.ravel(), ca.ravel(), ba.ravel()])
    np.testing.assert_allclose(z, np.linalg.solve(Adense.T, c), rtol=1e-10,
                               atol=1e-12 * np.abs(z).max())


@pytest.mark.parametrize('split', [None, 40])
def test_sparse_coupling_rows_are_the_dense_ones(split):
    """Coupling rows given by their few entries (``diag``, as the factor passes the
    Simpson-q rows: 3 coefficients a side) give the factor of the same rows stored
    densely, bitwise, and the solution of the dense matrix."""
    K, d = 40, 3
    m = 2 * d
    top, local, cond, bot, _ = dichotomic_abd(K=K, d=d)
    r2, cols = 2, np.array([[0, 3], [1, 5]])
    vals = np.random.default_rng(11).uniform(0.5, 1.5, size=(K, r2, 2, 2))
    dense = cond.copy()
    dense[:, m - r2:] = 0.0
    for i in range(K):
        for a in range(r2):
            for side in (0, 1):
                dense[i, m - r2 + a, side * m + cols[a]] = vals[i, a, side]
    ref = structured.Staircase(top, local, dense, bot, split=split)
    abd = structured.Staircase(top, local, cond[:, :m - r2], bot, split=split,
                               diag=(vals, cols))
    assert np.array_equal(structured._dense_coupling(cond[:, :m - r2], (vals, cols)), dense)
    rng = np.random.default_rng(12)
    rhs = (rng.normal(size=(d, 2)), np.zeros((K + 1, 0, 2)), rng.normal(size=(K, m, 2)),
           rng.normal(size=(d, 2)))
    Y = abd.solve(*rhs)
    assert np.array_equal(Y, ref.solve(*rhs))
    Ya = rng.normal(size=(K + 1, m, 2))
    for a, b in zip(abd.solve_t(Ya), ref.solve_t(Ya)):
        assert np.array_equal(a, b)
    assert abd.umax == ref.umax and abd.nnz == ref.nnz
    # and it is the solution of the dense matrix (rows: top, then per interval, then bot)
    A = np.zeros(((K + 1) * m, (K + 1) * m))
    A[:d, :m] = top
    for i in range(K):
        A[d + i * m:d + (i + 1) * m, i * m:(i + 2) * m] = dense[i]
    A[-d:, -m:] = bot
    b = np.concatenate([rhs[0], rhs[2].reshape(K * m, 2), rhs[3]])
    np.testing.assert_allclose(Y.reshape(-1, 2), np.linalg.solve(A, b), rtol=1e-9,
                               atol=1e-11 * np.abs(Y).max())
    with pytest.raises(structured.StructureError, match='sparse coupling rows'):
        structured.Staircase(top, local, cond[:, :m - r2], bot, diag=(vals, cols + m))


def test_a_zero_pivot_in_the_backward_sweep_names_its_node():
    K, d = 40, 3
    top, local, cond, bot, _ = dichotomic_abd(K=K, d=d)
    cond = cond.copy()
    cond[30] = 0.0            # interval 30 decouples: y_31 ... y_K lose their rows
    with pytest.raises(SingularInverseError, match=r'node 3[01] of 40'):
        structured.Staircase(top, local, cond, bot)


def test_alternate_column_row_elimination_matches_dense():
    """ReducedStaircase (column pivoting on the point rows, then row pivoting) and
    Staircase on an ABD matrix with local rows and a dichotomy, against dense GEPP."""
    rng = np.random.default_rng(11)
    K, d, l, h, lam = 30, 2, 2, 0.1, 25.0
    ns = 2 * d                       # state dimension, coupling rows r = ns
    m = ns + l
    Q, _ = np.linalg.qr(rng.normal(size=(ns, ns)))
    A = Q @ np.diag(lam * np.r_[np.ones(d), -np.ones(d)] * (1 + 0.3 * rng.random(ns))) @ Q.T
    local = np.concatenate([rng.normal(size=(K + 1, l, ns)),
                            np.eye(l) + 0.3 * rng.normal(size=(K + 1, l, l))], axis=2)
    local[:, :, 0] *= 1e-12          # the natural first pivot of a point row is ~0
    cond = np.zeros((K, ns, 2 * m))
    cond[:, :, :ns] = -(np.eye(ns) + 0.5 * h * A)
    cond[:, :, m:m + ns] = np.eye(ns) - 0.5 * h * A
    cond[:, :, ns:m] = rng.normal(size=(K, ns, l))
    cond[:, :, m + ns:] = rng.normal(size=(K, ns, l))
    top, bot = rng.normal(size=(d, m)), rng.normal(size=(d, m))
    N = (K + 1) * m
    Ad = np.zeros((N, N))
    r0 = 0
    Ad[r0:r0 + d, :m] = top
    r0 += d
    for s in range(K + 1):
        Ad[r0:r0 + l, s * m:(s + 1) * m] = local[s]
        r0 += l
        if s < K:
            Ad[r0:r0 + ns, s * m:(s + 2) * m] = cond[s]
            r0 += ns
    Ad[r0:, K * m:] = bot
    x_true = rng.normal(size=N)
    b = Ad @ x_true
    # split b into the row groups
    bt, bl, bc, r0 = b[:d, None], np.empty((K + 1, l, 1)), np.empty((K, ns, 1)), d
    for s in range(K + 1):
        bl[s, :, 0] = b[r0:r0 + l]
        r0 += l
        if s < K:
            bc[s, :, 0] = b[r0:r0 + ns]
            r0 += ns
    bb = b[r0:, None]
    c = rng.normal(size=N)
    z_ref = np.linalg.solve(Ad.T, c)
    for cls in (structured.Staircase, structured.ReducedStaircase):
        abd = cls(top, local, cond, bot)
        x = abd.solve(bt, bl, bc, bb).ravel()
        err = np.linalg.norm(x - x_true) / np.linalg.norm(x_true)
        ta, la, ca, ba = abd.solve_t(c.reshape(K + 1, m, 1))
        z = [ta.ravel()]
        for s in range(K + 1):
            z.append(la[s].ravel())
            if s < K:
                z.append(ca[s].ravel())
        z = np.concatenate(z + [ba.ravel()])
        errt = np.linalg.norm(z - z_ref) / np.linalg.norm(z_ref)
        print(f'\n{cls.__name__}: error {err:.1e}, transpose {errt:.1e}, growth '
              f'{abd.umax / abd.amax:.1f}')
        assert err < 1e-12 and errt < 1e-12


def test_alternate_elimination_in_the_structured_factor(monkeypatch):
    monkeypatch.setattr(structured, 'ELIMINATION', 'alternate')
    disc, J, D = scaled_system(CASES['ancf2-original']())
    A = (sp.diags(D) @ J).tocsc()
    lu = structured.factor(J, D, disc.block_structure())
    assert isinstance(lu.abd, structured.ReducedStaircase)
    b = np.random.default_rng(2).normal(size=disc.size)
    for trans in ('N', 'T'):
        x, x_ref = lu.solve(b, trans), spla.splu(A, permc_spec='NATURAL').solve(b, trans)
        assert np.linalg.norm(x - x_ref) < 1e-10 * np.linalg.norm(x_ref)


def test_condition_estimate_is_a_close_lower_bound_of_the_exact_condition_number():
    """meta['condition_estimate'] against the 1-norm condition number of the row-scaled
    Jacobian from its dense inverse (two-link arm, 2807 unknowns)."""
    from stableinv_ros.inversion.solve import condition_estimate
    problem = CASES['two_arm-original']()
    inv, _, grid, bc, _ = prepare(problem)
    disc = Discretisation(inv, grid, bc)
    res = solve(problem)
    X = np.concatenate([res.q, res.v, res.extras['w'], res.extras['lam'],
                        res.extras['effort']], axis=1).ravel()
    J = disc.jacobian(X)
    D = 1.0 / abs(J).max(axis=1).toarray().ravel()
    A = (sp.diags(D) @ J).toarray()
    exact = np.abs(A).sum(axis=0).max() * np.abs(np.linalg.inv(A)).sum(axis=0).max()
    est = condition_estimate(spla.splu(sp.csc_matrix(A), permc_spec='NATURAL'), D, disc, X)
    print(f"\ncondition estimate {est:.3e}, exact {exact:.3e}")
    assert exact / 3.0 <= est <= exact * (1.0 + 1e-8)
