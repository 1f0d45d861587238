"""Evaluate a feedforward the way the paper does (Sec. 4.2, Figs. 9-10).

A solver result u_ffw (computed on a coarse model) is applied to a finer model in a
forward simulation from T0 to tf + ``t_after`` (after Tf as ``simulate``: u = 0 for
the velocity input, the last sample held for a torque input); so is the rigid
reference u_rigid = z_d'. The figures are the maximum tracking error and the
residual oscillation after tf, both in degrees.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..models.rigid_beam import RigidBeamInverse
from ..params import finite_number
from ..results import Result
from ..trajectories import Trajectory, from_description


@dataclass
class Tracking:
    """Tracking figures of one simulation [deg]."""

    max_abs_error_deg: float
    rms_error_deg: float
    residual_oscillation_deg: float

    @classmethod
    def of(cls, sim: Result, tf: float) -> 'Tracking':
        e = np.degrees(sim.tracking_error[:, 0])
        after = sim.t >= tf
        if not after.any():     # a residual over no samples is no figure (it read 0.0)
            raise ValueError(f'the simulation ends at {sim.t[-1]:g} s, before tf = {tf:g} s: '
                             'no residual oscillation to measure')
        return cls(float(np.abs(e).max()), float(np.sqrt(np.mean(e ** 2))),
                   float(np.abs(e[after]).max()))

    def as_dict(self) -> dict:
        return dict(self.__dict__)


#: simulated time after the motion or command [s] (``t_after``): some, so that the
#: residual is measured (``simulate_feedforward``, ``simulate_rigid``, the robustness study)
T_AFTER_RANGE = (0.1, 60.0)


def trajectory_of(result: Result) -> Trajectory:
    """The desired output a solver result was computed for (from its meta)."""
    if 'trajectory' not in result.meta:
        raise ParameterError("the result's meta has no 'trajectory': not a solver result")
    return from_description(result.meta['trajectory'])


def check_t_after(t_after, after: str = 'tf') -> float:
    """``t_after`` [s] in T_AFTER_RANGE, else ParameterError (``after``: after what)."""
    t_after = finite_number('t_after', t_after, 's')
    if not T_AFTER_RANGE[0] <= t_after <= T_AFTER_RANGE[1]:
        raise ParameterError(f't_after must be in [{T_AFTER_RANGE[0]:g}, {T_AFTER_RANGE[1]:g}] '
                             f's (simulated time after {after}), got {t_after!r}')
    return t_after


def _check_plant(result: Result, plant):
    """ParameterError where the result's input does not drive ``plant`` (its kind, or
    the number of inputs)."""
    kind = (result.meta.get('model') or {}).get('input_kind')
    if kind is not None and kind != plant.input_kind:
        raise ParameterError(f"the result's u is a {kind} input, the plant {plant.name} takes "
                             f'a {plant.input_kind} input')
    if result.u.shape[1] != plant.m:
        raise ParameterError(f"the result has {result.u.shape[1]} inputs, the plant "
                             f'{plant.name} has {plant.m}')


def simulate_feedforward(result: Result, plant, t_after=2.0, interpolation='simpson',
                         step=None, nodes_only=False):
    """Apply the solver's u_ffw to ``plant`` from T0 to tf + t_after; (Result, Tracking).

    ``nodes_only``: use only the node samples (every h, e.g. 100 Hz), as a controller
    sampling the solver's grid would; else nodes and midpoints (every h/2).
    """
    from ..simulation import simulate

    t_after = check_t_after(t_after)
    _check_plant(result, plant)
    z_d = trajectory_of(result)
    t_u, u = (result.t[0::2], result.u[0::2]) if nodes_only else (result.t, result.u)
    sim = simulate(plant, t_u, u, z_d.tf + t_after, interpolation=interpolation,
                   step=step, z_d=z_d)
    return sim, Tracking.of(sim, z_d.tf)


def simulate_rigid(z_d: Trajectory, plant, t_start=None, t_after=2.0, step=None):
    """Apply u_rigid = z_d' to ``plant``; (Result, Tracking)."""
    from ..simulation import simulate

    t_after = check_t_after(t_after)
    if plant.input_kind != 'velocity':
        raise ParameterError(f"u_rigid = z_d' is a joint velocity, the plant {plant.name} "
                             f'takes a {plant.input_kind} input')
    t_u, u = RigidBeamInverse(z_d).samples(step=1e-3)
    t0 = z_d.t0 if t_start is None else finite_number('t_start', t_start, 's')
    if t0 > z_d.t0:
        raise ParameterError(f't_start must be a time <= t0 = {z_d.t0:g} s (the rest before '
                             f'the motion), got {t_start!r}')
    if t0 < t_u[0]:   # start at rest before t0 like the feedforward run
        t_u = np.concatenate([[t0], t_u])
        u = np.concatenate([np.zeros((1, u.shape[1])), u])
    sim = simulate(plant, t_u, u, z_d.tf + t_after, interpolation='linear', step=step, z_d=z_d)
    return sim, Tracking.of(sim, z_d.tf)
