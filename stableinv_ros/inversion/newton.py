"""Damped Newton for the discrete BVP: sparse LU and Deuflhard's natural-monotonicity damping.

Rows are equilibrated once (each row of the initial Jacobian scaled to unit max
norm) so that residuals of different units are comparable; the merit function is
the 2-norm of the scaled residual and convergence means it is below ``tol``.
Steps are damped by halving until the simplified Newton correction shrinks
(the natural monotonicity test); step norms relative to 1 + |X0| are recorded.
While full steps contract by at least CHORD_CONTRACTION the LU factor is kept
(simplified Newton); when a kept factor stops contracting it is refreshed.
(A watchdog that took one untested full step was tried and dropped: on the
10-element ANCF arm it led Newton to a spurious discrete solution.)
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ConvergenceError, SingularInverseError


@dataclass
class NewtonReport:
    """Iteration history: scaled residual norms, step norms, step lengths."""

    residual: list = field(default_factory=list)
    step: list = field(default_factory=list)
    damping: list = field(default_factory=list)
    iterations: int = 0
    factorisations: int = 0
    time_s: float = 0.0
    factor_time_s: float = 0.0

    def as_dict(self) -> dict:
        return {'iterations': self.iterations, 'factorisations': self.factorisations,
                'residual': self.residual, 'step': self.step,
                'damping': self.damping, 'time_s': self.time_s,
                'factor_time_s': self.factor_time_s}


#: keep the LU factor for the next step while a full step contracts at least this much
CHORD_CONTRACTION = 0.1



def _factor(J):
    """Sparse LU in the natural (time) order: the block-banded Jacobian then fills
    only inside its band; COLAMD was 40x slower on the ANCF problem."""
    try:
        return spla.splu(J, permc_spec='NATURAL')
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise SingularInverseError(f'the discrete inverse-model Jacobian is singular ({exc}); '
                                   'check the boundary-condition selection') from None


def newton(residual, jacobian, X0, tol=1e-10, max_iter=30, progress=None, name='BVP',
           weights=None):
    """Solve residual(X) = 0 from X0. Returns (X, NewtonReport, last LU factor, row scale).

    ``progress(iteration, residual_norm)`` is called after every iteration.
    Raises ConvergenceError (with the history) when it does not converge, and
    SingularInverseError when the Jacobian is singular.
    """
    t_start = time.perf_counter()
    rep = NewtonReport()
    X = np.array(X0, dtype=float)
    F = residual(X)
    if not np.all(np.isfinite(F)):
        raise ConvergenceError(f'{name}: the initial guess gives a non-finite residual')
    J = jacobian(X)
    row_max = abs(J).max(axis=1).toarray().ravel()
    if np.any(row_max == 0.0):
        raise SingularInverseError(f'{name}: {int((row_max == 0).sum())} Jacobian rows are zero')
    D = 1.0 / row_max
    Dm = sp.diags(D)
    xscale = (1.0 + np.abs(X)) / (1.0 if weights is None else weights)
    fnorm = np.linalg.norm(D * F)
    rep.residual.append(float(fnorm))
    lu = None
    fresh = True        # factorise a new Jacobian before the next step
    it = 0
    while it < max_iter:
        if fresh:
            if lu is not None:
                J = jacobian(X)
            tf0 = time.perf_counter()
            lu = _factor((Dm @ J).tocsc())
            rep.factor_time_s += time.perf_counter() - tf0
            rep.factorisations += 1
        dX = lu.solve(-(D * F))
        if not np.all(np.isfinite(dX)):
            raise SingularInverseError(f'{name}: the Newton step is not finite (singular Jacobian)')
        step_norm = float(np.max(np.abs(dX) / (1.0 + np.abs(X0))))
        # Natural monotonicity test (Deuflhard): the simplified Newton correction
        # with the same LU, dXbar = -J^-1 F(X + alpha dX), must shrink. It is
        # affine invariant, so it does not depend on how rows are scaled (a plain
        # residual test rejected good full steps on the ANCF arm).
        dnorm = np.linalg.norm(dX / xscale)
        alpha = 1.0
        while True:
            X_try = X + alpha * dX
            F_try = residual(X_try)
            theta = np.inf
            if np.all(np.isfinite(F_try)):
                f_try = np.linalg.norm(D * F_try)
                dbar = lu.solve(-(D * F_try))
                theta = np.linalg.norm(dbar / xscale) / max(dnorm, 1e-300)
                if theta <= 1.0 - alpha / 4.0 or f_try < tol:
                    break
            else:
                f_try = np.inf
            if alpha < 1e-4 or not fresh:
                break
            alpha *= 0.5
        if not fresh and (theta > CHORD_CONTRACTION and f_try >= tol):
            fresh = True          # the old factor no longer contracts: refactorise
            continue
        it += 1
        X, F, fnorm = X_try, F_try, f_try
        rep.residual.append(float(fnorm))
        rep.step.append(step_norm)
        rep.damping.append(alpha)
        rep.iterations = it
        if progress is not None:
            progress(it, fnorm)
        if not np.isfinite(fnorm) or fnorm < tol:
            break
        # Keep the factor (chord step) while full steps contract fast.
        fresh = not (alpha == 1.0 and theta <= CHORD_CONTRACTION)
    rep.time_s = time.perf_counter() - t_start
    if not (np.isfinite(fnorm) and fnorm < tol):
        hist = rep.residual if len(rep.residual) <= 6 else rep.residual[:3] + rep.residual[-3:]
        raise ConvergenceError(
            f'{name}: Newton did not converge in {rep.iterations} iterations '
            f'(scaled residual {fnorm:.3e} > tol {tol:.1e}; history '
            + ', '.join(f'{r:.2e}' for r in hist) + ')', rep.residual, last=X)
    return X, rep, lu, D
