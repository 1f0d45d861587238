"""Zero dynamics of the inverse model, computed numerically from its linearisation.

The inverse-model DAE (paper eqs. 5-8) linearised at the rest configuration
x_eq with constant output is the pencil (paper: "zero dynamics", eq. 12)

    E x' = A x,  x = [dq, dv, mu],
    E = diag(I, M, 0),  A = [[0, I, 0], [f_q, f_v, G^T], [G, 0, 0]],   G = [C; H].

Its finite generalised eigenvalues are the zero-dynamics eigenvalues (the
transmission zeros). For relative degree 2 (the two-link arm) QZ finds them
cleanly; for relative degree 4 (the ANCF arm: its mass matrix does not couple
positions and the root cross-section direction, so H M^-1 B = 0) the infinite
eigenvalues form long Jordan chains that round-off spreads into spurious large
"finite" ones. ``zero_dynamics`` therefore deflates the infinite part exactly:

1. dq = N xi with N an orthonormal null-space basis of C (geometric constraints),
   giving the ODE  M_r xi'' = K_r xi + D_r xi' + B_r tau,  y = H_r xi;
2. in state space s = [xi, xi'] with (A_s, b, c): the relative degree r is the
   first k with c A_s^(k-1) b != 0;
3. the zero dynamics live on Z = ker [c; c A_s; ...; c A_s^(r-1)] (dimension
   2f - r), invariant under the output-zeroing closed loop
   A_cl = A_s - b (c A_s^(r-1) b)^-1 c A_s^r;  A_z = Z^T A_cl Z.

The eigenvalues of A_z are the finite eigenvalues of the pencil; tests check the
two against each other where QZ is reliable. The eigenvectors give the stable
and unstable eigenspaces for the "original" boundary conditions (eqs. 21-22).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..errors import SingularInverseError, UnresolvedZeroDynamicsError
from .inverse_model import InverseModel
from .kept import keep_newest
from .runtime import single_blas_thread


@dataclass
class Linearisation:
    """Second-order linearisation at rest: M dq'' = Kq dq + Dv dq' + C^T lam + B tau."""

    M: np.ndarray      # (n, n)
    Kq: np.ndarray     # (n, n) = df/dq
    Dv: np.ndarray     # (n, n) = df/dv
    C: np.ndarray      # (nc, n)
    B: np.ndarray      # (n, m)
    H: np.ndarray      # (m, n)


