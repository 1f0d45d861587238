"""Idle CPU of each node: the four nodes started as in the pipeline, no stream, 10 s.

Each node runs as its own process with the params files of ``config/`` (so the
defaults a user gets with ``ros2 run ... --params-file``), LOCALHOST discovery and
a domain id of its own. After a start-up grace period the CPU time (user + system,
all threads, from /proc/PID/stat) each process uses over ``--seconds`` of wall
time is printed as a percentage of one core, with the scheduling policy its
threads ended up in.

    .venv/bin/python benchmarks/idle_cpu.py [--seconds 10] [--priority N]

``--priority N`` overrides ``thread_priority`` of plant and player (the opt-in
real-time case).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
NODES = ('plant_node', 'player_node', 'recorder_node', 'solver_node')
_POLICY = {0: 'OTHER', 1: 'FIFO', 2: 'RR', 3: 'BATCH', 5: 'IDLE'}


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of every thread of ``pid`` [s]."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def policies(pid: int) -> str:
    """How many threads of ``pid`` run in each scheduling policy, e.g. 'OTHER x12'."""
    counts = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            pol = os.sched_getscheduler(int(tid))
        except OSError:
            continue
        counts[_POLICY.get(pol, str(pol))] = counts.get(_POLICY.get(pol, str(pol)), 0) + 1
    return ', '.join(f'{k} x{v}' for k, v in sorted(counts.items()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=10.0)
    ap.add_argument('--grace', type=float, default=5.0, help='start-up time not counted [s]')
    ap.add_argument('--priority', type=int, default=None,
                    help='thread_priority of plant and player (default: the params files)')
    ap.add_argument('--executor', default=None, choices=('single_threaded', 'events'),
                    help='executor of plant and player (default: the params files)')
    ap.add_argument('--domain-id', type=int, default=93)
    args = ap.parse_args(argv)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(args.domain_id), PYTHONUNBUFFERED='1',
               PYTHONPATH=os.pathsep.join(p for p in (str(REPO), os.environ.get('PYTHONPATH'))
                                          if p))
    tmp = Path(tempfile.mkdtemp(prefix='stableinv_idle_'))
    procs = {}
    for name in NODES:
        argv_ = [sys.executable, '-m', f'stableinv_ros.nodes.{name}', '--ros-args',
                 '--params-file', str(REPO / 'config' / f'{name}.yaml')]
        if name == 'recorder_node':
            argv_ += ['-p', f'output:={tmp / "idle.mcap"}']
        if name == 'player_node':
            argv_ += ['-r', '/player_node/feedforward:=/solver_node/feedforward']
        if args.priority is not None and name in ('plant_node', 'player_node'):
            argv_ += ['-p', f'thread_priority:={args.priority}']
        if args.executor is not None and name in ('plant_node', 'player_node'):
            argv_ += ['-p', f'executor:={args.executor}']
        procs[name] = subprocess.Popen(argv_, env=env, stdout=open(tmp / f'{name}.log', 'wb'),
                                       stderr=subprocess.STDOUT)
    try:
        time.sleep(args.grace)
        for name, p in procs.items():
            if p.poll() is not None:
                print(f'{name} exited with {p.returncode}: '
                      f'{(tmp / f"{name}.log").read_text()[-800:]}')
                return 1
        c0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        w0 = time.monotonic()
        time.sleep(args.seconds)
        wall = time.monotonic() - w0
        c1 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        print(f'idle CPU over {wall:.1f} s after {args.grace:g} s of start-up '
              f'(% of one core; {os.cpu_count()} cores)')
        for n, p in procs.items():
            print(f'  {n:14s} {100 * (c1[n] - c0[n]) / wall:6.1f} %   threads: {policies(p.pid)}')
    finally:
        for p in procs.values():
            p.send_signal(2)
        for name, p in procs.items():
            try:
                code = p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                code = p.wait()
            if code != 0:
                print(f'  {name} exit code {code}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
