"""What the player streams: the feedforward resampled for a zero-order-hold actuator.

The plant holds each command until the next one arrives (zero-order hold, ZOH).
Holding the solver's own 100 Hz node samples lags the motion by half a sample,
about dz_d/dt_max * h / 2 = 0.3 deg for the paper's 0 -> 30 deg in 1 s. The player
therefore streams at ``rate`` (1 kHz by default) and sends, for the hold interval
[t_k, t_k + 1/rate), the feedforward linearly interpolated at the *middle* of that
interval, t_k + 1/(2 rate). A ZOH of midpoint samples has no half-sample lag (its
error is second order in 1/rate), so the closed loop meets an offline simulation
with linear interpolation of the solver samples.

Sample k is due at ROS time start + t_k with t_k = k / rate, k = 0 ... N - 1 where
t_{N-1} is the last t_k < duration; one final sample at t = duration is the end
command, held by the plant from then on: u = 0 for a velocity actuator (holding a small
non-zero u(Tf) would let the joint creep on forever), as ``simulate`` does, and u(Tf)
for a torque actuator (under gravity the holding torque of the final rest, to the
horizon's accuracy; u = 0 let the two-link arm fall by 180 deg). ``simulate`` holds the
exact rest torque there, which the player, not knowing the arm, cannot.
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .convert import Feedforward

#: the range of the player's ``rate`` parameter (nodes/player_node.py), also for the API
RATE_MIN_HZ, RATE_MAX_HZ = 1.0, 20000.0
#: samples of one schedule at most (2.8 h at 1 kHz; 1e8 samples took > 10 s and GBs)
MAX_SAMPLES = 10 ** 7


def _interp(t_new, t, y):
    return np.stack([np.interp(t_new, t, y[:, j]) for j in range(y.shape[1])], axis=1)


@dataclass
class StreamSchedule:
    """Sample times (from T0) with the command and the desired output for each."""

    times: np.ndarray     # (N,) [s] from T0
    commands: np.ndarray  # (N, m)
    z_d: np.ndarray       # (N, m) desired output at times [rad]
    rate: float
    sample_at: str

    @classmethod
    def build(cls, ff: Feedforward, rate: float = 1000.0, sample_at: str = 'midpoint'):
        if isinstance(rate, bool) or not isinstance(rate, numbers.Real) \
                or not RATE_MIN_HZ <= rate <= RATE_MAX_HZ:
            raise ParameterError(f'stream rate must be in [{RATE_MIN_HZ:g}, {RATE_MAX_HZ:g}] Hz '
                                 f'(the player\'s rate parameter), got {rate!r}')
        if ff.duration * rate > MAX_SAMPLES:
            raise ParameterError(f'the stream would hold {ff.duration * rate:.3g} samples '
                                 f'({ff.duration:.4g} s at {rate:g} Hz), more than {MAX_SAMPLES:.0e}: '
                                 'give a lower rate or a shorter feedforward')
        if sample_at not in ('midpoint', 'start'):
            raise ParameterError(f"sample_at must be 'midpoint' or 'start', got {sample_at!r}")
        h = 1.0 / rate
        T = ff.duration
        n = int(np.ceil(T * rate - 1e-9))
        times = np.append(np.arange(n) * h, T)
        at = times + (0.5 * h if sample_at == 'midpoint' else 0.0)
        at[-1] = T
        at = np.minimum(at, T) + ff.t[0]
        commands = _interp(at, ff.t, ff.u)
        if ff.input_kind == 'velocity':
            commands[-1] = 0.0          # the joint stops (a torque input holds u(Tf))
        return cls(times=times, commands=commands,
                   z_d=_interp(times + ff.t[0], ff.t, ff.z_d), rate=float(rate),
                   sample_at=sample_at)

    def __len__(self):
        return len(self.times)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def index_due(self, elapsed: float) -> int:
        """Index of the last sample due at ``elapsed`` seconds after start (-1: none)."""
        return int(np.searchsorted(self.times, elapsed + 1e-9, side='right')) - 1


def period_stats(times, period: float) -> dict:
    """Wall-clock periods between successive sends and their jitter |dt - period| [ms]."""
    t = np.asarray(times, dtype=float)
    if len(t) < 2:
        return {}
    dt = np.diff(t)
    jit = np.abs(dt - period)
    return {'period_p50_ms': 1e3 * float(np.percentile(dt, 50)),
            'period_p99_ms': 1e3 * float(np.percentile(dt, 99)),
            'period_max_ms': 1e3 * float(dt.max()),
            'jitter_p50_ms': 1e3 * float(np.percentile(jit, 50)),
            'jitter_p99_ms': 1e3 * float(np.percentile(jit, 99)),
            'jitter_max_ms': 1e3 * float(jit.max())}


#: A command's first layout dimension carries, in its label, what the stream knows of it
#: as ';'-separated fields: 'sample_time_ns:<ROS time of the sample in ns>' (the player's
#: ``lead`` mode: applied at that time) and 'sample:<k>/<n>' (sample k of a stream of n,
#: 0-based). ros2_control's forward_command_controller reads only ``data`` and ignores it.
#: The index lets the plant tell a new stream (k = 0) from one resumed after a stall,
#: count the samples that never came, and end its lockstep at the last sample (k = n - 1)
#: at once instead of after ``lockstep_timeout``. 'stream:end' marks the command the
#: player sends on ``~/stop`` (u = 0, no sample): the stream ends there.
SAMPLE_TIME_LABEL = 'sample_time_ns:'
SAMPLE_INDEX_LABEL = 'sample:'
STREAM_END_LABEL = 'stream:end'


def command_label(ns=None, index=None, total=None, end=False) -> str:
    """The layout label of a command: its sample time [ns] and/or its index in a stream,
    or (``end``) the end of a stopped stream."""
    if end:
        return STREAM_END_LABEL
    fields = []
    if ns is not None:
        fields.append(f'{SAMPLE_TIME_LABEL}{int(ns)}')
    if index is not None:
        if not 0 <= int(index) < int(total):
            raise ValueError(f'sample index {index} is outside 0..{int(total) - 1}')
        fields.append(f'{SAMPLE_INDEX_LABEL}{int(index)}/{int(total)}')
    return ';'.join(fields)


def _label_fields(msg) -> dict:
    dims = getattr(getattr(msg, 'layout', None), 'dim', None) or ()
    if not dims:
        return {}
    out = {}
    for field in dims[0].label.split(';'):
        key, sep, value = field.partition(':')
        if sep:
            out[key + sep] = value
    return out


def command_sample_time(msg):
    """The sample time [ns] a Float64MultiArray command carries, or None (unstamped)."""
    value = _label_fields(msg).get(SAMPLE_TIME_LABEL)
    try:
        return None if value is None else int(value)
    except ValueError:
        return None


def command_ends_stream(msg) -> bool:
    """Is this the command that ends a stopped stream ('stream:end')?"""
    key, _, value = STREAM_END_LABEL.partition(':')
    return _label_fields(msg).get(key + ':') == value


def command_sample_index(msg):
    """(k, n): the command is sample k of a stream of n; None when it does not say
    (or says something impossible: n < 1, k outside 0..n-1)."""
    value = _label_fields(msg).get(SAMPLE_INDEX_LABEL)
    if value is None:
        return None
    k, sep, n = value.partition('/')
    try:
        k, n = int(k), int(n)
    except ValueError:
        return None
    return (k, n) if sep and 0 <= k < n else None
