"""solver_node: stable inversion on request; the feedforward on a latched topic.

Parameters: every problem parameter of ``stableinv_ros.params`` (model, elements,
z_start_deg, z_end_deg, duration, bc, pre, post, step, tol, max_iter, u_max, ...)
with its range in the descriptor, plus ``cache_dir`` ('' = ``~/.cache/stableinv_ros``),
``use_cache`` and ``keep_memory`` (read-only: the memory a solve frees stays mapped for
the next request). Out-of-range or wrong-type sets are refused with the reason.

Service ``~/compute`` (std_srvs/Trigger): solves with the current parameters. The
solve runs in its own executor thread, so parameter services keep answering; a
request during a solve is answered at once with ``busy``. The response carries
success or the exact reason of a failure, plus a one-line summary (Newton
iterations, final residual, error estimate, solve time, pre/post-actuation dT). Identical
requests (same parameter values) are answered from a cache in memory and on disk.
Service ``~/cancel`` (std_srvs/Trigger): ends the running solve at its next progress
report (between Newton iterations); its ~/compute is answered with success false and
'SolveCancelled'. SIGINT/SIGTERM cancel a running solve the same way, so that its
request is answered before the node goes.

Topic in: ``~/desired_output`` (trajectory_msgs/JointTrajectory, one joint: the
output z_d [rad] at ``time_from_start``): checked at once (a bad one is refused
with the reason in the log and on /diagnostics, and the last good one is kept),
then used by the next ``~/compute``: receiving one sets ``trajectory`` to
'samples', and setting ``trajectory`` back selects the parameters again.

Topics out: ``~/problem`` (std_msgs/String, latched: JSON of the parameter values of
the last published feedforward, so a recording names the inverse model),
``~/feedforward`` (trajectory_msgs/JointTrajectory, TRANSIENT_LOCAL +
RELIABLE + KEEP_LAST 1; layout in ``stableinv_ros.recording.convert``) and
``/diagnostics`` (status ``solver_node: stable inversion``: stage and progress).
"""
from __future__ import annotations

import json
import sys
import threading
import time

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import params as P
from ..errors import ParameterError, SolveCancelled, StableInvError
from ..inversion.runtime import keep_freed_memory
from ..params import Param
from ..recording.cache import ResultCache, summary_line
from ..recording.convert import result_to_trajectory
from ._main import run_node
from ._params import declare
from ._qos import LATCHED, STREAM

#: [s] on SIGINT/SIGTERM: how long the node waits for a running solve to take its cancel
#: (one Newton iteration; N = 20: ~1.5 s), and then for the worker to send its answer
CANCEL_WAIT = 5.0
ANSWER_GRACE = 0.1
#: every parameter of the problem table (params.py), so a new one shows up here by itself
PROBLEM = tuple(p.name for p in P.PARAMS)
NODE_PARAMS = (
    Param('cache_dir', str, '', help="cache of solved problems; '' = ~/.cache/stableinv_ros",
          group='solver'),
    Param('use_cache', bool, True, help='answer identical requests from the cache',
          group='solver'),
    Param('keep_memory', bool, True,
          help='keep the memory a solve frees for the next solve (no page faults on '
               'it: later solves ~10 % faster; the process keeps its peak, 0.47 GB '
               'after a 10-element solve against 0.17 GB)', group='solver'),
)


