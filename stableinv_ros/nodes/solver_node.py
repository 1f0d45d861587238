"""solver_node: stable inversion on request; the feedforward on a latched topic.

Parameters: every problem parameter of ``stableinv_ros.params`` (model, elements,
z_start_deg, z_end_deg, duration, bc, pre, post, step, tol, max_iter, u_max, ...)
with its range in the descriptor, plus ``cache_dir`` ('' = ``~/.cache/stableinv_ros``) and
``use_cache``. Out-of-range or wrong-type sets are refused with the reason.

Service ``~/compute`` (std_srvs/Trigger): solves with the current parameters. The
solve runs in its own executor thread, so parameter services keep answering; a
request during a solve is answered at once with ``busy``. The response carries
success or the exact reason of a failure, plus a one-line summary (Newton
iterations, final residual, solve time, pre/post-actuation dT). Identical
requests (same parameter values) are answered from a cache in memory and on disk.

Topics out: ``~/feedforward`` (trajectory_msgs/JointTrajectory, TRANSIENT_LOCAL +
RELIABLE + KEEP_LAST 1; layout in ``stableinv_ros.recording.convert``) and
``/diagnostics`` (status ``solver_node: stable inversion``: stage and progress).
"""
from __future__ import annotations

import sys
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import params as P
from ..errors import StableInvError
from ..params import Param
from ..recording.cache import ResultCache, summary_line
from ..recording.convert import result_to_trajectory
from ._main import run_node
from ._params import declare
from ._qos import LATCHED, STREAM

#: every parameter of the problem table (params.py), so a new one shows up here by itself
PROBLEM = tuple(p.name for p in P.PARAMS)
NODE_PARAMS = (
    Param('cache_dir', str, '', help="cache of solved problems; '' = ~/.cache/stableinv_ros",
          group='solver'),
    Param('use_cache', bool, True, help='answer identical requests from the cache',
          group='solver'),
)


class SolverNode(Node):
    def __init__(self, **kwargs):
        super().__init__('solver_node', **kwargs)
        self._table = declare(self, [P.get(n) for n in PROBLEM] + list(NODE_PARAMS),
                             read_only=('cache_dir',))
        self._busy = threading.Lock()
        self._group = ReentrantCallbackGroup()
        self._pub = self.create_publisher(JointTrajectory, '~/feedforward', LATCHED)
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
        self.create_service(Trigger, '~/compute', self._on_compute, callback_group=self._group)
        self._cache = ResultCache(self.get_parameter('cache_dir').value or None)
        self.last_result = None
        self.solves = 0
        self._diagnose(DiagnosticStatus.OK, 'idle', 'waiting for ~/compute')

    def problem_values(self) -> dict:
        return {n: self.get_parameter(n).value for n in PROBLEM}

    def _diagnose(self, level, stage, message, fraction=None, extra=()):
        st = DiagnosticStatus(level=level, name='solver_node: stable inversion',
                              hardware_id='solver_node', message=message)
        st.values = [KeyValue(key='stage', value=stage)]
        if fraction is not None:
            st.values.append(KeyValue(key='progress', value=f'{fraction:.3f}'))
        st.values += [KeyValue(key=k, value=str(v)) for k, v in extra]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)

    def compute(self):
        """Solve (or take from the cache) and publish; returns (success, message)."""
        if not self._busy.acquire(blocking=False):
            return False, 'busy: a solve is running; try again when it has finished'
        try:
            values = self.problem_values()
            use_cache = self.get_parameter('use_cache').value
            result = self._cache.get(values) if use_cache else None
            cached = result is not None
            if not cached:
                from ..inversion.solve import problem_from_params, solve

                def progress(stage, fraction):
                    self._diagnose(DiagnosticStatus.OK, stage, f'{stage} {100 * fraction:.0f} %',
                                   fraction)
                self._diagnose(DiagnosticStatus.OK, 'setup', 'solving', 0.0)
                problem = problem_from_params(values, progress=progress)
                result = solve(problem)
                model = problem.model
                self.solves += 1
                if use_cache:
                    self._cache.put(values, result)
            else:
                from ..inversion.solve import problem_from_params
                model = problem_from_params(values).model
            self._pub.publish(result_to_trajectory(result, model))
            self.last_result = result
            line = summary_line(result, cached)
            self._diagnose(DiagnosticStatus.OK, 'done', line, 1.0)
            self.get_logger().info(line)
            return True, line
        except StableInvError as exc:
            reason = f'{type(exc).__name__}: {exc}'
            self._diagnose(DiagnosticStatus.ERROR, 'failed', reason)
            self.get_logger().error(f'solve failed: {reason}')
            return False, reason
        except Exception as exc:  # noqa: BLE001 - keep the node alive, report the cause
            reason = f'unexpected {type(exc).__name__}: {exc}'
            self._diagnose(DiagnosticStatus.ERROR, 'failed', reason)
            self.get_logger().error(f'solve failed: {reason}')
            return False, reason
        finally:
            self._busy.release()

    def _on_compute(self, request, response):
        response.success, response.message = self.compute()
        return response


def main(args=None):
    return run_node('solver_node', SolverNode, lambda: MultiThreadedExecutor(num_threads=4),
                    args=args)


if __name__ == '__main__':
    sys.exit(main())
