"""Desired outputs z_d(t) with their time derivatives.

The paper asks for a "smooth transition" from z(t0) to z(tf); we take (an
assumption, see README) the 7th-order rest-to-rest polynomial

    z_d = z0 + (zf - z0) * (35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7),
    tau = (t - t0) / (tf - t0) clipped to [0, 1],

whose velocity, acceleration and jerk vanish at both ends (``RestToRest``).
Two generalisations keep that continuity -- z_d is C^3 with a bounded 4th
derivative, constant before t0 and after tf:

* ``Waypoints``: rest to rest through a list of values, one such polynomial per
  segment, with optional dwells at the interior waypoints;
* ``SampledTrajectory``: a given trajectory from samples (t_k, z_k), interpolated by
  a degree-7 spline whose derivatives 1..3 are clamped to zero at both ends.

All three share one interface: ``z0``, ``zf`` (m,) [rad], ``t0``, ``tf`` [s], ``m``,
``duration``, ``__call__(t, order)`` -> (K, m), ``peak_velocity()`` (m,) [rad/s] and
``describe()`` (a JSON-serialisable dict, degrees at the edge) which
``from_description`` turns back into the trajectory.
"""
from __future__ import annotations

import csv
import io
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

import numpy as np

from .errors import ParameterError
from .params import finite_number, real_array, whole_number

# Coefficients of p(tau) = sum c_k tau^k, k = 0..7.
_POLY7 = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])


#: times [s] within +-TIME_LIMIT (t0, tf, samples): beyond it double precision no longer
#: resolves the grid's half steps (at t0 = 1e15 s adjacent knots were equal)
TIME_LIMIT = 1e6
#: shortest move, segment or sample spacing [s]: the derivatives of z_d scale as
#: 1 / duration^order (a 1e-300 s move gave inf and NaN)
MIN_DURATION = 1e-6
#: derivatives above this order of the degree-7 pieces are zero (returned at once: an
#: order of 1e8 ran the polynomial derivative loop for minutes)
MAX_NONZERO_ORDER = 7


def _poly7(tau, order):
    """The ``order``-th derivative of p(tau) at tau (K,) -> (K,), in units of 1/tau^order."""
    if order > MAX_NONZERO_ORDER:
        return np.zeros_like(tau)
    c = _POLY7.copy()
    for _ in range(order):
        c = c[1:] * np.arange(1, c.size)
    return np.polynomial.polynomial.polyval(tau, c) if c.size else np.zeros_like(tau)


def _check_order(order) -> int:
    return whole_number('order', order, 0)


def _times(t) -> np.ndarray:
    """Evaluation times: a time or a 1-D array of them, finite [s] -> (K,) floats;
    ParameterError naming t otherwise (a string was numpy's ValueError, NaN gave NaN,
    a 2-D array was flattened)."""
    a = np.atleast_1d(real_array('t', t, 's'))
    if a.ndim != 1:
        raise ParameterError(f't must be a time or a 1-D array of times [s], got shape '
                             f'{a.shape}')
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ParameterError(f't[{bad[0]}] must be finite, got {float(a[bad[0]])!r} s')
    return a


def _check_span(t0: float, tf: float, shortest: float, what: str) -> None:
    """t0 and tf within +-TIME_LIMIT, the shortest move at least MIN_DURATION."""
    for name, v in (('t0', t0), ('tf', tf)):
        if not abs(v) <= TIME_LIMIT:
            raise ParameterError(f'{name} = {v:g} s is outside [-{TIME_LIMIT:g}, '
                                 f'{TIME_LIMIT:g}] s (double precision resolves the grid '
                                 'only there)')
    if not shortest >= MIN_DURATION:
        raise ParameterError(f'{what} is {shortest:g} s, shorter than {MIN_DURATION:g} s '
                             "(z_d's derivatives grow as 1 / duration^order)")