@dataclass
class ZeroDynamics:
    """Eigen-structure of the zero dynamics at an equilibrium.

    eigenvalues      (2f - r,) complex
    vectors          (2n, 2f - r) complex right eigenvectors in [dq, dv] coordinates
    left             (2f - r, 2n) complex rows with left[i] @ vectors[:, j] = delta_ij,
                     zero on the complement of Z (the coordinate functionals)
    relative_degree  r
    hyperbolic_tol   |Re lambda| below this counts as a centre mode [1/s]
    """

    eigenvalues: np.ndarray
    vectors: np.ndarray
    left: np.ndarray
    relative_degree: int
    hyperbolic_tol: float
    #: (dim Z, 2n) orthonormal rows mapping [dq, dv] to coordinates of Z, and the
    #: zero-dynamics matrix A_z in those coordinates (for invariant subspaces)
    to_z: np.ndarray = None
    A_z: np.ndarray = None
    #: (r - 2, 2n) linearised hidden servo constraints beyond the velocity level
    #: (z'', ..., z^(r-1) as rows on [dq, dv]); empty for relative degree <= 2
    hidden_rows: np.ndarray = None

    #: and |Re lambda| below this fraction of |lambda| (a mode with a damping ratio
    #: below it is a centre mode: round-off of the stiff fine-mesh spectra)
    relative_tol: float = 0.0
    #: results computed once: ``annihilator`` rows by ``keep``, and 'summary'
    _kept: dict = field(default_factory=dict, repr=False, compare=False)

    def _band(self, ev):
        return np.maximum(self.hyperbolic_tol, self.relative_tol * np.abs(ev))

    @property
    def stable(self) -> np.ndarray:
        return self.eigenvalues.real < -self._band(self.eigenvalues)

    @property
    def unstable(self) -> np.ndarray:
        return self.eigenvalues.real > self._band(self.eigenvalues)

    @property
    def centre(self) -> np.ndarray:
        return ~(self.stable | self.unstable)

    @property
    def slowest_hyperbolic_rate(self) -> float:
        """min |Re lambda| over the hyperbolic eigenvalues [1/s] (inf if none)."""
        hyp = ~self.centre
        return float(np.min(np.abs(self.eigenvalues.real[hyp]))) if np.any(hyp) else np.inf

    @property
    def lightly_damped(self) -> np.ndarray:
        """Hyperbolic eigenvalues of a lightly damped vibration: stable, complex, with
        |Re lambda| < LIGHT_DAMPING_RATIO |lambda|, and without an unstable partner
        within |Re lambda| of their mirror image -conj(lambda). With Rayleigh damping the
        undamped arm's centre modes move off the imaginary axis on their own (by alpha / 2
        + beta omega^2 / 2); the members of a genuine hyperbolic quartet (N = 8: +-26.12
        +- 3113.94i) move together and keep their unstable pair (alpha shifts both by
        -alpha / 2: the pair stays alpha from the mirror, less than |Re lambda|)."""
        ev = self.eigenvalues
        cand = (self.stable & (np.abs(ev.imag) > 0.0)
                & (np.abs(ev.real) < LIGHT_DAMPING_RATIO * np.abs(ev)))
        up = ev[self.unstable]
        up = np.concatenate([up, up.conj()])
        for i in np.flatnonzero(cand):
            mirror = -ev[i].real + 1j * ev[i].imag
            if up.size and np.min(np.abs(up - mirror)) <= abs(ev[i].real):
                cand[i] = False
        return cand

    @property
    def horizon_rate(self) -> float:
        """The rate that sets the automatic horizon [1/s]: min |Re lambda| over the
        hyperbolic eigenvalues that are not ``lightly_damped`` (inf if none). Those decay
        with the arm's own vibration, like the undamped arm's centre modes, which no
        horizon waits for either (README "Horizon")."""
        keep = ~self.centre & ~self.lightly_damped
        ev = self.eigenvalues
        return float(np.min(np.abs(ev.real[keep]))) if np.any(keep) else np.inf

    def annihilator(self, keep: str) -> np.ndarray:
        """Rows R (k, 2n) with R x = 0 exactly for x in an invariant subspace of Z.

        ``keep`` names the subspace: 'unstable' (E^u) or 'stable+centre' (E^s + E^c).
        Built from an ordered real Schur form A_z = Q T Q^T with the kept
        eigenvalues first: Q[:, :k] spans the kept subspace, so the remaining
        orthonormal columns give the rows (no eigenvectors: robust when they are
        nearly parallel). Paper eqs. 21-22 in the servo-constraint coordinates.
        """
        hit = self._kept.get(keep)
        if hit is not None:
            return hit
        band = lambda re, im: self._band(np.hypot(re, im))  # noqa: E731
        if keep == 'unstable':
            select = lambda re, im: re > band(re, im)
        elif keep == 'stable+centre':
            select = lambda re, im: re <= band(re, im)
        else:
            raise ValueError(keep)
        _, Q, k = sla.schur(self.A_z, output='real', sort=select)
        rows = Q[:, k:].T @ self.to_z
        rows.flags.writeable = False
        self._kept[keep] = rows
        return rows

    def summary(self) -> dict:
        """Counts, rates and eigenvalues for meta (a new dict each call, computed once:
        the object is shared read-only by the cache)."""
        kept = self._kept.get('summary')
        if kept is None:
            kept = self._kept['summary'] = self._summary()
        return {**kept, 'eigenvalues_real': list(kept['eigenvalues_real']),
                'eigenvalues_imag': list(kept['eigenvalues_imag'])}

    def _summary(self) -> dict:
        ev = self.eigenvalues
        re = ev.real
        return {'resolved': True, 'relative_degree': self.relative_degree,
                'n_stable': int(self.stable.sum()), 'n_unstable': int(self.unstable.sum()),
                'n_centre': int(self.centre.sum()),
                'slowest_hyperbolic_rate': self.slowest_hyperbolic_rate,
                'horizon_rate': self.horizon_rate,
                'n_lightly_damped': int(self.lightly_damped.sum()),
                # the slowest unstable and stable real parts, by the classification above
                # (a fixed threshold counted round-off centre modes at N = 20)
                'lambda_u': float(re[self.unstable].min()) if self.unstable.any() else None,
                'lambda_s': float(re[self.stable].max()) if self.stable.any() else None,
                'eigenvalues_real': ev.real.tolist(), 'eigenvalues_imag': ev.imag.tolist()}


