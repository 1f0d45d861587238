"""Numpy arrays and figures of merit of a recorded run (no rclpy).

Which topic is which, found by type and name so that namespaces and remaps work:
  commands   std_msgs/msg/Float64MultiArray on a topic ending in ``/commands``
             (time = the recorder's log time, sim time in a pipeline run)
  z          sensor_msgs/msg/JointState on a topic ending in ``/output`` (plant; stamped)
  z_d        sensor_msgs/msg/JointState on a topic ending in ``/desired_output`` (player)
  shapes     visualization_msgs/msg/Marker (plant, LINE_STRIP, stamped)
  feedforward trajectory_msgs/msg/JointTrajectory (solver, latched)
  samples_sent  the player's ``samples_sent`` value on /diagnostics (its last report)
  plant count   the plant's ``stream_commands_received`` on /diagnostics (its last report),
                with ``stream_commands_missing`` (indices of the stream that never came,
                less the player's ``samples_skipped``: lost), ``stream_commands_late``
                (stamped ones that came after their step) and
                ``stream_lockstep_timeouts`` (waits for one that ran out)

Figures (angles in degrees): the error e = z - z_d is taken at the plant's output
samples from the first streamed sample on, with z_d linearly interpolated between
its samples and held at its end values. ``tf`` is where z_d reaches its final
value for good; ``residual_oscillation_deg`` is max |e| after tf.

Completeness (``completeness``): a figure computed from a run with holes is no
result. A run is complete when the file has its summary (not truncated), the
player's count of sent samples is in it and equals the commands and desired
outputs recorded, the plant's own count of the stream's commands (where it
reported one) equals it too with none skipped by the player, none missing or late
at the plant and no lockstep wait that ran out (then the plant did not get the
feedforward whole, or ran on without it: not the lockstep run), the plant output has
no gap, and the recording reaches the end of the stream. Otherwise ``metrics``
sets ``complete`` False with the reasons, and the report prints the reasons instead
of the figures.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from ..results import output_error
from .convert import Feedforward, feedforward_from_msg
from .reader import Recording, RecordingError, read_recording
from .stream import command_ends_stream, command_sample_time

REPORT_KEYS = ('complete', 'incomplete_reasons', 'max_abs_error_deg', 'rms_error_deg',
               'residual_oscillation_deg', 'samples_sent', 'samples_recorded')
#: the figures of merit, None in the report of an incomplete run
FIGURES = ('max_abs_error_deg', 'rms_error_deg', 'residual_oscillation_deg')
#: a step between two plant output samples longer than this many median steps is a gap
GAP_FACTOR = 1.5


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
    plant_commands: int | None = None
    samples_skipped: int | None = None   # the player's samples_skipped (never sent)
    plant_missing: int | None = None     # the plant's stream_commands_missing
    plant_timeouts: int | None = None    # the plant's stream_lockstep_timeouts
    plant_late: int | None = None        # the plant's stream_commands_late
    samples_total: int | None = None    # the player's samples_total (its schedule)
    player_state: str | None = None     # the player's last reported state
    truncated: bool = False
    truncation: str = ''
    n_zd_recorded: int = 0
    topics: dict = field(default_factory=dict)
    #: the plant's own arm (plant_node ~/arm) and the solver's request (~/problem), as
    #: recorded: params.py names, or None when the recording has none
    plant_arm: dict | None = None
    inverse_problem: dict | None = None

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
            if command_ends_stream(msg):       # the player's ~/stop: no sample
                continue
            stamp = command_sample_time(msg)   # sent ahead (player lead): its own time
            t_cmd.append((log_ns if stamp is None else stamp) * 1e-9)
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
    latched = {}
    for suffix in ('/arm', '/problem'):
        topic = _one(rec, 'std_msgs/msg/String', suffix, suffix[1:])
        for _, _, msg in (rec.messages(topic) if topic else ()):
            try:
                latched[suffix] = json.loads(msg.data)
            except ValueError:
                pass
    counts = {'samples_sent': None, 'stream_commands_received': None, 'samples_total': None,
              'samples_skipped': None,
              'stream_commands_missing': None, 'stream_lockstep_timeouts': None,
              'stream_commands_late': None}
    player_state = None
    for topic in _topics(rec, 'diagnostic_msgs/msg/DiagnosticArray'):
        for _, _, msg in rec.messages(topic):
            for status in msg.status:
                for kv in status.values:
                    if kv.key == 'state' and status.name == 'player_node: stream':
                        player_state = kv.value
                    if kv.key in counts:
                        try:
                            counts[kv.key] = int(kv.value)
                        except ValueError:
                            pass
    return RunData(t_cmd=np.array(t_cmd), u_cmd=_stack(u_cmd), t_z=np.array(t_z),
                   z=_stack(z), t_zd=np.array(t_zd), z_d=_stack(zd), t_shape=np.array(t_shape),
                   shapes=shapes, feedforward=ff, samples_sent=counts['samples_sent'],
                   plant_commands=counts['stream_commands_received'],
                   plant_missing=counts['stream_commands_missing'],
                   samples_skipped=counts['samples_skipped'],
                   plant_timeouts=counts['stream_lockstep_timeouts'],
                   plant_late=counts['stream_commands_late'],
                   samples_total=counts['samples_total'], player_state=player_state,
                   plant_arm=latched.get('/arm'), inverse_problem=latched.get('/problem'),
                   truncated=rec.truncated, truncation=rec.error, n_zd_recorded=len(t_zd),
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
    return t, output_error(run.z[keep], desired_at(run, t))


def completeness(run: RunData) -> list[str]:
    """Why the run is incomplete (empty: complete); see the module docstring."""
    why = []
    if run.truncated:
        why.append('the file is truncated: it ends before its summary'
                   + (f' ({run.truncation})' if run.truncation else '')
                   + '; messages after its last complete chunk are lost '
                   "('stableinv repair' makes it readable for every tool)")
    sent = run.samples_sent
    if sent is None:
        why.append("the player's count of sent samples (samples_sent on /diagnostics) is not "
                   'in the recording: lost samples cannot be ruled out')
    else:
        for what, n in (('commands', run.samples_recorded),
                        ('desired outputs', run.n_zd_recorded)):
            if n < sent:
                why.append(f'{sent - n} of the {sent} {what} the player sent are missing '
                           f'from the recording ({n} recorded)')
            elif n > sent:
                why.append(f'the recording holds {n} {what} but the last count of the player '
                           f'in it is {sent}: its final report is missing')
        if run.plant_commands is not None and run.plant_commands < sent:
            why.append(f'the plant received {run.plant_commands} of the {sent} commands the '
                       'player sent (stream_commands_received on its /diagnostics)')
        elif run.plant_commands is not None and run.plant_commands > sent:
            # a cut file: the player's last report in it is older than the plant's
            # ('the plant received 470 of the 0 commands the player sent' before)
            why.append(f'the plant reports {run.plant_commands} commands received but the '
                       f"last count of the player in the recording is {sent}: the player's "
                       'final report is missing')
    if run.samples_skipped:
        why.append(f'the player skipped {run.samples_skipped} samples (their ticks came '
                   'late: samples_skipped on its /diagnostics): the plant never got them, '
                   'and the closed loop is not the one of the feedforward')
    # the plant sees a gap in the indices also where the player skipped a sample (its
    # samples_skipped, said above); only the rest was lost on the way
    lost = (run.plant_missing or 0) - (run.samples_skipped or 0)
    if lost > 0:
        why.append(f'{lost} samples of the stream never reached the plant '
                   '(stream_commands_missing on its /diagnostics less the player\'s '
                   'samples_skipped)')
    if run.plant_late:
        why.append(f'{run.plant_late} stamped samples reached the plant after their step '
                   'and were applied late or never (stream_commands_late on its '
                   '/diagnostics): the closed loop is not the lockstep run')
    if run.plant_timeouts:
        why.append(f'the plant waited in vain for a command {run.plant_timeouts} time(s) '
                   '(longer than its lockstep_timeout) and ran on without it: the closed '
                   'loop is not the lockstep run (stream_lockstep_timeouts on its /diagnostics)')
    if run.player_state is not None and run.player_state != 'done':
        why.append(f'the recording ends before the player reported its stream done (last '
                   f'report: {run.player_state}, {sent} of {run.samples_total} samples sent)')
    if len(run.t_z) > 2:
        dt = np.diff(run.t_z)
        k = int(np.argmax(dt))
        if dt[k] > GAP_FACTOR * np.median(dt):
            why.append(f'the plant output has a gap of {dt[k]:.3f} s after t = '
                       f'{run.t_z[k]:.3f} s (median step {np.median(dt):.3f} s)')
    end = stream_end(run)
    if end is not None and len(run.t_z) and run.t_z[-1] < end - 1e-9:
        why.append(f'the recording ends at t = {run.t_z[-1]:.3f} s, before the end of the '
                   f'stream at {end:.3f} s')
    return why


def stream_end(run: RunData) -> float | None:
    """Time of the stream's last sample: its first sample plus the feedforward's span."""
    if run.feedforward is None or len(run.t_zd) == 0:
        return None
    return float(run.t_zd[0] + run.feedforward.t[-1] - run.feedforward.t[0])


def metrics(run: RunData) -> dict:
    """The report's figures (keys REPORT_KEYS, plus tf_s and the time window).

    The figures are computed whenever the arrays allow it; ``complete`` and
    ``incomplete_reasons`` say whether they are results (``report_dict``).
    ``residual_oscillation_deg`` is None when the recording ends before tf.
    """
    note = ' (the file is truncated: it ends before its summary)' if run.truncated else ''
    try:
        t, e = tracking_error(run)
    except RecordingError as exc:
        raise RecordingError(f'{exc}{note}') from None
    if len(t) == 0:
        raise RecordingError(f'no plant output after the stream started{note}')
    err = np.degrees(np.abs(e)).max(axis=1)
    tf = final_time(run)
    if run.feedforward is not None:   # the motion's end, also for a file cut before it
        ff = run.feedforward
        moving = np.nonzero(np.any(np.abs(ff.z_d - ff.z_d[-1]) > 1e-9, axis=1))[0]
        tf = float(run.t_zd[0] + (ff.t[moving[-1] + 1] if len(moving) else ff.t[0]) - ff.t[0])
    after = err[t > tf]
    why = completeness(run)
    return {
        'complete': not why,
        'incomplete_reasons': why,
        'max_abs_error_deg': float(err.max()),
        'rms_error_deg': float(np.sqrt(np.mean(err ** 2))),
        'residual_oscillation_deg': float(after.max()) if len(after) else None,
        'samples_sent': run.samples_sent,
        'samples_recorded': run.samples_recorded,
        'plant_commands_received': run.plant_commands,
        'tf_s': tf,
        'plant_arm': run.plant_arm,
        'inverse_model_arm': arm_of_problem(run.inverse_problem),
        'arm_mismatch': arm_mismatch(run),
        't_start_s': float(t[0]),
        't_end_s': float(t[-1]),
        'truncated': bool(run.truncated),
    }


def arm_of_problem(problem: dict | None) -> dict | None:
    """The physical parameters in the solver's recorded request (params.py names)."""
    if not problem:
        return None
    from ..params import ARM_PARAMS
    model = problem.get('model', 'ancf')
    return {'model': model, **{k: problem[k] for k in ARM_PARAMS.get(model, ())
                               if k in problem}}


