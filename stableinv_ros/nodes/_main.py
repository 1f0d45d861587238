"""The one ``main()`` every node shares, after ros2/demos.

Spin inside ``try/except (KeyboardInterrupt, ExternalShutdownException)`` so that
Ctrl-C and SIGTERM end without a traceback; a parameter or model error at start-up
ends with its message and exit code 2; ``finally`` shuts the executor down,
destroys the node and shuts rclpy down.
"""
from __future__ import annotations

import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException

from ..errors import StableInvError


def run_node(name, make_node, make_executor, before_spin=None, args=None) -> int:
    """Create the node and its executor, call ``before_spin(node)``, spin; exit code."""
    rclpy.init(args=args)
    node = executor = None
    try:
        node = make_node()
        executor = make_executor()
        executor.add_node(node)
        if before_spin is not None:
            before_spin(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():   # a take racing the SIGINT/SIGTERM shutdown is no error
            raise
    except (StableInvError, ParameterException) as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        return 2
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
