"""recorder_node: every topic of a run into one MCAP file, the way rosbag2 writes it.

Parameters: ``output`` (path of the .mcap), ``topics`` (empty = all discovered),
``exclude``, ``discovery_period`` [s], ``flush_period`` [s], ``chunk_size`` [bytes],
``qos_depth`` (0 = KEEP_ALL, the default); ``use_sim_time`` (standard) selects the
clock of the log times.
Subscriptions are ``raw=True`` (the exact CDR bytes, like rosbag2) with the QoS the
publishers offer (reliable / transient-local only if all of them do), KEEP_ALL so
that a recorder that falls behind queues instead of dropping; the offered profiles
go into the channel metadata. Chunks are flushed every ``flush_period``.

Why it keeps up (README "Reliability"): the node spins an EventsExecutor, which
takes a message in ~3 us against ~50 us for the SingleThreadedExecutor (a 1 kHz run
offers ~3000 messages per second).

Ending: SIGINT and SIGTERM (or ``~/stop``) stop discovery, take what is still queued
(each topic until it has caught up with the stop or been quiet for DRAIN_QUIET s --
DRAIN_REPAIR s after its last message where its one reliable publisher is still there,
whose heartbeat brings what the transport dropped -- at most DRAIN_LIMIT s:
``RecorderNode.drain``), then close the file with its summary
and exit 0. After SIGKILL the file still reads up to its
last flushed chunk (``stableinv repair`` makes it whole).
Diagnostics: ``/diagnostics`` status ``recorder_node: recording``: one key per
topic whose subscription has matched a publisher (the topic is recorded from then
on), value = messages written.
"""
from __future__ import annotations

import math
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from std_srvs.srv import Trigger

from ..errors import ParameterError, StableInvError
from ..params import Param
from ..recording.bag import BagWriter
from ..recording.ros import message_class, qos_to_dict, subscription_qos
from ._main import error_line, init, stop_on_signals
from ._params import declare, freeze_use_sim_time, topic_name_error
from ._qos import STREAM
from ._rt import PRIORITY_HELP, realtime_node

# The drain at stop (``RecorderNode.drain``) takes what is queued, topic by topic, until
# each has caught up with the moment of the stop (a message published after it: a
# reliable writer delivers in order, so all it published before is in) or has been
# quiet for DRAIN_QUIET; at most DRAIN_LIMIT. A drain that ended at the first 0.2 s of
# quiet over all topics never saw it while the plant published /clock at 1 kHz, always
# ran its 1 s and could cut a longer backlog.
DRAIN_QUIET = 0.2   # [s] wall time without a new message on a topic that ends its drain
# A reliable writer resends what the reader missed (a sample its full queue refused)
# only at its next heartbeat, every 3 s in Fast DDS: a quiet topic with its one reliable
# publisher still there may still get what was published before the stop, so it is
# drained until it has been quiet for DRAIN_REPAIR since its last message (a robustness
# review: SIGTERM right after a burst of 5000 kept 3054-3882 of them, 1 stop in 3; the
# rest came at the heartbeat, after the 0.2 s of quiet had ended the drain).
DRAIN_REPAIR = 3.5  # [s]
DRAIN_LIMIT = 15.0  # [s] longest drain
DRAIN_POLL = 0.002  # [s] pause between two rounds that took nothing

