"""Damped Newton for the discrete BVP: sparse LU and Deuflhard's natural-monotonicity damping.

Rows are equilibrated once (each row of the initial Jacobian scaled to unit max
norm) so that residuals of different units are comparable; the merit function is
the 2-norm of the scaled residual. Steps are damped by halving until the
simplified Newton correction shrinks (the natural monotonicity test); step norms
relative to 1 + |X0| are recorded.

Convergence is residual- and error-based: the scaled residual below ``tol`` and the
simplified Newton correction -- the error estimate of the last iterate, measured by
``error_of`` (default: max over the weighted unknowns relative to 1 + |x|) -- at
most ``xtol`` (default XTOL_PER_TOL * tol: 1e-9 for the default tol); that correction
is then added (Deuflhard's NLEQ-ERR). A Newton step that does not halve the estimate, or a
chord step that halves neither it nor the residual, marks the
round-off floor and ends the iteration there (``NewtonReport.error_estimate``
says how far it got). The residual test alone stopped where u_ffw still
depended on the iteration path (README "Newton").

Factor reuse (simplified Newton, chord steps): the LU is kept while full steps
contract by at least CHORD_CONTRACTION, or, up to CHORD_MAX_CONTRACTION, while the
error estimate needs at most CHORD_MAX_STEPS more chord steps at the measured
contraction (counted, not timed: the path must not depend on the machine's load). A chord step is
the simplified correction already computed for the monotonicity test, so it costs
no solve of its own; one that fails the monotonicity test is not taken and the
factor is refreshed at the last iterate.
(A watchdog that took one untested full step was tried and dropped: on the
10-element ANCF arm it led Newton to a spurious discrete solution.)

A diverging Newton is recognised early and ends in DivergenceError (README
"Hopeless requests") instead of running to ``max_iter``:

* non-finite: the residual is not finite for any damping factor down to
  DAMPING_MIN (the old loop ended there too, with an infinite residual);
* damping collapse (Deuflhard's lambda_min): the monotonicity test fails for every
  damping factor down to DAMPING_MIN; the step is not taken;
* stall: the last STALL_WINDOW steps were all damped to <= STALL_DAMPING and the
  Newton correction is no smaller than before them (with such damping the
  monotonicity test only promises a decrease of ~6 % a step; when not even that
  shows in the fresh corrections, Newton is not approaching a solution);
* creep: the last CREEP_WINDOW steps were all damped to <= CREEP_DAMPING (1/256):
  together they move X by about 3 % of the corrections or less, and converging runs
  leave such a phase within 3 steps.

The damping collapse and the stall apply only when the first correction -- the
inverse linearised about the initial guess, RMS over q, v relative to 1 + |x|
(``NewtonReport.correction``) -- exceeds EARLY_STOP_CORRECTION: the request is then
far outside the range of the linearisation. With a moderate first correction damped
Newton can pass through a long, strongly damped phase, the damping collapsing to
DAMPING_MIN on the way, and still converge; there the smallest step is taken and
Newton goes on until max_iter or the creep test. Measured on the test suite and on
sweeps of durations, motions, meshes, steps and stiffnesses: no run that converges
meets a test that applies to it.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ConvergenceError, DivergenceError, SingularInverseError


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
    #: RMS over the weighted unknowns (q, v) of each Newton correction relative to 1 + |x|
    correction: list = field(default_factory=list)
    #: why Newton stopped: 'converged', 'iterations', 'damping', 'non-finite', 'stall' or 'creep'
    reason: str = ''
    #: the linear solver used: 'structured', 'superlu' or 'superlu (fallback: why)'
    linear_solver: str = 'superlu'
    #: ``error_of`` of the simplified Newton correction at the last iterate (solve: the
    #: relative change of u_ffw and q); None when the residual never fell below tol
    error_estimate: float | None = None
    #: per accepted step: True where it reused an older factor (chord step)
    chord: list = field(default_factory=list)
    #: the error-based tolerance used; an error_estimate above it is the round-off floor
    xtol: float | None = None

    def as_dict(self) -> dict:
        return {'iterations': self.iterations, 'factorisations': self.factorisations,
                'residual': self.residual, 'step': self.step,
                'damping': self.damping, 'time_s': self.time_s,
                'factor_time_s': self.factor_time_s, 'correction': self.correction,
                'reason': self.reason, 'linear_solver': self.linear_solver,
                'error_estimate': self.error_estimate, 'chord': self.chord,
                'xtol': self.xtol}


#: keep the LU factor for the next step while a full step contracts at least this much
CHORD_CONTRACTION = 0.1
#: error-based stop: Newton ends when the scaled residual is below tol and the
#: simplified Newton correction is below xtol = XTOL_PER_TOL * tol (1e-9 for the
#: default tol = 1e-10), so a looser tol still buys a faster, looser solve
XTOL_PER_TOL = 10.0
#: up to this contraction the factor is also kept while the chord steps still needed
#: to reach xtol are at most CHORD_MAX_STEPS (``_chord_is_cheaper``)
CHORD_MAX_CONTRACTION = 0.5
CHORD_MAX_STEPS = 6
#: smallest damping factor tried (Deuflhard's lambda_min)
DAMPING_MIN = 1e-4
#: the early divergence tests (damping collapse, stall) apply when the first Newton
#: correction -- the inverse linearised about the initial guess -- changes the states
#: by more than this (RMS over q, v relative to 1 + |x|). Below it damped Newton may
#: wander through a long strongly damped phase and still converge (ANCF arm, rigid
#: start: 90 deg in 0.4 s in 22 iterations, 180 deg in 0.8 s in 28 with the damping
#: down to 6e-5; first corrections 0.37 and 0.18), so it keeps all of max_iter.
EARLY_STOP_CORRECTION = 1.0
#: stall: STALL_WINDOW steps in a row damped to <= STALL_DAMPING without the Newton
#: correction shrinking
STALL_WINDOW = 5
STALL_DAMPING = 0.25
#: creep: CREEP_WINDOW accepted steps in a row damped to <= CREEP_DAMPING, whatever the
#: first correction. Converging runs pass through such phases and leave them: over the
#: test suite and a sweep of 216 requests (ANCF N = 2-6, E 3e5-1.2e7 Pa, 30-150 deg in
#: 0.3-1 s, both kinds of boundary conditions), of 340 Newton runs that converged none
#: had more than 3 such steps in a row; of 203 that used all of max_iter 129 had 8
#: (README "Hopeless requests")
CREEP_WINDOW = 8
CREEP_DAMPING = 2.0 ** -8
#: linear solver when ``newton`` gets none: 'auto' (the default) = the structured
#: factor (``structured.py``) when a block structure with at least AUTO_MIN_NX unknowns
#: per point is given, SuperLU otherwise; 'structured' whenever a block structure is
#: given; 'superlu' = the reference path. On the ANCF arm the structured factor is
#: 1.2-1.7x faster per whole solve (README "Linear algebra"); on the two-link arm
#: (7 unknowns per point) its per-node Python work makes it 2-3x slower than SuperLU.
DEFAULT_LINEAR_SOLVER = 'auto'
AUTO_MIN_NX = 24
LINEAR_SOLVERS = ('auto', 'structured', 'superlu')


def _row_max(J) -> np.ndarray:
    """max_j |J_ij| per row i of the sparse J, (rows,): one unbuffered maximum over
    the stored entries (scipy's abs(J).max(axis=1) converts to CSR first: 7.4 -> 2.1 ms
    at ANCF N = 10, 0.28 -> 0.03 ms on the two-link arm)."""
    if J.format != 'csc' or not J.has_canonical_format:
        J = J.tocsc(copy=True)
        J.sum_duplicates()          # entries of a row position add up, as in abs(J)
    out = np.zeros(J.shape[0])
    np.maximum.at(out, J.indices, np.abs(J.data))
    return out


def _row_scaled(J, D) -> sp.csc_matrix:
    """diag(D) J in CSC (the matrix SuperLU factors), without a sparse product."""
    J = J.tocsc(copy=True)
    J.data *= D[J.indices]
    return J


#: SuperLU's panel size and supernode relaxation for these banded Jacobians: one column
#: a panel, supernodes relaxed to 2 columns. Against scipy's defaults, alternating in one
#: process (2026-12-17): two-link h = 0.01 s 2.66 -> 1.86 ms, h = 2.5 ms 8.7 -> 6.7 ms;
#: ANCF N = 4 222 -> 194 ms (the same fill to 0.3 %, residuals alike)
SUPERLU_OPTIONS = {'panel_size': 1, 'relax': 2}


def _factor(J):
    """Sparse LU in the natural (time) order: the block-banded Jacobian then fills
    only inside its band; COLAMD was 40x slower on the ANCF problem."""
    try:
        return spla.splu(J, permc_spec='NATURAL', **SUPERLU_OPTIONS)
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise SingularInverseError(f'the discrete inverse-model Jacobian is singular ({exc}); '
                                   'check the boundary-condition selection') from None


def uses_structured_factor(nx: int, solver: str | None = None) -> bool:
    """Whether ``solver`` (default DEFAULT_LINEAR_SOLVER) factors a Jacobian of ``nx``
    unknowns a point with the structured solver ('auto': from AUTO_MIN_NX on), not
    SuperLU."""
    solver = DEFAULT_LINEAR_SOLVER if solver is None else solver
    return solver == 'structured' or (solver == 'auto' and nx >= AUTO_MIN_NX)


def newton(residual, jacobian, X0, tol=1e-10, max_iter=30, progress=None, name='BVP',
           weights=None, structure=None, linear_solver=None, xtol=None, error_of=None,
           block_jacobian=None):
    """Solve residual(X) = 0 from X0. Returns (X, NewtonReport, last LU factor, row scale).

    ``structure``: the ``structured.BlockStructure`` of the Jacobian
    (``Discretisation.block_structure()``); with it ``linear_solver`` 'structured'
    factors with the almost-block-diagonal solver, 'auto' (the default,
    DEFAULT_LINEAR_SOLVER) does so from AUTO_MIN_NX unknowns per point on, and
    'superlu' factors with SuperLU. Where the structured factor
    cannot be used (a Jacobian outside the layout, growth above
    structured.GROWTH_LIMIT) Newton falls back to SuperLU and says why in
    ``NewtonReport.linear_solver``. ``block_jacobian(X)``: the same Jacobian as a
    ``collocation.BlockJacobian`` (its entries with their places in the blocks of
    ``structure``); the structured factor then takes it instead of the sparse
    ``jacobian(X)``, which is formed only for SuperLU.

    ``xtol``: the error-based stop (module docstring; default XTOL_PER_TOL * tol).
    ``error_of(X, dX)`` measures a
    correction dX at X (default: max over the weighted unknowns of |dX| / (1 + |X|));
    ``solve`` measures it on what the result is for (``solve.newton_error``).

    ``progress(iteration, residual_norm)`` is called after every iteration.
    Raises ConvergenceError (with the history) when it does not converge in
    ``max_iter`` iterations, DivergenceError (a ConvergenceError, with the report)
    as soon as it is recognised as diverging (module docstring), and
    SingularInverseError when the Jacobian is singular.
    """
    t_start = time.perf_counter()
    if xtol is None:
        xtol = XTOL_PER_TOL * tol
    rep = NewtonReport(xtol=float(xtol))
    X = np.array(X0, dtype=float)
    F = residual(X)
    if not np.all(np.isfinite(F)):
        raise ConvergenceError(f'{name}: the initial guess gives a non-finite residual')
    solver = DEFAULT_LINEAR_SOLVER if linear_solver is None else linear_solver
    if solver not in LINEAR_SOLVERS:
        raise ValueError(f'linear_solver must be one of {LINEAR_SOLVERS}, got {solver!r}')
    if solver == 'structured' and structure is None:
        raise ValueError("linear_solver='structured' needs the block structure")
    structured = structure is not None and uses_structured_factor(structure.nx, solver)
    blocks = structured and block_jacobian is not None     # J: a BlockJacobian
    J = block_jacobian(X) if blocks else jacobian(X)
    row_max = J.row_max() if blocks else _row_max(J)
    if np.any(row_max == 0.0):
        raise SingularInverseError(f'{name}: {int((row_max == 0).sum())} Jacobian rows are zero')
    D = 1.0 / row_max
    xscale = (1.0 + np.abs(X)) / (1.0 if weights is None else weights)
    # unknowns that count in the step norm (weights 1e-300 switch the others off)
    n_weighted = X.size if weights is None else max(int(np.sum(np.asarray(weights) > 1e-100)), 1)
    if error_of is None:
        emask = np.flatnonzero(np.ones(X.size, dtype=bool) if weights is None
                               else np.asarray(weights) > 1e-100)

        def error_of(X, dX):
            return float(np.max(np.abs(dX[emask]) / (1.0 + np.abs(X[emask]))))
    levels = []          # Newton correction norm at the start of every accepted iteration
    first = None         # RMS size of the first correction (EARLY_STOP_CORRECTION)
    fnorm = np.linalg.norm(D * F)
    rep.residual.append(float(fnorm))
    rep.linear_solver = 'structured' if structured else 'superlu'
    lu = None
    fresh = True        # factorise a new Jacobian before the next step
    dbar = None         # simplified Newton correction at X with the current factor
    it = 0
    while it < max_iter:
        if fresh:
            if lu is not None:
                # the old factor goes before the new one is built: one factor's
                # memory less at the peak (0.15 GB at N = 10), faulted in once less
                lu = None
                J = block_jacobian(X) if blocks else jacobian(X)
            tf0 = time.perf_counter()
            if structured:
                from . import structured as _st
                try:
                    if blocks:
                        # the factor gets the only reference to the blocks: it frees
                        # the condensed ones before the staircase
                        buf, amax = J.scaled_blocks(D)
                        holder, J, buf = [buf], None, None
                        lu = _st.factor_blocks(holder, amax, structure)
                    else:
                        lu = _st.factor(J, D, structure)
                except _st.StructureError as exc:
                    structured = blocks = False
                    rep.linear_solver = f'superlu (fallback: {exc})'
                    J = jacobian(X)
            if not structured:
                lu = _factor(_row_scaled(J, D))
            rep.factor_time_s += time.perf_counter() - tf0
            rep.factorisations += 1
            dX = lu.solve(-(D * F))
        else:
            # chord step: the simplified correction of the last trial is J_old^-1 F(X)
            dX = dbar
        newton_step = fresh
        if not np.all(np.isfinite(dX)):
            raise SingularInverseError(f'{name}: the Newton step is not finite (singular Jacobian)')
        step_norm = float(np.max(np.abs(dX) / (1.0 + np.abs(X0))))
        # Natural monotonicity test (Deuflhard): the simplified Newton correction
        # with the same LU, dXbar = -J^-1 F(X + alpha dX), must shrink. It is
        # affine invariant, so it does not depend on how rows are scaled (a plain
        # residual test rejected good full steps on the ANCF arm).
        dnorm = np.linalg.norm(dX / xscale)
        if first is None:
            first = float(dnorm / np.sqrt(n_weighted))
        early = first > EARLY_STOP_CORRECTION
        if (early and len(levels) >= STALL_WINDOW
                and max(rep.damping[-STALL_WINDOW:]) <= STALL_DAMPING
                and dnorm >= levels[-STALL_WINDOW]):
            rep.correction.append(float(dnorm / np.sqrt(n_weighted)))
            _diverged(rep, t_start, name, 'stall',
                      f'{STALL_WINDOW} steps in a row were damped to <= {STALL_DAMPING:g} and the '
                      f'Newton correction did not shrink ({levels[-STALL_WINDOW]:.1e} -> '
                      f'{dnorm:.1e})', X)
        alpha = 1.0
        finite = False
        while True:
            X_try = X + alpha * dX
            F_try = residual(X_try)
            theta = np.inf
            if np.all(np.isfinite(F_try)):
                finite = True
                f_try = np.linalg.norm(D * F_try)
                dbar = lu.solve(-(D * F_try))
                theta = np.linalg.norm(dbar / xscale) / max(dnorm, 1e-300)
                if theta <= 1.0 - alpha / 4.0 or f_try < tol:
                    break
            else:
                f_try = np.inf
            if not fresh:
                break
            if alpha < DAMPING_MIN:
                # no damped step passes the monotonicity test
                if not finite:
                    rep.correction.append(float(dnorm / np.sqrt(n_weighted)))
                    _diverged(rep, t_start, name, 'non-finite',
                              'the residual is not finite for any damping factor down to '
                              f'{DAMPING_MIN:g}', X)
                if early:     # Deuflhard's lambda_min test
                    rep.correction.append(float(dnorm / np.sqrt(n_weighted)))
                    _diverged(rep, t_start, name, 'damping',
                              'the natural monotonicity test failed for every damping factor '
                              f'down to {DAMPING_MIN:g}', X)
                break         # take the smallest step and go on
            alpha *= 0.5
        if not fresh and not (theta <= 0.75 or f_try < tol):
            fresh = True          # the old factor does not contract: refactorise at X
            continue
        it += 1
        levels.append(dnorm)
        rep.correction.append(float(dnorm / np.sqrt(n_weighted)))
        X, F, fnorm = X_try, F_try, f_try
        rep.residual.append(float(fnorm))
        rep.step.append(step_norm)
        rep.damping.append(alpha)
        rep.chord.append(not newton_step)
        rep.iterations = it
        if progress is not None:
            progress(it, fnorm)
        if not np.isfinite(fnorm):
            break
        # Error-based stop (Deuflhard's NLEQ-ERR): the simplified correction dbar
        # estimates the error left in X; at or below xtol it is added (it is already
        # computed), leaving an error of ~theta xtol. The residual test alone stops
        # where u_ffw still depends on the iteration path. A step that halves neither
        # the estimate nor (chord steps) the residual marks the round-off floor: stop
        # there (N = 20: the u_ffw estimate levels off at 1.1e-9 and the residual at
        # 4.6e-13; a new factor there cost 1.3 s and gained nothing).
        err = error_of(X, dbar) if np.isfinite(theta) else np.inf
        if fnorm < tol:
            floor = (rep.error_estimate is not None and err > 0.5 * rep.error_estimate
                     and (newton_step or fnorm > 0.5 * rep.residual[-2]))
            rep.error_estimate = err
            if err <= xtol:
                X_fin = X + dbar
                F_fin = residual(X_fin)
                f_fin = np.linalg.norm(D * F_fin)
                if f_fin < tol:
                    X, F, fnorm = X_fin, F_fin, f_fin
                    rep.residual.append(float(fnorm))
                break
            if floor:
                break
        if (len(rep.damping) >= CREEP_WINDOW
                and max(rep.damping[-CREEP_WINDOW:]) <= CREEP_DAMPING):
            _diverged(rep, t_start, name, 'creep',
                      f'{CREEP_WINDOW} steps in a row were damped to <= {CREEP_DAMPING:.2g} '
                      f'(scaled residual {rep.residual[-CREEP_WINDOW - 1]:.2e} -> '
                      f'{fnorm:.2e}): Newton creeps instead of approaching a solution', X)
        # Keep the factor (chord step) while full steps contract fast, or while few
        # chord steps still reach xtol at the contraction of the error estimate
        # itself (on the ANCF arm the unresolved stiff modes make v, and so theta,
        # converge more slowly than u_ffw and q).
        fresh = not (alpha == 1.0 and (
            theta <= CHORD_CONTRACTION
            or _chord_is_cheaper(err / max(error_of(X - dX, dX), 1e-300), err, xtol)))
    rep.time_s = time.perf_counter() - t_start
    if not (np.isfinite(fnorm) and fnorm < tol):
        rep.reason = 'iterations'
        exc = ConvergenceError(
            f'{name}: Newton did not converge in {rep.iterations} iterations '
            f'(scaled residual {fnorm:.3e} > tol {tol:.1e}; history '
            + _history(rep.residual) + ')', rep.residual, last=X)
        exc.report = rep
        raise exc
    rep.reason = 'converged'
    return X, rep, lu, D


def _chord_is_cheaper(theta, err, xtol) -> bool:
    """Whether the chord steps still needed from the error estimate err down to xtol
    at contraction theta number at most CHORD_MAX_STEPS (about the cost of a new
    Jacobian and factor on the ANCF arm: there a factor costs 5-10 chord steps).
    By counts, not timings, so that the iteration path and u_ffw do not depend on
    the load of the machine."""
    if not err > xtol:
        return True
    if not theta <= CHORD_MAX_CONTRACTION:
        return False
    return bool(np.log(xtol / err) / np.log(theta) <= CHORD_MAX_STEPS)


def _history(residual) -> str:
    hist = residual if len(residual) <= 6 else residual[:3] + residual[-3:]
    return ', '.join(f'{r:.2e}' for r in hist)


def _diverged(rep: NewtonReport, t_start: float, name: str, reason: str, why: str, X):
    """Raise DivergenceError: Newton was recognised as diverging (``why``)."""
    rep.time_s = time.perf_counter() - t_start
    rep.reason = reason
    raise DivergenceError(
        f'{name}: Newton did not converge, it diverges (recognised after {rep.iterations} '
        f'iterations and {rep.factorisations} factorisations): {why} (scaled residual history '
        + _history(rep.residual) + ')', rep.residual, last=X, reason=reason, report=rep)