@dataclass(frozen=True)
class RestToRest:
    """Rest-to-rest 7th-order polynomial from z0 to zf on [t0, tf] (SI: rad, s).

    ``z0`` and ``zf`` are arrays of shape (m,) so multi-output models fit too.
    """

    z0: np.ndarray
    zf: np.ndarray
    t0: float = 0.0
    tf: float = 1.0

    def __post_init__(self):
        z0, zf = _vector('z_start', self.z0, 'rad'), _vector('z_end', self.zf, 'rad')
        # the output is an angle in (-pi, pi], as for Waypoints
        _check_within('z_start', z0, -np.pi, np.pi, 'rad')
        _check_within('z_end', zf, -np.pi, np.pi, 'rad')
        object.__setattr__(self, 'z0', z0)
        object.__setattr__(self, 'zf', zf)
        object.__setattr__(self, 't0', finite_number('t0', self.t0, 's'))
        object.__setattr__(self, 'tf', finite_number('tf', self.tf, 's'))
        if z0.shape != zf.shape:
            raise ParameterError('z_start and z_end must have the same length')
        if z0.size == 0:
            raise ParameterError('z_start and z_end need at least one output value')
        if not self.tf - self.t0 > 0.0:
            raise ParameterError(f'duration must be > 0 s, got {self.tf - self.t0!r} s')
        _check_span(self.t0, self.tf, self.tf - self.t0, 'the duration')

    @classmethod
    def from_degrees(cls, z_start_deg=0.0, z_end_deg=30.0, duration=1.0, t0=0.0):
        """User-facing constructor: angles in degrees, times in seconds."""
        z0 = _vector('z_start_deg', z_start_deg, 'deg')
        zf = _vector('z_end_deg', z_end_deg, 'deg')
        # the output is an angle in (-180, 180] deg, as for Waypoints and params.py
        _check_within('z_start_deg', z0, -180.0, 180.0, 'deg')
        _check_within('z_end_deg', zf, -180.0, 180.0, 'deg')
        duration, t0 = finite_number('duration', duration, 's'), finite_number('t0', t0, 's')
        if not duration > 0.0:
            raise ParameterError(f'duration must be > 0 s, got {duration!r} s')
        return cls(np.radians(z0), np.radians(zf), t0, t0 + duration)

    @property
    def m(self) -> int:
        return self.z0.shape[0]

    @property
    def duration(self) -> float:
        return self.tf - self.t0

    def __call__(self, t, order: int = 0) -> np.ndarray:
        """The ``order``-th time derivative of z_d at times t (K,) -> (K, m)."""
        order = _check_order(order)
        t = _times(t)
        if order > MAX_NONZERO_ORDER:
            return np.zeros((t.size, self.m))
        T = self.tf - self.t0
        tau = np.clip((t - self.t0) / T, 0.0, 1.0)
        inside = (t > self.t0) & (t < self.tf)
        p = _poly7(tau, order)
        if order == 0:
            return self.z0 + np.outer(p, self.zf - self.z0)
        p = np.where(inside, p, 0.0) / T ** order
        return np.outer(p, self.zf - self.z0)

    def peak_velocity(self) -> np.ndarray:
        """max |z_d'| = 35/16 |zf - z0| / T (at tau = 1/2), shape (m,)."""
        return 35.0 / 16.0 * np.abs(self.zf - self.z0) / self.duration

    def describe(self) -> dict:
        return {'kind': 'rest_to_rest_poly7', 'z_start_deg': np.degrees(self.z0).tolist(),
                'z_end_deg': np.degrees(self.zf).tolist(), 't0': self.t0, 'tf': self.tf}


# -- waypoints ------------------------------------------------------------------------
def _vector(name, value, unit):
    """``value`` as a finite 1-D float array (n,); the error names the first bad entry."""
    v = np.atleast_1d(real_array(name, value, unit))
    if v.ndim != 1:
        raise ParameterError(f'{name} must be a 1-D list of values, got shape {v.shape}')
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise ParameterError(f'{name}[{bad[0]}] must be finite, got {float(v[bad[0]])!r} {unit}')
    return v


def _check_length(name, v, n, why):
    if v.size != n:
        raise ParameterError(f'{name} needs {n} values ({why}), got {v.size}')


def _check_within(name, v, lo, hi, unit):
    """Every entry of v in [lo, hi]; the error names the first one outside."""
    bad = np.flatnonzero((v < lo) | (v > hi))
    if bad.size:
        raise ParameterError(f'{name}[{bad[0]}] = {v[bad[0]]:g} {unit} is outside the '
                             f'allowed range [{lo:g}, {hi:g}] {unit}')


