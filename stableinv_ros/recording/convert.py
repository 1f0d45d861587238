"""Result <-> trajectory_msgs/JointTrajectory: the one place where the two meet.

Layout of the feedforward message (``solver_node`` publishes it latched on
``~/feedforward``; ``player_node`` reads it back):

* ``joint_names`` = the actuated joints (``alpha`` for the two-link arm, ``gamma``
  for the ANCF arm's root cross-section), then one pseudo-joint per output named
  ``z_d`` (``z_d0``, ``z_d1``... when m > 1) that carries the desired output.
* one point per grid time (nodes and midpoints); ``time_from_start`` = t - T0, so
  the first point is the start of pre-actuation; ``header.stamp`` = 0 ("start when
  told", as joint_trajectory_controller reads it).
* actuated joints: ``positions`` = joint angle Gamma(t) [rad], ``velocities`` =
  dGamma/dt [rad/s], ``accelerations`` = d/dt of the velocities [rad/s^2];
  torque input (two-link): ``effort`` = u_ffw [N m]; velocity input (ANCF):
  u_ffw = ``velocities`` and ``effort`` is left empty.
  So: effort present <=> torque input, and u_ffw is effort; otherwise u_ffw is velocities.
* ``z_d`` pseudo-joints: positions z_d [rad], velocities and accelerations its
  derivatives (on the grid), effort 0.

No rclpy here: ``feedforward_to_msg`` imports ``trajectory_msgs`` lazily, and
``feedforward_from_msg`` only reads attributes, so it also takes the messages
``mcap_ros2`` decodes from a recording.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..results import Result

JOINT_NAMES = {'two_arm': ['alpha'], 'ancf': ['gamma']}
OUTPUT_NAME = 'z_d'


def joint_names_for(model_name: str, m: int = 1) -> list[str]:
    names = JOINT_NAMES.get(model_name)
    if names is None or len(names) != m:
        names = [f'joint{i + 1}' for i in range(m)]
    return list(names)


def output_names(m: int) -> list[str]:
    return [OUTPUT_NAME] if m == 1 else [f'{OUTPUT_NAME}{i}' for i in range(m)]


def _derivative(t, y):
    if len(t) < 2:
        return np.zeros_like(y)
    return np.gradient(y, t, axis=0, edge_order=1)


@dataclass
class Feedforward:
    """The feedforward as the player needs it: u_ffw and z_d on a grid from T0 (t[0] = 0)."""

    t: np.ndarray               # (K,) time from T0 [s]
    u: np.ndarray               # (K, m) u_ffw
    z_d: np.ndarray             # (K, m) desired output [rad]
    input_kind: str             # 'torque' | 'velocity'
    joint_names: list
    positions: np.ndarray | None = None   # (K, m) joint angle, when known
    velocities: np.ndarray | None = None  # (K, m)
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        self.u = np.asarray(self.u, dtype=float).reshape(len(self.t), -1)
        self.z_d = np.asarray(self.z_d, dtype=float).reshape(len(self.t), -1)
        if len(self.t) < 2:
            raise ParameterError('a feedforward needs at least two samples')
        if np.any(np.diff(self.t) <= 0):
            raise ParameterError('feedforward times must increase strictly')
        for name in ('t', 'u', 'z_d'):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ParameterError(f'feedforward {name} holds non-finite values')
        if self.input_kind not in ('torque', 'velocity'):
            raise ParameterError(f'unknown input kind {self.input_kind!r}')
        for name in ('positions', 'velocities'):
            a = getattr(self, name)
            if a is None:
                continue
            a = np.asarray(a, dtype=float)
            if a.size != self.u.size:
                raise ParameterError(f'feedforward {name} must have one value per joint and '
                                     f'sample, {self.u.shape}, got shape {a.shape}')
            if not np.all(np.isfinite(a)):
                raise ParameterError(f'feedforward {name} holds non-finite values')
            setattr(self, name, a.reshape(self.u.shape))

    @property
    def m(self) -> int:
        return self.u.shape[1]

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def u_dot(self) -> np.ndarray:
        return _derivative(self.t, self.u)


def _joint_angle(result: Result, model):
    """Gamma(q) and dGamma/dt of the actuated joint(s): from the Result's extras
    (the solver stores them), else from the model, else (None, None)."""
    if 'joint_angle' in result.extras and 'joint_rate' in result.extras:
        return (np.asarray(result.extras['joint_angle']).reshape(len(result.t), -1),
                np.asarray(result.extras['joint_rate']).reshape(len(result.t), -1))
    if model is None:
        return None, None
    return model.joint_motion(result.q, result.v)


def feedforward_from_result(result: Result, model=None) -> Feedforward:
    """Feedforward of a solver Result; the model (or ``meta['input_kind']``) tells the input kind."""
    kind = getattr(model, 'input_kind', None) or result.meta.get('input_kind') or \
        (result.meta.get('model_info') or {}).get('input_kind') or 'torque'
    name = getattr(model, 'name', None) or result.meta.get('model', '')
    if isinstance(name, dict):
        name = name.get('name', '')
    pos, vel = _joint_angle(result, model)
    if kind == 'velocity' and vel is None:
        vel = result.u
    t = result.t - result.t[0]
    return Feedforward(t=t, u=result.u, z_d=result.z_d, input_kind=kind,
                       joint_names=joint_names_for(str(name), result.u.shape[1]),
                       positions=pos, velocities=vel,
                       meta={'t0_abs': float(result.t[0]), 'model': str(name)})


def _duration(msg_cls, seconds: float):
    ns = int(round(seconds * 1e9))
    return msg_cls(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def feedforward_to_msg(ff: Feedforward, stamp=None):
    """A trajectory_msgs/JointTrajectory in the layout of the module docstring."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    m = ff.m
    zd_dot = _derivative(ff.t, ff.z_d)
    zd_ddot = _derivative(ff.t, zd_dot)
    pos = ff.positions if ff.positions is not None else np.zeros_like(ff.u)
    if ff.input_kind == 'velocity':
        vel = ff.u
    else:
        vel = ff.velocities if ff.velocities is not None else np.zeros_like(ff.u)
    acc = _derivative(ff.t, vel)
    msg = JointTrajectory()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.joint_names = list(ff.joint_names) + output_names(m)
    points = []
    for k in range(len(ff.t)):
        p = JointTrajectoryPoint()
        p.positions = [*map(float, pos[k]), *map(float, ff.z_d[k])]
        p.velocities = [*map(float, vel[k]), *map(float, zd_dot[k])]
        p.accelerations = [*map(float, acc[k]), *map(float, zd_ddot[k])]
        if ff.input_kind == 'torque':
            p.effort = [*map(float, ff.u[k]), *([0.0] * m)]
        p.time_from_start = _duration(Duration, float(ff.t[k]))
        points.append(p)
    msg.points = points
    return msg


