"""The rigid reference: inversion of the equivalent rigid beam (paper Sec. 4.2, Fig. 9).

For a rigid beam pinned at the joint, the tip angle equals the joint angle,
z = gamma, so with the velocity-controlled actuator of paper eq. 37 (u = gamma')
the exact inverse is

    u_rigid(t) = z_d'(t).

Applied to the flexible arm it ignores the flexibility: the paper's comparison case,
which leaves a residual oscillation after tf (about 5.4 deg amplitude and 6.5 deg
maximum tracking error for the 7th-order 0 -> 30 deg in 1 s trajectory, N = 10;
numerics.md Sec. 4 -- the paper quotes "about 8 deg").

Any desired output of ``trajectories`` will do (``RestToRest``, ``Waypoints``,
``SampledTrajectory``): each is C^3 with a bounded 4th derivative and at rest outside
[t0, tf], so u_rigid is C^2 with a bounded 3rd derivative (what the O(step^3) error
of ``samples`` needs) and zero outside [t0, tf].
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..params import finite_number
from ..trajectories import TRAJECTORIES, Trajectory

#: samples of one rigid-input table at most (as ``shaping.MAX_SAMPLES``)
MAX_SAMPLES = 10_000_000


class RigidBeamInverse:
    """u_rigid(t) = z_d'(t) for a desired output of ``trajectories``; zero outside [t0, tf]."""

    def __init__(self, trajectory: Trajectory):
        if not isinstance(trajectory, TRAJECTORIES):
            names = ', '.join(c.__name__ for c in TRAJECTORIES)
            raise ParameterError(f'trajectory must be a desired output ({names}), '
                                 f'got {type(trajectory).__name__}')
        self.trajectory = trajectory

    def __call__(self, t):
        """u_rigid at times t (K,) -> (K, m) [rad/s]."""
        return self.trajectory(t, order=1)

    def samples(self, t_start=None, t_end=None, step=1e-3):
        """(t (K,), u (K, m)) on a uniform grid with an odd number of points, so that
        the 'simpson' interpolation of the simulator applies (error O(step^3))."""
        tr = self.trajectory
        t_start = tr.t0 if t_start is None else finite_number('t_start', t_start, 's')
        t_end = tr.tf if t_end is None else finite_number('t_end', t_end, 's')
        if not finite_number('step', step, 's') > 0:
            raise ParameterError(f'step must be > 0 s, got {step!r}')
        if not t_end > t_start:
            raise ParameterError(f't_end must be > t_start, got [{t_start}, {t_end}]')
        k = (t_end - t_start) / step
        if k > MAX_SAMPLES:      # t_start = -1e9 s asked numpy for 7 TiB
            raise ParameterError(f'[{t_start:g}, {t_end:g}] s at a step of {step:g} s is '
                                 f'{k:.3g} samples, more than {MAX_SAMPLES:.0e}')
        k = int(np.ceil(k))
        k += k % 2                                   # even number of intervals
        t = np.linspace(t_start, t_end, k + 1)
        return t, self(t)


def rigid_input(trajectory: Trajectory, step=1e-3):
    """Samples (t, u) of u_rigid over [t0, tf] of ``trajectory``."""
    return RigidBeamInverse(trajectory).samples(step=step)
