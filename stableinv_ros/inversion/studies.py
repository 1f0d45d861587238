"""Convergence of the approximated boundary conditions (paper Sec. 3.3, Fig. 5).

For growing pre/post-actuation dT the approximated solution (states pinned to
the equilibrium at T0 and Tf) approaches the original one (eigenspace
conditions). Pinning instead of starting on the unstable manifold injects an
error ~ |eta(t0)| exp(-lambda_u dT) at T0 that decays inward with lambda_s (the
mirror image at Tf), so inside [t0, tf] the error falls like
exp(-(lambda_u + |lambda_s|) dT). ``approximation_study`` measures it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .solve import Problem, solve


@dataclass
class ApproximationStudy:
    """Errors e(t) = |eta_approx - eta_orig| for each dT, and the fitted decay rate.

    dT (L,), t (list of (K_l,)), error (list of (K_l,)), max_inside (L,) = max of
    e over [t0, tf]; fitted_rate: slope of -ln(max_inside) over dT [1/s];
    lambda_u, lambda_s: the computed zero-dynamics eigenvalues [1/s].
    """

    dT: np.ndarray
    t: list
    error: list
    max_inside: np.ndarray
    fitted_rate: float
    lambda_u: float
    lambda_s: float
    results_approx: list
    results_orig: list

    def table(self) -> str:
        lines = ['  dT [s]   max e on [t0, tf]',
                 *[f'  {d:6.3f}   {e:.3e}' for d, e in zip(self.dT, self.max_inside)],
                 f'fitted decay rate {self.fitted_rate:.3f} 1/s; '
                 f'lambda_u + |lambda_s| = {self.lambda_u + abs(self.lambda_s):.3f} 1/s '
                 f'(lambda_u = {self.lambda_u:.4f}, lambda_s = {self.lambda_s:.4f}); '
                 f'ratio {self.fitted_rate / (self.lambda_u + abs(self.lambda_s)):.4f}']
        return '\n'.join(lines)


def internal_state(result, model) -> np.ndarray:
    """eta = (beta, beta') for the two-link arm: the passive joint, shape (K, 2)."""
    i = model.coordinate_names().index('beta')
    return np.stack([result.q[:, i], result.v[:, i]], axis=1)


def approximation_study(model, z_d, dTs=(0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3), step=0.01,
                        fit_range=(0.05, 0.3), progress=None) -> ApproximationStudy:
    """Solve approx and original for every dT; fit the decay of the error inside [t0, tf].

    The model must have the two-link arm's passive joint 'beta' (``internal_state``);
    dTs (each >= 0 s) needs two values inside ``fit_range`` (lo < hi) for the fit.
    ParameterError before any solve otherwise.
    """
    if 'beta' not in getattr(model, 'coordinate_names', lambda: ())():
        raise ParameterError("the approximation study compares the passive joint 'beta' of "
                             f'the two-link arm; {getattr(model, "name", model)!r} has none')
    try:
        dTs = np.asarray(dTs, dtype=float).ravel()
        lo, hi = (float(x) for x in fit_range)
    except (TypeError, ValueError):
        raise ParameterError('dTs must be numbers [s] and fit_range a pair (lo, hi) [s]') \
            from None
    if not (np.all(np.isfinite(dTs)) and np.all(dTs >= 0.0)):
        raise ParameterError(f'dTs must be finite values >= 0 s, got {dTs.tolist()}')
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ParameterError(f'fit_range must be (lo, hi) with lo < hi, got {fit_range!r}')
    if np.count_nonzero((dTs >= lo - 1e-12) & (dTs <= hi + 1e-12)) < 2:
        raise ParameterError(f'dTs needs at least two values in fit_range [{lo:g}, {hi:g}] s '
                             'for the rate fit')
    ts, errs, maxes, ra, ro = [], [], [], [], []
    lam = None
    for i, dT in enumerate(dTs):
        a = solve(Problem(model, z_d, pre=dT, post=dT, step=step, bc='approx'))
        o = solve(Problem(model, z_d, pre=dT, post=dT, step=step, bc='original'))
        e = np.linalg.norm(internal_state(a, model) - internal_state(o, model), axis=1)
        inside = (a.t >= z_d.t0 - 1e-12) & (a.t <= z_d.tf + 1e-12)
        ts.append(a.t)
        errs.append(e)
        maxes.append(e[inside].max())
        ra.append(a)
        ro.append(o)
        if lam is None:
            ev = np.asarray(o.meta['zero_dynamics']['eigenvalues_real'])
            lam = (ev.max(), ev.min())
        if progress:
            progress('study', (i + 1) / dTs.size)
    maxes = np.array(maxes)
    sel = (dTs >= lo - 1e-12) & (dTs <= hi + 1e-12) & (maxes > 0)
    slope = np.polyfit(dTs[sel], np.log(maxes[sel]), 1)[0]
    return ApproximationStudy(dT=dTs, t=ts, error=errs, max_inside=maxes, fitted_rate=-slope,
                              lambda_u=lam[0], lambda_s=lam[1], results_approx=ra,
                              results_orig=ro)
