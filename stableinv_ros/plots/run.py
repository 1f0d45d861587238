"""Figures of one recorded run, from the recording alone (no rclpy, Agg backend).

``plot_run(run, outdir)`` writes
  run_input.png     u_ffw as streamed (the recorded commands)
  run_output.png    z and z_d [deg]
  run_error.png     z - z_d [deg]
  run_shapes.png    snapshots of the arm's centreline (plant markers)
and returns their paths.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..recording.analysis import RunData, final_time, tracking_error  # noqa: E402
from . import save_figure


def plot_run(run: RunData, outdir, snapshots: int = 8) -> list[Path]:
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    t0 = run.t_zd[0] if len(run.t_zd) else (run.t_z[0] if len(run.t_z) else 0.0)
    paths = []

    fig, ax = plt.subplots(figsize=(7, 3.2))
    if len(run.t_cmd):
        ax.step(run.t_cmd - t0, run.u_cmd, where='post', lw=0.8)
    ax.set_xlabel('t - T0 [s] (recorder time)')
    ax.set_ylabel('u_ffw (command)')
    ax.set_title(f'streamed feedforward: {run.samples_recorded} samples recorded')
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, outdir / 'run_input.png', dpi=110))

    fig, ax = plt.subplots(figsize=(7, 3.2))
    if len(run.t_z):
        ax.plot(run.t_z - t0, np.degrees(run.z), label='z (plant)')
    if len(run.t_zd):
        ax.plot(run.t_zd - t0, np.degrees(run.z_d), '--', label='z_d (player)')
    ax.set_xlabel('t - T0 [s]')
    ax.set_ylabel('output [deg]')
    ax.legend()
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, outdir / 'run_output.png', dpi=110))

    fig, ax = plt.subplots(figsize=(7, 3.2))
    if len(run.t_z) and len(run.t_zd):
        t, e = tracking_error(run)
        ax.plot(t - t0, np.degrees(e))
        ax.axvline(final_time(run) - t0, color='k', lw=0.6, ls=':', label='tf')
        ax.legend()
    ax.set_xlabel('t - T0 [s]')
    ax.set_ylabel('z - z_d [deg]')
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, outdir / 'run_error.png', dpi=110))

    fig, ax = plt.subplots(figsize=(5, 5))
    if run.shapes:
        # snapshots spread over the stream (pre-actuation, motion, post-actuation)
        window = np.arange(len(run.shapes))
        if len(run.t_zd):
            inside = np.nonzero((run.t_shape >= run.t_zd[0]) & (run.t_shape <= run.t_zd[-1]))[0]
            window = inside if len(inside) else window
        idx = np.unique(window[np.linspace(0, len(window) - 1, snapshots).round().astype(int)])
        cmap = plt.get_cmap('viridis')
        for j, i in enumerate(idx):
            pts = run.shapes[i]
            if len(pts):
                ax.plot(pts[:, 0], pts[:, 1], color=cmap(j / max(len(idx) - 1, 1)),
                        label=f't = {run.t_shape[i] - t0:.2f} s')
        ax.legend(fontsize=7)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title('arm shape (plant markers)')
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, outdir / 'run_shapes.png', dpi=110))
    return paths