def _check_waypoints(name, v, bound, unit):
    """At least two waypoints, each within [-bound, bound] (the output range)."""
    if v.size < 2:
        raise ParameterError(f'{name} needs at least 2 values (start and end), got {v.size}')
    _check_within(name, v, -bound, bound, unit)


class _SingleOutput:
    """m = 1 and duration = tf - t0, shared by the single-output trajectories."""

    @property
    def m(self) -> int:
        return 1

    @property
    def duration(self) -> float:
        return self.tf - self.t0


@dataclass(frozen=True, eq=False)
class Waypoints(_SingleOutput):
    """Rest to rest through waypoints (single output, m = 1; SI: rad, s).

    Parameters
    ----------
    points : array_like, shape (P,)
        Output values z_0 .. z_{P-1} [rad], P >= 2, each in [-pi, pi].
    segment_durations : array_like, shape (P-1,)
        Duration of the move from points[i] to points[i+1] [s], each > 0.
    dwell_times : array_like, shape (P-2,), optional
        Time spent at rest at each interior waypoint [s], each >= 0; default 0.
    t0 : float
        Start of the first move [s].

    Each move is the 7th-order rest-to-rest polynomial of ``RestToRest``, so
    derivatives 1..3 vanish at every waypoint: z_d is C^3 with a bounded (piecewise
    continuous) 4th derivative, and constant outside [t0, tf].
    """

    points: np.ndarray
    segment_durations: np.ndarray
    dwell_times: np.ndarray = None
    t0: float = 0.0
    #: start of each move [s], shape (P-1,)
    starts: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        z = _vector('points', self.points, 'rad')
        _check_waypoints('points', z, np.pi, 'rad')
        T = _vector('segment_durations', self.segment_durations, 's')
        _check_length('segment_durations', T, z.size - 1, f'one per move between {z.size} '
                      'waypoints')
        bad = np.flatnonzero(T <= 0.0)
        if bad.size:
            raise ParameterError(f'segment_durations[{bad[0]}] = {T[bad[0]]:g} s must be > 0 s')
        dwell = np.zeros(z.size - 2) if self.dwell_times is None else \
            _vector('dwell_times', self.dwell_times, 's')
        _check_length('dwell_times', dwell, z.size - 2,
                      f'one per interior waypoint of {z.size}')
        bad = np.flatnonzero(dwell < 0.0)
        if bad.size:
            raise ParameterError(f'dwell_times[{bad[0]}] = {dwell[bad[0]]:g} s must be >= 0 s')
        t0 = finite_number('t0', self.t0, 's')
        for name, value in (('points', z), ('segment_durations', T), ('dwell_times', dwell),
                            ('t0', t0)):
            object.__setattr__(self, name, value)
        # move i starts after moves 0..i-1 and the dwells between them
        with np.errstate(over='ignore', invalid='ignore'):   # a huge sum is refused below
            object.__setattr__(self, 'starts',
                               t0 + np.concatenate([[0.0], np.cumsum(T[:-1] + dwell)]))
            tf = self.tf
        _check_span(t0, tf, float(T.min()), 'the shortest segment')

    @classmethod
    def from_degrees(cls, waypoints_deg, segment_durations, dwell_times=None, t0=0.0):
        """User-facing constructor: waypoints in degrees [-180, 180], times in seconds."""
        w = _vector('waypoints_deg', waypoints_deg, 'deg')
        _check_waypoints('waypoints_deg', w, 180.0, 'deg')
        return cls(np.radians(w), segment_durations, dwell_times, t0)

    @property
    def z0(self) -> np.ndarray:
        return self.points[:1]

    @property
    def zf(self) -> np.ndarray:
        return self.points[-1:]

    @property
    def tf(self) -> float:
        return float(self.starts[-1] + self.segment_durations[-1])

    def __call__(self, t, order: int = 0) -> np.ndarray:
        """The ``order``-th time derivative of z_d at times t (K,) -> (K, 1)."""
        order = _check_order(order)
        t = _times(t)
        if order > MAX_NONZERO_ORDER:
            return np.zeros((t.size, 1))
        T = self.segment_durations
        # the move that started last; before t0 move 0 (tau = 0), in a dwell the move
        # just ended (tau = 1)
        i = np.clip(np.searchsorted(self.starts, t, side='right') - 1, 0, T.size - 1)
        tau = np.clip((t - self.starts[i]) / T[i], 0.0, 1.0)
        dz = np.diff(self.points)[i]
        p = _poly7(tau, order)
        if order == 0:
            return (self.points[i] + dz * p)[:, None]
        inside = (t > self.starts[i]) & (t < self.starts[i] + T[i])
        return (np.where(inside, p, 0.0) * dz / T[i] ** order)[:, None]

    def peak_velocity(self) -> np.ndarray:
        """max |z_d'| over all moves, 35/16 |dz_i| / T_i at mid-move, shape (1,)."""
        return np.array([np.max(35.0 / 16.0 * np.abs(np.diff(self.points))
                                / self.segment_durations)])

    def describe(self) -> dict:
        return {'kind': 'waypoints', 'z_start_deg': np.degrees(self.z0).tolist(),
                'z_end_deg': np.degrees(self.zf).tolist(), 't0': self.t0, 'tf': self.tf,
                'waypoints_deg': np.degrees(self.points).tolist(),
                'segment_durations': self.segment_durations.tolist(),
                'dwell_times': self.dwell_times.tolist()}


