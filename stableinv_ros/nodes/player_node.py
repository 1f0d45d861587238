"""player_node: streams a feedforward u_ffw sample by sample into the plant, on ROS time.

Where the trajectory comes from (parameter ``trajectory_file``):
  ''          the latched ``~/feedforward`` topic (trajectory_msgs/JointTrajectory,
              TRANSIENT_LOCAL + RELIABLE + KEEP_LAST 1; remap it to the solver's
              ``/solver_node/feedforward``)
  *.npz       a Result written by ``stableinv solve``
  *.mcap      the (last) JointTrajectory feedforward in a recording
Services: ``~/start`` (Trigger) streams from T0 (pre-actuation first), ``~/stop`` (ends
the stream with a command u = 0 labelled 'stream:end', which is no sample: the plant
ends its lockstep there).
Topics out: commands (std_msgs/Float64MultiArray) on ``command_topic`` ('' =
``/velocity_controller/commands`` for a velocity input, ``/effort_controller/commands``
for a torque input), ``~/desired_output`` (sensor_msgs/JointState, name ``z_d``,
position = z_d [rad], stamped with the sample's ROS time), ``/diagnostics``
(status ``player_node: stream`` with ``samples_sent``).

Timing: with ``use_sim_time`` the node follows the plant's ``/clock`` messages and
sends the sample that is due at each tick (sample k at start + k / rate); without
it a wall timer at ``rate`` does. With ``lead`` > 0 (sim time) it sends every sample
``lead`` samples ahead of its time, each stamped with its sample time in
``layout.dim[0].label`` ('sample_time_ns:<ns>'); the plant queues them and applies
each at its time, so the closed loop no longer waits a round trip per step. On sim
time sample 0 is START_MARGIN (0.2 s) after the tick that starts the stream, and it
and the next ``lead`` samples go out stamped at that tick, so that a late first
answer is still ahead of its time at the plant (it ticks on while idle); with lead 0
the later samples answer their ticks unstamped. Every
command also says which sample of the stream it is ('sample:<k>/<n>' in the same
label, ';'-separated): the plant counts the stream by it, tells a stream resumed after
a stall from a new one, and ends its lockstep at the last sample. What each sample
holds (midpoint of its hold interval, 1 kHz by default) is explained in
``stableinv_ros.recording.stream``.
``thread_priority`` (default 0 = ordinary; opt-in): the node's threads, the
middleware's included, in SCHED_FIFO (see ``stableinv_ros.nodes._rt``).
"""
from __future__ import annotations

import sys
import threading
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..errors import ParameterError, StableInvError
from ..params import Param
from ..recording.convert import feedforward_from_msg, feedforward_from_npz, output_names
from ..recording.stream import (RATE_MAX_HZ, RATE_MIN_HZ, StreamSchedule, period_stats,
                                command_label)
from ._main import chosen_executor, executor_param, run_node
from ._params import check_topic_name, declare, freeze_use_sim_time
from ._qos import LATCHED, STREAM
from ._rt import PRIORITY_HELP, realtime_node

#: [s] on sim time: sample 0 is this long after the tick that starts the stream, and
#: goes out stamped at that tick (with ``lead`` 0 too). The idle plant ticks every
#: publish_period (10 ms) while the first answer is on its way; a sample that arrives
#: after its time is never applied, and in the serial lockstep an answer later than one
#: idle tick made the player skip the samples between (0.2 s covers a first answer up
#: to ~0.19 s late)
START_MARGIN = 0.2
COMMAND_TOPICS = {'velocity': '/velocity_controller/commands',
                  'torque': '/effort_controller/commands'}

PARAMS = (
    Param('trajectory_file', str, '', help="'' = the ~/feedforward topic; else a .npz or .mcap",
          group='player'),
    Param('rate', float, 1000.0, 'Hz', RATE_MIN_HZ, RATE_MAX_HZ, help='streaming rate', group='player'),
    Param('sample_at', str, 'midpoint', choices=('midpoint', 'start'),
          help='where in its hold interval each sample takes the feedforward', group='player'),
    Param('command_topic', str, '', help="'' = by input kind (velocity/effort controller)",
          group='player'),
    Param('min_subscribers', int, 1, '', 0, 100,
          help='~/start refuses while fewer subscribers match the command topic',
          group='player'),
    Param('autostart', bool, False, help='start streaming as soon as a trajectory is there',
          group='player'),
    Param('thread_priority', int, 0, '', 0, 99, help=PRIORITY_HELP, group='player'),
    Param('lead', int, 0, 'samples', 0, 10000,
          help='with use_sim_time: send each sample this many samples ahead of its time, '
               'stamped with its sample time (the plant queues it); 0 = each sample at '
               'its own tick (the lockstep protocol)', group='player'),
    executor_param('player'),
)