def unresolved_summary(reason: str) -> dict:
    """``ZeroDynamics.summary`` of zero dynamics that were not computed: the keys of a
    summary, None and empty, and ``reason`` (the UnresolvedZeroDynamicsError's text)."""
    return {'resolved': False, 'reason': reason, 'relative_degree': None,
            'n_stable': None, 'n_unstable': None, 'n_centre': None,
            'slowest_hyperbolic_rate': None, 'horizon_rate': None, 'n_lightly_damped': None,
            'lambda_u': None, 'lambda_s': None,
            'eigenvalues_real': [], 'eigenvalues_imag': []}


def linearise(inv: InverseModel, z_eq) -> Linearisation:
    """Linearisation of the model at the rest configuration with output z_eq.

    At a loaded rest (gravity) the reactions and the holding effort mu_eq are not
    zero, and their geometric stiffness d(C^T lam + B tau)/dq joins -dQ/dq.
    """
    model = inv.model
    q, mu = model.static_state(np.atleast_1d(z_eq))
    q0 = q[None, :]
    v0 = np.zeros_like(q0)
    t0 = np.array([inv.z_d.t0])
    fq, fv = model.forces_jacobian(q0, v0, t0)
    Kq = fq[0]
    if np.any(mu):
        Kq = (Kq + model.constraint_reaction_dq(q0, mu[None, :model.nc])[0]
              + model.input_matrix_dq(q0, mu[None, model.nc:])[0])
    return Linearisation(M=model.mass_matrix(q0)[0], Kq=Kq, Dv=fv[0],
                         C=model.constraint_jacobian(q0)[0], B=model.input_matrix(q0)[0],
                         H=model.output_jacobian(q0)[0])


def dae_pencil(lin: Linearisation):
    """(A, E) of the linearised inverse-model DAE in x = [dq, dv, lam, tau]."""
    n = lin.M.shape[0]
    G = np.vstack([lin.C, lin.H])
    GT = np.hstack([lin.C.T, lin.B])
    p = G.shape[0]
    Z = np.zeros
    A = np.block([[Z((n, n)), np.eye(n), Z((n, p))],
                  [lin.Kq, lin.Dv, GT],
                  [G, Z((p, n)), Z((p, p))]])
    E = sla.block_diag(np.eye(n), lin.M, Z((p, p)))
    return A, E


def pencil_eigenvalues(lin: Linearisation, inf_tol: float = 1e-9) -> np.ndarray:
    """Finite generalised eigenvalues of the DAE pencil by QZ (reliable for r <= 2).

    An eigenvalue alpha/beta counts as infinite when |beta| <= inf_tol * |alpha|
    after balancing the rows of (A, E).
    """
    A, E = dae_pencil(lin)
    s = 1.0 / np.maximum(np.abs(np.hstack([A, E])).max(axis=1), 1e-300)
    w = sla.eig(s[:, None] * A, s[:, None] * E, right=False, homogeneous_eigvals=True)
    alpha, beta = w
    finite = np.abs(beta) > inf_tol * np.abs(alpha)
    return np.sort_complex(alpha[finite] / beta[finite])