def result_to_trajectory(result: Result, model=None, stamp=None):
    return feedforward_to_msg(feedforward_from_result(result, model), stamp=stamp)


def feedforward_from_msg(msg) -> Feedforward:
    """Read a feedforward JointTrajectory (rclpy or mcap_ros2-decoded); clear error if malformed."""
    names = list(msg.joint_names)
    out_idx = [i for i, n in enumerate(names) if n.startswith(OUTPUT_NAME)]
    j_idx = [i for i, n in enumerate(names) if not n.startswith(OUTPUT_NAME)]
    if not out_idx or len(out_idx) != len(j_idx):
        raise ParameterError(f'trajectory joint_names {names} do not follow the feedforward '
                             f'layout (actuated joints, then {OUTPUT_NAME!r} pseudo-joints)')
    pts = list(msg.points)
    if len(pts) < 2:
        raise ParameterError(f'trajectory has {len(pts)} points; a feedforward needs >= 2')
    n = len(names)
    torque = len(pts[0].effort) > 0
    t, u, zd, pos, vel = [], [], [], [], []
    for k, p in enumerate(pts):
        if len(p.positions) != n or len(p.velocities) != n or \
                (torque and len(p.effort) != n):
            raise ParameterError(f'trajectory point {k} does not have one value per joint')
        t.append(p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec)
        pv, vv = np.asarray(p.positions, float), np.asarray(p.velocities, float)
        u.append(np.asarray(p.effort, float)[j_idx] if torque else vv[j_idx])
        zd.append(pv[out_idx])
        pos.append(pv[j_idx])
        vel.append(vv[j_idx])
    return Feedforward(t=np.array(t), u=np.array(u), z_d=np.array(zd),
                       input_kind='torque' if torque else 'velocity',
                       joint_names=[names[i] for i in j_idx],
                       positions=np.array(pos), velocities=np.array(vel))


def trajectory_to_result(msg) -> Result:
    """A Result of the joint-space view of a feedforward message.

    q and v are the actuated joint angle and rate (not the model's full
    coordinates, which the message does not carry), z is z_d.
    """
    ff = feedforward_from_msg(msg)
    return Result(t=ff.t, u=ff.u, q=ff.positions, v=ff.velocities, z=ff.z_d, z_d=ff.z_d,
                  meta={'source': 'trajectory_msgs/JointTrajectory', 'input_kind': ff.input_kind,
                        'joint_names': ff.joint_names,
                        'note': 'q, v: actuated joint; z: the desired output'})


def feedforward_from_npz(path) -> Feedforward:
    return feedforward_from_result(Result.load_npz(path))