def _time_msg(seconds: float) -> Time:
    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class PlayerNode(Node):
    def __init__(self, **kwargs):
        super().__init__('player_node', **kwargs)
        # read-only: what is read once here (lead: set at start-up, like the clock mode)
        self._table = declare(self, PARAMS, read_only=('command_topic', 'trajectory_file',
                                                      'thread_priority', 'executor', 'lead'))
        check_topic_name(self, 'command_topic')
        self._lock = threading.Lock()
        self._ff = None
        self._schedule = None
        self._start_ns = None      # ROS time of sample 0 (set at the first tick after start)
        self._armed = False
        self._next = 0
        # samples ahead of the clock (sim time only; a wall timer has no plant to queue)
        self._sim_time = self.get_parameter('use_sim_time').value
        freeze_use_sim_time(self)
        self._lead = self.get_parameter('lead').value if self._sim_time else 0
        self.samples_sent = 0
        self.samples_skipped = 0
        self.feedforwards_rejected = 0
        self._send_wall = []
        self.timing = {}     # wall-clock period statistics of the last stream [ms]
        self._cmd_pubs = {}
        self._stream_group = MutuallyExclusiveCallbackGroup()
        self._srv_group = ReentrantCallbackGroup()
        self._zd_pub = self.create_publisher(JointState, '~/desired_output', STREAM)
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
        self.create_subscription(JointTrajectory, '~/feedforward', self._on_feedforward, LATCHED,
                                 callback_group=self._srv_group)
        self.create_service(Trigger, '~/start', self._on_start, callback_group=self._srv_group)
        self.create_service(Trigger, '~/stop', self._on_stop, callback_group=self._srv_group)
        if self.get_parameter('use_sim_time').value:
            # depth 1: act on the newest tick only, never on a backlog of stale ones
            self.create_subscription(Clock, '/clock', self._on_clock, 1,
                                     callback_group=self._stream_group)
        else:
            self._timer_rate = self.get_parameter('rate').value
            self._timer = self.create_timer(1.0 / self._timer_rate, self._on_timer,
                                            callback_group=self._stream_group)
        self.create_timer(1.0, self._report, callback_group=self._srv_group)
        path = self.get_parameter('trajectory_file').value
        if path:
            self._load_file(path)

    # -- trajectory in ---------------------------------------------------------
    def _load_file(self, path):
        if not path.endswith(('.mcap', '.npz')):
            raise ParameterError(f'trajectory_file must be a .npz result or a .mcap recording '
                                 f"('' = the ~/feedforward topic), got {path!r}")
        if path.endswith('.mcap'):
            from ..recording.reader import read_recording
            rec = read_recording(path)
            msgs = [m for t in rec.topics_of_type('trajectory_msgs/msg/JointTrajectory')
                    for _, _, m in rec.messages(t)]
            if not msgs:
                raise StableInvError(f'{path}: no trajectory_msgs/JointTrajectory in the recording')
            ff = feedforward_from_msg(msgs[-1])
        else:
            ff = feedforward_from_npz(path)
        self._set_feedforward(ff, f'file {path}')

    def _on_feedforward(self, msg):
        try:
            ff = feedforward_from_msg(msg)
        except (StableInvError, ValueError) as exc:
            self.feedforwards_rejected += 1
            self.get_logger().warn(f'ignoring feedforward: {exc}')
            return
        self._set_feedforward(ff, 'topic')

    def _set_feedforward(self, ff, where):
        with self._lock:
            if self._armed:
                self.get_logger().warn('new feedforward while streaming: used from the next start')
            self._ff = ff
            topic = self.get_parameter('command_topic').value or COMMAND_TOPICS[ff.input_kind]
            if topic not in self._cmd_pubs:
                self._cmd_pubs[topic] = self.create_publisher(Float64MultiArray, topic, STREAM)
            self._cmd_pub = self._cmd_pubs[topic]
        self.get_logger().info(f'feedforward from {where}: {len(ff.t)} points over '
                               f'{ff.duration:.3f} s, {ff.input_kind} input on {topic}')
        if self.get_parameter('autostart').value:
            ok, text = self.start()
            self.get_logger().info(text)

    @property
    def feedforward(self):
        return self._ff

    @property
    def streaming(self) -> bool:
        return self._armed

    # -- services --------------------------------------------------------------
    def start(self):
        with self._lock:
            if self._ff is None:
                return False, 'no feedforward yet (nothing on ~/feedforward and no trajectory_file)'
            if self._armed:
                return False, f'busy: streaming, {self.samples_sent} samples sent so far'
            need = self.get_parameter('min_subscribers').value
            have = self._cmd_pub.get_subscription_count()
            if have < need:
                return False, (f'{self._cmd_pub.topic_name} has {have} subscriber(s), '
                               f'min_subscribers is {need}: is the plant running?')
            try:
                self._schedule = StreamSchedule.build(
                    self._ff, self.get_parameter('rate').value,
                    self.get_parameter('sample_at').value)
            except StableInvError as exc:
                return False, str(exc)
            rate = self.get_parameter('rate').value
            if getattr(self, '_timer', None) is not None and rate != self._timer_rate:
                self.destroy_timer(self._timer)      # wall-clock mode follows a new rate
                self._timer_rate = rate
                self._timer = self.create_timer(1.0 / rate, self._on_timer,
                                                callback_group=self._stream_group)
            self._start_ns = None
            self._next = 0
            self.samples_sent = 0
            self.samples_skipped = 0
            self._send_wall = []
            self.timing = {}
            self._armed = True
            s = self._schedule
        self._report()
        text = (f'streaming {len(s)} samples at {s.rate:g} Hz over {s.duration:.3f} s '
                f'on {self._cmd_pub.topic_name}')
        self.get_logger().info(text)      # the start in the log, as 'stream done' the end
        return True, text

    def _on_start(self, request, response):
        response.success, response.message = self.start()
        return response

    def _on_stop(self, request, response):
        with self._lock:
            was = self._armed
            self._armed = False
            if was and self._start_ns is not None:
                # u = 0 marked as the end: the plant stops the arm and ends its lockstep
                # now, instead of waiting lockstep_timeout for a sample that never comes
                self._cmd_pub.publish(_command([0.0] * self._schedule.commands.shape[1],
                                               command_label(end=True)))
        response.success = True
        response.message = (f'stopped after {self.samples_sent} samples' if was
                            else 'not streaming')
        self._report()
        return response

    # -- streaming -------------------------------------------------------------
    def _on_clock(self, msg):
        self._tick(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)

    def _on_timer(self):
        self._tick(self.get_clock().now().nanoseconds)

    def _tick(self, now_ns):
        done = False
        with self._lock:
            if not self._armed:
                return
            s = self._schedule
            lead = self._lead
            first = self._start_ns is None
            ahead = first and self._sim_time
            if first:
                # on sim time sample 0 is START_MARGIN after this tick and sent ahead,
                # stamped, so that a first answer that reaches the plant late (it ticks
                # on while idle) is still ahead of its time (at sample 0 = this tick:
                # 15 ms late lost the first 10 samples of a lead stream, and 50 ms late
                # made the serial lockstep skip 49)
                self._start_ns = now_ns + (int(START_MARGIN * 1e9) if self._sim_time else 0)
            k = s.index_due((now_ns - self._start_ns) * 1e-9 + lead / s.rate)
            if ahead:
                k = max(k, s.index_due(lead / s.rate))   # the first lead + 1 go out now
            if k < self._next:
                return
            if lead or ahead:
                # ahead of the clock: every sample, in order, stamped with its time
                first = self._next
            else:
                self.samples_skipped += k - self._next
                first = k
            for j in range(first, k + 1):
                self._send(s, j, stamped=bool(lead) or ahead)
            if ahead:      # the periods count from the first send after the margin
                self._send_wall = []
            self._next = k + 1
            if self._next >= len(s):
                self._armed = False
                done = True
                self.timing = period_stats(self._send_wall, 1.0 / s.rate)
        if done:
            self.get_logger().info(f'stream done: {self.samples_sent} samples sent, '
                                   f'{self.samples_skipped} skipped')
            self._report()

    def _send(self, s, k, stamped):
        """Publish sample k: the command and the desired output at its sample time."""
        t_ns = self._start_ns + int(round(s.times[k] * 1e9))
        # sample k of len(s) (the plant counts, resumes and ends its lockstep by it) and,
        # sent ahead, the sample time it applies at
        self._cmd_pub.publish(_command([float(x) for x in s.commands[k]],
                                       command_label(t_ns if stamped else None, k, len(s))))
        self._send_wall.append(time.monotonic())
        zd = JointState(name=output_names(s.z_d.shape[1]), position=[float(x) for x in s.z_d[k]])
        zd.header.stamp = _time_msg(t_ns * 1e-9)
        self._zd_pub.publish(zd)
        self.samples_sent += 1

    def _report(self):
        st = DiagnosticStatus(name='player_node: stream', hardware_id='player_node')
        st.level = DiagnosticStatus.OK
        state = 'streaming' if self._armed else ('idle' if self._ff is None or
                                                 self._schedule is None else 'done')
        st.message = f'{state}: {self.samples_sent} samples sent'
        st.values = [KeyValue(key='state', value=state),
                     KeyValue(key='samples_sent', value=str(self.samples_sent)),
                     KeyValue(key='samples_skipped', value=str(self.samples_skipped)),
                     KeyValue(key='rate_hz', value=str(self.get_parameter('rate').value)),
                     KeyValue(key='samples_total',
                              value=str(len(self._schedule) if self._schedule else 0))]
        st.values += [KeyValue(key=k, value=f'{v:.4f}') for k, v in self.timing.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)


def _command(values, label) -> Float64MultiArray:
    """A command: ``values`` with a 1-D layout whose label says what it is."""
    cmd = Float64MultiArray(data=values)
    cmd.layout.dim = [MultiArrayDimension(label=label, size=len(values), stride=len(values))]
    return cmd


def main(args=None):
    # the ``executor`` parameter: EventsExecutor by default (lockstep RTF 0.9-0.95
    # against 0.65-0.83 with the SingleThreadedExecutor), always in run_node's spin_once loop
    # (its spin() busy-looped in a node with a second Python thread: README "Executors")
    return run_node('player_node', PlayerNode, chosen_executor, realtime_node, args)


if __name__ == '__main__':
    sys.exit(main())