def _orth_null(A: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis of the null space of A (columns)."""
    if A.shape[0] == 0:
        return np.eye(A.shape[1])
    return sla.null_space(A, rcond=rtol)


def mechanical_zero_dynamics(lin: Linearisation, rtol: float = 1e-10):
    """Zero dynamics of relative degree 4 from M, Kq, Dv directly: (A_z, Q) or None.

    With the output held (H dq = 0) and the constraints (C dq = 0), dq = N1 xi,
    and the reactions and the input [lam, tau] are removed by a left basis L with
    L^T [C^T, B] = 0:

        Mz xi'' = Dz xi' + Kz xi,    Mz = L^T M N1, Dz = L^T Dv N1, Kz = L^T Kq N1

    (f - 1 equations). Relative degree 4 with respect to tau is Mz singular with a
    left null vector l (H M^-1 B = 0 on the constrained system) and l^T Dz = 0; then
    l^T Kz xi = 0 is the hidden position constraint (the linearised z'' = 0), xi =
    N2 eta, and the R = l-complement rows give the explicit zero dynamics of size
    2 (f - 2) = 2f - r:

        eta'' = (R^T Mz N2)^-1 (R^T Kz N2 eta + R^T Dz N2 eta').

    Unlike the state-space route (closing the loop with 1 / (c A^3 b), entries up to
    1e19 at N = 20) this never divides by the small input gain. Returns None when
    the structure is not that of relative degree 4 (the caller uses the general
    route). Q = N1 N2 (n, f - 2) maps eta to dq (orthonormal columns).
    """
    N1 = _orth_null(np.vstack([lin.C, lin.H]))              # (n, f - 1)
    L = _orth_null(np.vstack([lin.C, lin.B.T]))             # (n, f - 1)
    if N1.shape[1] != L.shape[1] or N1.shape[1] < 2:
        return None
    Mz, Dz, Kz = L.T @ lin.M @ N1, L.T @ lin.Dv @ N1, L.T @ lin.Kq @ N1
    U, sv, _ = np.linalg.svd(Mz)
    if not sv[-1] <= rtol * sv[0] or sv[-2] <= rtol * sv[0]:
        return None                                          # not exactly rank f - 2
    ell = U[:, -1]
    if np.linalg.norm(ell @ Dz) > rtol * max(np.linalg.norm(Dz), 1e-300) and np.any(Dz):
        return None                                          # damping: relative degree 3
    N2 = _orth_null((ell @ Kz)[None, :])                     # (f - 1, f - 2)
    R = _orth_null(ell[None, :])                             # (f - 1, f - 2)
    Mzz = R.T @ Mz @ N2
    k = N2.shape[1]
    A_z = np.block([[np.zeros((k, k)), np.eye(k)],
                    [np.linalg.solve(Mzz, R.T @ Kz @ N2), np.linalg.solve(Mzz, R.T @ Dz @ N2)]])
    return A_z, N1 @ N2


#: a Markov parameter c A^(k-1) b counts as non-zero above this fraction of its
#: round-off scale |c| |A|^(k-1) |b| (see zero_dynamics)
RELATIVE_DEGREE_TOL = 1e-8
#: |Re lambda| <= CENTRE_BAND eps ||A_z|| counts as a centre mode (see zero_dynamics)
CENTRE_BAND = 1e3
#: a stable complex eigenvalue with |Re lambda| below this fraction of |lambda| and no
#: unstable partner near its mirror image is a lightly damped vibration
#: (``ZeroDynamics.lightly_damped``): it does not set the automatic horizon. (The
#: undamped arm's genuine hyperbolic quartets can be as flat, |Re| = 0.0084 |lambda| at
#: N = 8; their partners tell them apart.)
LIGHT_DAMPING_RATIO = 0.01
#: |Re lambda| <= CENTRE_RELATIVE |lambda| counts as a centre mode: the undamped
#: fine-mesh spectra carry round-off real parts up to 2e-6 |lambda| (N = 40; genuine
#: hyperbolic zeros have |Re| >= 0.01 |lambda|)
CENTRE_RELATIVE = 1e-5


#: zero dynamics kept by their linearisation (``zero_dynamics``), the newest last: the
#: solver node's later requests for the same arm skip the eigen-analysis (N = 10: 11
#: ms, and 9 ms for each eigenspace condition's Schur form; two-link 0.34 ms of 7)
ZERO_DYNAMICS_CACHE_SIZE = 8
_ZERO_DYNAMICS_CACHE: dict = {}


# single-threaded BLAS, as inside solve: at N = 20 the slowest hyperbolic rate moves by
# 0.013 (4e-4 relative) between 1 and 2 OpenBLAS threads; the same answer for every caller
@single_blas_thread()
def zero_dynamics(inv: InverseModel, z_eq, hyperbolic_tol: float = 1e-6) -> ZeroDynamics:
    """Zero-dynamics eigenvalues/eigenvectors at rest with output z_eq (see module doc).

    A function of the linearisation alone: kept for the last ZERO_DYNAMICS_CACHE_SIZE
    linearisations (compared bit by bit) and shared, read-only, by their callers.
    Raises SingularInverseError if the input never reaches the output (no finite
    relative degree) or the zero dynamics are not well defined.
    """
    lin = linearise(inv, z_eq)
    key = (float(hyperbolic_tol),) + tuple(
        (a.shape, np.ascontiguousarray(a, dtype=float).tobytes())
        for a in (lin.M, lin.Kq, lin.Dv, lin.C, lin.B, lin.H))
    zd = _ZERO_DYNAMICS_CACHE.pop(key, None)
    if zd is None:
        zd = _zero_dynamics_of(lin, hyperbolic_tol)
        for a in vars(zd).values():
            if isinstance(a, np.ndarray):
                a.flags.writeable = False
    keep_newest(_ZERO_DYNAMICS_CACHE, key, zd, ZERO_DYNAMICS_CACHE_SIZE)
    return zd


def _zero_dynamics_of(lin: Linearisation, hyperbolic_tol: float) -> ZeroDynamics:
    """``zero_dynamics`` of a linearisation, computed."""
    n = lin.M.shape[0]
    m = lin.B.shape[1]
    if m != 1:
        raise NotImplementedError('zero_dynamics: only single-output models are handled')
    N = _orth_null(lin.C)                      # (n, f)
    f = N.shape[1]
    Mr = N.T @ lin.M @ N
    Minv = np.linalg.inv(Mr)
    A_s = np.block([[np.zeros((f, f)), np.eye(f)],
                    [Minv @ (N.T @ lin.Kq @ N), Minv @ (N.T @ lin.Dv @ N)]])
    b = np.concatenate([np.zeros(f), Minv @ (N.T @ lin.B[:, 0])])
    c = np.concatenate([lin.H[0] @ N, np.zeros(f)])
    # Relative degree: first k with c A^(k-1) b != 0. "Non-zero" is judged against
    # the round-off scale of that product, |c| |A|^(k-1) |b| (elementwise absolute
    # values): structural zeros come out exactly 0, the first non-zero Markov
    # parameter at 0.1-0.6 of its scale for N = 4 ... 40. (Normalising c A^(k-1) by its
    # own norm instead lets the stiffest modes swamp it: 5e-19 at N = 30.)
    rows = []
    row = c / np.linalg.norm(c)
    scale = np.abs(row)
    r = None
    absA, absb = np.abs(A_s), np.abs(b)
    for k in range(1, 2 * f + 1):
        rows.append(row / np.linalg.norm(row))
        if abs(row @ b) > RELATIVE_DEGREE_TOL * (scale @ absb):
            r = k
            break
        row, scale = row @ A_s, scale @ absA
        nr = np.linalg.norm(scale)
        if np.linalg.norm(row) == 0.0 or nr == 0.0:
            break
        row, scale = row / nr, scale / nr
    if r is None:
        raise SingularInverseError('the input does not reach the output of the linearised '
                                   'model (no finite relative degree)')
    O = np.array(rows)                         # (r, 2f): c A^k, k < r (normalised)
    P = sla.block_diag(N, N)                   # [xi, xi'] -> [dq, dv]
    mech = mechanical_zero_dynamics(lin) if r == 4 else None
    if mech is not None:
        A_y, Q = mech
        E = sla.block_diag(Q, Q)               # [eta, eta'] -> [dq, dv], orthonormal
    else:
        Z = _orth_null(O)                      # (2f, 2f - r)
        cAr1 = rows[-1]                        # c A^(r-1) / scale
        A_cl = A_s - np.outer(b, (cAr1 @ A_s)) / (cAr1 @ b)
        A_y, E = Z.T @ A_cl @ Z, P @ Z
    # Balanced coordinates y = T^-1 E^T x: the state-space route's closed loop has
    # entries up to ~1e13 (N = 10) beside eigenvalues of ~1e4, and an unbalanced
    # Schur form would move the centre eigenvalues by eps ||A_z||.
    A_z, T = sla.matrix_balance(A_y, permute=False)
    T = np.diag(T) if T.ndim == 1 else T
    Tinv = np.diag(1.0 / np.diag(T))
    ev, V = sla.eig(A_z)
    order = np.argsort(ev.real)
    ev, V = ev[order], V[:, order]
    W = np.linalg.inv(V)                       # rows: coordinate functionals in y
    vectors = E @ (T @ V)
    to_z = Tinv @ E.T                          # [dq, dv] -> y
    left = W @ to_z
    hidden = O[2:] @ P.T if r > 2 else np.zeros((0, 2 * n))
    # The Schur reordering of ``annihilator`` moves eigenvalues by ~eps ||A_z||; the
    # stiff ANCF zero dynamics have ||A_z|| ~ 3e9 (1e-6 1/s of error, enough to make
    # an undamped mode look unstable under gravity's prestress): keep the centre
    # band well above that.
    tol = max(hyperbolic_tol, CENTRE_BAND * np.finfo(float).eps * np.linalg.norm(A_z))
    zd = ZeroDynamics(eigenvalues=ev, vectors=vectors, left=left, relative_degree=r,
                        hyperbolic_tol=tol, relative_tol=CENTRE_RELATIVE, to_z=to_z, A_z=A_z,
                        hidden_rows=hidden)
    if not np.any(lin.Dv) and zd.stable.sum() != zd.unstable.sum():
        # undamped: the spectrum is symmetric (lambda, -lambda); if it does not come out
        # so, double precision does not resolve it (the ANCF arm beyond ~20 elements)
        raise UnresolvedZeroDynamicsError(
            f'the zero dynamics of this undamped model must have as many stable as unstable '
            f'eigenvalues, the computation gave {int(zd.stable.sum())} and '
            f'{int(zd.unstable.sum())}: its eigenvalue problem (size {A_z.shape[0]}) is not '
            'resolved in double precision; use fewer elements (the ANCF arm: at most 20), '
            "or bc='approx' with pre and post given, which need no zero dynamics")
    return zd


def zero_dynamics_eigenvalues(inv: InverseModel, z_eq=None) -> np.ndarray:
    """Convenience: the zero-dynamics eigenvalues at rest with output z_eq (default z_d(t0))."""
    if z_eq is None:
        z_eq = inv.z_d.z0
    return zero_dynamics(inv, z_eq).eigenvalues
