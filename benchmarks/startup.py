"""Start-up: `stableinv --help`, and each node's time from exec to its first service answer.

For each node a fresh process is started with its params file (LOCALHOST discovery, a
domain id of its own) and a client in this process calls the node's
``~/get_parameters`` until it answers; the time from the process start to that answer
is printed (best and median of --repeat). Also whether matplotlib was imported by the
CLI without --plot.

    .venv/bin/python benchmarks/startup.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
NODES = ('solver_node', 'plant_node', 'player_node', 'recorder_node')


def cli_help(repeat: int) -> list[float]:
    exe = Path(sys.executable).parent / 'stableinv'
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([str(exe), '--help'], capture_output=True, check=True, timeout=60)
        times.append(time.perf_counter() - t0)
    return times


def matplotlib_imported() -> bool:
    code = ('import sys; from stableinv_ros.cli import build_parser; build_parser(); '
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, cwd=REPO)
    return out.stdout.strip() == 'True'


def first_answer(node_name: str, env: dict, tmp: Path) -> float:
    import rclpy
    from rcl_interfaces.srv import GetParameters
    argv = [sys.executable, '-m', f'stableinv_ros.nodes.{node_name}', '--ros-args',
            '--params-file', str(REPO / 'config' / f'{node_name}.yaml')]
    if node_name == 'recorder_node':
        argv += ['-p', f'output:={tmp / "startup.mcap"}']
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    from rclpy.executors import SingleThreadedExecutor
    probe = rclpy.create_node('startup_probe', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(probe)
    cli = probe.create_client(GetParameters, f'/{node_name}/get_parameters')
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        while time.perf_counter() - t0 < 60:
            if cli.wait_for_service(timeout_sec=0.01):
                fut = cli.call_async(GetParameters.Request(names=['use_sim_time']))
                ex.spin_until_future_complete(fut, timeout_sec=5.0)
                if fut.done():
                    return time.perf_counter() - t0
        return float('nan')
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        ex.shutdown()
        probe.destroy_node()
        ctx.try_shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--repeat', type=int, default=3)
    args = ap.parse_args(argv)
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                      ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '96'))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get('PYTHONPATH')) if p))
    t = cli_help(args.repeat)
    print(f'stableinv --help: best {min(t):.2f} s, median {np.median(t):.2f} s; '
          f'matplotlib imported without --plot: {matplotlib_imported()}')
    tmp = Path(os.environ.get('TMPDIR', '/tmp'))
    for name in NODES:
        t = [first_answer(name, env, tmp) for _ in range(args.repeat)]
        print(f'{name:14s} exec -> first service answer: best {np.nanmin(t):.2f} s, '
              f'median {np.nanmedian(t):.2f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
