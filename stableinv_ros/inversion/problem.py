"""The stable-inversion request: ``Problem``, and the mapping from ``params.py`` values.

``problem_from_params`` turns the parameter names of the CLI and the nodes into a
Problem: the arm through ``models.factory.make_model``, the desired output through
``trajectory_from_params``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import params as P
from ..errors import ParameterError
from ..models.base import MultibodyModel
from ..trajectories import Trajectory


@dataclass
class Problem:
    """A stable-inversion request. Times in s, angles in rad."""

    model: MultibodyModel
    z_d: Trajectory
    pre: float = -1.0           # t0 - T0 [s]; -1: automatic
    post: float = -1.0          # Tf - tf [s]; -1: automatic
    step: float = 0.01          # Simpson step h [s]
    bc: str = 'approx'          # 'approx' (eqs. 25-26) or 'original' (eqs. 21-22)
    level: str | None = None    # servo-constraint level; None: the model's default
    select_start: list | None = None   # approx: indices into [q, v] pinned at T0
    select_end: list | None = None     # approx: indices into [q, v] pinned at Tf
    tol: float = 1e-10
    max_iter: int = 30
    initial_guess: np.ndarray | None = None   # (2K+1, nx); overrides ``guess``
    guess: str = 'auto'         # 'auto' | 'rigid' | 'paper' | 'coarse' (README "Initial guess")
    progress: Callable | None = None          # progress(stage: str, fraction: float)
    estimate_condition: bool = False          # 1-norm condition estimate into meta
    u_max: float = 0.0          # actuator limit on |u_ffw|; 0: none
    meta: dict = field(default_factory=dict)

    def servo_level(self) -> str:
        """The servo-constraint level in use: ``level``, else the model's default."""
        return self.level or self.defaults()['level']

    def defaults(self) -> dict:
        d = getattr(self.model, 'inversion_defaults', lambda: {})()
        return {'level': d.get('level', 'position'),
                'select_start': d.get('select_start'), 'select_end': d.get('select_end')}


def trajectory_from_params(v: dict, samples=None):
    """The desired output named by ``v['trajectory']`` (``params.py`` names).

    'rest_to_rest': z_start_deg -> z_end_deg in duration; 'waypoints': waypoints_deg,
    segment_durations, dwell_times (one dwell value applies to every interior
    waypoint); 'samples': ``samples``, a trajectory built by the caller (from a
    file on the CLI, from ~/desired_output on the solver node).
    """
    from .. import trajectories as tr

    if not isinstance(v, dict):
        raise ParameterError(f'the parameter values must be a dict, got {type(v).__name__}')
    v = {**P.defaults(), **P.validate(v)}     # names missing take their defaults
    kind = v['trajectory']
    if kind == 'samples':
        if samples is None:
            raise ParameterError("trajectory 'samples' needs the samples: --trajectory-file "
                                 'on the CLI, a JointTrajectory on ~/desired_output on the '
                                 'solver node')
        if not isinstance(samples, tr.TRAJECTORIES):
            raise ParameterError(f'samples must be a trajectory (e.g. SampledTrajectory), '
                                 f'got {type(samples).__name__}')
        return samples
    if kind == 'waypoints':
        pts, seg = list(v['waypoints_deg']), list(v['segment_durations'])
        dwell = list(v['dwell_times'])
        if len(seg) != len(pts) - 1:
            raise ParameterError(f'segment_durations must have one value per segment '
                                 f'({len(pts) - 1} for {len(pts)} waypoints), got {len(seg)}')
        if len(dwell) == 1:
            dwell = dwell * max(len(pts) - 2, 0)
        return tr.Waypoints.from_degrees(pts, seg, dwell)
    return tr.RestToRest.from_degrees(v['z_start_deg'], v['z_end_deg'], v['duration'])


def problem_from_params(values: dict, progress=None, samples=None) -> Problem:
    """Problem from the ``params.py`` names (model and its physical parameters, the
    trajectory, bc, pre, post, step, ...); ``samples`` for trajectory 'samples'."""
    from ..models.factory import make_model

    if not isinstance(values, dict):
        raise ParameterError(f'the parameter values must be a dict, got '
                             f'{type(values).__name__}')
    v = P.defaults()
    v.update(P.validate(values))
    model = make_model(v)
    z_d = trajectory_from_params(v, samples)
    return Problem(model=model, z_d=z_d, pre=v['pre'], post=v['post'], step=v['step'],
                   bc=v['bc'], tol=v['tol'], max_iter=v['max_iter'], progress=progress,
                   estimate_condition=True, u_max=v['u_max'],
                   meta={'params': v})