# -- sampled trajectory ---------------------------------------------------------------
_DEGREE = 7
_MIN_SAMPLES = _DEGREE + 1
#: samples of a sampled trajectory at most (1e6: a .csv of them reads in ~6 s; 2e6 took
#: 12 s before any check); refused before they are parsed
MAX_SAMPLES = 10 ** 6
# derivatives 1, 2, 3 are zero at each end (3 + 3 = k - 1 conditions of an odd-k spline)
_AT_REST = [(1, 0.0), (2, 0.0), (3, 0.0)]
#: end velocity / peak velocity above which the samples are not at rest at an end
REST_TOLERANCE = 1e-2
#: spline disagreement or overshoot / range of z above which the samples are too rough
ROUGHNESS_TOLERANCE = 1e-2
# where in each sample interval the two splines are compared (fractions of it)
_PROBES = np.arange(1, 8) / 8.0


def _check_count(k: int) -> None:
    """ParameterError above MAX_SAMPLES samples."""
    if k > MAX_SAMPLES:
        raise ParameterError(f'a sampled trajectory takes at most {MAX_SAMPLES:.0e} samples, '
                             f'got {k}: resample it (the spline needs far fewer)')


def _check_samples(t, z):
    """Shapes, count, finiteness, monotone t and the output range of the samples."""
    if t.ndim != 1 or t.shape != z.shape:
        raise ParameterError(f't and z must be 1-D of the same length, got shapes '
                             f'{t.shape} and {z.shape}')
    if t.size < _MIN_SAMPLES:
        raise ParameterError(f'a sampled trajectory needs at least {_MIN_SAMPLES} samples '
                             f'(degree-{_DEGREE} spline), got {t.size}')
    _check_count(t.size)
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        k = bad[0]
        raise ParameterError(f't[{k}] (sample {k}) must be finite, got {float(t[k])!r}')
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        k = bad[0] + 1
        raise ParameterError(f't must be strictly increasing: sample {k} has '
                             f't = {float(t[k])!r} s <= t = {float(t[k - 1])!r} s of sample '
                             f'{k - 1}')
    _check_span(float(t[0]), float(t[-1]), float(np.diff(t).min()),
                'the closest spacing of the samples')
    bad = np.flatnonzero(~np.isfinite(z))
    if bad.size:
        k = bad[0]
        raise ParameterError(f'z of sample {k} (t = {t[k]:g} s) must be finite, '
                             f'got {float(z[k])!r}')
    bad = np.flatnonzero(np.abs(z) > np.pi)
    if bad.size:
        k = bad[0]
        raise ParameterError(f'z of sample {k} (t = {t[k]:g} s) is {np.degrees(z[k]):g} deg, '
                             'outside the output range [-180, 180] deg')


