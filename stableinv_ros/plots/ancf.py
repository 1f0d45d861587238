"""Figures of a forward simulation of the ANCF arm (paper Figs. 9 and 10).

``plot_simulation(result, model, out_dir, tf=None, gif=False)`` writes
  simulation_output.png  z and z_d [deg] over t,
  simulation_error.png   z - z_d [deg] over t,
  simulation_xy.png      the deformed beam in the x-y plane at several instants (Fig. 10),
  simulation.gif         (optional) the motion as an animation (PillowWriter),
and returns their paths. Matplotlib runs with the Agg backend (no display).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _shapes(result, model):
    """(times (S,), shapes (S, P, 2)) from the result extras or recomputed from q."""
    if 'shapes' in result.extras and 'shapes_t' in result.extras:
        return np.asarray(result.extras['shapes_t']), np.asarray(result.extras['shapes'])
    if model is not None and hasattr(model, 'centreline'):
        idx = np.linspace(0, result.t.size - 1, min(result.t.size, 200)).astype(int)
        return result.t[idx], model.centreline(result.q[idx])
    return None, None


def plot_output(result, path, tf=None):
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(result.t, np.degrees(result.z_d[:, 0]), 'k--', label='$z_d$')
    ax.plot(result.t, np.degrees(result.z[:, 0]), label='$z$')
    if tf is not None:
        ax.axvline(tf, color='0.7', lw=0.8)
    ax.set(xlabel='t [s]', ylabel='output [deg]', title='Simulated output')
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_error(result, path, tf=None):
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(result.t, np.degrees(result.tracking_error[:, 0]))
    if tf is not None:
        ax.axvline(tf, color='0.7', lw=0.8)
    ax.set(xlabel='t [s]', ylabel='$z - z_d$ [deg]', title='Tracking error')
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_xy(times, shapes, path, instants=9):
    """The beam at ``instants`` equally spaced sample times, in a 3 x 3 grid (Fig. 10)."""
    idx = np.linspace(0, len(times) - 1, instants).astype(int)
    lim = np.abs(shapes).max() * 1.1
    rows = int(np.ceil(instants / 3))
    fig, axes = plt.subplots(rows, 3, figsize=(9, 3 * rows), squeeze=False)
    for ax, i in zip(axes.ravel(), idx):
        ax.plot(shapes[0, :, 0], shapes[0, :, 1], color='0.8', lw=1)
        ax.plot(shapes[i, :, 0], shapes[i, :, 1], lw=2)
        ax.plot(shapes[i, -1, 0], shapes[i, -1, 1], 'o', ms=4)
        ax.plot(0, 0, 'ks', ms=5)
        ax.set(xlim=(-0.1 * lim, lim), ylim=(-0.3 * lim, lim), aspect='equal',
               title=f't = {times[i]:.2f} s')
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(idx):]:
        ax.axis('off')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def animate(times, shapes, path, fps=20, max_frames=60):
    """Animated GIF of the beam (matplotlib PillowWriter), at most ``max_frames`` frames."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    keep = np.linspace(0, len(times) - 1, min(len(times), max_frames)).astype(int)
    times, shapes = np.asarray(times)[keep], np.asarray(shapes)[keep]

    lim = np.abs(shapes).max() * 1.1
    fig, ax = plt.subplots(figsize=(4, 4))
    ax.set(xlim=(-0.1 * lim, lim), ylim=(-0.3 * lim, lim), aspect='equal',
           xlabel='x [m]', ylabel='y [m]')
    ax.grid(alpha=0.3)
    line, = ax.plot([], [], lw=2)
    label = ax.set_title('')

    def frame(i):
        line.set_data(shapes[i, :, 0], shapes[i, :, 1])
        label.set_text(f't = {times[i]:.2f} s')
        return line, label

    anim = FuncAnimation(fig, frame, frames=len(times), blit=False)
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path


def plot_simulation(result, model, out_dir, tf=None, gif=False):
    """Write the figures of a simulation Result into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot_output(result, out / 'simulation_output.png', tf),
             plot_error(result, out / 'simulation_error.png', tf)]
    times, shapes = _shapes(result, model)
    if shapes is not None:
        paths.append(plot_xy(times, shapes, out / 'simulation_xy.png'))
        if gif:
            paths.append(animate(times, shapes, out / 'simulation.gif'))
    return paths