def arm_mismatch(run: RunData) -> dict | None:
    """{name: (inverse model's value, plant's value)} where the two arms differ
    (the number of elements aside); None when either set is not recorded."""
    inv, plant = arm_of_problem(run.inverse_problem), run.plant_arm
    if not inv or not plant:
        return None
    return {k: (v, plant[k]) for k, v in inv.items()
            if k not in ('elements', 'model') and k in plant
            and not (isinstance(v, (int, float)) and abs(v - plant[k]) <= 1e-12 * max(1, abs(v)))}


def report_dict(rep: dict) -> dict:
    """The contract keys (REPORT_KEYS); the figures are None for an incomplete run."""
    out = {k: rep[k] for k in REPORT_KEYS}
    if not rep['complete']:
        out.update(dict.fromkeys(FIGURES))
    return out


def format_report(rep: dict, indent: str = '') -> str:
    """Text report: the figures of a complete run, the reasons for an incomplete one."""
    sent = rep['samples_sent']
    lines = [f'samples sent / recorded  {"?" if sent is None else sent} / '
             f'{rep["samples_recorded"]}']
    if rep.get('plant_commands_received') is not None:
        lines.append(f'commands at the plant    {rep["plant_commands_received"]}')
    inv, plant = rep.get('inverse_model_arm'), rep.get('plant_arm')
    if inv and plant:
        diff = rep.get('arm_mismatch') or {}
        meshes = (f"inverse model {inv['elements']} elements, plant "
                  f"{plant.get('elements', '-')}; " if 'elements' in inv else '')
        lines.append('arms                     ' + meshes
                     + ('same physical parameters' if not diff else 'differ in '
                        + ', '.join(f'{k} ({a:g} vs {b:g})' for k, (a, b) in diff.items())))
    elif plant or inv:
        lines.append('arms                     only the ' + ('plant' if plant else 'solver')
                     + ' recorded its parameters')
    if rep['complete']:
        res = rep['residual_oscillation_deg']
        res = 'none recorded' if res is None else f'{res:.4f} deg'
        lines = [f'max |z - z_d|            {rep["max_abs_error_deg"]:.4f} deg',
                 f'RMS |z - z_d|            {rep["rms_error_deg"]:.4f} deg',
                 f'residual after tf        {res} (tf = {rep["tf_s"]:.3f} s)'] + lines
    else:
        lines = ['INCOMPLETE RUN: no tracking figures (they would be computed from a '
                 'recording with holes)'] + [f'  - {r}' for r in rep['incomplete_reasons']] \
            + lines
    return '\n'.join(indent + line for line in lines)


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