def _check_at_rest(t, z):
    """The samples start and end at rest.

    The velocity at an end is estimated by the difference quotient over the end
    interval and compared with the largest difference quotient of all intervals: a
    ratio above ``REST_TOLERANCE`` means 'not at rest'. For samples of a trajectory
    that is at rest to 3rd order (C^3, derivatives 1..3 zero at the ends, like
    ``RestToRest``) the end quotient is O(h^4 z''''/24) / h, i.e. a ratio of
    16/N^3 for the polynomial sampled with N intervals per move: 1.6e-5 at N = 100,
    1.8e-3 at N = 20, below 1e-2 for N >= 12. A move cut off in motion gives O(1).
    """
    v = np.diff(z) / np.diff(t)
    peak = np.abs(v).max()
    for end, vk, tk in (('first', v[0], t[0]), ('last', v[-1], t[-1])):
        if abs(vk) > REST_TOLERANCE * peak:
            raise ParameterError(
                f'the samples are not at rest at t = {tk:g} s: the velocity over the {end} '
                f'interval is {np.degrees(vk):.3g} deg/s, {abs(vk) / peak:.2g} of the peak '
                f'{np.degrees(peak):.3g} deg/s (at rest: <= {REST_TOLERANCE:g} of it); '
                'start and end the samples at rest')


def _check_smooth(t, z, spline):
    """The degree-7 spline follows the samples between them.

    It is compared, at 7 points inside each sample interval, with the cubic spline
    through the same samples (clamped: z' = 0 at the ends), and with the range of the
    samples: a disagreement, or an overshoot beyond [min z, max z], of more than
    ``ROUGHNESS_TOLERANCE`` of the range of z means the samples change too fast for
    their spacing (the high-degree spline rings). Smooth samples disagree by
    O(h^4 z''''): 1.2e-5 of the range for ``RestToRest`` with N = 20 intervals per move.
    """
    span = np.ptp(z)
    if span == 0.0:          # constant samples: both splines are that constant
        return
    tt = t[:-1, None] + np.diff(t)[:, None] * _PROBES          # (K-1, 7)
    s7 = spline(tt)
    from scipy.interpolate import make_interp_spline   # here: its import costs ~0.3 s

    gap = np.abs(s7 - make_interp_spline(t, z, k=3, bc_type='clamped')(tt)).max(axis=1)
    over = np.maximum(s7.max(axis=1) - z.max(), z.min() - s7.min(axis=1))
    for what, excess in (('the degree-7 spline and a cubic spline through the same samples '
                          'differ', gap), ('the degree-7 spline overshoots the sample range',
                                           over)):
        k = int(np.argmax(excess))
        if excess[k] > ROUGHNESS_TOLERANCE * span:
            raise ParameterError(
                f'the samples are too rough to interpolate: on [{t[k]:g}, {t[k + 1]:g}] s '
                f'(samples {k}, {k + 1}) {what} by {np.degrees(excess[k]):.3g} deg, '
                f'{100 * excess[k] / span:.3g} % of the range of z (limit '
                f'{100 * ROUGHNESS_TOLERANCE:g} %); sample more densely or smooth them')


