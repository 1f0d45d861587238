"""The input u(t) of a forward simulation, rebuilt from samples (t_k, u_k).

Three readings of a sampled input:

* ``'simpson'``: piecewise quadratic through consecutive triples (t_2j, t_2j+1, t_2j+2).
  For a Hermite-Simpson solver result, whose grid holds nodes and midpoints with
  uniform spacing h/2, this is the solver's own interpolant of u. If the grid does
  not fit (even number of samples or non-uniform panels) it falls back to 'linear'.
* ``'linear'``: piecewise linear.
* ``'zoh'``: zero-order hold, u(t) = u_k on [t_k, t_k+1): what a sampled velocity
  interface does; it lags by half a sample (about 0.3 deg at 100 Hz for the paper's
  trajectory, numerics.md Sec. 4).

Before t_0 u = 0. After the last sample u = 0 as well (a velocity-controlled joint
stops there: a small non-zero u would let it creep on), or, with ``after``, a value
held: 'last' (the last sample) or a given one (``simulate``: a torque input holds the
holding torque of the final rest, 0 without gravity; u = 0 under gravity let the
two-link arm fall by 180 deg, and its last sample, off that torque by a cut
post-actuation, made it creep on). ``integral(t)`` =
int_{t_0}^t u ds is exact for each interpolant; a velocity-controlled actuator imposes
it at position level, Gamma(t) = Gamma(t_0) + integral(t).
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..params import finite_number, real_array
from ..trajectories import TIME_LIMIT

INTERPOLATIONS = ('simpson', 'linear', 'zoh')


def _times(t) -> np.ndarray:
    """Evaluation times (J,): real and finite (NaN read u = 0, silently); ParameterError
    otherwise."""
    a = np.atleast_1d(real_array('t', t, 's'))
    if not np.all(np.isfinite(a)):
        raise ParameterError('t must be finite times [s]')
    return a


def _fits_simpson(t):
    """True when t has an odd number >= 3 of samples and each panel has equal halves."""
    if t.size < 3 or t.size % 2 == 0:
        return False
    h1 = t[1::2] - t[0:-1:2]
    h2 = t[2::2] - t[1::2]
    return bool(np.allclose(h1, h2, rtol=1e-6, atol=1e-12))


class InputSignal:
    """u(t) from samples ``t`` (K,) and ``u`` (K,) or (K, m).

    Attributes: ``kind`` (the interpolation actually used), ``t0``, ``t_last``,
    ``after`` (the value held after t_last, (m,): 0 by default). Call ``signal(t)`` for u
    at times t (J,) -> (J, m); ``integral(t)`` likewise.
    ``after``: None (0), 'last' (the last sample) or m finite values.
    """

    def __init__(self, t, u, interpolation='simpson', after=None):
        try:
            t, u = real_array('t', t, 's').ravel(), real_array('u', u)
        except ParameterError:
            raise ParameterError('input samples must be real numbers: t (K,) [s] and u (K,) or '
                                 '(K, m)') from None
        if u.ndim == 0 or u.ndim > 2:
            raise ParameterError(f'input samples u must have shape (K,) or (K, m), got '
                                 f'{u.shape}')
        if u.ndim == 1:
            u = u[:, None]
        if interpolation not in INTERPOLATIONS:
            raise ParameterError(f'interpolation must be one of {", ".join(INTERPOLATIONS)}, '
                                 f'got {interpolation!r}')
        if t.size < 1 or u.shape[0] != t.size:
            raise ParameterError(f'input samples: t has {t.size} entries, u has {u.shape[0]} rows')
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u))):
            raise ParameterError('input samples must be finite')
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ParameterError('input sample times must be strictly increasing')
        if np.abs(t).max() > TIME_LIMIT:    # 1e308 s overflowed the integral to inf
            raise ParameterError(f'input sample times must be within +-{TIME_LIMIT:g} s, '
                                 f'got {t[np.argmax(np.abs(t))]:g} s')
        if interpolation == 'simpson' and not _fits_simpson(t):
            interpolation = 'linear'
        if interpolation == 'linear' and t.size < 2:
            interpolation = 'zoh'
        self.kind = interpolation
        self.t, self.u = t, u
        self.after = self._after(after, u)
        self.t0, self.t_last = float(t[0]), float(t[-1])
        self.m = u.shape[1]
        self._cum = self._cumulative()

    # -- pieces --------------------------------------------------------------------
    def _breaks(self):
        """Left ends of the pieces: panels for simpson, intervals otherwise."""
        return self.t[:-1:2] if self.kind == 'simpson' else self.t[:-1]

    def _piece_integral(self, j, s):
        """int from the left end of piece j to s (both (J,)) -> (J, m)."""
        t, u = self.t, self.u
        if self.kind == 'zoh':
            return u[j] * (s - t[j])[:, None]
        if self.kind == 'linear':
            d = (s - t[j])[:, None]
            slope = (u[j + 1] - u[j]) / (t[j + 1] - t[j])[:, None]
            return u[j] * d + 0.5 * slope * d * d
        # quadratic Lagrange on (t0, t1, t2) of panel j, integrated in closed form
        i = 2 * j
        a, b, c = u[i], u[i + 1], u[i + 2]
        H = (t[i + 2] - t[i])[:, None]
        x = ((s - t[i])[:, None]) / H                   # in [0, 1]
        # basis on x = 0, 1/2, 1: l0 = (2x-1)(x-1), l1 = 4x(1-x), l2 = x(2x-1)
        I0 = 2 * x**3 / 3 - 1.5 * x**2 + x
        I1 = 2 * x**2 - 4 * x**3 / 3
        I2 = 2 * x**3 / 3 - 0.5 * x**2
        return H * (a * I0 + b * I1 + c * I2)

    def _cumulative(self):
        """Integral from t0 to the left end of every piece, plus the total: (P+1, m)."""
        left = self._breaks()
        if left.size == 0:
            return np.zeros((1, self.m))
        j = np.arange(left.size)
        right = self.t[2::2] if self.kind == 'simpson' else self.t[1:]
        full = self._piece_integral(j, right)
        return np.vstack([np.zeros((1, self.m)), np.cumsum(full, axis=0)])

    def _locate(self, t):
        left = self._breaks()
        return np.clip(np.searchsorted(left, t, side='right') - 1, 0, max(left.size - 1, 0))

    # -- evaluation -------------------------------------------------------------------
    def __call__(self, t):
        """u(t), (J,) -> (J, m); zero before t0, ``after`` after t_last (zoh: u_last on
        its sample only)."""
        t = _times(t)
        out = np.zeros((t.size, self.m))
        out[t > self.t_last] = self.after
        inside = (t >= self.t0) & (t <= self.t_last)
        if not inside.any():
            return out
        s = t[inside]
        if self.kind == 'zoh':
            k = np.clip(np.searchsorted(self.t, s, side='right') - 1, 0, self.t.size - 1)
            out[inside] = self.u[k]
            return out
        if self.kind == 'linear':
            out[inside] = np.stack([np.interp(s, self.t, self.u[:, i]) for i in range(self.m)], -1)
            return out
        j = self._locate(s)
        i = 2 * j
        x = ((s - self.t[i]) / (self.t[i + 2] - self.t[i]))[:, None]
        out[inside] = (self.u[i] * (2 * x - 1) * (x - 1) + self.u[i + 1] * 4 * x * (1 - x)
                       + self.u[i + 2] * x * (2 * x - 1))
        return out

    def integral(self, t):
        """int_{t0}^t u ds, (J,) -> (J, m); zero before t0, after t_last growing with
        ``after`` (constant for 0)."""
        t = _times(t)
        s = np.clip(t, self.t0, self.t_last)
        if self.t.size == 1:
            out = np.zeros((t.size, self.m))
        else:
            j = self._locate(s)
            out = self._cum[j] + self._piece_integral(j, s)
        return out + self.after * np.maximum(t - self.t_last, 0.0)[:, None]

    @staticmethod
    def _after(after, u) -> np.ndarray:
        """The value held after the last sample, (m,)."""
        if after is None:
            return np.zeros(u.shape[1])
        if isinstance(after, str):
            if after != 'last':
                raise ParameterError(f"after must be None, 'last' or {u.shape[1]} values, "
                                     f'got {after!r}')
            return u[-1].copy()
        try:
            a = np.asarray(real_array('after', after), dtype=float).reshape(-1)
        except (ParameterError, ValueError):
            a = None
        if a is None or a.size != u.shape[1] or not np.all(np.isfinite(a)):
            raise ParameterError(f"after must be None, 'last' or {u.shape[1]} finite values, "
                                 f'got {after!r}')
        return a

    def derivative(self, t, dt=1e-7):
        """du/dt from the right by a forward difference (only for consistent initial
        accelerations at the start time)."""
        t = _times(t)
        if not finite_number('dt', dt, 's') > 0.0:
            raise ParameterError(f'dt must be > 0 s, got {dt!r}')
        return (self(t + dt) - self(t)) / dt
