"""A linear solver made for the Simpson collocation Jacobian (README "Linear algebra").

The time-ordered Jacobian of ``collocation.Discretisation`` with its separated
boundary rows is almost block diagonal, the classical structure of collocation BVP
codes (COLSYS/COLNEW, bvp4c). This module factors it with a method made for that
structure instead of a general sparse LU, in three steps:

1. **Condensing, substitution** (all intervals at once, O(K n^2); steps 1 and 2 run
   in two halves of the intervals in two threads from CONDENSE_SPLIT_MIN entries on,
   the same arithmetic per interval): the midpoint
   unknowns q_m, v_m, w_m of interval i appear with a single entry in the Hermite-q,
   Hermite-v and Simpson-v rows of that interval; these rows are the pivots for
   them and the other rows of the interval (midpoint point rows, Simpson-q rows)
   are cleared of q_m, v_m, w_m. In the row-scaled matrix (every row max-norm 1, as
   Newton uses it) the pivots are 1, 1 and 2h/3, so the multipliers are bounded by
   1, 1 and 3/(2h): the local growth is bounded by ~2/h, independent of the
   horizon, and the step cannot amplify a growing mode.
2. **Condensing, batched GEPP** (all intervals at once): the remaining midpoint
   unknowns mu_m (p of them) appear only in the n + p midpoint point rows;
   Gaussian elimination with partial pivoting on that (n + p) x p block, vectorised
   over the K intervals, leaves n rows free of midpoint unknowns. With the n
   Simpson-q rows they form the condensed block row [A_i, B_i] (2n rows) that
   couples the node states y_i, y_{i+1} (nx each). The Simpson-q rows are kept as
   their 3 coefficients a side (q, v, w of their component; ``Staircase``'s
   ``diag``), the midpoint rows densely: half the memory of dense [A_i, B_i].
3. **Almost-block-diagonal staircase** (sequential in K, dense LAPACK per block):
   the condensed system -- T0 boundary rows and the point rows of node 0, then per
   interval [A_i, B_i] and the point rows of node i+1, then the Tf rows -- is
   factored by Gaussian elimination with row pivoting restricted to each block
   column's window (de Boor & Weiss, SOLVEBLOK): at node s the window holds the
   k0 rows left over from node s-1, the point rows of node s and the interval rows
   [A_s, B_s]; getrf on its nx columns, the rows carried to node s+1 are its Schur
   complement. Because every row below the window is zero in these columns, this
   *is* Gaussian elimination with partial pivoting of the whole condensed matrix in
   time order: it has GEPP's backward-error bound c nx eps rho |A| with the growth
   factor rho, and unlike block-tridiagonal elimination without pivoting (or
   marching/condensing onto y_0, which amplifies the growing modes of the zero
   dynamics by e^(lambda_u T)) it picks each pivot where the mode is resolved. The
   growth factor is computed for every factorisation (``growth``); above
   GROWTH_LIMIT (Wright's exponential-growth examples) the factor is refused with
   StructureError and Newton falls back to SuperLU.
   From TWO_SIDED_MIN nodes on the staircase is eliminated from both ends at once:
   a forward sweep from the T0 rows and a backward sweep from the Tf rows, in two
   threads, meet at node K // 2 in a square m x m system. That is GEPP of the same
   matrix in another column order (y_0 .., y_K .., then the middle node), with the
   same bound; each node is one getrf of [window | coupling rows on the next node],
   which releases the GIL (scipy's dtrsm and dgemm do not). 1.2-1.4x faster per
   factorisation on 2 cores (N = 4, 10, 20), the same on a busy machine.

``ELIMINATION = 'alternate'`` replaces step 3 by alternate column and row
elimination (``ReducedStaircase``, COLROW-style: the point rows of each node are
eliminated with column pivoting, then the 2n-column blocks with row pivoting). It
saves flops in the row step and spends them in the column step: measured equal at
N = 10 and slower at N = 4, so the default stays 'row'.

Cost: steps 1-2 are O(K n^2 + K (n + p) p nx) in a few batched numpy operations;
step 3 is O(K nx^3) in K calls of dense LAPACK: linear in the horizon and cubic in
the per-point size (measured ~nx^2.3 for nx = 93..741, where the LAPACK calls are not
yet at their asymptotic rate), with memory ~(2 nx + k0) nx doubles per node. SuperLU
in the natural order fills the same band and scales alike (README "Linear algebra");
in our runs the structured factor was 1.1-1.8x faster per factorisation after the
first of a solve, and about as fast in the first (benchmarks/linear_solver.py).
Newton hands the blocks over directly (``factor_blocks``: the stored entries placed
by ``collocation.Discretisation.block_jacobian`` from the block structure alone);
``factor`` takes a CSC matrix instead and maps its pattern to the blocks
(``BlockStructure.destinations``, cached per layout). The dense work runs with
OpenBLAS single-threaded (``single_blas_thread``).

``factor`` returns a ``StructuredLU`` with ``solve(b, trans='N'|'T')``, ``nnz``
(stored factor entries, dense blocks, the counterpart of SuperLU's L.nnz + U.nnz)
and ``growth``. The reference path stays SuperLU (``newton._factor``);
test/test_structured_solver.py checks both give the same Newton steps to round-off.
"""
from __future__ import annotations

import threading

import numpy as np
from scipy.linalg.blas import dtrmm, dtrsm
from scipy.linalg.lapack import dgetrf, dlaswp, dtrtrs

from ..errors import SingularInverseError
from .kept import keep_newest
from .runtime import no_huge_pages, single_blas_thread

#: growth factor (largest |entry| of the factors over the largest of the row-scaled
#: Jacobian) above which the structured factor is refused and Newton falls back to SuperLU
GROWTH_LIMIT = 1e10


#: how the condensed ABD system is factored: 'alternate' (column pivoting on the point
#: rows of each node, then row pivoting across the blocks; ``ReducedStaircase``) or
#: 'row' (row pivoting over all columns of each node; ``Staircase``)
ELIMINATION = 'row'
#: from this many nodes on, ``Staircase`` eliminates from both ends at once (two
#: threads: getrf releases the GIL) and meets at node K // 2
TWO_SIDED_MIN = 16
#: from this many midpoint-row entries K (n + p) nx on (ANCF N >= 6), the condensing
#: runs in two halves in two threads: per factorisation N = 8 189 -> 167 ms, N = 10
#: 241 -> 226 ms; at N = 4 (0.5e6 entries) the threads cost what they save
CONDENSE_SPLIT_MIN = 800_000
#: layouts whose destination maps are kept (``BlockStructure.destinations``)
DEST_CACHE_SIZE = 4
_DEST_CACHE: dict = {}


class StructureError(ValueError):
    """The matrix does not have the layout the structured solver needs."""


