"""The Simpson discretisation's Jacobian layout (``inversion/collocation.py``): the
boundary rows, the layout cache.

References: SuperLU's fill on the assembled matrix; a layout built afresh.
"""
import numpy as np

from stableinv_ros.inversion import collocation
from stableinv_ros.inversion import newton as newton_module
from stableinv_ros.inversion.collocation import Discretisation
from stableinv_ros.inversion.solve import Problem, prepare
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.models.two_arm import TwoArm
from stableinv_ros.trajectories import RestToRest

Z_D = RestToRest.from_degrees(0.0, 30.0, 1.0)


def test_boundary_rows_store_only_their_own_end():
    """The T0 rows hold entries on the first point only, the Tf rows on the last: stored
    zeros of the other end let SuperLU fill the whole matrix in the natural order."""
    inv, _, grid, bcs, _ = prepare(Problem(TwoArm(), Z_D, pre=0.5, post=0.5, step=0.05,
                                           bc='original'))
    disc = Discretisation(inv, grid, bcs)
    J = disc.jacobian(inv.rigid_guess(grid.t).ravel()).tocsr()
    k0, kf, nx = bcs.k0, bcs.kf, disc.nx
    st = disc.block_structure()
    for rows, cols in ((range(k0), range(nx)), (range(J.shape[0] - kf, J.shape[0]),
                                                 range(J.shape[1] - nx, J.shape[1]))):
        for r in rows:                       # time-ordered: T0 rows first, Tf rows last
            assert set(J.indices[J.indptr[r]:J.indptr[r + 1]]) <= set(cols)
    assert st.k0 == k0 and st.kf == kf
    # what the row order gives: SuperLU in the natural order fills only along the band
    D = 1.0 / newton_module._row_max(J)
    lu = newton_module._factor(newton_module._row_scaled(J.tocsc(), D))
    assert lu.L.nnz + lu.U.nnz < 12 * J.nnz


def _jacobian(problem):
    inv, _, grid, bcs, _ = prepare(problem)
    disc = Discretisation(inv, grid, bcs)
    X = inv.rigid_guess(grid.t).ravel()
    return disc, disc.jacobian(X), disc.residual(X)


def test_a_kept_layout_gives_the_jacobian_of_a_fresh_one(monkeypatch):
    """Later Discretisations of the same layout take it from the cache; the Jacobian
    (values and pattern) and the residual are those of a layout built afresh, and a
    change of step, horizon or model is a layout of its own."""
    kept = {}
    monkeypatch.setattr(collocation, '_STRUCTURE_CACHE', kept)
    cases = [Problem(TwoArm(), Z_D, pre=0.5, post=0.5, step=0.05, bc='original'),
             Problem(TwoArm(), Z_D, pre=0.4, post=0.5, step=0.05, bc='approx'),
             Problem(TwoArm(), Z_D, pre=0.5, post=0.5, step=0.04, bc='original'),
             Problem(AncfManipulator(2), Z_D, pre=0.2, post=0.2, step=0.02, bc='approx')]
    layouts = []
    for problem in cases:
        first, _, _ = _jacobian(problem)                         # lays it out, keeps it
        cached, J1, F1 = _jacobian(problem)
        assert cached._perm is first._perm                       # taken from the cache
        assert all(cached._perm is not other for other in layouts)
        layouts.append(cached._perm)
        with monkeypatch.context() as m:
            m.setattr(collocation, '_STRUCTURE_CACHE', {})
            fresh, J0, F0 = _jacobian(problem)
        assert fresh._perm is not cached._perm
        np.testing.assert_array_equal(J1.indptr, J0.indptr)
        np.testing.assert_array_equal(J1.indices, J0.indices)
        np.testing.assert_array_equal(J1.data, J0.data)
        np.testing.assert_array_equal(F1, F0)
    assert len(kept) == collocation.STRUCTURE_CACHE_SIZE


def test_a_kept_block_map_gives_the_block_jacobian_of_a_fresh_one(monkeypatch):
    """The structured path's block maps are kept like the CSC layouts: a later
    Discretisation of the same layout takes them (the same arrays), its block Jacobian
    is that of a map built afresh, and another step or mesh has a map of its own."""
    kept = {}
    monkeypatch.setattr(collocation, '_BLOCK_MAP_CACHE', kept)
    cases = [Problem(AncfManipulator(2), Z_D, pre=0.2, post=0.2, step=0.02, bc='approx'),
             Problem(AncfManipulator(2), Z_D, pre=0.2, post=0.2, step=0.025, bc='approx'),
             Problem(AncfManipulator(3), Z_D, pre=0.2, post=0.2, step=0.02, bc='original')]
    maps = []

    def blocks(problem):
        inv, _, grid, bcs, _ = prepare(problem)
        disc = Discretisation(inv, grid, bcs)
        bj = disc.block_jacobian(inv.rigid_guess(grid.t).ravel())
        return disc, bj.scaled_blocks(1.0 / bj.row_max())[0]

    for problem in cases:
        first, _ = blocks(problem)
        cached, B1 = blocks(problem)
        assert cached._block_map[1] is first._block_map[1]
        assert all(cached._block_map[1] is not other for other in maps)
        maps.append(cached._block_map[1])
        with monkeypatch.context() as m:
            m.setattr(collocation, '_BLOCK_MAP_CACHE', {})
            fresh, B0 = blocks(problem)
        assert fresh._block_map[1] is not cached._block_map[1]
        np.testing.assert_array_equal(B1, B0)
        assert not cached._block_map[1].flags.writeable
    assert len(kept) == collocation.STRUCTURE_CACHE_SIZE


def test_a_grid_makes_its_points_on_first_use_only():
    """The memory check sizes a grid from K: a grid of 1e10 intervals (160 GB of points)
    is made without its points, and a small one's points are the same as before."""
    from stableinv_ros.inversion.collocation import SimpsonGrid
    huge = SimpsonGrid(0.0, 1e6, 10 ** 10)
    assert huge.K == 10 ** 10 and huge.npts == 2 * 10 ** 10 + 1 and 't' not in vars(huge)
    g = SimpsonGrid(-0.5, 1.5, 200)
    assert g.t.size == 401 and g.t[0] == -0.5 and g.t[-1] == 1.5
    expected = -0.5 + 0.5 * g.h * np.arange(401)
    expected[-1] = 1.5
    np.testing.assert_array_equal(g.t, expected)
    assert g.t is g.t                      # made once
