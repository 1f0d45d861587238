"""A client node that drives one run: compute, wait for the graph, start, watch the stream.

Used by ``stableinv_ros.pipeline`` (which itself stays free of rclpy) and by tests.
All waits are bounded; every failure raises StableInvError with the reason.
"""
from __future__ import annotations

import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from ..errors import StableInvError


class RunError(StableInvError):
    exit_code = 7


class RunClient(Node):
    def __init__(self, solver='/solver_node', player='/player_node', recorder='/recorder_node',
                 **kwargs):
        super().__init__('stableinv_pipeline', **kwargs)
        self._exec = SingleThreadedExecutor(context=self.context)
        self._exec.add_node(self)
        self.compute_cli = self.create_client(Trigger, f'{solver}/compute')
        self.start_cli = self.create_client(Trigger, f'{player}/start')
        self.stop_cli = self.create_client(Trigger, f'{recorder}/stop')
        self.status = {}       # DiagnosticStatus.name -> {key: value}
        self.messages = {}
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)

    def _on_diag(self, msg):
        for st in msg.status:
            self.status[st.name] = {kv.key: kv.value for kv in st.values}
            self.messages[st.name] = st.message

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._exec.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def wait_for(self, predicate, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return
            self._exec.spin_once(timeout_sec=0.05)
        if not predicate():
            raise RunError(f'timed out after {timeout:g} s waiting for {what}')

    def call(self, client, timeout, what):
        if not client.wait_for_service(timeout_sec=min(timeout, 30.0)):
            raise RunError(f'{client.srv_name} is not available ({what})')
        future = client.call_async(Trigger.Request())
        self._exec.spin_until_future_complete(future, timeout_sec=timeout)
        if not future.done():
            raise RunError(f'{client.srv_name} did not answer within {timeout:g} s ({what})')
        return future.result()

    def compute(self, timeout=600.0):
        res = self.call(self.compute_cli, timeout, 'stable inversion')
        if not res.success:
            raise RunError(f'solver: {res.message}')
        return res.message

    def recorder_topics(self):
        return set(self.status.get('recorder_node: recording', {}))

    def wait_recording(self, topics, timeout=30.0):
        self.wait_for(lambda: set(topics) <= self.recorder_topics(), timeout,
                      f'the recorder to subscribe to {sorted(topics)}')

    def start_stream(self, timeout=30.0):
        """Call the player's ~/start until it accepts (feedforward there, plant matched)."""
        end = time.monotonic() + timeout
        last = ''
        while time.monotonic() < end:
            res = self.call(self.start_cli, 10.0, 'start the stream')
            if res.success:
                return res.message
            last = res.message
            self.spin_for(0.2)
        raise RunError(f'player refused to start: {last}')

    def player_state(self):
        return self.status.get('player_node: stream', {})

    def plant_state(self):
        return self.status.get('plant_node: simulation', {})

    def recorded(self, topic) -> int:
        """Messages of ``topic`` the recorder reports written (-1: not recorded)."""
        return int(self.status.get('recorder_node: recording', {}).get(topic, -1))

    def wait_counts(self, command_topic, sent, timeout=20.0) -> dict:
        """Wait until the recorder has ``sent`` commands and the plant reports them all.

        Never raises: returns what was seen ('counts': recorder, plant, whether they
        met ``sent``) so that the report of the recording can say what is missing.
        """
        plant = lambda: int(self.plant_state().get('stream_commands_received', -1))  # noqa
        met = lambda: self.recorded(command_topic) >= sent and plant() >= sent  # noqa: E731
        end = time.monotonic() + timeout
        while time.monotonic() < end and not met():
            self._exec.spin_once(timeout_sec=0.05)
        return {'counts': {'sent': sent, 'recorded': self.recorded(command_topic),
                           'plant': plant(), 'met': met()}}

    def wait_stream_done(self, timeout):
        self.wait_for(lambda: self.player_state().get('state') == 'done', timeout,
                      'the end of the stream')
        return self.player_state()

    def close(self):
        self._exec.shutdown()
        self.destroy_node()


def run_session(steps, context_args=None):
    """Run ``steps(client)`` with a RunClient in its own context; returns its value."""
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, args=context_args)
    client = None
    try:
        client = RunClient(context=ctx)
        return steps(client)
    finally:
        if client is not None:
            client.close()
        ctx.try_shutdown()
