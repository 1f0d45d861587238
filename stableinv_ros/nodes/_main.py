"""The one ``main()`` every node shares, after ros2/demos.

SIGINT and SIGTERM only set a flag that the spin loop checks every SPIN_PERIOD s:
rclpy's own handlers wake the executors that exist when the signal comes, so a
signal that arrived while the node was still being built (the solver's start-up
takes a second) was lost, and the node spun on until SIGKILL (measured: a
solver_node still running 20 s after SIGTERM). Here a signal at any moment after
``rclpy.init`` ends the node with exit code 0. A parameter or model error at
start-up ends with its message and exit code 2, and so do ROS arguments rcl refuses (a
params file missing or malformed); ``finally`` shuts the executor down, destroys the
node and shuts rclpy down.
"""
from __future__ import annotations

import signal
import sys
import threading

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from ..errors import StableInvError
from ..params import Param
from ._params import RCLError, rcl_reason


#: the executors a streaming node can spin (its ``executor`` parameter)
EXECUTORS = {'single_threaded': SingleThreadedExecutor, 'events': EventsExecutor}
SPIN_PERIOD = 0.1   # [s] longest time between two looks at the stop flag

EXECUTOR_HELP = ("rclpy executor: 'single_threaded' or 'events' (rclpy.experimental."
                 "EventsExecutor, spun with spin_once: README \"Executors\")")


def executor_param(group: str) -> Param:
    """The ``executor`` parameter of a streaming node (read-only: chosen before spinning)."""
    return Param('executor', str, 'events', choices=tuple(EXECUTORS), help=EXECUTOR_HELP,
                 group=group)


def chosen_executor(node):
    """The executor the node's ``executor`` parameter names, on the node's context."""
    return EXECUTORS[node.get_parameter('executor').value](context=node.context)


def init(name: str, args=None) -> bool:
    """rclpy.init without rclpy's signal handlers; False (and one line on stderr) where
    rcl refuses the ROS arguments (a params file missing or malformed: a traceback
    before)."""
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:
        print(f'{name}: error: the ROS arguments are not valid: {rcl_reason(exc)}',
              file=sys.stderr)
        return False
    return True


def error_line(name: str, exc: BaseException) -> str:
    """'name: error: what', without the node's name twice (the parameter checks name
    the node for in-process use)."""
    return f"{name}: error: {str(exc).removeprefix(f'{name}: ')}"


def stop_on_signals() -> threading.Event:
    """rclpy without its signal handlers; SIGINT/SIGTERM set the returned event."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def run_node(name, make_node, make_executor, before_spin=None, args=None) -> int:
    """Create the node, its executor ``make_executor(node)``, call ``before_spin(node)``,
    spin until SIGINT/SIGTERM; exit code."""
    if not init(name, args):
        return 2
    stop = stop_on_signals()
    node = executor = None
    try:
        node = make_node()
        executor = make_executor(node)
        executor.add_node(node)
        if before_spin is not None:
            before_spin(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD)
        if hasattr(node, 'before_shutdown'):
            node.before_shutdown()      # e.g. the solver: cancel a running solve, answer it
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():   # a take racing the SIGINT/SIGTERM shutdown is no error
            raise
    except (StableInvError, ParameterException) as exc:
        print(error_line(name, exc), file=sys.stderr)
        return 2
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