class BlockStructure:
    """Row layout of the time-ordered Simpson Jacobian (``Discretisation.block_structure``).

    Rows (time order): k0 boundary rows at T0; the n + p point rows of node 0; per
    interval i (``per`` = 2(n + p) + 4n rows from ``row0 + i per``) the n + p point
    rows of its midpoint, the n + p point rows of its right node and its 4n
    collocation rows (Simpson q, Hermite q, Simpson v, Hermite v; n each); the kf
    boundary rows at Tf. Columns: point by point, x_j = [q, v, w, mu] (nx).
    """

    def __init__(self, K, n, p, k0, kf):
        self.K, self.n, self.p, self.k0, self.kf = int(K), int(n), int(p), int(k0), int(kf)
        self.nx = 3 * self.n + self.p
        self.per = 2 * (self.n + self.p) + 4 * self.n
        self.row0 = self.k0 + self.n + self.p
        self.size = (2 * self.K + 1) * self.nx
        self._cache = None      # (indices, indptr, destination map)
        # work arrays reused by the factorisations of one Newton run (no factor keeps a
        # reference to them): the block buffer and the condensed rows
        self._buf = None
        self._cond = None
        self._outside = (np.zeros(0, int), np.zeros(0, int))

    def __repr__(self):
        return (f'BlockStructure(K={self.K}, n={self.n}, p={self.p}, k0={self.k0}, '
                f'kf={self.kf})')

    # -- where every non-zero of a CSC matrix goes -----------------------------------
    def _layout(self):
        K, n, p, nx, k0, kf = self.K, self.n, self.p, self.nx, self.k0, self.kf
        sizes = [('top', k0 * nx), ('bot', kf * nx), ('node', (K + 1) * (n + p) * nx),
                 ('mid', K * (n + p) * nx), ('midn', K * (n + p) * 2 * nx),
                 ('cn', K * 4 * n * 2 * 3), ('cm', K * 4 * n * 3)]
        off, o = {}, 0
        for name, s in sizes:
            off[name] = o
            o += s
        return off, o

    def regions(self, buf) -> dict:
        """Views of a block buffer (``_layout``) by name: top (k0, nx), bot (kf, nx), node
        (K+1, n+p, nx), mid (K, n+p, nx), midn (K, n+p, 2, nx) [interval, row, side,
        column], cn (K, 4, n, 2, 3) [interval, block, k, side, section], cm (K, 4, n, 3)
        [interval, block, k, section] (the row groups of the class docstring)."""
        K, n, p, nx = self.K, self.n, self.p, self.nx
        npp = n + p
        shapes = {'top': (self.k0, nx), 'bot': (self.kf, nx), 'node': (K + 1, npp, nx),
                  'mid': (K, npp, nx), 'midn': (K, npp, 2, nx), 'cn': (K, 4, n, 2, 3),
                  'cm': (K, 4, n, 3)}
        off, _ = self._layout()
        return {name: buf[off[name]:off[name] + int(np.prod(shape))].reshape(shape)
                for name, shape in shapes.items()}

    def column_abs_sums(self, buf) -> np.ndarray:
        """sum_i |A_ij| of every column j (point by point, as the unknowns X) of the
        matrix in the block buffer, (size,): its 1-norm is the largest."""
        n, nx = self.n, self.nx
        R = self.regions(buf)
        cs = np.zeros((2 * self.K + 1, nx))
        absum = lambda a, axis: np.abs(a).sum(axis=axis)
        cs[0::2] += absum(R['node'], 1)
        cs[1::2] += absum(R['mid'], 1)
        cs[0:-1:2] += absum(R['midn'][:, :, 0], 1)        # left node of interval i
        cs[2::2] += absum(R['midn'][:, :, 1], 1)          # right node
        a, b = absum(R['cn'], 1), absum(R['cm'], 1)       # (K, n, 2, 3), (K, n, 3)
        for sec in range(3):
            cols = slice(sec * n, (sec + 1) * n)
            cs[0:-1:2, cols] += a[:, :, 0, sec]
            cs[2::2, cols] += a[:, :, 1, sec]
            cs[1::2, cols] += b[:, :, sec]
        cs[0] += absum(R['top'], 0)
        cs[-1] += absum(R['bot'], 0)
        return cs.ravel()

    def destinations(self, indices, indptr):
        """Position in the block buffer of every stored entry of a CSC matrix.

        Cached per layout and sparsity pattern (also across Discretisations: repeated
        solves of one configuration reuse it; _DEST_CACHE keeps the last few).
        """
        c = self._cache
        if c is not None and c[0] is indices:
            return c[2]
        key = (self.K, self.n, self.p, self.k0, self.kf)
        hit = _DEST_CACHE.get(key)
        if hit is not None and hit[0].shape == indices.shape and hit[1].shape == indptr.shape \
                and np.array_equal(hit[0], indices) and np.array_equal(hit[1], indptr):
            dest, self._outside = hit[2], hit[3]
        else:
            dest = self._destinations(indices, indptr)
            keep_newest(_DEST_CACHE, key, (indices.copy(), indptr.copy(), dest, self._outside),
                        DEST_CACHE_SIZE)
        self._cache = (indices, indptr, dest)
        return dest

    def _destinations(self, indices, indptr):
        """Buffer position of every stored entry (CSC order); entries outside the layout
        get positions past its end (``factor`` checks that they hold zeros), listed in
        ``_outside``. Where the columns of the interior intervals repeat one pattern (the
        collocation Jacobian does), one interval's map is computed and tiled
        (``_periodic_destinations``), otherwise every entry is mapped."""
        size = self.size
        if indptr.size != size + 1:
            raise StructureError(f'matrix of size {indptr.size - 1}, layout {size}')
        tables = self._tables()
        dest = self._periodic_destinations(indices, indptr, tables)
        if dest is None:
            dest = self._map_entries(tables, indices, _entry_columns(indptr, 0, size))
        # entries outside the layout (a Jacobian of another pattern) must hold exact
        # zeros: they go to a scratch region that ``factor`` checks
        bad = np.flatnonzero(dest < 0)
        _, total = self._layout()
        dest[bad] = total + np.arange(bad.size)
        if bad.size:
            self._outside = (indices[bad].astype(np.int64),
                             _entry_columns(indptr, 0, size)[bad])
        else:
            self._outside = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        return dest

    def _tables(self):
        """Per row: the point its block starts at (jref), for the points jref .. jref + 2
        the buffer offset of its entries (tab, -1: none) and, for collocation rows, the
        component k (kcol, else -1); per column: point, local column, section, component."""
        K, n, p, nx, k0, kf = self.K, self.n, self.p, self.nx, self.k0, self.kf
        size, npp = self.size, n + p
        off, _ = self._layout()
        jref = np.zeros(size, dtype=np.int64)
        tab = np.full((size, 3), -1, dtype=np.int64)
        kcol = np.full(size, -1, dtype=np.int64)
        r = np.arange(k0)
        tab[r, 0] = off['top'] + r * nx
        r = np.arange(kf)
        jref[size - kf + r] = 2 * K
        tab[size - kf + r, 0] = off['bot'] + r * nx
        r = np.arange(npp)
        tab[k0 + r, 0] = off['node'] + r * nx
        i, o = np.divmod(np.arange(K * self.per), self.per)
        rows = self.row0 + i * self.per + o
        jref[rows] = 2 * i
        m = o < npp                                      # midpoint point rows
        base = (i[m] * npp + o[m])
        tab[rows[m], 0] = off['midn'] + (base * 2) * nx
        tab[rows[m], 1] = off['mid'] + base * nx
        tab[rows[m], 2] = off['midn'] + (base * 2 + 1) * nx
        m = (o >= npp) & (o < 2 * npp)                   # right-node point rows
        jref[rows[m]] = 2 * i[m] + 2
        tab[rows[m], 0] = off['node'] + ((i[m] + 1) * npp + o[m] - npp) * nx
        m = o >= 2 * npp                                 # collocation rows
        b, k = np.divmod(o[m] - 2 * npp, n)
        cb = (i[m] * 4 + b) * n + k
        tab[rows[m], 0] = off['cn'] + (cb * 2) * 3
        tab[rows[m], 1] = off['cm'] + cb * 3
        tab[rows[m], 2] = off['cn'] + (cb * 2 + 1) * 3
        kcol[rows[m]] = k
        jc_c, lc_c = np.divmod(np.arange(size, dtype=np.int64), nx)
        sec_c, comp_c = np.divmod(lc_c, n)
        return jref, tab.ravel(), kcol, jc_c, lc_c, sec_c, comp_c

    @staticmethod
    def _map_entries(tables, row, col):
        """Buffer position of the entries (row, col), -1 where the layout has none."""
        jref, tab, kcol, jc_c, lc_c, sec_c, comp_c = tables
        row = row.astype(np.int64)
        delta = jc_c[col] - jref[row]
        ok = (delta >= 0) & (delta <= 2)
        dest = tab[row * 3 + np.clip(delta, 0, 2)]
        ok &= dest >= 0
        kc = kcol[row]
        iscol = kc >= 0
        sec = sec_c[col]
        dest += np.where(iscol, sec, lc_c[col])
        ok &= ~iscol | ((comp_c[col] == kc) & (sec < 3))
        dest[~ok] = -1
        return dest

    def _periodic_destinations(self, indices, indptr, tables):
        """The map with the interior intervals tiled, or None where the pattern does not
        repeat. Interval i's columns (its midpoint and right node, i < K - 1) reach the
        rows of intervals i and i + 1 only, where every table is linear in i; so where
        their pattern is interval 0's shifted by ``per`` rows, their map is interval
        0's plus i times (interval 1's - interval 0's), exactly. Checked entry by entry
        against the pattern; an entry outside the layout falls back to the full map."""
        K, nx, per, size = self.K, self.nx, self.per, self.size
        if K < 3:
            return None
        c0, w = nx, 2 * nx                    # interval 0's columns: points 1 and 2
        starts = indptr[c0:c0 + (K - 1) * w + 1:w]          # K entries: pairs 0 .. K-1
        a, P = int(indptr[c0]), int(indptr[c0 + w] - indptr[c0])
        i = np.arange(K - 1)
        if not np.array_equal(starts, a + P * np.arange(K)):
            return None
        inner = indptr[c0:c0 + (K - 1) * w].reshape(K - 1, w) - starts[:-1, None]
        if not (inner == inner[0]).all():
            return None
        body = indices[a:a + (K - 1) * P].reshape(K - 1, P)
        if not np.array_equal(body, body[0] + (per * i)[:, None]):
            return None
        d01 = self._map_entries(tables, indices[a:a + 2 * P],
                                _entry_columns(indptr, c0, c0 + 2 * w))
        d0, d1 = d01[:P], d01[P:]
        if (d01 < 0).any():
            return None
        dest = np.empty(indices.size, dtype=np.int64)
        head = slice(0, a)
        dest[head] = self._map_entries(tables, indices[head], _entry_columns(indptr, 0, c0))
        dest[a:a + (K - 1) * P].reshape(K - 1, P)[...] = d0 + i[:, None] * (d1 - d0)
        t0 = a + (K - 1) * P
        ct = c0 + (K - 1) * w
        dest[t0:] = self._map_entries(tables, indices[t0:], _entry_columns(indptr, ct, size))
        return dest


