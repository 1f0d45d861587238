"""Desired outputs z_d(t) with their time derivatives.

The paper asks for a "smooth transition" from z(t0) to z(tf); we take (an
assumption, see README) the 7th-order rest-to-rest polynomial

    z_d = z0 + (zf - z0) * (35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7),
    tau = (t - t0) / (tf - t0) clipped to [0, 1],

whose velocity, acceleration and jerk vanish at both ends.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError

# Coefficients of p(tau) = sum c_k tau^k, k = 0..7.
_POLY7 = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])


def _check_finite(name, value):
    if not np.all(np.isfinite(value)):
        raise ParameterError(f'{name} must be finite, got {value!r}')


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
        z0 = np.atleast_1d(np.asarray(self.z0, dtype=float))
        zf = np.atleast_1d(np.asarray(self.zf, dtype=float))
        object.__setattr__(self, 'z0', z0)
        object.__setattr__(self, 'zf', zf)
        _check_finite('z_start', z0)
        _check_finite('z_end', zf)
        _check_finite('t0', self.t0)
        _check_finite('duration', self.tf)
        if z0.shape != zf.shape:
            raise ParameterError('z_start and z_end must have the same length')
        if not self.tf - self.t0 > 0.0:
            raise ParameterError(f'duration must be > 0 s, got {self.tf - self.t0!r} s')

    @classmethod
    def from_degrees(cls, z_start_deg=0.0, z_end_deg=30.0, duration=1.0, t0=0.0):
        """User-facing constructor: angles in degrees, times in seconds."""
        _check_finite('z_start_deg', z_start_deg)
        _check_finite('z_end_deg', z_end_deg)
        _check_finite('duration', duration)
        if not duration > 0.0:
            raise ParameterError(f'duration must be > 0 s, got {duration!r} s')
        return cls(np.radians(np.atleast_1d(z_start_deg)), np.radians(np.atleast_1d(z_end_deg)),
                   float(t0), float(t0) + float(duration))

    @property
    def m(self) -> int:
        return self.z0.shape[0]

    @property
    def duration(self) -> float:
        return self.tf - self.t0

    def __call__(self, t, order: int = 0) -> np.ndarray:
        """The ``order``-th time derivative of z_d at times t (K,) -> (K, m)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        T = self.tf - self.t0
        tau = np.clip((t - self.t0) / T, 0.0, 1.0)
        inside = (t > self.t0) & (t < self.tf)
        c = _POLY7.copy()
        for _ in range(order):
            c = c[1:] * np.arange(1, c.size)
        p = np.polynomial.polynomial.polyval(tau, c) if c.size else np.zeros_like(tau)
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

