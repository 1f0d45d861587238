"""Figures of the two-link benchmark: the paper's Fig. 3 (solution) and Fig. 5 (convergence)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import matplotlib.pyplot as plt

from ..inversion.studies import ApproximationStudy, internal_state
from . import save_figure


def solution_figures(result, model, out_dir, z_sim=None) -> list[Path]:
    """Fig. 3: (a) z_d and achieved z, (b) u_ffw with pre-actuation, (c) phase portrait.

    ``z_sim`` (K, 1): output of a forward simulation under u_ffw, if available.
    """
    out = Path(out_dir)
    t = result.t
    tr = result.meta.get('trajectory', {})
    t0, tf = tr.get('t0', 0.0), tr.get('tf', 1.0)
    paths = []

    fig, ax = plt.subplots(figsize=(5, 3.4))
    ax.plot(t, np.degrees(result.z_d[:, 0]), 'k--', label='$z_d$')
    ax.plot(t, np.degrees(result.z[:, 0]), label='$z$ (inverse model)')
    if z_sim is not None:
        ax.plot(t, np.degrees(z_sim[:, 0]), ':', label='$z$ (forward simulation)')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('output [deg]')
    ax.legend()
    ax.grid(alpha=.3)
    paths.append(save_figure(fig, out / 'two_arm_output.png'))

    fig, ax = plt.subplots(figsize=(5, 3.4))
    ax.plot(t, result.u[:, 0])
    ax.axvspan(t[0], t0, color='tab:orange', alpha=.12, label='pre-actuation')
    ax.axvspan(tf, t[-1], color='tab:green', alpha=.12, label='post-actuation')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('$u_{ffw}$ [N m]')
    ax.legend()
    ax.grid(alpha=.3)
    paths.append(save_figure(fig, out / 'two_arm_input.png'))

    eta = internal_state(result, model)
    fig, ax = plt.subplots(figsize=(4.6, 4))
    ax.plot(np.degrees(eta[:, 0]), np.degrees(eta[:, 1]), label='solution')
    zd = result.meta.get('zero_dynamics', {})
    ev = np.array(zd.get('eigenvalues_real', []))
    r = np.degrees(np.abs(eta[:, 0]).max()) * 0.6
    for lam, name, style in ((ev.max(initial=0), '$E^u$', 'r--'), (ev.min(initial=0), '$E^s$', 'g--')):
        if lam:
            d = np.array([1.0, lam]) / np.hypot(1.0, lam)
            s = r / abs(d[0]) if d[0] else r
            ax.plot([-s * d[0], s * d[0]], [-s * d[1], s * d[1]], style, lw=1,
                    label=f'{name} ($\\lambda$ = {lam:.3f} 1/s)')
    ax.set_xlabel(r'$\beta$ [deg]')
    ax.set_ylabel(r'$\dot\beta$ [deg/s]')
    ax.legend(fontsize=8)
    ax.grid(alpha=.3)
    paths.append(save_figure(fig, out / 'two_arm_phase.png'))
    return paths


def convergence_figures(study: ApproximationStudy, out_dir) -> list[Path]:
    """Fig. 5: u for growing dT (approx vs orig), and e(t) on a log axis."""
    out = Path(out_dir)
    paths = []
    fig, ax = plt.subplots(figsize=(5.4, 3.6))
    ro = study.results_orig[-1]
    ax.plot(ro.t, ro.u[:, 0], 'k', lw=2, label=f'orig, dT = {study.dT[-1]:.2f} s')
    for dT, ra in zip(study.dT, study.results_approx):
        ax.plot(ra.t, ra.u[:, 0], lw=1, label=f'approx, dT = {dT:.2f} s')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('u [N m]')
    ax.legend(fontsize=7)
    ax.grid(alpha=.3)
    paths.append(save_figure(fig, out / 'two_arm_convergence_input.png'))

    fig, ax = plt.subplots(figsize=(5.4, 3.6))
    for dT, t, e in zip(study.dT, study.t, study.error):
        ax.semilogy(t, np.maximum(e, 1e-16), lw=1, label=f'dT = {dT:.2f} s')
    ax.set_xlabel('t [s]')
    ax.set_ylabel(r'$e(t) = \|\eta_{approx} - \eta_{orig}\|$')
    ax.set_title(f'fitted rate {study.fitted_rate:.2f} 1/s vs '
                 f'$\\lambda_u + |\\lambda_s|$ = {study.lambda_u + abs(study.lambda_s):.2f} 1/s',
                 fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=.3, which='both')
    paths.append(save_figure(fig, out / 'two_arm_convergence_error.png'))
    return paths