def _entry_columns(indptr, start, stop):
    """Column of every stored entry of the CSC columns start .. stop - 1."""
    return np.repeat(np.arange(start, stop), np.diff(indptr[start:stop + 1]))


def _in_threads(tasks, parallel=True):
    """Results of the callables ``tasks``: the first runs in this thread and, with
    ``parallel``, each other one in a thread of its own (else after it, in order, until
    one fails); OpenBLAS single-threaded in each. The exception of the first task (in
    task order) that failed is raised here."""
    results, errors = [None] * len(tasks), [None] * len(tasks)

    def run(i):
        try:
            with single_blas_thread():
                results[i] = tasks[i]()
        except Exception as exc:  # noqa: BLE001 - re-raised in the caller's thread
            errors[i] = exc

    workers = ([threading.Thread(target=run, args=(i,), name='structured-worker')
                for i in range(1, len(tasks))] if parallel else [])
    for w in workers:
        w.start()
    try:
        run(0)
        if not parallel:
            for i in range(1, len(tasks)):
                if errors[i - 1] is not None:
                    break
                run(i)
    finally:
        for w in workers:
            w.join()
    for exc in errors:
        if exc is not None:
            raise exc
    return results


def _swap_rows(X, idx, a, b):
    """Swap rows a (int) and b (K,) of the stacked arrays X (K, R, ...)."""
    tmp = X[idx, a].copy()
    X[idx, a] = X[idx, b]
    X[idx, b] = tmp


