"""Eigenspace boundary conditions of the discretised inverse model (paper eqs. 21-22 on the grid).

The original conditions say: at T0 the state has no component on the stable (and, for
the undamped arm, centre) modes, at Tf none on the unstable ones. On the grid, the modes
that matter are those of the *discrete* problem: at rest the Simpson equations of one
interval, with its midpoint eliminated, are a linear recurrence of the node states,

    E y_{i+1} + F y_i = 0,     y = x - x_eq (nx,),

whose multipliers rho (y_{i+1} = rho y_i) split into growing (|rho| > 1) and the rest.
The discrete problem is well conditioned when the T0 rows fix every non-growing mode and
the Tf rows every growing one (a discrete dichotomy; de Hoog & Mattheij 1987, and
Ascher, Mattheij & Russell, Numerical Solution of BVPs for ODEs, on dichotomy and
conditioning). With the position-level servo
constraint the modes of the recurrence are not those of the continuous zero dynamics:
the discretisation adds spurious hyperbolic modes (ANCF N = 2 ... 10, h = 0.01 s: 4 or
6, among them two zig-zags, rho < 0) and puts the fast continuous ones (Re lambda h > 1,
Im lambda h >> 1) on the unit circle, where Lobatto IIIA puts every stiff oscillation.
Rows from the continuous eigenspaces then leave one decaying mode unfixed at T0: the
Jacobian is singular to round-off (README "Boundary conditions on the grid").

Multipliers on the unit circle (the undamped arm's vibrations) and inside it go to T0,
as the continuous centre modes do: the arm is at rest in them before the motion.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import SingularInverseError
from .boundary import BoundaryConditions, LinearRows
from .collocation import Discretisation, SimpsonGrid
from .inverse_model import InverseModel
from .kept import keep_newest

#: |rho| > 1 + DISCRETE_CENTRE_BAND is a growing mode of the interval map. The unit-circle
#: multipliers come out within 2e-5 of 1 (ANCF N = 10, h = 0.01 s), the slowest growing
#: one at 1.12 (a spurious pair, 11.5 1/s) and the physical one at e^(33.7 h)
DISCRETE_CENTRE_BAND = 1e-3
DICHOTOMY_CACHE_SIZE = 8
_DICHOTOMY_CACHE: dict = {}


@dataclass(frozen=True)
class DiscreteDichotomy:
    """The interval map's modes at rest and the boundary rows they give.

    multipliers  (nx,) complex   rho of E y_{i+1} + F y_i = 0 (inf where beta = 0)
    rows_start   (2n - k, nx)    R0: R0 (x(T0) - x_eq) = 0 fixes every non-growing mode
                                 (beside the point rows of the first node)
    rows_end     (k, nx)         Rf: Rf (x(Tf) - x_eq) = 0, no growing component
    x_eq         (nx,)           the rest state linearised about
    """

    multipliers: np.ndarray
    rows_start: np.ndarray
    rows_end: np.ndarray
    x_eq: np.ndarray

    @property
    def growing(self) -> int:
        return self.rows_end.shape[0]


def interval_pencil(inv: InverseModel, step: float, x_eq: np.ndarray):
    """(F, E, P) at rest x_eq: one interval's rows after eliminating its midpoint,
    E y_{i+1} + F y_i = 0 (nx, nx each), and P (n + p, nx) the point rows of a node.

    Taken from the Jacobian of the shipped discretisation on a 2-interval grid (its
    second interval, so that every row is an interior one), so the recurrence is the
    one Newton sees, entry by entry. The midpoint columns (nx) of the interval's 2 nx
    rows have full rank; their left null space combines the rows into E and F."""
    n, p, nx = inv.n, inv.p, inv.nx
    grid = SimpsonGrid(0.0, 2.0 * step, 2)
    square = BoundaryConditions(start=[LinearRows(np.zeros((2 * n, nx)), x_eq)])
    disc = Discretisation(inv, grid, square)
    J = disc.jacobian(np.tile(x_eq, grid.npts)).tocsr()
    pos = disc._row_position
    point = lambda j: pos[j * (n + p) + np.arange(n + p)]  # noqa: E731
    rows = np.concatenate([point(3), point(4),
                           pos[disc.n_point_rows + 4 * n + np.arange(4 * n)]])
    cols = lambda j: slice(j * nx, (j + 1) * nx)  # noqa: E731
    block = J[rows].toarray()
    mid = block[:, cols(3)]
    U, s, _ = np.linalg.svd(mid)
    if s[-1] <= 1e-13 * s[0]:
        raise SingularInverseError('the discretised inverse model at rest has a singular '
                                   'midpoint block: its interval map is not defined')
    L = U[:, nx:].T
    P = J[point(0)].toarray()[:, cols(0)]
    return L @ block[:, cols(2)], L @ block[:, cols(4)], P


def _real_span(vectors: np.ndarray, k: int) -> np.ndarray:
    """Orthonormal real basis (nx, k) of the span of complex columns (conjugate pairs)."""
    U, s, _ = np.linalg.svd(np.concatenate([vectors.real, vectors.imag], axis=1),
                            full_matrices=False)
    if k and s[k - 1] < 1e-10 * s[0]:
        raise SingularInverseError('the growing modes of the interval map at rest are '
                                   "not independent; use bc='approx'")
    return U[:, :k]


def discrete_dichotomy(inv: InverseModel, step: float, z_eq) -> DiscreteDichotomy:
    """Boundary rows from the interval map at rest with output z_eq (module docstring).

    Kept for the last DICHOTOMY_CACHE_SIZE (step, level, point Jacobian at rest)
    keys: with the collocation constants of the step, the point Jacobian at rest fixes
    the interval's rows (the solver node's later requests skip N = 10's 0.1 s).
    Raises SingularInverseError if the rows do not separate (no clear dichotomy)."""
    x_eq = inv.equilibrium_point(z_eq)
    pj = inv.jacobian(np.zeros(1), x_eq[None, :])
    key = (float(step), inv.level, inv.n, inv.p, x_eq.tobytes(),
           tuple(np.ascontiguousarray(a).tobytes() for a in vars(pj).values()))
    hit = _DICHOTOMY_CACHE.pop(key, None)
    if hit is None:
        hit = _dichotomy_of(inv, *interval_pencil(inv, step, x_eq), x_eq)
    keep_newest(_DICHOTOMY_CACHE, key, hit, DICHOTOMY_CACHE_SIZE)
    return hit


def _dichotomy_of(inv, F, E, P, x_eq) -> DiscreteDichotomy:
    """The rows from the growing modes alone: their right eigenvectors (T0 rows
    annihilate them) and left ones (u^H E is zero on every other mode: the Tf rows).
    Neither needs the superstable and unit-circle groups resolved one by one, and no
    reordered QZ form (whose swaps LAPACK refuses for some steps)."""
    n, nx = inv.n, inv.nx
    rho, vl, vr = sla.eig(-F, E, left=True, right=True)
    if np.any(np.isnan(rho)):
        raise SingularInverseError('the interval map at rest is a singular pencil (an '
                                   "undetermined mode); use bc='approx'")
    grows = ~(np.abs(rho) <= 1.0 + DISCRETE_CENTRE_BAND)           # inf grows
    k = int(np.count_nonzero(grows))
    if k > 2 * n:
        raise SingularInverseError(f'the interval map at rest has {k} growing modes, more '
                                   f"than the {2 * n} boundary rows; use bc='approx'")
    Vg = _real_span(vr[:, grows], k)                        # growing right subspace
    Rf = _real_span((vl[:, grows].conj().T @ E).T, k).T     # zero on the other modes
    # T0: annihilate the growing subspace; the first node's point rows (which every mode
    # with rho != 0 satisfies) are already in the system, so keep the complement of theirs
    Qp = sla.orth(P.T)
    A0 = sla.null_space(Vg.T).T                             # (nx - k, nx), A0 Vg = 0
    G = A0 - (A0 @ Qp) @ Qp.T
    _, s, Vt = np.linalg.svd(G)
    k0 = 2 * n - k
    if s[k0 - 1] < 1e-8 * s[0] or (s.size > k0 and s[k0] > 1e-6 * s[0]):
        raise SingularInverseError(
            'the discrete eigenspace rows at T0 are not separated from the point rows '
            f'(singular values {s[k0 - 1]:.1e}, {s[k0] if s.size > k0 else 0.0:.1e}); '
            "use bc='approx'")
    out = DiscreteDichotomy(multipliers=rho, rows_start=Vt[:k0].copy(), rows_end=Rf.copy(),
                            x_eq=x_eq.copy())
    for a in (out.multipliers, out.rows_start, out.rows_end, out.x_eq):
        a.flags.writeable = False
    return out