@dataclass(frozen=True, eq=False)
class SampledTrajectory(_SingleOutput):
    """A given desired output from samples (single output, m = 1; SI: rad, s).

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times [s], strictly increasing, K >= 8; t0 = t[0], tf = t[-1].
    z : array_like, shape (K,)
        Output at the sample times [rad], each in [-pi, pi], at rest at both ends.

    z_d is the degree-7 interpolating spline (``make_interp_spline``, k = 7) with
    z_d' = z_d'' = z_d''' = 0 at t0 and tf, continued by the constants z[0] before t0
    and z[-1] after tf.

    Why this continuity: the inverse model of a system with relative degree r
    contains z_d^(r). The two-link arm (torque input) has r = 2; the ANCF arm has
    r = 4 with respect to its joint effort (its velocity input u = joint rate sees
    z_d'''). So z_d must be C^(r-1) with a bounded r-th derivative, and at rest at
    both ends so that the constant continuation keeps that continuity. C^3 with a
    bounded 4th derivative -- the continuity of ``RestToRest`` -- serves both models;
    hence degree 7 with derivatives 1..3 clamped to zero.

    The samples are checked (``ParameterError`` naming the sample): at least 8 of
    them, finite, t strictly increasing, |z| <= pi, at rest at both ends
    (``_check_at_rest``) and smooth enough for the spline (``_check_smooth``). The
    spline interpolates, it does not smooth: noise in the samples reaches the
    derivatives of z_d amplified.
    """

    t: np.ndarray
    z: np.ndarray
    spline: 'scipy.interpolate.BSpline' = field(init=False, repr=False)

    def __post_init__(self):
        t, z = real_array('t', self.t, 's'), real_array('z', self.z, 'rad')
        _check_samples(t, z)
        _check_at_rest(t, z)
        from scipy.interpolate import make_interp_spline   # only sampled motions need it

        spline = make_interp_spline(t, z, k=_DEGREE, bc_type=(_AT_REST, _AT_REST))
        _check_smooth(t, z, spline)
        for name, value in (('t', t), ('z', z), ('spline', spline)):
            object.__setattr__(self, name, value)

    @classmethod
    def from_degrees(cls, t, z_deg):
        """User-facing constructor: t (K,) [s], z_deg (K,) [deg]."""
        return cls(t, np.radians(real_array('z_deg', z_deg, 'deg')))

    @classmethod
    def from_file(cls, path):
        """Samples from ``path``: ``.npz`` or ``.csv``.

        ``.npz``: arrays 't' [s] and either 'z_deg' [deg] or 'z' [rad], each (K,).
        ``.csv``: comma separated with a header row naming the columns ``t`` and either
        ``z_deg`` or ``z``; other columns are ignored.
        """
        if not isinstance(path, (str, os.PathLike)):
            raise ParameterError(f'the trajectory file must be a path (str or Path), got '
                                 f'{path!r}')
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in ('.npz', '.csv'):
            raise ParameterError(f'trajectory file {str(path)!r} must end in .npz or .csv, '
                                 f'got {path.suffix!r}')
        if not path.is_file():
            raise ParameterError(f'trajectory file {str(path)!r} does not exist')
        columns = _read_npz(path) if suffix == '.npz' else _read_csv(path)
        if 't' not in columns or ('z' in columns) == ('z_deg' in columns):
            raise ParameterError(f'trajectory file {str(path)!r} must hold t [s] and one of '
                                 f'z_deg [deg] or z [rad], it holds {sorted(columns)}')
        try:        # the file's name in front of what is wrong with its samples
            if 'z' in columns:
                return cls(columns['t'], columns['z'])
            return cls.from_degrees(columns['t'], columns['z_deg'])
        except (ParameterError, ValueError, TypeError) as e:
            raise ParameterError(f'trajectory file {str(path)!r}: {e}') from None

    @property
    def z0(self) -> np.ndarray:
        return self.z[:1]

    @property
    def zf(self) -> np.ndarray:
        return self.z[-1:]

    @property
    def t0(self) -> float:
        return float(self.t[0])

    @property
    def tf(self) -> float:
        return float(self.t[-1])

    def __call__(self, t, order: int = 0) -> np.ndarray:
        """The ``order``-th time derivative of z_d at times t (K,) -> (K, 1)."""
        order = _check_order(order)
        t = _times(t)
        if order > _DEGREE:
            return np.zeros((t.size, 1))
        s = self.spline(np.clip(t, self.t0, self.tf), nu=order)
        if order == 0:       # the exact end samples outside, not the spline's rounding
            s = np.where(t <= self.t0, self.z[0], np.where(t >= self.tf, self.z[-1], s))
        else:
            s = np.where((t > self.t0) & (t < self.tf), s, 0.0)
        return s[:, None]

    def peak_velocity(self) -> np.ndarray:
        """max |z_d'| (at a root of z_d'' inside [t0, tf]; z_d' = 0 at the ends), (1,)."""
        from scipy.interpolate import PPoly

        roots = PPoly.from_spline(self.spline.derivative(2)).roots(extrapolate=False)
        roots = roots[np.isfinite(roots)]    # a piece with z_d'' = 0 gives nan
        v = self.spline(np.concatenate([roots, self.t]), nu=1)
        return np.array([np.abs(v).max()])

    def describe(self) -> dict:
        """Includes all samples: from_description rebuilds z_d up to the rounding of
        one rad -> deg -> rad conversion (<= 1 ulp)."""
        return {'kind': 'samples', 'z_start_deg': np.degrees(self.z0).tolist(),
                'z_end_deg': np.degrees(self.zf).tolist(), 't0': self.t0, 'tf': self.tf,
                't': self.t.tolist(), 'z_deg': np.degrees(self.z).tolist()}


