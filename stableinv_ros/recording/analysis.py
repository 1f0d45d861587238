"""Numpy arrays and figures of merit of a recorded run (no rclpy).

Which topic is which, found by type and name so that namespaces and remaps work:
  commands   std_msgs/msg/Float64MultiArray on a topic ending in ``/commands``
             (time = the recorder's log time, sim time in a pipeline run)
  z          sensor_msgs/msg/JointState on a topic ending in ``/output`` (plant; stamped)
  z_d        sensor_msgs/msg/JointState on a topic ending in ``/desired_output`` (player)
  shapes     visualization_msgs/msg/Marker (plant, LINE_STRIP, stamped)
  feedforward trajectory_msgs/msg/JointTrajectory (solver, latched)
  samples_sent  the player's ``samples_sent`` value on /diagnostics (its last report)

Figures (angles in degrees): the error e = z - z_d is taken at the plant's output
samples from the first streamed sample on, with z_d linearly interpolated between
its samples and held at its end values. ``tf`` is where z_d reaches its final
value for good; ``residual_oscillation_deg`` is max |e| after tf.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .convert import Feedforward, feedforward_from_msg
from .reader import Recording, RecordingError, read_recording

REPORT_KEYS = ('max_abs_error_deg', 'rms_error_deg', 'residual_oscillation_deg',
               'samples_sent', 'samples_recorded')


def _stamp(msg) -> float:
    s = msg.header.stamp
    return s.sec + 1e-9 * s.nanosec


def _topics(rec: Recording, type_name: str, suffix: str = '') -> list[str]:
    return [t for t in rec.topics_of_type(type_name) if t.endswith(suffix)]


def _one(rec, type_name, suffix, what):
    found = _topics(rec, type_name, suffix)
    if len(found) > 1:
        raise RecordingError(f'{rec.path}: several {what} topics {found}; expected one')
    return found[0] if found else None


@dataclass
class RunData:
    t_cmd: np.ndarray
    u_cmd: np.ndarray
    t_z: np.ndarray
    z: np.ndarray
    t_zd: np.ndarray
    z_d: np.ndarray
    t_shape: np.ndarray = field(default_factory=lambda: np.zeros(0))
    shapes: list = field(default_factory=list)
    feedforward: Feedforward | None = None
    samples_sent: int | None = None
    truncated: bool = False
    topics: dict = field(default_factory=dict)

    @property
    def samples_recorded(self) -> int:
        return len(self.t_cmd)


def _stack(rows, width=None):
    if not rows:
        return np.zeros((0, width or 1))
    return np.array(rows, dtype=float).reshape(len(rows), -1)


def run_data(source) -> RunData:
    """Arrays of one run from a path or a Recording."""
    rec = source if isinstance(source, Recording) else read_recording(source)
    cmd = _one(rec, 'std_msgs/msg/Float64MultiArray', '/commands', 'command')
    out = _one(rec, 'sensor_msgs/msg/JointState', '/output', 'plant output')
    des = _one(rec, 'sensor_msgs/msg/JointState', '/desired_output', 'desired output')
    t_cmd, u_cmd = [], []
    if cmd:
        for _, log_ns, msg in rec.messages(cmd):
            t_cmd.append(log_ns * 1e-9)
            u_cmd.append(list(msg.data))
    t_z, z = [], []
    if out:
        for _, _, msg in rec.messages(out):
            t_z.append(_stamp(msg))
            z.append(list(msg.position))
    t_zd, zd = [], []
    if des:
        for _, _, msg in rec.messages(des):
            t_zd.append(_stamp(msg))
            zd.append(list(msg.position))
    t_shape, shapes = [], []
    for topic in _topics(rec, 'visualization_msgs/msg/Marker'):
        for _, _, msg in rec.messages(topic):
            t_shape.append(_stamp(msg))
            shapes.append(np.array([[p.x, p.y, p.z] for p in msg.points]))
    ff = None
    for topic in _topics(rec, 'trajectory_msgs/msg/JointTrajectory'):
        for _, _, msg in rec.messages(topic):
            try:
                ff = feedforward_from_msg(msg)
            except ValueError:
                ff = None
    sent = None
    for topic in _topics(rec, 'diagnostic_msgs/msg/DiagnosticArray'):
        for _, _, msg in rec.messages(topic):
            for status in msg.status:
                for kv in status.values:
                    if kv.key == 'samples_sent':
                        try:
                            sent = int(kv.value)
                        except ValueError:
                            pass
    return RunData(t_cmd=np.array(t_cmd), u_cmd=_stack(u_cmd), t_z=np.array(t_z),
                   z=_stack(z), t_zd=np.array(t_zd), z_d=_stack(zd), t_shape=np.array(t_shape),
                   shapes=shapes, feedforward=ff, samples_sent=sent, truncated=rec.truncated,
                   topics={'commands': cmd, 'output': out, 'desired_output': des})


def desired_at(run: RunData, t) -> np.ndarray:
    """z_d at times t (K,) -> (K, m): linear between samples, held at both ends."""
    return np.stack([np.interp(t, run.t_zd, run.z_d[:, j]) for j in range(run.z_d.shape[1])],
                    axis=1)


def final_time(run: RunData, tol=1e-9) -> float:
    """tf: the first z_d time from which z_d equals its final value (within tol rad)."""
    moving = np.nonzero(np.any(np.abs(run.z_d - run.z_d[-1]) > tol, axis=1))[0]
    return float(run.t_zd[moving[-1] + 1]) if len(moving) else float(run.t_zd[0])


def tracking_error(run: RunData):
    """(t, e) with e = z - z_d [rad] at the output samples from the stream's start on."""
    if len(run.t_zd) == 0:
        raise RecordingError('the recording holds no desired output (player desired_output)')
    if len(run.t_z) == 0:
        raise RecordingError('the recording holds no plant output (plant output topic)')
    keep = run.t_z >= run.t_zd[0]
    t = run.t_z[keep]
    return t, run.z[keep] - desired_at(run, t)


