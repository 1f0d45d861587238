"""rclpy round trip between two processes, per executor: the floor of the 1 kHz lockstep.

The pinger publishes a Clock, the echo process answers each with a Float64MultiArray
from its callback (as the player answers a plant tick). Both spin in a ``spin_once``
loop (as ``nodes/_main.run_node`` does), and the echo process has a second Python
thread waiting on an event, as plant and player do. The pinger's loop thread waits
for the answer on a threading.Event set by its executor thread (the plant's hand-off:
``--handoff``, the default) or spins the executor itself (``--no-handoff``).
Prints the round trip (mean, p50, p95 over 3000 pings) for each pair of executors.

    .venv/bin/python benchmarks/ping_pong.py [--pings 3000] [--no-handoff]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time

import numpy as np

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '95')

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
EXECUTORS = {'single_threaded': SingleThreadedExecutor, 'events': EventsExecutor}


def echo(kind: str) -> None:
    """The answering process: one answer per tick, from the callback."""
    rclpy.init()
    node = rclpy.create_node('ping_pong_echo')
    pub = node.create_publisher(Float64MultiArray, 'pong', QOS)
    node.create_subscription(Clock, 'ping', lambda _: pub.publish(Float64MultiArray(data=[1.0])),
                             QOS)
    idle = threading.Event()
    threading.Thread(target=idle.wait, daemon=True).start()   # a second Python thread
    ex = EXECUTORS[kind](context=node.context)
    ex.add_node(node)
    try:
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def ping(kind: str, echo_kind: str, pings: int, handoff: bool) -> np.ndarray:
    """Round trips [ms] against an echo process spinning ``echo_kind``."""
    proc = subprocess.Popen([sys.executable, __file__, '--echo', echo_kind],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('ping_pong_pinger', context=ctx)
    got = threading.Event()
    node.create_subscription(Float64MultiArray, 'pong', lambda _: got.set(), QOS)
    pub = node.create_publisher(Clock, 'ping', QOS)
    ex = EXECUTORS[kind](context=ctx)
    ex.add_node(node)
    stop = threading.Event()

    def spinner():
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.05)

    rt = []
    try:
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() == 0 or node.count_publishers('pong') == 0:
            if time.monotonic() > deadline:
                raise RuntimeError('the echo process did not match within 20 s')
            ex.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        thread = threading.Thread(target=spinner, daemon=True) if handoff else None
        if thread is not None:
            thread.start()
        for _ in range(pings + 100):
            got.clear()
            t = time.perf_counter()
            pub.publish(Clock())
            if handoff:
                if not got.wait(1.0):
                    continue
            else:
                while not got.is_set():
                    ex.spin_once(timeout_sec=1.0)
            rt.append(time.perf_counter() - t)
        stop.set()
        if thread is not None:
            thread.join()
    finally:
        proc.send_signal(2)
        proc.wait(timeout=10)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return 1e3 * np.array(rt[100:])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--pings', type=int, default=3000)
    ap.add_argument('--no-handoff', dest='handoff', action='store_false')
    ap.add_argument('--echo', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.echo:
        echo(args.echo)
        return 0
    print(f'round trip [ms], {args.pings} pings, hand-off to a loop thread: {args.handoff}')
    print(f'{"pinger":>16} {"echo":>16} | {"mean":>6} {"p50":>6} {"p95":>6}')
    for kind in EXECUTORS:
        for echo_kind in EXECUTORS:
            rt = ping(kind, echo_kind, args.pings, args.handoff)
            print(f'{kind:>16} {echo_kind:>16} | {rt.mean():6.3f} {np.median(rt):6.3f} '
                  f'{np.percentile(rt, 95):6.3f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