PARAMS = (
    Param('output', str, 'out/run.mcap', help='MCAP file to write', group='recorder'),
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
    Param('qos_depth', int, 0, '', 0, 100000,
          help='subscription queue: 0 = KEEP_ALL (nothing dropped while the recorder '
               'lags), N = KEEP_LAST(N)', group='recorder'),
    Param('thread_priority', int, 0, '', 0, 99,
          help=PRIORITY_HELP + '; recording is no part of the loop: if plant and player '
          'are made real-time, keep this below theirs',
          group='recorder'),
)


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__('recorder_node', **kwargs)
        # read-only: what builds the file and the timers once, here
        self._table = declare(self, PARAMS, read_only=('output', 'chunk_size', 'thread_priority',
                                                       'discovery_period', 'flush_period'),
                              on_change=self._refused_topics)
        freeze_use_sim_time(self)   # the clock of the log times is set up from it, once
        p = {n: self.get_parameter(n).value for n in self._table}
        for name in ('topics', 'exclude'):
            why = self._bad_topic_names(name, p[name])
            if why:
                raise ParameterError(why)
        try:
            self._writer = BagWriter(p['output'], chunk_size=p['chunk_size'],
                                     flush_period=p['flush_period'])
        except ParameterError as exc:     # a missing or unwritable folder, a full disk
            raise ParameterError(f'output: {exc}') from None
        self._subs = {}
        self._last_rx = {}          # topic -> monotonic time of its last message
        self._stop_requested = threading.Event()
        self._discovery_group = MutuallyExclusiveCallbackGroup()
        self._record_group = MutuallyExclusiveCallbackGroup()
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
        self.create_timer(p['discovery_period'], self._discover,
                          callback_group=self._discovery_group)
        self.create_timer(1.0, self._report, callback_group=self._discovery_group)
        self.create_timer(max(p['flush_period'], 0.05), self._writer.flush,
                          callback_group=self._discovery_group)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self.get_logger().info(f'recording to {self._writer.path}')
        self._discover()

    def _bad_topic_names(self, name, values) -> str:
        """Why the list parameter ``name`` ('topics', 'exclude') is refused, or ''. An
        invalid name (e.g. 'bad topic!!') was taken and matched nothing, silently."""
        for v in values or []:
            why = topic_name_error(self, v) if v else ''      # [''] = every topic
            if why:
                return (f'{self.get_name()}: {name} must hold valid ROS topic names, got '
                        f'{v!r}: {why}')
        return ''

    def _refused_topics(self, parameters) -> str:
        for param in parameters:
            if param.name in ('topics', 'exclude'):
                why = self._bad_topic_names(param.name, param.value)
                if why:
                    return why
        return ''

    @property
    def path(self):
        return self._writer.path

    @property
    def recorded_topics(self):
        return sorted(self._subs)

    def _discover(self):
        if self._writer.closed or self.stop_requested:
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
        self._last_rx[topic] = time.monotonic()

    def matched_topics(self) -> list[str]:
        """Topics whose subscription has matched a publisher: recorded from here on."""
        return sorted(t for t, sub in self._subs.items()
                      if sub is not None and sub.get_publisher_count() > 0)

    def _report(self):
        counts = self._writer.message_counts
        ready = self.matched_topics()
        st = DiagnosticStatus(level=DiagnosticStatus.OK, name='recorder_node: recording',
                              hardware_id=str(self._writer.path),
                              message=f'{sum(counts.values())} messages on {len(counts)} topics')
        st.values = [KeyValue(key=t, value=str(counts.get(t, 0))) for t in ready]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)

    @property
    def stop_requested(self) -> bool:
        return self._stop_requested.is_set()

    def request_stop(self):
        """End the recording as SIGINT does: no new topics, drain, close (in ``main``)."""
        self._stop_requested.set()

    def _on_stop(self, request, response):
        self.request_stop()
        response.success = True
        response.message = f'stopping: taking what is queued, then closing {self._writer.path}'
        return response

    def drain(self, quiet=DRAIN_QUIET, limit=DRAIN_LIMIT, repair=DRAIN_REPAIR) -> dict:
        """Take what the subscriptions still hold after a stop: {'taken': messages,
        'ended': {topic: 'caught up' | 'quiet' | 'limit'}}.

        The messages are taken from each subscription directly (the executor is no longer
        spun: the take returns the message info with the publish time, which rclpy's
        EventsExecutor does not pass on). A topic is done when its queue is empty and
        either its newest message was published after the drain began (one publisher:
        DDS delivers a reliable writer's messages in order, so everything it published
        before the stop is in) or nothing came on it for ``quiet`` s (a publisher that
        has stopped; a topic of several publishers, whose order across them is not
        known) -- for ``repair`` s since its last message where its one publisher is
        reliable and still there (DRAIN_REPAIR: what the reader missed comes at the
        writer's next heartbeat). At most ``limit`` s.
        """
        # the publish times are the publishers' system clocks: on this machine the same
        # clock; a remote publisher's clock ahead by d cuts what it sent in the last d
        t_stop = time.time_ns()
        start = time.monotonic()
        pending = {t: s for t, s in self._subs.items() if s is not None}
        last_seen = {t: self._last_rx.get(t, -math.inf) for t in pending}
        taken, ended = 0, {}
        while pending and time.monotonic() - start < limit:
            took = False
            for topic, sub in list(pending.items()):
                caught_up = False
                while True:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                    if got is None:
                        break
                    data, info = got
                    self._writer.write(topic, data, self.get_clock().now().nanoseconds)
                    taken += 1
                    took = True
                    last_seen[topic] = time.monotonic()
                    caught_up = caught_up or info.get('source_timestamp', 0) >= t_stop
                publishers = sub.get_publisher_count()
                repairable = (publishers == 1 and sub.qos_profile.reliability
                              == ReliabilityPolicy.RELIABLE)
                if caught_up and publishers <= 1:
                    ended[topic] = 'caught up'
                elif time.monotonic() - last_seen[topic] >= (repair if repairable else quiet):
                    ended[topic] = 'quiet'
                else:
                    continue
                del pending[topic]
            if not took:
                time.sleep(DRAIN_POLL)
        if pending:
            self.get_logger().warn(f'drain ended after {limit:g} s with {sorted(pending)} '
                                   'still delivering')
            ended.update(dict.fromkeys(pending, 'limit'))
        return {'taken': taken, 'ended': ended}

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


def main(args=None) -> int:
    """Spin until SIGINT/SIGTERM or ~/stop, then drain and close the file; exit code.

    rclpy's own signal handlers would shut the context down at once, and every
    message still queued in the subscriptions would be lost: this main installs
    its own, which only ask the spin loop to end.
    """
    if not init('recorder_node', args):
        return 2
    stop = stop_on_signals()
    node = executor = None
    code = 0
    try:
        node = RecorderNode()
        executor = EventsExecutor(context=node.context)
        executor.add_node(node)
        realtime_node(node)
        while not (stop.is_set() or node.stop_requested) and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        node.drain()
    except (StableInvError, ParameterException) as exc:
        print(error_line('recorder_node', exc), file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.close()
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
