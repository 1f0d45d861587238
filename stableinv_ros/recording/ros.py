"""The ROS half of recording: message classes by name, QoS <-> rosbag2's YAML vocabulary."""
from __future__ import annotations

import importlib

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

from .bag import qos_profile_dict

_INF_NS = 9223372036854775807


def message_class(type_name: str):
    """'pkg/msg/Type' -> the generated Python class."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _policy_name(p) -> str:
    return p.name.lower() if hasattr(p, 'name') else str(p).lower()


def _duration_dict(d) -> dict:
    ns = d.nanoseconds if hasattr(d, 'nanoseconds') else int(d)
    if ns <= 0 or ns >= _INF_NS:
        return {'sec': 9223372036, 'nsec': 854775807}
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_to_dict(qos: QoSProfile) -> dict:
    return qos_profile_dict(
        history=_policy_name(qos.history), depth=qos.depth,
        reliability=_policy_name(qos.reliability), durability=_policy_name(qos.durability),
        liveliness=_policy_name(qos.liveliness), deadline=_duration_dict(qos.deadline),
        lifespan=_duration_dict(qos.lifespan),
        liveliness_lease_duration=_duration_dict(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def _duration(d: dict):
    ns = int(d.get('sec', 0)) * 1_000_000_000 + int(d.get('nsec', 0))
    return None if ns >= _INF_NS - 1 or ns <= 0 else Duration(nanoseconds=ns)


def qos_from_dict(d: dict) -> QoSProfile:
    """A publisher QoS from one recorded profile (as ``ros2 bag play`` re-offers it)."""
    def enum(cls, value, default):
        if isinstance(value, int):
            return cls(value)
        try:
            return cls[str(value).upper()]
        except KeyError:
            return default
    history = enum(HistoryPolicy, d.get('history', 'keep_last'), HistoryPolicy.KEEP_LAST)
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL):
        history = HistoryPolicy.KEEP_LAST
    kw = dict(history=history, depth=max(1, int(d.get('depth', 10) or 10)),
              reliability=enum(ReliabilityPolicy, d.get('reliability'), ReliabilityPolicy.RELIABLE),
              durability=enum(DurabilityPolicy, d.get('durability'), DurabilityPolicy.VOLATILE),
              liveliness=enum(LivelinessPolicy, d.get('liveliness'), LivelinessPolicy.AUTOMATIC))
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        dur = _duration(d.get(key) or {})
        if dur is not None:
            kw[key] = dur
    for key in ('reliability', 'durability', 'liveliness'):
        if kw[key].name in ('SYSTEM_DEFAULT', 'UNKNOWN', 'BEST_AVAILABLE'):
            kw.pop(key)
    return QoSProfile(**kw)


def subscription_qos(publisher_qos: list[QoSProfile], depth: int = 0) -> QoSProfile:
    """Like rosbag2: reliable / transient-local only when every publisher offers it.

    ``depth`` 0 (default): KEEP_ALL, a queue that does not drop what the executor has
    not taken yet (Fast DDS holds up to 5000 samples per reader before the reliable
    protocol stops acknowledging); > 0: KEEP_LAST(depth), which drops the oldest.
    """
    reliable = bool(publisher_qos) and all(
        q.reliability == ReliabilityPolicy.RELIABLE for q in publisher_qos)
    latched = bool(publisher_qos) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in publisher_qos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if depth <= 0 else HistoryPolicy.KEEP_LAST,
        depth=max(1, depth),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