def _read_npz(path: Path) -> dict:
    """{name: array} of an .npz file; a ParameterError if it is no readable .npz."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if 't' in data.files:
                _check_count(int(np.prod(data['t'].shape)))
            return {name: data[name] for name in data.files}
    except ParameterError as e:
        raise ParameterError(f'trajectory file {str(path)!r}: {e}') from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, AttributeError) as e:
        raise ParameterError(f'cannot read trajectory file {str(path)!r} as .npz: {e}') from e


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _read_csv(path: Path) -> dict:
    """{name: column} of a .csv file with a header row: the columns t, z, z_deg as (K,)
    float arrays, the others None (not parsed: they may hold anything); blank lines are
    skipped."""
    try:
        text = path.read_text(encoding='utf-8-sig')      # -sig: a spreadsheet's BOM
    except (OSError, UnicodeDecodeError) as e:
        raise ParameterError(f'cannot read trajectory file {str(path)!r}: {e}') from e
    try:     # before the rows are parsed: a header and one non-blank line per sample
        _check_count(sum(1 for line in text.splitlines() if line.strip()) - 1)
    except ParameterError as e:
        raise ParameterError(f'trajectory file {str(path)!r}: {e}') from None
    rows = [(n, [c.strip() for c in row]) for n, row in
            enumerate(csv.reader(io.StringIO(text)), start=1) if any(c.strip() for c in row)]
    if not rows:
        raise ParameterError(f'trajectory file {str(path)!r} is empty')
    header = rows[0][1]
    if all(_is_number(c) for c in header):
        # numbers in the first row: no header (a file of np.savetxt without header=...
        # was told 'repeated column names in the header' when two values were equal)
        raise ParameterError(f'trajectory file {str(path)!r} has no header row: its first '
                             f'line must name the columns, t and z (rad) or z_deg (deg), '
                             f'e.g. "t,z_deg"')
    if len(set(header)) != len(header):
        raise ParameterError(f'trajectory file {str(path)!r}: repeated column names in the '
                             f'header {header}')
    columns = dict.fromkeys(header)
    for j, name in enumerate(header):
        if name not in ('t', 'z', 'z_deg'):
            continue
        values = []
        for n, row in rows[1:]:
            cell = row[j] if j < len(row) else ''
            try:
                values.append(float(cell))
            except ValueError:
                raise ParameterError(f'trajectory file {str(path)!r} line {n}, column '
                                     f'{name!r}: cannot read {cell!r} as a number') from None
        columns[name] = np.array(values)
    return columns


# -- any of them ----------------------------------------------------------------------
Trajectory = Union[RestToRest, Waypoints, SampledTrajectory]
#: the desired-output classes, for isinstance checks
TRAJECTORIES = (RestToRest, Waypoints, SampledTrajectory)


def _rest_to_rest(d):
    # through from_degrees: its checks name the description's own keys
    t0 = finite_number('t0', d['t0'], 's')
    return RestToRest.from_degrees(d['z_start_deg'], d['z_end_deg'],
                                   finite_number('tf', d['tf'], 's') - t0, t0)


def _waypoints(d):
    return Waypoints.from_degrees(d['waypoints_deg'], d['segment_durations'],
                                  d.get('dwell_times'), d['t0'])


def _samples(d):
    return SampledTrajectory.from_degrees(d['t'], d['z_deg'])


_BUILDERS = {'rest_to_rest_poly7': _rest_to_rest, 'waypoints': _waypoints,
             'samples': _samples}
# what a RestToRest description written before 'kind' existed holds
_OLD_REST_TO_REST = {'z_start_deg', 'z_end_deg', 't0', 'tf'}


def from_description(d: Mapping) -> Trajectory:
    """The trajectory whose ``describe()`` is ``d`` (a dict without 'kind' that holds
    z_start_deg, z_end_deg, t0 and tf is an old RestToRest description)."""
    if not isinstance(d, Mapping):
        raise ParameterError(f'a trajectory description must be a dict, got {type(d).__name__}')
    kind = d.get('kind', 'rest_to_rest_poly7' if _OLD_REST_TO_REST <= d.keys() else None)
    if not isinstance(kind, str) or kind not in _BUILDERS:
        raise ParameterError(f'unknown trajectory kind {kind!r}; known: {sorted(_BUILDERS)}')
    try:
        return _BUILDERS[kind](d)
    except KeyError as e:
        raise ParameterError(f'the {kind!r} trajectory description lacks {e.args[0]!r}') \
            from None