class SolverNode(Node):
    def __init__(self, **kwargs):
        super().__init__('solver_node', **kwargs)
        self._table = declare(self, [P.get(n) for n in PROBLEM] + list(NODE_PARAMS),
                             read_only=('cache_dir', 'keep_memory'))
        self._busy = threading.Lock()
        self._cancel = threading.Event()
        self._group = ReentrantCallbackGroup()
        self._pub = self.create_publisher(JointTrajectory, '~/feedforward', LATCHED)
        self._problem_pub = self.create_publisher(String, '~/problem', LATCHED)
        self._samples = None          # the last good ~/desired_output, a SampledTrajectory
        self.create_subscription(JointTrajectory, '~/desired_output', self._on_desired_output,
                                 LATCHED)
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
        self.create_service(Trigger, '~/compute', self._on_compute, callback_group=self._group)
        self.create_service(Trigger, '~/cancel', self._on_cancel, callback_group=self._group)
        self._cache = ResultCache(self.get_parameter('cache_dir').value or None)
        self.last_result = None
        self.solves = 0
        # held for the node's life: a solve's freed blocks stay mapped for the next
        # request (inversion/runtime.py; each solve alone returns them at its end)
        self._memory = (keep_freed_memory().__enter__()
                        if self.get_parameter('keep_memory').value else None)
        self._diagnose(DiagnosticStatus.OK, 'idle', 'waiting for ~/compute')

    def problem_values(self) -> dict:
        # double arrays may come back as array.array: lists keep the cache key JSON
        return {n: (list(v) if not isinstance(v, (str, bool, int, float)) else v)
                for n, v in ((n, self.get_parameter(n).value) for n in PROBLEM)}

    def _on_desired_output(self, msg):
        """Check a given trajectory now; keep it for the next ~/compute."""
        from ..trajectories import SampledTrajectory
        try:
            if len(msg.joint_names) > 1 or any(len(p.positions) != 1 for p in msg.points):
                raise ParameterError(
                    f'~/desired_output must carry one joint (the output), got joint_names '
                    f'{list(msg.joint_names)} and points with '
                    f'{sorted({len(p.positions) for p in msg.points})} positions')
            t = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in msg.points]
            z = [p.positions[0] for p in msg.points]
            samples = SampledTrajectory(np.asarray(t, float), np.asarray(z, float))
        except StableInvError as exc:
            reason = f'~/desired_output refused, the last good trajectory is kept: {exc}'
            self.get_logger().error(reason)
            self._diagnose(DiagnosticStatus.ERROR, 'desired_output', reason)
            return
        self._samples = samples
        self.set_parameters([Parameter('trajectory', value='samples')])
        line = (f'~/desired_output: {len(t)} samples, {t[0]:g} .. {t[-1]:g} s; used by the '
                'next ~/compute')
        self.get_logger().info(line)
        self._diagnose(DiagnosticStatus.OK, 'desired_output', line)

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
        self._cancel.clear()
        try:
            values = self.problem_values()
            samples = self._samples if values['trajectory'] == 'samples' else None
            if values['trajectory'] == 'samples' and samples is None:
                raise ParameterError("trajectory is 'samples' but no trajectory has arrived "
                                     'on ~/desired_output')
            # the samples are part of the request: they go into the cache key
            key = {**values, 'samples': samples.describe()} if samples is not None else values
            use_cache = self.get_parameter('use_cache').value
            result = self._cache.get(key) if use_cache else None
            cached = result is not None
            if not cached:
                from ..inversion.solve import problem_from_params, solve

                def progress(stage, fraction):
                    if self._cancel.is_set():
                        raise SolveCancelled('the solve was cancelled (~/cancel or the '
                                             f'node stopping) at {stage} {100 * fraction:.0f} %')
                    self._diagnose(DiagnosticStatus.OK, stage, f'{stage} {100 * fraction:.0f} %',
                                   fraction)
                self._diagnose(DiagnosticStatus.OK, 'setup', 'solving', 0.0)
                problem = problem_from_params(values, progress=progress, samples=samples)
                result = solve(problem)
                self.solves += 1
                if use_cache:
                    self._cache.put(key, result)
            # the Result carries the joint angle and rate: no model needed here
            self._pub.publish(result_to_trajectory(result))
            self._problem_pub.publish(String(data=json.dumps(
                {**values, 'trajectory_description': result.meta.get('trajectory')})))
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

    @property
    def busy(self) -> bool:
        return self._busy.locked()

    def cancel(self, wait: float = 0.0) -> bool:
        """Ask a running solve to stop at its next progress report; with ``wait`` > 0
        wait up to that long for it to end. Whether no solve runs (any more)."""
        if not self._busy.locked():
            return True
        self._cancel.set()
        end = time.monotonic() + wait
        while self._busy.locked() and time.monotonic() < end:
            time.sleep(0.01)
        return not self._busy.locked()

    def before_shutdown(self):
        """run_node's hook on SIGINT/SIGTERM: cancel a running solve and wait for it,
        so that its ~/compute is answered ('SolveCancelled') before the node goes."""
        if self.cancel(wait=CANCEL_WAIT):
            time.sleep(ANSWER_GRACE)     # the worker thread sends the response after this

    def _on_cancel(self, request, response):
        response.success = self.busy
        self.cancel()
        response.message = ('cancel requested: the running solve stops at its next progress '
                            "report (one that ends before it is answered as usual; its "
                            "~/compute answer says which)"
                            if response.success else 'no solve is running')
        return response

    def destroy_node(self):
        if self._memory is not None:
            self._memory.__exit__(None, None, None)
            self._memory = None
        return super().destroy_node()

    def _on_compute(self, request, response):
        response.success, response.message = self.compute()
        return response


def main(args=None):
    return run_node('solver_node', SolverNode,
                    lambda node: MultiThreadedExecutor(num_threads=4, context=node.context),
                    args=args)


if __name__ == '__main__':
    sys.exit(main())
