"""Simpson (Hermite-Simpson, 3-stage Lobatto IIIA) discretisation of the inverse model.

Grid: K intervals of width h on [T0, Tf]; collocation points are the K + 1 nodes
and the K midpoints, numbered j = 0..2K (nodes even, midpoints odd). The
unknowns are the point vectors x_j = [q, v, w, mu] (``InverseModel``), stacked
point by point into X of length (2K + 1) nx.

Equations, in this order:
1. point equations at every point j (n + p rows each): the equations of motion
   (6) and the algebraic equations at the model's level. With the position-level
   servo constraint the algebraic rows are imposed at the nodes only and a
   midpoint's mu is the mean of its nodes (its own position-level servo row would
   let in a zig-zag mode, see README "Discretisation").
2. collocation on every interval i (4n rows), with y' = g for (y, g) = (q, v), (v, w):
       y_{i+1} - y_i - h/6 (g_i + 4 g_m + g_{i+1}) = 0          (Simpson)
       y_m - (y_i + y_{i+1})/2 - h/8 (g_i - g_{i+1}) = 0       (Hermite midpoint)
3. the boundary conditions (``boundary.BoundaryConditions``), rows at T0 then Tf.
Rows are then stored in time order (``_time_ordered_rows``) so that the Jacobian is
block-banded.

The Jacobian is assembled from its block structure: the collocation part is
constant and built once, the point blocks are scattered from dense per-point
arrays through the model's sparsity patterns, into a fixed CSC layout.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .boundary import BoundaryConditions
from .inverse_model import InverseModel
from .structured import BlockStructure


#: layouts kept across Discretisations (``_build_structure``), the newest last: the
#: solver node's later requests with the same model, grid and boundary rows skip the
#: build (ANCF N = 4: 10-19 ms of a 0.17-0.2 s solve; two-link 1 ms of 8). Layouts
#: of more than STRUCTURE_CACHE_MAX_NNZ stored entries (N >~ 15) are not kept: there
#: the build is a small part of the solve and the index arrays are 40 MB and more.
STRUCTURE_CACHE_SIZE = 2
STRUCTURE_CACHE_MAX_NNZ = 2_000_000
_STRUCTURE_CACHE: dict = {}
_STRUCTURE_FIELDS = ('_row_position', '_blocks', '_n_var', '_const_vals', '_n_const',
                     '_perm', '_indices', '_indptr')


class SimpsonGrid:
    """Uniform grid on [T0, Tf] with K intervals; ``t`` (2K + 1,) holds nodes and midpoints."""

    def __init__(self, T0: float, Tf: float, K: int):
        if K < 1:
            raise ValueError('the grid needs at least one interval')
        self.T0, self.Tf, self.K = float(T0), float(Tf), int(K)
        self.h = (self.Tf - self.T0) / self.K
        self.t = self.T0 + 0.5 * self.h * np.arange(2 * self.K + 1)
        self.t[-1] = self.Tf

    @property
    def nodes(self) -> np.ndarray:
        return self.t[0::2]

    @property
    def npts(self) -> int:
        return 2 * self.K + 1


class Discretisation:
    """Residual F(X) and sparse Jacobian dF/dX of the discrete BVP (square)."""

    def __init__(self, inv: InverseModel, grid: SimpsonGrid, bc: BoundaryConditions):
        self.inv, self.grid, self.bc = inv, grid, bc
        n, p, nx = inv.n, inv.p, inv.nx
        self.n, self.p, self.nx = n, p, nx
        self.npts = grid.npts
        self.size = self.npts * nx
        self.n_point_rows = self.npts * (n + p)
        self.n_colloc_rows = 4 * n * grid.K
        self.bc_row0 = self.n_point_rows + self.n_colloc_rows
        n_rows = self.bc_row0 + bc.k0 + bc.kf
        if n_rows != self.size:
            raise ValueError(f'the discrete BVP is not square: {n_rows} equations for '
                             f'{self.size} unknowns ({bc.k0 + bc.kf} boundary rows given, '
                             f'{self.size - self.bc_row0} needed)')
        self.position_level = inv.level == 'position'
        self._ref = inv.servo_reference(grid.t)
        self._build_structure()

    # -- residual ------------------------------------------------------------
    def residual(self, X: np.ndarray) -> np.ndarray:
        inv, n, p, h = self.inv, self.n, self.p, self.grid.h
        P = X.reshape(self.npts, self.nx)
        t = self.grid.t
        dyn = inv.dynamics(t, P)
        if self.position_level:
            alg = np.empty((self.npts, p))
            alg[0::2] = inv.algebraic(t[0::2], P[0::2], self._ref[0::2])
            mu = P[:, 3 * n:]
            alg[1::2] = mu[1::2] - 0.5 * (mu[0:-1:2] + mu[2::2])
        else:
            alg = inv.algebraic(t, P, self._ref)
        point = np.concatenate([dyn, alg], axis=1).ravel()
        q, v, w = P[:, :n], P[:, n:2 * n], P[:, 2 * n:3 * n]
        colloc = np.stack([
            self._simpson(q, v, h), self._hermite(q, v, h),
            self._simpson(v, w, h), self._hermite(v, w, h)], axis=1).ravel()
        bc = self.bc.residual(P[0], P[-1])
        F = np.empty(self.size)
        F[self._row_position] = np.concatenate([point, colloc, bc])
        return F

    @staticmethod
    def _simpson(y, g, h):
        """y_{i+1} - y_i - h/6 (g_i + 4 g_m + g_{i+1}), shape (K, n)."""
        return y[2::2] - y[0:-1:2] - h / 6.0 * (g[0:-1:2] + 4.0 * g[1::2] + g[2::2])

    @staticmethod
    def _hermite(y, g, h):
        """y_m - (y_i + y_{i+1})/2 - h/8 (g_i - g_{i+1}), shape (K, n)."""
        return y[1::2] - 0.5 * (y[0:-1:2] + y[2::2]) - h / 8.0 * (g[0:-1:2] - g[2::2])

    # -- Jacobian structure -------------------------------------------------------
    def _scatter_index(self, points, row_off, col_off, pattern):
        """Global (rows, cols) of a per-point block with boolean ``pattern``."""
        ii, jj = np.nonzero(pattern)
        rows = points[:, None] * (self.n + self.p) + row_off + ii[None, :]
        cols = points[:, None] * self.nx + col_off + jj[None, :]
        return rows.ravel(), cols.ravel(), (ii, jj)

    def _time_ordered_rows(self) -> np.ndarray:
        """Position of every equation in time order: T0 rows, then per point its point
        equations followed (after each node j > 0) by the collocation rows of the
        interval it closes, then the Tf rows. The Jacobian is then block-banded in
        its natural order, so LU without column reordering has fill only inside the
        band (README "Linear algebra")."""
        n, p, K = self.n, self.p, self.grid.K
        # per interval i: point rows of its midpoint and right node, then its collocation rows
        pt = lambda j: j[:, None] * (n + p) + np.arange(n + p)[None, :]
        mids, right = 2 * np.arange(K) + 1, 2 * np.arange(K) + 2
        colloc = self.n_point_rows + 4 * n * np.arange(K)[:, None] + np.arange(4 * n)[None, :]
        body = np.concatenate([pt(mids), pt(right), colloc], axis=1).ravel()
        order = np.concatenate([np.arange(self.bc_row0, self.bc_row0 + self.bc.k0),
                                np.arange(n + p), body,
                                np.arange(self.bc_row0 + self.bc.k0, self.size)])
        position = np.empty_like(order)
        position[order] = np.arange(order.size)
        return position

    def _build_structure(self):
        """The fixed CSC layout of the Jacobian, from ``_STRUCTURE_CACHE`` where the same
        sizes, step, level, boundary rows and model sparsity were laid out before."""
        pat = self.inv.patterns()
        key = (self.n, self.p, self.grid.K, self.grid.h, self.position_level, self.bc.k0,
               self.bc.kf, tuple((name, a.shape, a.tobytes()) for name, a in vars(pat).items()))
        hit = _STRUCTURE_CACHE.pop(key, None)
        if hit is None:
            self._lay_out(pat)
            hit = tuple(getattr(self, name) for name in _STRUCTURE_FIELDS)
            for a in hit:       # shared by every Discretisation of the layout: read-only
                if isinstance(a, np.ndarray):
                    a.flags.writeable = False
        else:
            for name, value in zip(_STRUCTURE_FIELDS, hit):
                setattr(self, name, value)
        if self._perm.size <= STRUCTURE_CACHE_MAX_NNZ:
            _STRUCTURE_CACHE[key] = hit
            while len(_STRUCTURE_CACHE) > STRUCTURE_CACHE_SIZE:
                _STRUCTURE_CACHE.pop(next(iter(_STRUCTURE_CACHE)))

    def _lay_out(self, pat):
        n, p, nx, K, h = self.n, self.p, self.nx, self.grid.K, self.grid.h
        self._row_position = self._time_ordered_rows()
        all_pts = np.arange(self.npts)
        alg_pts = all_pts[0::2] if self.position_level else all_pts
        # (name, points, row offset, column offset, pattern) of the varying blocks
        spec = [('dyn_q', all_pts, 0, 0, pat.dyn_q), ('dyn_v', all_pts, 0, n, pat.dyn_v),
                ('dyn_w', all_pts, 0, 2 * n, pat.dyn_w), ('dyn_mu', all_pts, 0, 3 * n, pat.dyn_mu),
                ('alg_q', alg_pts, n, 0, pat.alg_q), ('alg_v', alg_pts, n, n, pat.alg_v),
                ('alg_w', alg_pts, n, 2 * n, pat.alg_w)]
        self._blocks = []
        rows, cols = [], []
        for name, pts, ro, co, pattern in spec:
            r, c, ij = self._scatter_index(pts, ro, co, pattern)
            if r.size:
                self._blocks.append((name, pts, ij))
                rows.append(r)
                cols.append(c)
        self._n_var = sum(r.size for r in rows)
        # constant entries: midpoint mean rows (position level) and collocation
        crow, ccol, cval = [], [], []
        if self.position_level:
            mids = all_pts[1::2]
            base = mids * (n + p) + n
            for k in range(p):
                crow += [base + k] * 3
                ccol += [mids * nx + 3 * n + k, (mids - 1) * nx + 3 * n + k,
                         (mids + 1) * nx + 3 * n + k]
                cval += [np.ones(K), -0.5 * np.ones(K), -0.5 * np.ones(K)]
        # collocation rows of interval i: block b (Simpson q, Hermite q, Simpson v,
        # Hermite v) holds rows r0_i + b n + (0..n-1); entries (point, offset, value)
        eye = np.arange(n)[None, :]
        r0 = self.n_point_rows + 4 * n * np.arange(K)[:, None]
        jn, jm, jn1 = (2 * np.arange(K))[:, None], (2 * np.arange(K) + 1)[:, None], \
            (2 * np.arange(K) + 2)[:, None]
        for blk, (yo, go) in enumerate(((0, n), (0, n), (n, 2 * n), (n, 2 * n))):
            if blk % 2 == 0:   # Simpson
                entries = ((jn1, yo, 1.0), (jn, yo, -1.0), (jn, go, -h / 6.0),
                           (jm, go, -4.0 * h / 6.0), (jn1, go, -h / 6.0))
            else:              # Hermite midpoint
                entries = ((jm, yo, 1.0), (jn, yo, -0.5), (jn1, yo, -0.5),
                           (jn, go, -h / 8.0), (jn1, go, h / 8.0))
            for j, off, val in entries:
                crow.append((r0 + blk * n + eye).ravel())
                ccol.append((j * nx + off + eye).ravel())
                cval.append(np.full(K * n, val))
        crow = np.concatenate(crow)
        ccol = np.concatenate(ccol)
        self._const_vals = np.concatenate(cval)
        # boundary rows, separated: the k0 T0 rows dense over the first point, the kf
        # Tf rows over the last (stored zeros of the other end made SuperLU fill the
        # whole matrix in the natural order: two-link factor 2.0 -> 1.1 ms)
        k0, kf = self.bc.k0, self.bc.kf
        brow0 = np.repeat(self.bc_row0 + np.arange(k0), nx)
        browf = np.repeat(self.bc_row0 + k0 + np.arange(kf), nx)
        bcol0 = np.tile(np.arange(nx), k0)
        bcolf = np.tile(np.arange(nx), kf) + (self.npts - 1) * nx
        all_rows = self._row_position[np.concatenate(rows + [crow, brow0, browf])]
        all_cols = np.concatenate(cols + [ccol, bcol0, bcolf])
        self._n_const = crow.size
        # Fixed CSC layout: remember where each COO entry lands.
        order = sp.coo_matrix((np.arange(1, all_rows.size + 1, dtype=float),
                               (all_rows, all_cols)), shape=(self.size, self.size)).tocsc()
        if order.nnz != all_rows.size:
            raise RuntimeError('duplicate Jacobian entries in the block layout')
        self._perm = order.data.astype(np.int64) - 1
        self._indices, self._indptr = order.indices, order.indptr

    def block_structure(self) -> BlockStructure:
        """The time-ordered row layout, for the structured linear solver (``structured``).

        Checked against ``_time_ordered_rows``: a change of the row order here must
        show up as an error, not as a wrong factor.
        """
        st = BlockStructure(self.grid.K, self.n, self.p, self.bc.k0, self.bc.kf)
        n, p, K = self.n, self.p, self.grid.K
        pos = self._row_position
        i = np.arange(K)
        expect = {  # equation (untimed numbering) -> time-ordered row
            'T0 rows': (self.bc_row0 + np.arange(self.bc.k0), np.arange(self.bc.k0)),
            'node 0': (np.arange(n + p), self.bc.k0 + np.arange(n + p)),
            'midpoints': ((2 * i + 1) * (n + p), st.row0 + i * st.per),
            'right nodes': ((2 * i + 2) * (n + p), st.row0 + i * st.per + n + p),
            'collocation': (self.n_point_rows + 4 * n * i, st.row0 + i * st.per + 2 * (n + p)),
            'Tf rows': (self.bc_row0 + self.bc.k0 + np.arange(self.bc.kf),
                        self.size - self.bc.kf + np.arange(self.bc.kf))}
        for what, (eq, row) in expect.items():
            if not np.array_equal(pos[eq], row):
                raise RuntimeError(f'block_structure: the time-ordered rows moved ({what})')
        return st

    # -- Jacobian values ---------------------------------------------------------
    def jacobian(self, X: np.ndarray) -> sp.csc_matrix:
        P = X.reshape(self.npts, self.nx)
        pj = self.inv.jacobian(self.grid.t, P)
        vals = []
        for name, pts, (ii, jj) in self._blocks:
            block = getattr(pj, name)
            # one gather of the pattern entries (block[pts] first would copy the
            # whole dense (points, n, n) block: 12 MB a block at N = 10)
            sel = slice(None) if pts.size == block.shape[0] else pts[:, None]
            vals.append(block[sel, ii, jj].ravel())
        J0, Jf = self.bc.jacobian(P[0], P[-1])
        k0 = self.bc.k0
        data = np.concatenate(vals + [self._const_vals, J0[:k0].ravel(), Jf[k0:].ravel()])
        return sp.csc_matrix((data[self._perm], self._indices, self._indptr),
                             shape=(self.size, self.size))
