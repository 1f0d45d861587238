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
constant and built once, the point blocks are gathered from dense per-point
arrays through the model's sparsity patterns. For SuperLU they go into a fixed CSC
layout (``jacobian``, built on its first call); for the structured solver straight
into its blocks (``block_jacobian``: each entry's place follows from the block
structure, no sparse layout or sort).
"""
from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp

from .boundary import BoundaryConditions
from .inverse_model import InverseModel
from .kept import keep_newest
from .structured import BlockStructure


#: CSC layouts kept across Discretisations (``_build_structure``), the newest last: the
#: solver node's later requests with the same model, grid and boundary rows skip the
#: build (two-link 1 ms of 8; the ANCF arm's structured path builds none). Layouts
#: of more than STRUCTURE_CACHE_MAX_NNZ stored entries (N >~ 15) are not kept: there
#: the build is a small part of the solve and the index arrays are 40 MB and more.
STRUCTURE_CACHE_SIZE = 2
STRUCTURE_CACHE_MAX_NNZ = 2_000_000
_STRUCTURE_CACHE: dict = {}
_STRUCTURE_FIELDS = ('_n_var', '_const_vals', '_n_const', '_perm', '_indices', '_indptr')
#: the block maps of the structured path (``Discretisation._block_entries``), kept alike:
#: a later solve of the same layout skips their build (N = 10: 5 ms)
_BLOCK_MAP_CACHE: dict = {}


def _keep(cache: dict, key, arrays: tuple, entries: int) -> None:
    """Keep ``arrays`` (made read-only: shared by every Discretisation of the layout)
    under ``key`` as the newest of STRUCTURE_CACHE_SIZE, if of at most
    STRUCTURE_CACHE_MAX_NNZ entries."""
    for a in arrays:
        if isinstance(a, np.ndarray):
            a.flags.writeable = False
    if entries <= STRUCTURE_CACHE_MAX_NNZ:
        keep_newest(cache, key, arrays, STRUCTURE_CACHE_SIZE)


def collocation_entries(h: float, n: int):
    """The constant entries of the 4n collocation rows of an interval (eqs. of step 2
    of the module docstring): (block, point, section, value) with block 0..3 = Simpson
    q, Hermite q, Simpson v, Hermite v (rows block * n + k), point 'left', 'mid' or
    'right' and section 0..2 = q, v, w (column section * n + k of that point's x)."""
    out = []
    for blk, (ys, gs) in enumerate(((0, 1), (0, 1), (1, 2), (1, 2))):
        if blk % 2 == 0:   # Simpson
            out += [(blk, 'right', ys, 1.0), (blk, 'left', ys, -1.0),
                    (blk, 'left', gs, -h / 6.0), (blk, 'mid', gs, -4.0 * h / 6.0),
                    (blk, 'right', gs, -h / 6.0)]
        else:              # Hermite midpoint
            out += [(blk, 'mid', ys, 1.0), (blk, 'left', ys, -0.5), (blk, 'right', ys, -0.5),
                    (blk, 'left', gs, -h / 8.0), (blk, 'right', gs, h / 8.0)]
    return out


class SimpsonGrid:
    """Uniform grid on [T0, Tf] with K intervals; ``t`` (2K + 1,) holds nodes and midpoints."""

    def __init__(self, T0: float, Tf: float, K: int):
        if K < 1:
            raise ValueError('the grid needs at least one interval')
        self.T0, self.Tf, self.K = float(T0), float(Tf), int(K)
        self.h = (self.Tf - self.T0) / self.K

    @functools.cached_property
    def t(self) -> np.ndarray:
        """(2K + 1,) nodes and midpoints, made on first use: the memory check sizes a
        grid from K alone (a 99e6-interval request spent 5 s building t to be refused)."""
        t = self.T0 + 0.5 * self.h * np.arange(2 * self.K + 1)
        t[-1] = self.Tf
        return t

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
        self._patterns = inv.patterns()
        self._row_position = self._time_ordered_rows()
        # the CSC layout is built on the first ``jacobian`` call: the structured solver
        # takes ``block_jacobian`` and never needs it (ANCF N = 10: 35 ms a fresh layout)
        self._laid_out = False
        self._structure = None
        self._block_map = None
        self._point_blocks = self._point_block_list()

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

    def _layout_key(self):
        """What a layout depends on: sizes, step, level, boundary rows, model sparsity."""
        return (self.n, self.p, self.grid.K, self.grid.h, self.position_level, self.bc.k0,
                self.bc.kf, tuple((name, a.shape, a.tobytes())
                                  for name, a in vars(self._patterns).items()))

    def _build_structure(self):
        """The fixed CSC layout of the Jacobian, from ``_STRUCTURE_CACHE`` where the same
        sizes, step, level, boundary rows and model sparsity were laid out before."""
        self._laid_out = True
        key = self._layout_key()
        hit = _STRUCTURE_CACHE.pop(key, None)
        if hit is None:
            self._lay_out()
            hit = tuple(getattr(self, name) for name in _STRUCTURE_FIELDS)
        else:
            for name, value in zip(_STRUCTURE_FIELDS, hit):
                setattr(self, name, value)
        _keep(_STRUCTURE_CACHE, key, hit, self._perm.size)

    def _point_block_list(self):
        """(name, points, (ii, jj) pattern entries, row offset, column offset) of the
        per-point blocks with stored entries: the point equations (dyn rows 0..n-1, alg
        rows n..n+p-1) on the point's own unknowns [q, v, w, mu]."""
        n, pat = self.n, self._patterns
        all_pts = np.arange(self.npts)
        alg_pts = all_pts[0::2] if self.position_level else all_pts
        spec = [('dyn_q', all_pts, 0, 0), ('dyn_v', all_pts, 0, n), ('dyn_w', all_pts, 0, 2 * n),
                ('dyn_mu', all_pts, 0, 3 * n), ('alg_q', alg_pts, n, 0),
                ('alg_v', alg_pts, n, n), ('alg_w', alg_pts, n, 2 * n)]
        out = []
        for name, pts, ro, co in spec:
            ij = np.nonzero(getattr(pat, name))
            if ij[0].size:
                out.append((name, pts, ij, ro, co))
        return out

    def _lay_out(self):
        n, p, nx, K, h = self.n, self.p, self.nx, self.grid.K, self.grid.h
        all_pts = np.arange(self.npts)
        rows, cols = [], []
        for name, pts, (ii, jj), ro, co in self._point_blocks:
            rows.append((pts[:, None] * (n + p) + ro + ii[None, :]).ravel())
            cols.append((pts[:, None] * nx + co + jj[None, :]).ravel())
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
        point = {'left': (2 * np.arange(K))[:, None], 'mid': (2 * np.arange(K) + 1)[:, None],
                 'right': (2 * np.arange(K) + 2)[:, None]}
        for blk, where, sec, val in collocation_entries(h, n):
            crow.append((r0 + blk * n + eye).ravel())
            ccol.append((point[where] * nx + sec * n + eye).ravel())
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
        """The time-ordered row layout, for the structured linear solver (``structured``);
        one per Discretisation (it holds the factorisations' work arrays).

        Checked against ``_time_ordered_rows``: a change of the row order here must
        show up as an error, not as a wrong factor.
        """
        if self._structure is None:
            self._structure = self._checked_block_structure()
        return self._structure

    def _checked_block_structure(self) -> BlockStructure:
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
    def _block_entries(self):
        """Where the stored entries of ``jacobian`` sit in the structured solver's block
        buffer, computed from the block structure alone (no CSC layout, no sorting):
        (time-ordered row, buffer position) of every entry -- the point blocks' in the
        order ``block_jacobian`` gathers them, then the constant ones -- and the
        constant values. The boundary rows are dense blocks of their own (top, bot)."""
        if self._block_map is not None:
            return self._block_map
        key = self._layout_key()
        hit = _BLOCK_MAP_CACHE.pop(key, None)
        if hit is None:
            hit = self._map_block_entries()
        _keep(_BLOCK_MAP_CACHE, key, hit, hit[0].size)
        self._block_map = hit
        return hit

    def _map_block_entries(self):
        # rows: the equations' own numbering (as in _lay_out) through _row_position, the
        # one record of the time order; places: the regions of BlockStructure._layout
        st = self.block_structure()
        n, p, nx, K = self.n, self.p, self.nx, self.grid.K
        npp = n + p
        off, _ = st._layout()
        i_node, i_mid = np.arange(K + 1), np.arange(K)
        # buffer position of each point's first point row: nodes in 'node', midpoints in 'mid'
        first_buf = np.empty(self.npts, dtype=np.int64)
        first_buf[0::2] = off['node'] + i_node * npp * nx
        first_buf[1::2] = off['mid'] + i_mid * npp * nx
        rows, dest = [], []
        for name, pts, (ii, jj), row, col in self._point_blocks:
            rows.append((pts[:, None] * npp + (row + ii)[None, :]).ravel())
            dest.append((first_buf[pts][:, None] + ((row + ii) * nx + col + jj)[None, :]).ravel())
        crow, cdest, cval = [], [], []
        if self.position_level:      # mean rows mu_m - (mu_i + mu_i+1) / 2
            for k in range(p):
                r = (2 * i_mid + 1) * npp + n + k
                own = off['mid'] + (i_mid * npp + n + k) * nx + 3 * n + k
                side = off['midn'] + ((i_mid * npp + n + k) * 2) * nx + 3 * n + k
                crow += [r, r, r]
                cdest += [own, side, side + nx]
                cval += [np.ones(K), np.full(K, -0.5), np.full(K, -0.5)]
        eye = np.arange(n)[None, :]
        cb = (4 * i_mid[:, None]) * n                     # (interval, block 0, k 0)
        for blk, where, sec, val in collocation_entries(self.grid.h, n):
            crow.append((self.n_point_rows + cb + blk * n + eye).ravel())
            e = cb + blk * n + eye                         # index of row (i, blk, k)
            if where == 'mid':
                cdest.append((off['cm'] + e * 3 + sec).ravel())
            else:
                cdest.append((off['cn'] + (e * 2 + (where == 'right')) * 3 + sec).ravel())
            cval.append(np.full(K * n, val))
        return (self._row_position[np.concatenate(rows + crow)],
                np.concatenate(dest + cdest), np.concatenate(cval))

    def block_jacobian(self, X: np.ndarray) -> 'BlockJacobian':
        """dF/dX at X for the structured solver (``BlockJacobian``): the stored entries of
        ``jacobian(X)``, with their rows and places in the block buffer; no CSC layout
        is built."""
        rows, dest, cval = self._block_entries()
        vals, top, bot = self._varying_entries(X)
        return BlockJacobian(self.block_structure(), rows, dest,
                             np.concatenate(vals + [cval]), top, bot)

    def _varying_entries(self, X):
        """The entries that depend on X: per point block its pattern entries at its
        points, (points * nnz,) each, in ``_point_blocks`` order, and the boundary rows
        at T0 (k0, nx) and Tf (kf, nx). One gather a block (block[pts] first would copy
        the whole dense (points, n, n) block: 12 MB a block at N = 10)."""
        P = X.reshape(self.npts, self.nx)
        pj = self.inv.jacobian(self.grid.t, P)
        vals = []
        for name, pts, (ii, jj), _, _ in self._point_blocks:
            block = getattr(pj, name)
            sel = slice(None) if pts.size == block.shape[0] else pts[:, None]
            vals.append(block[sel, ii, jj].ravel())
        J0, Jf = self.bc.jacobian(P[0], P[-1])
        return vals, J0[:self.bc.k0], Jf[self.bc.k0:]

    def jacobian(self, X: np.ndarray) -> sp.csc_matrix:
        if not self._laid_out:
            self._build_structure()
        vals, top, bot = self._varying_entries(X)
        data = np.concatenate(vals + [self._const_vals, top.ravel(), bot.ravel()])
        return sp.csc_matrix((data[self._perm], self._indices, self._indptr),
                             shape=(self.size, self.size))


class BlockJacobian:
    """dF/dX at one X for the structured solver: the stored entries of
    ``Discretisation.jacobian`` (values ``vals``, time-ordered ``rows``, places ``dest``
    in the block buffer of ``st``) and the dense boundary rows ``top`` (k0, nx) and
    ``bot`` (kf, nx). The same matrix as the CSC one, entry by entry."""

    def __init__(self, st: BlockStructure, rows, dest, vals, top, bot):
        self.st, self.rows, self.dest, self.vals = st, rows, dest, vals
        self.top, self.bot = top, bot

    def row_max(self) -> np.ndarray:
        """max_j |J_ij| of every row (time order), (size,): Newton's row equilibration,
        as ``newton._row_max`` of the CSC matrix."""
        st = self.st
        out = np.zeros(st.size)
        np.maximum.at(out, self.rows, np.abs(self.vals))
        if st.k0:
            out[:st.k0] = np.maximum(out[:st.k0], np.abs(self.top).max(axis=1))
        if st.kf:
            out[st.size - st.kf:] = np.maximum(out[st.size - st.kf:],
                                               np.abs(self.bot).max(axis=1))
        return out

    def scaled_blocks(self, D):
        """(block buffer of diag(D) J, max |entry|): what ``structured.factor_blocks``
        factors."""
        st = self.st
        _, total = st._layout()
        # written zeros, not calloc's unmapped pages (see structured._factor)
        buf = np.empty(total)
        buf.fill(0.0)
        vals = self.vals * D[self.rows]
        buf[self.dest] = vals
        R = st.regions(buf)
        R['top'][...] = self.top * D[:st.k0, None]
        R['bot'][...] = self.bot * D[st.size - st.kf:, None]
        amax = max(float(np.abs(vals).max(initial=0.0)),
                   float(np.abs(R['top']).max(initial=0.0)),
                   float(np.abs(R['bot']).max(initial=0.0)))
        return buf, amax