class StructuredLU:
    """Factor of the row-scaled collocation Jacobian; see the module docstring.

    ``buf``: the scattered blocks (``BlockStructure._layout``), an array, or a list
    holding the only reference to it: the factor then takes it over and frees the
    midpoint blocks once they are condensed (``factor`` does so).
    """

    transpose_solve = True

    def __init__(self, st: BlockStructure, buf, amax: float = 1.0):
        self.st = st
        if isinstance(buf, list):       # handed over: this factor holds the only reference
            buf = buf.pop()
        K, n, p, nx = st.K, st.n, st.p, st.nx
        npp = n + p
        R = st.regions(buf)
        top, bot, node, mid, midn = R['top'], R['bot'], R['node'], R['mid'], R['midn']
        cn, cm = R['cn'], R['cm']
        del R
        # -- 1.-2. condensing, interval by interval (independent): from CONDENSE_SPLIT_MIN
        # entries on in two halves, in two threads (numpy releases the GIL in them)
        self.piv = np.empty((K, 3, n))
        self.cn = np.empty_like(cn)
        self.m_sq = np.empty((K, n))
        self.L1 = np.empty((K, 3, npp, n))
        self.perm2 = np.empty((K, npp), dtype=np.intp)
        self.Lmu = np.empty((K, npp, p))
        self.Umu = np.empty((K, p, p))
        self.Upn = np.empty((K, p, 2 * nx))
        if st._cond is None or st._cond.shape != (K, n, 2, nx):
            st._cond = np.empty((K, n, 2, nx))
        cond = st._cond                      # the condensed midpoint rows, fully overwritten
        # the Simpson-q rows keep their 3 coefficients per side (on q, v, w of component
        # k), not dense rows: half the condensed system's memory (N = 10: 34 MB)
        sq = np.empty((K, n, 2, 3))
        halves = ([slice(0, K // 2), slice(K // 2, K)]
                  if K >= 2 and K * npp * nx >= CONDENSE_SPLIT_MIN else [slice(0, K)])
        _in_threads([lambda sl=sl: self._condense(sl, cm[sl], cn[sl], mid[sl], midn[sl],
                                                  cond[sl], sq[sl]) for sl in halves])
        L = self.L1
        cond = cond.reshape(K, n, 2 * nx)
        diag = (sq, n * np.arange(3)[None, :] + np.arange(n)[:, None])   # columns (n, 3)
        # the midpoint blocks are spent: keep the staircase rows, free the rest
        top, bot, node = top.copy(), bot.copy(), node.copy()
        del buf, mid, midn, cn, cm
        # -- 3. staircase: GEPP with the row window of each node
        if ELIMINATION == 'alternate':
            self.abd = ReducedStaircase(top, node, _dense_coupling(cond, diag), bot)
        else:
            self.abd = Staircase(top, node, cond, bot, diag=diag)
        # growth factor: largest entry of the factors over the largest of the matrix
        amax = max(amax, 1e-300)
        self.growth = self.abd.umax / amax
        self.local_growth = max(float(np.abs(L).max(initial=0.0)) / amax, 1.0)
        if not np.isfinite(self.growth) or self.growth > GROWTH_LIMIT:
            raise StructureError(f'growth factor {self.growth:.1e} of the staircase '
                                 f'elimination exceeds {GROWTH_LIMIT:.0e}')
        self.nnz = int(self.abd.nnz + L.size + self.Lmu.size + self.Umu.size
                       + self.Upn.size)
        self.shape = (st.size, st.size)

    def _condense(self, sl, cm, cn, mid, midn, cond, sq_out):
        """Steps 1 and 2 of the module docstring for the intervals ``sl``: the row blocks
        cm, cn, mid, midn, cond and sq_out are theirs (sliced along the first axis); the
        multipliers go into this factor's arrays at ``sl``, the condensed midpoint rows
        into cond (K, n, 2, nx), the Simpson-q rows' coefficients into sq_out (K, n, 2, 3)."""
        n, p, nx = self.st.n, self.st.p, self.st.nx
        npp, K = n + p, cm.shape[0]
        # -- 1. substitution of q_m (Hermite q), v_m (Hermite v), w_m (Simpson v)
        need_zero = [(1, 1), (1, 2), (3, 0), (3, 2), (2, 0), (2, 1), (0, 0), (0, 2)]
        for blk, sec in need_zero:
            if np.any(cm[:, blk, :, sec]):
                raise StructureError('collocation rows couple midpoint unknowns other than '
                                     'the Hermite-Simpson pattern')
        piv_q, piv_v, piv_w = cm[:, 1, :, 0], cm[:, 3, :, 1], cm[:, 2, :, 2]
        for piv in (piv_q, piv_v, piv_w):
            if np.any(np.abs(piv) < 1e-300):
                raise StructureError('zero pivot in a collocation row')
        self.piv[sl] = np.stack([piv_q, piv_v, piv_w], axis=1)      # (K, 3, n)
        self.cn[sl] = cn
        m_sq = self.m_sq[sl]
        m_sq[...] = cm[:, 0, :, 1] / piv_v                           # (K, n)
        # Simpson-q rows without v_m: node coefficients (K, n, side, section)
        sq = cn[:, 0] - m_sq[:, :, None, None] * cn[:, 3]
        L = self.L1[sl]                                              # multipliers
        L[:, 0] = mid[:, :, :n] / piv_q[:, None, :]
        L[:, 1] = mid[:, :, n:2 * n] / piv_v[:, None, :]
        L[:, 2] = mid[:, :, 2 * n:3 * n] / piv_w[:, None, :]
        # clear q_m, v_m, w_m from the midpoint rows: their node coefficients (K, npp,
        # side, nx) take -L times the pivot rows' (Hermite q, Hermite v, Simpson v)
        # pivot-row node coefficients per eliminated unknown: Hq, Hv, Sv
        R = np.stack([cn[:, 1], cn[:, 3], cn[:, 2]], axis=1)         # (K, 3, n, 2, 3)
        W = midn                                                     # (K, npp, 2, nx), ours
        for side in (0, 1):
            for sec in range(3):
                W[:, :, side, sec * n:(sec + 1) * n] -= np.einsum(
                    'kurn,kun->krn', L, R[:, :, :, side, sec])
        W = W.reshape(K, npp, 2 * nx)
        # -- 2. batched GEPP on the mu_m columns of the midpoint rows: P Wm = Lm Um
        Wm = mid[:, :, 3 * n:].copy()                                # (K, npp, p)
        idx = np.arange(K)
        perm = self.perm2[sl]
        perm[...] = np.arange(npp)
        for j in range(p):
            r = j + np.argmax(np.abs(Wm[:, j:, j]), axis=1)
            for X in (Wm, perm):
                _swap_rows(X, idx, j, r)
            pv = Wm[idx, j, j]
            if np.any(pv == 0.0):
                i0 = int(np.argmax(pv == 0.0)) + sl.start
                raise SingularInverseError(
                    'the discrete inverse-model Jacobian is singular (the reactions at the '
                    f'midpoint of interval {i0} are not determined); check the '
                    'boundary-condition selection')
            Wm[:, j + 1:, j] /= pv[:, None]                          # multipliers
            Wm[:, j + 1:, j + 1:] -= Wm[:, j + 1:, j, None] * Wm[:, j, None, j + 1:]
        Lmu = self.Lmu[sl]
        Lmu[...] = np.tril(Wm, -1)                                   # (K, npp, p)
        self.Umu[sl] = np.triu(Wm[:, :p, :p])                        # (K, p, p)
        # apply P and Lm^-1 to the node columns of the midpoint rows
        Upn = self.Upn[sl]
        Upn[...] = W[idx[:, None], perm[:, :p]]                      # (K, p, 2nx)
        for j in range(1, p):
            Upn[:, j] -= np.einsum('ki,kic->kc', Lmu[:, j, :j], Upn[:, :j])
        # condensed interval rows [A_i, B_i]: the n midpoint rows (K, n, 2nx) here, the
        # n Simpson q rows as their coefficients on (q, v, w)_k of either node
        rest = cond.reshape(K, n, 2 * nx)
        rest[...] = W[idx[:, None], perm[:, p:]]
        rest -= np.matmul(Lmu[:, p:], Upn)
        sq_out[...] = sq

    # -- solves -------------------------------------------------------------------
    def solve(self, b, trans='N'):
        """x with A x = b (trans='N') or A^T x = b ('T'); b (size,) or (size, r)."""
        b = np.asarray(b, dtype=float)
        vec = b.ndim == 1
        B = b.reshape(b.shape[0], -1)
        with single_blas_thread():
            X = self._solve(B) if trans == 'N' else self._solve_t(B)
        return X[:, 0] if vec else X

    def _split_rows(self, B):
        st = self.st
        K, n, p, k0, kf = st.K, st.n, st.p, st.k0, st.kf
        npp, r = n + p, B.shape[1]
        body = B[st.row0:st.size - kf].reshape(K, st.per, r)
        return (B[:k0], B[k0:st.row0], body[:, :npp], body[:, npp:2 * npp],
                body[:, 2 * npp:].reshape(K, 4, n, r), B[st.size - kf:])

    def _solve(self, B):
        st = self.st
        K, n, p, nx = st.K, st.n, st.p, st.nx
        r = B.shape[1]
        top, node0, bm, bn, bc, bot = self._split_rows(B)
        # 1. substitution
        bsq = bc[:, 0] - self.m_sq[:, :, None] * bc[:, 3]
        bh = np.stack([bc[:, 1], bc[:, 3], bc[:, 2]], axis=1)        # (K, 3, n, r)
        bm = bm - np.einsum('kurn,kunj->krj', self.L1, bh)
        # 2. batched GEPP
        bm = np.take_along_axis(bm, self.perm2[:, :, None], axis=1)
        for j in range(p):
            bm[:, j + 1:] -= self.Lmu[:, j + 1:, j, None] * bm[:, j, None, :]
        cr = np.concatenate([bm[:, p:], bsq], axis=1)                # (K, 2n, r)
        nodes = np.concatenate([node0[None], bn], axis=0)            # (K+1, npp, r)
        # 3. staircase
        Y = self.abd.solve(top, nodes, cr, bot)
        # midpoints: mu_m from the GEPP pivot rows, then w_m, v_m, q_m
        YN = np.concatenate([Y[:-1], Y[1:]], axis=1)                 # (K, 2nx, r)
        rhs = bm[:, :p] - np.einsum('kpc,kcj->kpj', self.Upn, YN)
        mu = np.empty((K, p, r))
        for j in range(p - 1, -1, -1):
            acc = rhs[:, j] - np.einsum('ki,kij->kj', self.Umu[:, j, j + 1:], mu[:, j + 1:])
            mu[:, j] = acc / self.Umu[:, j, j, None]
        Yq = Y[:, :3 * n].reshape(K + 1, 3, n, r)                    # q, v, w sections
        YS = np.stack([Yq[:-1], Yq[1:]], axis=3)                     # (K, 3, n, 2, r)
        out = np.empty((2 * K + 1, nx, r))
        out[0::2] = Y
        # blocks: Hermite q (1) -> q_m, Hermite v (3) -> v_m, Simpson v (2) -> w_m
        for sec, blk in ((0, 1), (1, 3), (2, 2)):
            part = np.einsum('knsc,kcnsj->knj', self.cn[:, blk], YS)
            out[1::2, sec * n:(sec + 1) * n] = (bc[:, blk] - part) / self.piv[:, sec, :, None]
        out[1::2, 3 * n:] = mu
        return out.reshape(st.size, r)

    def _solve_t(self, C):
        """A^T x = c: the transposes of the steps of ``_solve`` in reverse order."""
        st = self.st
        K, n, p, nx, k0, kf = st.K, st.n, st.p, st.nx, st.k0, st.kf
        npp, r = n + p, C.shape[1]
        Cp = C.reshape(2 * K + 1, nx, r)
        # adjoints of the quantities of _solve (names with a trailing _a)
        cY = Cp[0::2].copy()                                          # (K+1, nx, r)
        cm = Cp[1::2]                                                 # (K, nx, r)
        bc_a = np.zeros((K, 4, n, r))
        YS_a = np.zeros((K, 3, n, 2, r))
        for sec, blk in ((0, 1), (1, 3), (2, 2)):
            t = cm[:, sec * n:(sec + 1) * n] / self.piv[:, sec, :, None]   # (K, n, r)
            bc_a[:, blk] += t
            YS_a -= np.einsum('knsc,knj->kcnsj', self.cn[:, blk], t)
        cY[:-1, :3 * n] += YS_a[:, :, :, 0].reshape(K, 3 * n, r)
        cY[1:, :3 * n] += YS_a[:, :, :, 1].reshape(K, 3 * n, r)
        # mu back-substitution transposed: Umu mu = rhs -> Umu^T rhs_a = mu_a
        mu_a = cm[:, 3 * n:]
        rhs_a = np.empty((K, p, r))
        for j in range(p):
            acc = mu_a[:, j] - np.einsum('ki,kij->kj', self.Umu[:, :j, j], rhs_a[:, :j])
            rhs_a[:, j] = acc / self.Umu[:, j, j, None]
        bm_a = np.zeros((K, npp, r))
        bm_a[:, :p] = rhs_a
        YN_a = -np.einsum('kpc,kpj->kcj', self.Upn, rhs_a)            # (K, 2nx, r)
        cY[:-1] += YN_a[:, :nx]
        cY[1:] += YN_a[:, nx:]
        # staircase transposed
        top_a, nodes_a, cr_a, bot_a = self.abd.solve_t(cY)
        bm_a[:, p:] += cr_a[:, :n]
        bsq_a = cr_a[:, n:]
        # batched GEPP transposed
        for j in range(p - 1, -1, -1):
            bm_a[:, j] -= np.einsum('ki,kij->kj', self.Lmu[:, j + 1:, j], bm_a[:, j + 1:])
        tmp = np.empty_like(bm_a)
        np.put_along_axis(tmp, self.perm2[:, :, None], bm_a, axis=1)
        bm_a = tmp
        # substitution transposed
        bh_a = -np.einsum('kurn,krj->kunj', self.L1, bm_a)
        bc_a[:, 1] += bh_a[:, 0]
        bc_a[:, 3] += bh_a[:, 1]
        bc_a[:, 2] += bh_a[:, 2]
        bc_a[:, 0] += bsq_a
        bc_a[:, 3] -= self.m_sq[:, :, None] * bsq_a
        out = np.empty((st.size, r))
        out[:k0] = top_a
        out[k0:st.row0] = nodes_a[0]
        body = out[st.row0:st.size - kf].reshape(K, st.per, r)
        body[:, :npp] = bm_a
        body[:, npp:2 * npp] = nodes_a[1:]
        body[:, 2 * npp:] = bc_a.reshape(K, 4 * n, r)
        out[st.size - kf:] = bot_a
        return out



def _staircase_shape(top, local, cond, bot, diag=None):
    """(K, m, k0, l, r, kf) of a staircase: top (k0, m), local (K+1, l, m) rows per node,
    cond (K, r1, 2m) dense coupling rows and ``diag`` = (vals (K, r2, 2, s), cols (r2, s))
    sparse ones after them (r = r1 + r2), bot (kf, m); StructureError unless it is square."""
    K, r, m2 = cond.shape
    m = top.shape[1]
    if diag is not None:
        vals, cols = diag
        if vals.shape != (K, cols.shape[0], 2, cols.shape[1]) or (
                cols.size and not 0 <= cols.min() <= cols.max() < m):
            raise StructureError(f'sparse coupling rows of shape {vals.shape}, columns '
                                 f'{cols.shape} do not fit K={K}, m={m}')
        r += cols.shape[0]
    k0, l, kf = top.shape[0], local.shape[1], bot.shape[0]
    if m2 != 2 * m or l + r != m or k0 + l + kf != m or local.shape[0] != K + 1:
        raise StructureError(f'not a square staircase: k0={k0}, l={l}, r={r}, kf={kf}, '
                             f'm={m}, K={K}')
    return K, m, k0, l, r, kf


def _dense_coupling(cond, diag):
    """The coupling rows of a staircase as one dense (K, r1 + r2, 2m) array: ``cond``
    (K, r1, 2m) and the sparse rows ``diag`` = (vals (K, r2, 2, s), cols (r2, s)),
    value vals[i, a, side, b] at column side m + cols[a, b] of row r1 + a."""
    if diag is None:
        return cond
    vals, cols = diag
    K, r1, m2 = cond.shape
    m, r2 = m2 // 2, cols.shape[0]
    out = np.zeros((K, r1 + r2, m2))
    out[:, :r1] = cond
    rows = r1 + np.arange(r2)[:, None]
    for side in (0, 1):
        out[:, rows, side * m + cols] = vals[:, :, side]
    return out


class _Sweep:
    """GEPP of one side of an ABD matrix: its nodes in elimination order.

    Node j of the sweep has the window rows [g_j (k carried rows); ``local[j]`` (l);
    ``piv[j]`` (r coupling rows, their columns on this node)] on this node's m
    columns, and the coupling rows' other half ``other[j]`` (r, m) on the next node
    of the sweep. One LAPACK getrf of the (k + m) x 2m matrix [window | coupling rows
    on the next node] eliminates the node's m columns with partial pivoting over
    the whole window and, in the same call, forms U12 = L11^-1 P R and the Schur
    complement of the k rows not chosen as pivots; getrf goes on to factor that
    Schur complement (k x m), which is multiplied back (P_S S = L_S U_S: the rows
    carried to the next node, in getrf's final row order, with l21 in that order).
    getrf releases the GIL, so the two sweeps of ``Staircase`` run in parallel.
    ``diag`` = (dpiv (n, r2, s), dother (n, r2, s), cols (r2, s)): r2 more coupling rows
    after ``piv``'s, with their values at the columns ``cols`` of this node and of the
    next (the Simpson-q rows of the collocation matrix: 3 entries a side).
    """

    def __init__(self, first, local, piv, other, diag=None):
        n = local.shape[0]
        k, m = first.shape
        l, r1 = local.shape[1], piv.shape[1]
        if diag is None:
            dpiv = dother = dcols = None
            r2 = 0
        else:
            dpiv, dother, dcols = diag
            r2 = dcols.shape[0]
        r = r1 + r2
        self.k, self.m, self.l, self.r = k, m, l, r
        self.stages = []
        umax = 0.0
        S = first
        M = k + l + r
        below = np.tril_indices(M - m, -1)       # strictly lower part of the carried block
        # one work array for the whole sweep: getrf overwrites it, the factor keeps
        # copies (fresh arrays per node cost page faults: the first factorisation of a
        # process took 2.5x the next ones)
        A = np.empty((M, 2 * m), order='F')
        drows = (k + l + r1 + np.arange(r2))[:, None]
        for j in range(n):
            A[:k, :m] = S
            A[k:k + l, :m] = local[j]
            A[k + l:k + l + r1, :m] = piv[j]
            A[:k + l, m:] = 0.0
            A[k + l:k + l + r1, m:] = other[j]
            if r2:
                A[k + l + r1:] = 0.0
                A[drows, dcols] = dpiv[j]
                A[drows, m + dcols] = dother[j]
            lu, ipiv, info = dgetrf(A, overwrite_a=1)
            if info > 0 and info <= m:
                raise _ZeroPivot(j)
            pr = _perm_from_ipiv(ipiv, M)
            lu11 = np.asfortranarray(lu[:m, :m])
            l21 = np.ascontiguousarray(lu[m:, :m])
            U12 = np.asfortranarray(lu[:m, m:])
            # the carried rows S = L_S U_S: trmm with the unit lower L_S on U_S in place,
            # into Fortran order, so that the next window takes S without a transpose
            # (N = 10: 80 -> 50 us a node against tril, triu and a matmul)
            S = np.asfortranarray(lu[m:, m:])
            if S.size:
                S[below] = 0.0
                S = dtrmm(1.0, lu[m:, m:M], S, lower=1, diag=1, overwrite_b=1)
            # U11, U12 (and the multipliers, <= 1) and the carried rows
            umax = max(umax, _absmax(lu11), _absmax(U12), _absmax(S))
            self.stages.append((lu11, l21, pr, U12))
        self.carried = S
        self.umax = umax
        self.nnz = int(sum(a.size + b.size + c.size for a, b, _, c in self.stages))

    def forward(self, first, local, piv):
        """z_j (the L-solved pivot rows) and the carried right-hand side g."""
        m = self.m
        g, zs = first, []
        for j, (lu11, l21, pr, _) in enumerate(self.stages):
            w = np.concatenate([g, local[j], piv[j]])[pr]
            # LAPACK trtrs, not BLAS trsm: 20-30 % faster solves through scipy's
            # wrappers; its info is 0 here (the factor refused zero pivots)
            z = dtrtrs(lu11, w[:m], lower=1, unitdiag=1)[0]
            g = w[m:] - l21 @ z
            zs.append(z)
        return zs, g

    def back(self, zs, y_end, Y, order):
        """Back substitution from the node after the sweep (y_end) into Y[order[j]]."""
        y = y_end
        for j in range(len(self.stages) - 1, -1, -1):
            lu11, _, _, U12 = self.stages[j]
            y = dtrtrs(lu11, zs[j] - U12 @ y, lower=0, overwrite_b=1)[0]
            Y[order[j]] = y

    def back_t(self, acc, order, nxt):
        """Transpose of ``back``: z_j adjoints from acc (updated in place); nxt[j] is
        the index in acc of the node each U12 refers to."""
        zs_a = [None] * len(self.stages)
        for j in range(len(self.stages)):
            lu11, _, _, U12 = self.stages[j]
            zs_a[j] = dtrtrs(lu11, acc[order[j]], lower=0, trans=1)[0]
            acc[nxt[j]] -= U12.T @ zs_a[j]
        return zs_a

    def forward_t(self, zs_a, g_a):
        """Transpose of ``forward``: (first_a, local_a, piv_a) from the z and g adjoints."""
        m, k, l = self.m, self.k, self.l
        nrhs = g_a.shape[1]
        n = len(self.stages)
        local_a = np.zeros((n, l, nrhs))
        piv_a = np.zeros((n, self.r, nrhs))
        for j in range(n - 1, -1, -1):
            lu11, l21, pr, _ = self.stages[j]
            w_a = np.zeros((k + l + self.r, nrhs))
            w_a[m:] = g_a
            w_a[:m] = dtrtrs(lu11, zs_a[j] - l21.T @ g_a, lower=1, trans=1, unitdiag=1,
                             overwrite_b=1)[0]
            wa = np.empty_like(w_a)
            wa[pr] = w_a
            g_a = wa[:k]
            local_a[j] = wa[k:k + l]
            piv_a[j] = wa[k + l:]
        return g_a, local_a, piv_a


class _ZeroPivot(Exception):
    """A zero pivot at node j of a sweep (re-raised as SingularInverseError)."""

    def __init__(self, j):
        super().__init__(j)
        self.j = j


class Staircase:
    """Gaussian elimination with row pivoting in column windows of an ABD matrix.

    The matrix (columns y_0 .. y_K, m each) has, in this row order: ``top`` (k0, m)
    on y_0; per node s the ``local`` rows (K+1, l, m) on y_s, and for s < K the
    coupling rows ``cond[s]`` (r, 2m) on [y_s, y_{s+1}]; ``bot`` (kf, m) on y_K
    after the local rows of node K. Square when l + r = m and k0 + l + kf = m. With
    ``diag`` = (vals (K, r2, 2, s), cols (r2, s)) the last r2 of the r coupling rows of
    each interval are sparse: value vals[s, a, side] at the columns cols[a] of y_s
    (side 0) and of y_{s+1} (side 1); ``cond`` holds the first r1 = r - r2 densely.

    Two sweeps meet at the node ``split`` (default K // 2 from TWO_SIDED_MIN nodes
    on, else K): the forward sweep eliminates y_0 .. y_{split-1}, starting from
    ``top``; the backward sweep y_K .. y_{split+1}, starting from ``bot``; the k0
    and kf rows they carry and the local rows of node split form a square m x m
    system (getrf). At each node the window holds the rows carried from the node
    before, the local rows and the coupling rows that reach the next node of the
    sweep; LU with partial pivoting of its m columns, the rows that are not pivots
    carry their Schur complement on. Every row outside a window is zero in its
    columns, so this *is* Gaussian elimination with partial pivoting of the whole
    matrix, in the column order y_0 .. y_{split-1}, y_K .. y_{split+1}, y_split, with
    fill only inside the windows (de Boor & Weiss's SOLVEBLOK order, run from both
    ends). The backward sweep runs in a second thread (getrf releases the GIL).
    """

    def __init__(self, top, local, cond, bot, split=None, diag=None):
        K, m, k0, l, r, kf = _staircase_shape(top, local, cond, bot, diag)
        self.K, self.m, self.k0, self.l, self.r, self.kf = K, m, k0, l, r, kf
        if split is None:
            split = K // 2 if K >= TWO_SIDED_MIN else K
        if not 0 <= split <= K:
            raise ValueError(f'split {split} outside 0..{K}')
        self.split = s0 = split
        if not cond.flags.c_contiguous:
            cond = np.ascontiguousarray(cond)
        self.amax = max(float(np.abs(a).max(initial=0.0)) for a in (top, local, bot))
        back_nodes = np.arange(K, s0, -1)                       # K .. split+1
        if diag is None:
            fdiag = bdiag = None
        else:
            vals, cols = diag
            fdiag = (vals[:s0, :, 0], vals[:s0, :, 1], cols)
            bdiag = (vals[back_nodes - 1, :, 1], vals[back_nodes - 1, :, 0], cols)

        def forward():
            try:
                return _Sweep(top, local[:s0], cond[:s0, :, :m], cond[:s0, :, m:], fdiag)
            except _ZeroPivot as exc:
                raise _singular(exc.j, K) from None

        def backward():
            try:
                return _Sweep(bot, local[back_nodes], cond[back_nodes - 1, :, m:],
                              cond[back_nodes - 1, :, :m], bdiag)
            except _ZeroPivot as exc:
                raise _singular(int(back_nodes[exc.j]), K) from None

        self.F, self.B = _in_threads([forward, backward],
                                     parallel=back_nodes.size >= TWO_SIDED_MIN // 2)
        W = np.empty((m, m), order='F')
        W[:k0] = self.F.carried
        W[k0:k0 + l] = local[s0]
        W[k0 + l:] = self.B.carried
        lu, ipiv, info = dgetrf(W, overwrite_a=1)
        if info > 0:
            raise _singular(s0, K)
        self.mid = (lu, _perm_from_ipiv(ipiv, m))
        self.umax = max(self.F.umax, self.B.umax, float(np.abs(lu).max()))
        self.nnz = int(self.F.nnz + self.B.nnz + lu.size)

    def solve(self, top, local, cond, bot):
        """Y (K+1, m, nrhs) from the right-hand sides of the row groups (same split)."""
        K, m, s0 = self.K, self.m, self.split
        back_nodes = np.arange(K, s0, -1)
        zf, gf = self.F.forward(top, local[:s0], cond[:s0])
        zb, gb = self.B.forward(bot, local[back_nodes], cond[back_nodes - 1])
        lu, pr = self.mid
        w = np.concatenate([gf, local[s0], gb])[pr]
        Y = np.empty((K + 1, m, top.shape[1]))
        Y[s0] = dtrtrs(lu, dtrtrs(lu, w, lower=1, unitdiag=1)[0], lower=0, overwrite_b=1)[0]
        self.F.back(zf, Y[s0], Y, np.arange(s0))
        self.B.back(zb, Y[s0], Y, back_nodes)
        return Y

    def solve_t(self, Ya):
        """Transpose solve: (top, local, cond, bot) parts of A^-T applied to Ya (K+1, m, r)."""
        K, m, k0, l, s0 = self.K, self.m, self.k0, self.l, self.split
        nrhs = Ya.shape[2]
        back_nodes = np.arange(K, s0, -1)
        acc = np.array(Ya, dtype=float)
        # back substitutions transposed (each feeds the node it came from, ending at split)
        zb_a = self.B.back_t(acc, back_nodes, back_nodes - 1)
        zf_a = self.F.back_t(acc, np.arange(s0), np.arange(1, s0 + 1))
        # the middle system transposed
        lu, pr = self.mid
        z_a = dtrtrs(lu, acc[s0], lower=0, trans=1)[0]
        w_a = dtrtrs(lu, z_a, lower=1, trans=1, unitdiag=1, overwrite_b=1)[0]
        wa = np.empty_like(w_a)
        wa[pr] = w_a
        local_a = np.zeros((K + 1, l, nrhs))
        cond_a = np.zeros((K, self.r, nrhs))
        local_a[s0] = wa[k0:k0 + l]
        top_a, la, ca = self.F.forward_t(zf_a, wa[:k0])
        local_a[:s0], cond_a[:s0] = la, ca
        bot_a, lb, cb = self.B.forward_t(zb_a, wa[k0 + l:])
        local_a[back_nodes], cond_a[back_nodes - 1] = lb, cb
        return top_a, local_a, cond_a, bot_a


def _singular(s, K):
    return SingularInverseError(
        'the discrete inverse-model Jacobian is singular (zero pivot at node '
        f'{s} of {K}); check the boundary-condition selection')


class ReducedStaircase:
    """Alternate column and row elimination (COLROW-style) of the same ABD matrix.

    Same matrix and interface as ``Staircase``. The local rows of node s (l of them,
    on y_s only) are eliminated first with *column* pivoting (GEPP of their
    transpose, getrf): with z = y_s[pr] = [z1; z2] they read U^T xi = b, xi =
    L1^T z1 + L2^T z2, so xi follows from them alone and z1 = L1^-T (xi - L2^T z2).
    Every other row on y_s is rewritten in z2 (m - l unknowns): C y = C1 L1^-T xi +
    (C2 - C1 L1^-T L2^T) z2. The multipliers of this column elimination are bounded
    by 1 (partial pivoting of the transpose); it touches only rows of node s, so all
    nodes are independent. The rows left -- boundary and coupling rows in z2 --
    form an ABD matrix with blocks of m - l columns that ``Staircase`` factors with
    row pivoting. This is the alternation of Varah (1976) and Diaz, Fairweather &
    Keast (COLROW, 1983): column pivoting for the rows that see one block column,
    row pivoting across blocks, with no fill outside the blocks. Per node it costs
    ~(m l^2 + 4 r l (m - l)) for the column step and ~(8/3 (m - l)^3) for the row
    step, against ~(8/3 m^3) for row pivoting over all m columns.
    """

    def __init__(self, top, local, cond, bot):
        K, m, k0, l, r, kf = _staircase_shape(top, local, cond, bot)
        self.K, self.m, self.k0, self.l, self.r, self.kf = K, m, k0, l, r, kf
        mr = m - l
        self.amax = max(float(np.abs(a).max(initial=0.0)) for a in (top, local, bot))
        top_r = np.empty((k0, mr))
        bot_r = np.empty((kf, mr))
        cond_r = np.empty((K, r, 2 * mr))
        self.nodes = []
        umax = 0.0
        for s in range(K + 1):
            lu, ipiv, info = dgetrf(np.asfortranarray(local[s].T))
            if info > 0:
                raise SingularInverseError(
                    'the discrete inverse-model Jacobian is singular (the point equations of '
                    f'node {s} of {K} are rank deficient)')
            pr = _perm_from_ipiv(ipiv, m)
            lu1 = np.asfortranarray(lu[:l])
            L2 = np.ascontiguousarray(lu[l:])                         # (m - l, l)
            umax = max(umax, float(np.abs(lu1).max(initial=0.0)))
            parts = ([top] if s == 0 else [cond[s - 1, :, m:]]) + \
                ([cond[s, :, :m]] if s < K else [bot])
            C = np.concatenate(parts)[:, pr]
            E = dtrsm(1.0, lu1, np.asfortranarray(C[:, :l]), side=1, lower=1, trans_a=1, diag=1)
            Ct = C[:, l:] - E @ L2.T
            umax = max(umax, float(np.abs(Ct).max(initial=0.0)),
                       float(np.abs(E).max(initial=0.0)))
            q0 = parts[0].shape[0]
            E0, E1 = np.ascontiguousarray(E[:q0]), np.ascontiguousarray(E[q0:])
            if s == 0:
                top_r[:] = Ct[:q0]
            else:
                cond_r[s - 1, :, mr:] = Ct[:q0]
            if s < K:
                cond_r[s, :, :mr] = Ct[q0:]
            else:
                bot_r[:] = Ct[q0:]
            self.nodes.append((lu1, L2, pr, E0, E1))
        self.inner = Staircase(top_r, np.zeros((K + 1, 0, mr)), cond_r, bot_r)
        self.umax = max(umax, self.inner.umax)
        self.nnz = int(self.inner.nnz + sum(a.size + b.size + c.size + d.size
                                            for a, b, _, c, d in self.nodes))

    def solve(self, top, local, cond, bot):
        """Y (K+1, m, nrhs) from the right-hand sides of the row groups (same split)."""
        K, m, l = self.K, self.m, self.l
        xi = [dtrsm(1.0, lu1, local[s], lower=0, trans_a=1)
              for s, (lu1, _, _, _, _) in enumerate(self.nodes)]
        top_r = top - self.nodes[0][3] @ xi[0]
        bot_r = bot - self.nodes[K][4] @ xi[K]
        cond_r = np.array(cond, dtype=float)
        for s in range(K):
            cond_r[s] -= self.nodes[s][4] @ xi[s] + self.nodes[s + 1][3] @ xi[s + 1]
        Z2 = self.inner.solve(top_r, np.zeros((K + 1, 0, top.shape[1])), cond_r, bot_r)
        Y = np.empty((K + 1, m, top.shape[1]))
        for s, (lu1, L2, pr, _, _) in enumerate(self.nodes):
            z1 = dtrsm(1.0, lu1, xi[s] - L2.T @ Z2[s], lower=1, trans_a=1, diag=1)
            Y[s, pr[:l]] = z1
            Y[s, pr[l:]] = Z2[s]
        return Y

    def solve_t(self, Ya):
        """Transpose solve: (top, local, cond, bot) parts of A^-T applied to Ya (K+1, m, r)."""
        K, l = self.K, self.l
        nrhs = Ya.shape[2]
        Z2a = np.empty((K + 1, self.m - l, nrhs))
        xia = []
        for s, (lu1, L2, pr, _, _) in enumerate(self.nodes):
            za = Ya[s][pr]
            t = dtrsm(1.0, lu1, za[:l], lower=1, diag=1)
            xia.append(t)
            Z2a[s] = za[l:] - L2 @ t
        top_a, _, cond_a, bot_a = self.inner.solve_t(Z2a)
        xia[0] = xia[0] - self.nodes[0][3].T @ top_a
        xia[K] = xia[K] - self.nodes[K][4].T @ bot_a
        for s in range(K):
            xia[s] = xia[s] - self.nodes[s][4].T @ cond_a[s]
            xia[s + 1] = xia[s + 1] - self.nodes[s + 1][3].T @ cond_a[s]
        local_a = np.stack([dtrsm(1.0, lu1, xia[s], lower=0)
                            for s, (lu1, _, _, _, _) in enumerate(self.nodes)])
        return top_a, local_a, cond_a, bot_a


def _absmax(a) -> float:
    """max |a| (0 for an empty a) from max and min, without an |a| temporary."""
    return max(float(a.max(initial=0.0)), -float(a.min(initial=0.0)))


def _perm_from_ipiv(ipiv, M):
    """Row permutation (gather order) of LAPACK's sequential interchanges (0-based, as
    scipy's getrf returns them): dlaswp applied to 0..M-1."""
    return dlaswp(np.arange(M, dtype=float)[:, None], ipiv).ravel().astype(np.int64)


def factor(J, D, st: BlockStructure) -> StructuredLU:
    """Structured factor of diag(D) J (J sparse in the ``st`` layout)."""
    with no_huge_pages():
        return _factor(J, D, st)


def factor_blocks(holder: list, amax: float, st: BlockStructure) -> StructuredLU:
    """Structured factor of the row-scaled Jacobian held in the block buffer
    ``holder[0]`` (``collocation.BlockJacobian.scaled_blocks``; ``amax`` its largest
    |entry|), handed over: the factor frees the midpoint blocks once condensed."""
    with no_huge_pages(), single_blas_thread():
        return StructuredLU(st, holder, amax)


def _factor(J, D, st):
    if J.format != 'csc':
        J = J.tocsc()
    dest = st.destinations(J.indices, J.indptr)
    _, total = st._layout()
    # written zeros, not np.zeros: calloc leaves fresh pages unmapped, the condensing
    # reads the untouched (all-zero) ones through the shared zero page, and the first
    # write there is then a copy-on-write fault with a TLB shootdown to the other core
    # (an IPI, a VM exit on a virtual machine): N = 20 1.7 -> 0.9 s system time,
    # factor 1.66-1.8 -> 1.33-1.35 s (perf: native_write_msr under do_wp_page)
    buf = np.empty(max(total, int(dest.max()) + 1 if dest.size else 0))
    buf.fill(0.0)
    vals = J.data * D[J.indices]
    buf[dest] = vals
    outside = buf[total:]
    if np.any(outside != 0.0):
        k = int(np.flatnonzero(outside)[0])
        r, c = st._outside[0][k], st._outside[1][k]
        raise StructureError(f'{int(np.count_nonzero(outside))} Jacobian entries outside the '
                             f'block layout (first at row {r}, column {c})')
    amax = float(np.abs(vals).max(initial=0.0))
    # the factor gets the only reference to the blocks: it frees the condensing ones
    # before the staircase, whose factor then reuses their pages
    holder = [buf[:total]]
    del buf, outside, vals
    with single_blas_thread():
        return StructuredLU(st, holder, amax)