def metrics(run: RunData) -> dict:
    """The report's figures (keys REPORT_KEYS, plus tf_s and the time window)."""
    note = ' (the file is truncated: it ends before its summary)' if run.truncated else ''
    try:
        t, e = tracking_error(run)
    except RecordingError as exc:
        raise RecordingError(f'{exc}{note}') from None
    if len(t) == 0:
        raise RecordingError(f'no plant output after the stream started{note}')
    err = np.degrees(np.abs(e)).max(axis=1)
    tf = final_time(run)
    after = err[t > tf]
    return {
        'max_abs_error_deg': float(err.max()),
        'rms_error_deg': float(np.sqrt(np.mean(err ** 2))),
        'residual_oscillation_deg': float(after.max()) if len(after) else 0.0,
        'samples_sent': run.samples_sent,
        'samples_recorded': run.samples_recorded,
        'tf_s': tf,
        't_start_s': float(t[0]),
        't_end_s': float(t[-1]),
        'truncated': bool(run.truncated),
    }


def offline_difference(run: RunData, result, model, interpolation: str = 'linear',
                       step=None) -> dict:
    """Closed loop vs offline: simulate ``model`` under the solver's ``result`` offline.

    The recording's first streamed sample is the solver's T0 (``result.t[0]``).
    Returns max |z_closed - z_offline| [deg] over the recorded output samples that
    fall in the offline run, and how many samples were compared.
    """
    from ..simulation import simulate
    t_end = result.t[-1] + max(0.0, float(run.t_z[-1] - run.t_zd[-1]))
    off = simulate(model, result.t, result.u, t_end, interpolation=interpolation, step=step)
    t = run.t_z - run.t_zd[0] + result.t[0]
    keep = (t >= off.t[0]) & (t <= off.t[-1])
    z_off = np.stack([np.interp(t[keep], off.t, off.z[:, j]) for j in range(off.z.shape[1])],
                     axis=1)
    d = np.degrees(np.abs(run.z[keep] - z_off))
    return {'closed_loop_vs_offline_max_deg': float(d.max()) if d.size else float('nan'),
            'compared_samples': int(keep.sum()), 'offline_interpolation': interpolation}
