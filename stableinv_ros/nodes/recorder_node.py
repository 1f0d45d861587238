"""recorder_node: every topic of a run into one MCAP file, the way rosbag2 writes it.

Parameters: ``output`` (path of the .mcap), ``topics`` (empty = all discovered),
``exclude``, ``discovery_period`` [s], ``flush_period`` [s], ``chunk_size`` [bytes],
``qos_depth``; ``use_sim_time`` (standard) selects the clock of the log times.
Subscriptions are ``raw=True`` (the exact CDR bytes, like rosbag2) with the QoS the
publishers offer (reliable / transient-local only if all of them do); the offered
profiles go into the channel metadata. Chunks are flushed every ``flush_period``;
SIGINT/SIGTERM close the file with its summary, and after SIGKILL the file still
reads up to its last flushed chunk.
Diagnostics: ``/diagnostics`` status ``recorder_node: recording`` with message counts.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from ..errors import StableInvError
from ..params import Param
from ..recording.bag import BagWriter
from ..recording.ros import message_class, qos_to_dict, subscription_qos
from ._main import run_node
from ._params import declare
from ._rt import PRIORITY_HELP, realtime_node

PARAMS = (
    Param('output', str, 'bags/run.mcap', help='MCAP file to write', group='recorder'),
    Param('topics', list, [''], help="topics to record; [''] = every topic discovered",
          group='recorder'),
    Param('exclude', list, ['/rosout', '/parameter_events'], help='topics never recorded',
          group='recorder'),
    Param('discovery_period', float, 0.2, 's', 0.01, 60.0,
          help='how often to look for new topics', group='recorder'),
    Param('flush_period', float, 0.5, 's', 0.0, 3600.0,
          help='close and write the chunk in progress this often (bounded loss on a crash)',
          group='recorder'),
    Param('chunk_size', int, 262144, 'bytes', 1024, 1 << 30,
          help='uncompressed chunk size that ends a chunk by itself', group='recorder'),
    Param('qos_depth', int, 1000, '', 1, 100000,
          help='subscription queue depth (KEEP_LAST)', group='recorder'),
    Param('thread_priority', int, 0, '', 0, 99,
          help=PRIORITY_HELP + '; 0 by default: recording is no part of the loop, and on '
          'a small machine a real-time recorder takes CPU time from the plant and the player '
          '(1 kHz: player p99 0.9-1.9 ms at 0, 3.1-4.3 ms at 40); below theirs (50) if set',
          group='recorder'),
)


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__('recorder_node', **kwargs)
        self._table = declare(self, PARAMS, read_only=('output', 'chunk_size', 'thread_priority'))
        p = {n: self.get_parameter(n).value for n in self._table}
        self._writer = BagWriter(p['output'], chunk_size=p['chunk_size'],
                                 flush_period=p['flush_period'])
        self._subs = {}
        self._discovery_group = MutuallyExclusiveCallbackGroup()
        self._record_group = MutuallyExclusiveCallbackGroup()
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(p['discovery_period'], self._discover,
                          callback_group=self._discovery_group)
        self.create_timer(1.0, self._report, callback_group=self._discovery_group)
        self.create_timer(max(p['flush_period'], 0.05), self._writer.flush,
                          callback_group=self._discovery_group)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self.get_logger().info(f'recording to {self._writer.path}')
        self._discover()

    @property
    def path(self):
        return self._writer.path

    @property
    def recorded_topics(self):
        return sorted(self._subs)

    def _discover(self):
        if self._writer.closed:
            return
        wanted = [t for t in (self.get_parameter('topics').value or []) if t]
        exclude = set(self.get_parameter('exclude').value)
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in exclude or (wanted and topic not in wanted):
                continue
            if len(types) != 1:
                self.get_logger().warn(f'skipping {topic}: several types {types}')
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far: record once someone publishes
            try:
                cls = message_class(types[0])
                self._writer.add_topic(topic, types[0], [qos_to_dict(i.qos_profile) for i in infos])
            except (StableInvError, ImportError, AttributeError, ValueError) as exc:
                self.get_logger().warn(f'cannot record {topic} ({types[0]}): {exc}')
                self._subs[topic] = None
                continue
            qos = subscription_qos([i.qos_profile for i in infos],
                                   depth=self.get_parameter('qos_depth').value)
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self._on_message(t, data), qos, raw=True,
                callback_group=self._record_group)
            self.get_logger().info(f'recording {topic} [{types[0]}]')

    def _on_message(self, topic, data):
        self._writer.write(topic, data, self.get_clock().now().nanoseconds)

    def _report(self):
        counts = self._writer.message_counts
        st = DiagnosticStatus(level=DiagnosticStatus.OK, name='recorder_node: recording',
                              hardware_id=str(self._writer.path),
                              message=f'{sum(counts.values())} messages on {len(counts)} topics')
        st.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(counts.items())]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)

    def _on_stop(self, request, response):
        self.close()
        response.success = True
        response.message = f'closed {self._writer.path}'
        return response

    def close(self):
        if not self._writer.closed:
            self._writer.close()
            text = f'closed {self._writer.path}: {self._writer.message_counts}'
            if self.context.ok():
                self.get_logger().info(text)
            else:
                print(f'[recorder_node] {text}', file=sys.stderr)

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None):
    # short callbacks: the single-threaded executor has the lowest latency
    return run_node('recorder_node', RecorderNode, SingleThreadedExecutor, realtime_node,
                    args)


if __name__ == '__main__':
    sys.exit(main())
