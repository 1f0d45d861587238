"""The nodes' console entry points (``ros2 run stableinv_ros <node>``; setup.py).

A SIGINT or SIGTERM that comes while a node's modules are still being imported (numpy,
scipy, rclpy: a second or more on a busy machine) ends the process with exit code 0
and no traceback, as one at any later moment does (``_main.run_node``). Before, Ctrl-C
there printed a KeyboardInterrupt traceback and the process died of the signal (exit
code -2; seen in a fresh-clone run of the colcon test here, a plant stopped 0.5 s
after the solver answered).
"""
from __future__ import annotations

import importlib
import signal

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: the nodes, by module name (``stableinv_ros.nodes.<name>``)
NODES = ('solver_node', 'plant_node', 'player_node', 'recorder_node')


class _Stopped(BaseException):
    """A stop signal that came before the node installed its own handlers."""


def _raise_stopped(signum, frame):
    raise _Stopped(signum)


def run(module: str) -> int:
    """Import ``stableinv_ros.nodes.<module>`` (one of NODES) and run its ``main()``; 0 if
    stopped before the node's own signal handlers are in place (run_node installs them
    after rclpy.init)."""
    for sig in _SIGNALS:
        signal.signal(sig, _raise_stopped)
    try:
        return importlib.import_module(f'stableinv_ros.nodes.{module}').main()
    except _Stopped:
        return 0


def solver_node() -> int:
    return run('solver_node')


def plant_node() -> int:
    return run('plant_node')


def player_node() -> int:
    return run('player_node')


def recorder_node() -> int:
    return run('recorder_node')
