"""The ROS half of replay: publish a Recording's raw CDR with its timing and QoS.

The recorded QoS is offered again (as ``ros2 bag play`` does), except that a
KEEP_LAST writer keeps at least STREAM_DEPTH samples: with the depth 10 that most
publishers offer, a reliable subscriber that lags by 10 samples loses them (README
"Reliability"). Before the node ends, every publisher waits (bounded) until its
reliable subscribers have acknowledged everything.
"""
from __future__ import annotations

import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from ..errors import ParameterError, StableInvError
from ..nodes._qos import STREAM_DEPTH
from .reader import Recording
from .ros import message_class, qos_from_dict


ACK_TIMEOUT = 5.0   # [s] longest wait per publisher for its subscribers' acknowledgements


def replay(rec: Recording, rate=1.0, topics=None, loop=False, wait=0.5, context=None) -> int:
    """Publish every message of ``rec`` (or of ``topics``); returns the number published.
    A topic that the recording does not hold is refused (ParameterError naming those it
    holds) before anything is published."""
    missing = sorted(set(topics or ()) - set(rec.topics))
    if missing:
        raise ParameterError(f"--topics {' '.join(missing)}: not in the recording; it holds "
                             f"{' '.join(sorted(rec.topics))}")
    own = context is None
    ctx = context or rclpy.context.Context()
    if own:
        rclpy.init(context=ctx)
    node = None
    count = 0
    try:
        node = rclpy.create_node('stableinv_replay', context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        pubs = {}
        for name, info in rec.topics.items():
            if topics and name not in topics:
                continue
            try:
                cls = message_class(info.type)
            except (ImportError, AttributeError, ValueError) as exc:
                raise StableInvError(f'cannot replay {name}: type {info.type} '
                                     f'is not installed ({exc})') from None
            qos = qos_from_dict(info.offered_qos_profiles[0] if info.offered_qos_profiles
                                else {})
            qos.depth = max(qos.depth, STREAM_DEPTH)
            pubs[name] = node.create_publisher(cls, name, qos)
        end = time.monotonic() + wait
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        rows = [r for r in rec.raw if r[0] in pubs]
        while True:
            if not rows:
                break
            t_first = rows[0][1]
            wall0 = time.monotonic()
            for topic, log_ns, _pub, data in rows:
                due = wall0 + (log_ns - t_first) * 1e-9 / rate
                while True:
                    left = due - time.monotonic()
                    if left <= 0:
                        break
                    ex.spin_once(timeout_sec=min(left, 0.01)) if left > 0.002 else time.sleep(left)
                pubs[topic].publish(data)  # raw CDR bytes: published as recorded
                count += 1
            if not loop:
                break
        for pub in pubs.values():   # reliable samples acknowledged before the node ends
            pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if own:
            ctx.try_shutdown()
    return count
