"""Input shaping: the feedforward that stable inversion is compared against.

An input shaper is a sequence of n impulses with amplitudes A_i and times t_i,

    0 = t_1 < t_2 < ... < t_n,        sum_i A_i = 1,

and the shaped command is the convolution u_s(t) = sum_i A_i u(t - t_i).  Its
effect on one mode x'' + 2 zeta omega x' + omega^2 x = omega^2 y is measured
by the residual vibration of Singer & Seering [1],

    V(omega, zeta) = exp(-zeta omega t_n) sqrt(C^2 + S^2),
    C = sum_i A_i exp(zeta omega t_i) cos(omega_d t_i),
    S = sum_i A_i exp(zeta omega t_i) sin(omega_d t_i),
    omega_d = omega sqrt(1 - zeta^2),

the amplitude of the vibration left after the last impulse divided by the
amplitude an unshaped unit impulse (or step) applied at t_n would leave
(V = 1: no reduction; the literature quotes 100 V as a percentage).

Shapers built here, for a mode of frequency f [Hz] and damping ratio zeta,
with T_d = 1 / (f sqrt(1 - zeta^2)) the damped period and
K = exp(-zeta pi / sqrt(1 - zeta^2)):

* ZV  [1]:  A = [1, K] / (1 + K),               t = [0, T_d/2]
            (V = 0 at the design frequency).
* ZVD [1]:  A = [1, 2K, K^2] / (1 + K)^2,       t = [0, T_d/2, T_d]
            (V = 0 and dV/domega = 0 at the design frequency).
* EI  [2, 3]: three impulses whose vibration equals a tolerance V_tol at the
  design frequency, where it has zero slope (a hump), and vanishes at two
  frequencies omega_lo < omega < omega_hi.  For zeta = 0 the closed form [2] is

            A = [(1 + V_tol)/4, (1 - V_tol)/2, (1 + V_tol)/4],  t = [0, T/2, T].

  For zeta > 0 Singhose et al. publish polynomial fits in zeta [3]; they are
  not used here (their coefficients could not be checked against the source).
  Instead the seven conditions (sum A_i = 1; V(omega) = V_tol;
  dV/domega(omega) = 0; C = S = 0 at omega_lo and at omega_hi) in the seven
  unknowns (A_1, A_2, A_3, t_2, t_3, omega_lo, omega_hi) are solved with
  Powell's hybrid method (scipy.optimize.root), continued in zeta from the
  closed form; a solution is accepted only with every residual below 1e-12,
  all amplitudes positive and 0 < t_2 < t_3.  The branch ends at a finite
  zeta that falls as V_tol grows: for V_tol = 0.05 it is followed to
  zeta ~ 0.68, where omega_hi has run off to ~15 omega; for V_tol = 0.5 it
  folds back at zeta ~ 0.14.  Beyond the end a ParameterError is raised.

References
----------
.. [1] N. C. Singer and W. P. Seering, "Preshaping command inputs to reduce
       system vibration", J. Dyn. Sys., Meas., Control 112(1):76-82, 1990.
.. [2] W. Singhose, W. Seering and N. Singer, "Residual vibration reduction
       using vector diagrams to generate shaped inputs", J. Mech. Design
       116(2):654-659, 1994.
.. [3] W. Singhose, S. Derezinski and N. Singer, "Extra-insensitive input
       shapers for controlling flexible spacecraft", J. Guidance, Control,
       and Dynamics 19(2):385-391, 1996; W. Singhose, W. Seering and N. Singer,
       "Vibration reduction using multi-hump input shapers", J. Dyn. Sys.,
       Meas., Control 119(2):320-326, 1997.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from .errors import ParameterError
from .params import finite_number, real_array

# Accepted residual of the EI defining conditions (they are O(1) quantities).
_EI_TOL = 1e-12


#: most samples ``Shaper.apply`` returns (10 million: 80 MB a column)
MAX_SAMPLES = 10_000_000
#: lowest shaper frequency [Hz] (its impulse times, 1 / (2 f), stay finite)
MIN_FREQUENCY = 1e-9


def _check_frequency(f_hz):
    f = finite_number('f_hz', f_hz)
    if not f >= MIN_FREQUENCY:
        raise ParameterError(f'f_hz must be a frequency >= {MIN_FREQUENCY:g} Hz, got {f_hz!r}')
    return f


def _check_zeta(zeta):
    z = finite_number('zeta', zeta)
    if not 0.0 <= z < 1.0:
        raise ParameterError(f'zeta must be a damping ratio in [0, 1), got {zeta!r}')
    return z


def _check_v_tol(v_tol):
    v = finite_number('v_tol', v_tol)
    if not 0.0 < v < 1.0:
        raise ParameterError(f'v_tol must be a residual-vibration fraction in (0, 1), '
                             f'got {v_tol!r}')
    return v


@dataclass(frozen=True, eq=False)
class Shaper:
    """An impulse sequence: ``amplitudes`` (n,) [-] at ``times`` (n,) [s].

    ``times`` start at 0 and do not decrease; ``amplitudes`` sum to 1, so a
    shaped command reaches the same end value as the unshaped one.  The arrays
    are stored read-only (``eq=False``: shapers compare by identity, since
    numpy arrays have no single truth value).
    """

    name: str
    amplitudes: np.ndarray
    times: np.ndarray

    def __post_init__(self):
        try:
            a = np.array(self.amplitudes, dtype=float).reshape(-1)
            t = np.array(self.times, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ParameterError(f'shaper {self.name!r}: amplitudes and times must be '
                                 'numbers') from None
        if a.size == 0 or a.shape != t.shape:
            raise ParameterError(f'shaper {self.name!r}: amplitudes and times must be '
                                 f'non-empty and of equal length, got {a.size} and {t.size}')
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(t))):
            raise ParameterError(f'shaper {self.name!r}: amplitudes and times must be finite')
        if t[0] != 0.0 or np.any(np.diff(t) < 0.0):
            raise ParameterError(f'shaper {self.name!r}: times must start at 0 s and not '
                                 f'decrease, got {t.tolist()}')
        if abs(a.sum() - 1.0) > 1e-9:
            raise ParameterError(f'shaper {self.name!r}: amplitudes must sum to 1, '
                                 f'got {a.sum()!r}')
        a.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, 'amplitudes', a)
        object.__setattr__(self, 'times', t)

    @property
    def duration(self) -> float:
        """Time of the last impulse [s]: the delay the shaper adds to a command."""
        return float(self.times[-1])

    def residual_vibration(self, f_hz, zeta=0.0) -> np.ndarray:
        """V(omega, zeta) of Singer & Seering (module docstring), same shape as ``f_hz``.

        ``f_hz`` [Hz] >= 0 is the frequency of the mode the shaper acts on
        (any array shape), ``zeta`` its damping ratio in [0, 1).  Returns the
        fraction in [0, ...) of the vibration an unshaped command leaves
        (multiply by 100 for the percentage).
        """
        z = _check_zeta(zeta)
        try:
            f = np.asarray(f_hz, dtype=float)
        except (TypeError, ValueError):
            f = np.array(np.nan)
        # below 1e300 Hz: 2 pi f t stays finite (1e308 Hz gave NaN)
        if not np.all(np.isfinite(f)) or np.any(f < 0.0) or np.any(f > 1e300):
            raise ParameterError(f'f_hz must be frequencies in [0, 1e300] Hz, got {f_hz!r}')
        omega = 2.0 * np.pi * f[..., None]
        # exp(-zeta omega t_n) folded into the sum: exponents <= 0, no overflow
        # for heavily damped or long shapers.
        decay = np.exp(z * omega * (self.times - self.times[-1]))
        phase = omega * np.sqrt(1.0 - z * z) * self.times
        c = np.sum(self.amplitudes * decay * np.cos(phase), axis=-1)
        s = np.sum(self.amplitudes * decay * np.sin(phase), axis=-1)
        return np.hypot(c, s)

    def apply(self, t, u):
        """Shape a sampled command: (t_out (K + p,), u_out (K + p,) or (K + p, m)).

        ``t`` (K,) [s] is a uniform grid, ``u`` (K,) or (K, m) the command on
        it, taken as its piecewise-linear interpolant on [t[0], t[-1]] and 0
        outside (the commands shaped here are velocities from rest to rest).
        u_out(t) = sum_i A_i u(t - t_i) is evaluated exactly at each output
        sample, whatever the impulse times are relative to the step (no
        rounding of t_i to the grid).  ``t_out`` continues ``t`` with the same
        step for p = ceil(duration / dt) samples, so the tail of the shaped
        command is not cut.
        """
        t, u = real_array('t', t, 's'), real_array('u', u)
        if t.ndim != 1 or t.size < 2:
            raise ParameterError(f't must be a 1-D grid of at least 2 samples, got shape {t.shape}')
        if u.ndim not in (1, 2) or u.shape[0] != t.size:
            raise ParameterError(f'u must have shape (K,) or (K, m) with K = {t.size}, '
                                 f'got {u.shape}')
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u))):
            raise ParameterError('t and u must be finite')
        dt = (t[-1] - t[0]) / (t.size - 1)
        if not dt > 0.0 or not np.allclose(np.diff(t), dt, rtol=1e-6, atol=0.0):
            raise ParameterError('t must be increasing with a uniform step')
        # the small allowance keeps a duration that is a multiple of dt from
        # adding a sample for rounding noise alone
        with np.errstate(over='ignore'):       # a float first: 1e308 s / dt is inf
            p = self.duration / dt - 1e-9
        if t.size + p > MAX_SAMPLES:     # zv(1e-6 Hz) made 5e7 samples in 4.8 s
            raise ParameterError(f'the shaped input would have {t.size + p:.3g} samples (the '
                                 f'shaper lasts {self.duration:.4g} s at a step of {dt:.3g} s),'
                                 f' more than {MAX_SAMPLES:.0e}: check the shaper frequency '
                                 'or give a coarser grid')
        p = int(np.ceil(p))
        t_out = np.concatenate([t, t[-1] + dt * np.arange(1, p + 1)])
        cols = u.reshape(t.size, -1)
        out = np.zeros((t_out.size, cols.shape[1]))
        for a, ti in zip(self.amplitudes, self.times):
            for j in range(cols.shape[1]):
                out[:, j] += a * np.interp(t_out - ti, t, cols[:, j], left=0.0, right=0.0)
        return t_out, out.reshape((t_out.size,) + u.shape[1:])

    def apply_function(self, f):
        """The shaped signal t -> sum_i A_i f(t - t_i) of a callable ``f``.

        ``f`` maps an array of times [s] to values of any trailing shape; it
        is called once per impulse, so an analytic ``f`` gives the shaped
        signal exactly (``f`` itself decides its values before its start).
        """
        if not callable(f):
            raise ParameterError(f'f must be a callable f(t) of an array of times, got {f!r}')
        amplitudes, times = self.amplitudes, self.times

        def shaped(t):
            t = real_array('t', t, 's')
            return sum(a * np.asarray(f(t - ti), dtype=float) for a, ti in zip(amplitudes, times))
        return shaped


def _damped(f_hz, zeta):
    """(damped period T_d [s], K = exp(-zeta pi / sqrt(1 - zeta^2)))."""
    s = np.sqrt(1.0 - zeta * zeta)
    return 1.0 / (f_hz * s), np.exp(-zeta * np.pi / s)


def zv(f_hz, zeta=0.0) -> Shaper:
    """Zero-vibration shaper [1] for a mode of ``f_hz`` [Hz], damping ``zeta`` in [0, 1)."""
    f, z = _check_frequency(f_hz), _check_zeta(zeta)
    T_d, K = _damped(f, z)
    return Shaper('zv', np.array([1.0, K]) / (1.0 + K), np.array([0.0, 0.5 * T_d]))


def zvd(f_hz, zeta=0.0) -> Shaper:
    """Zero-vibration-and-derivative shaper [1] for ``f_hz`` [Hz], ``zeta`` in [0, 1)."""
    f, z = _check_frequency(f_hz), _check_zeta(zeta)
    T_d, K = _damped(f, z)
    return Shaper('zvd', np.array([1.0, 2.0 * K, K * K]) / (1.0 + K) ** 2,
                  np.array([0.0, 0.5 * T_d, T_d]))


# -- EI: the defining conditions, in units where the design omega is 1 rad/s ------------
def _ei_conditions(x, zeta, v_tol):
    """Residuals (7,) of the EI conditions at x = (A1, A2, A3, tau2, tau3, r_lo, r_hi).

    tau_i = omega t_i [rad]; r = omega' / omega is a frequency ratio.  With
    lam = zeta + i sqrt(1 - zeta^2) and P(r) = sum_i A_i exp(lam r tau_i),
    V(r) = exp(-zeta r tau_3) |P(r)| is the module's V at omega' = r omega.
    """
    a = x[:3]
    tau = np.array([0.0, x[3], x[4]])
    lam = zeta + 1j * np.sqrt(1.0 - zeta * zeta)

    def p(r):
        return np.sum(a * np.exp(lam * r * tau)) * np.exp(-zeta * r * tau[2])

    p1 = p(1.0)
    dp1 = np.sum(a * lam * tau * np.exp(lam * tau)) * np.exp(-zeta * tau[2])
    # d(V^2)/dr / 2 at r = 1; V > 0 there, so this vanishes with dV/dr
    slope = (np.conj(p1) * dp1).real - zeta * tau[2] * abs(p1) ** 2
    p_lo, p_hi = p(x[5]), p(x[6])
    return np.array([a.sum() - 1.0, abs(p1) - v_tol, slope,
                     p_lo.real, p_lo.imag, p_hi.real, p_hi.imag])


def _ei_undamped(v_tol):
    """The closed-form solution x of ``_ei_conditions`` for zeta = 0 [2]."""
    # V(r) = |(1 + V) cos(pi r) / 2 + (1 - V) / 2|: zeros where
    # cos(pi r) = -(1 - V) / (1 + V), symmetric about r = 1
    r_lo = np.arccos(-(1.0 - v_tol) / (1.0 + v_tol)) / np.pi
    return np.array([(1.0 + v_tol) / 4.0, (1.0 - v_tol) / 2.0, (1.0 + v_tol) / 4.0,
                     np.pi, 2.0 * np.pi, r_lo, 2.0 - r_lo])


def _ei_acceptable(x, x_prev, zeta, v_tol):
    """Converged, physical, and on the branch followed (no jump to another one)."""
    return (np.max(np.abs(_ei_conditions(x, zeta, v_tol))) <= _EI_TOL
            and np.all(x[:3] > 0.0) and 0.0 < x[3] < x[4] and x[5] < 1.0 < x[6]
            and np.max(np.abs(x - x_prev)) < 0.5)


@functools.lru_cache(maxsize=128)
def _ei_damped(zeta, v_tol):
    """Solution x (7,) of the EI conditions at ``zeta``, continued from zeta = 0."""
    x, z, h = _ei_undamped(v_tol), 0.0, min(0.05, zeta)
    while z < zeta:
        z_next = min(zeta, z + h)
        sol = root(_ei_conditions, x, args=(z_next, v_tol), method='hybr', tol=1e-15)
        if _ei_acceptable(sol.x, x, z_next, v_tol):
            x, z, h = sol.x, z_next, min(2.0 * h, 0.1)
        else:
            h *= 0.5
            if h < 1e-4:
                raise ParameterError(
                    f'ei: no three-impulse EI shaper with v_tol={v_tol!r} was found for '
                    f'zeta={zeta!r}: the solution of its defining conditions, continued '
                    f'from zeta=0, ends near zeta={z:.3f} (zeros of V at {x[5]:.3g} and '
                    f'{x[6]:.3g} times the design frequency there); use a smaller zeta '
                    f'or v_tol, or the zvd shaper')
    x.setflags(write=False)
    return x


def ei(f_hz, zeta=0.0, v_tol=0.05) -> Shaper:
    """Extra-insensitive shaper [2, 3] for ``f_hz`` [Hz], ``zeta`` in [0, 1).

    ``v_tol`` in (0, 1) is the residual vibration allowed at the design
    frequency (0.05: 5 %).  zeta = 0: the closed form; zeta > 0: the defining
    conditions solved numerically (module docstring), which exist only up to
    a zeta that depends on ``v_tol`` (ParameterError beyond).
    """
    f, z, v = _check_frequency(f_hz), _check_zeta(zeta), _check_v_tol(v_tol)
    x = _ei_undamped(v) if z == 0.0 else _ei_damped(z, v)
    omega = 2.0 * np.pi * f
    return Shaper('ei', x[:3] / x[:3].sum(), np.array([0.0, x[3], x[4]]) / omega)


SHAPERS = {'zv': zv, 'zvd': zvd, 'ei': ei}


def make_shaper(name, f_hz, zeta=0.0, **options) -> Shaper:
    """The shaper ``name`` (a key of SHAPERS) for ``f_hz`` [Hz] and ``zeta``.

    ``options`` go to the constructor (``v_tol`` for 'ei').
    """
    key = str(name).lower()
    if key not in SHAPERS:
        raise ParameterError(f'shaper must be one of {sorted(SHAPERS)}, got {name!r}')
    try:
        return SHAPERS[key](f_hz, zeta, **options)
    except TypeError as exc:        # an option the constructor does not take
        raise ParameterError(f'shaper {key!r}: {exc}') from None
