"""plant_node: the simulated manipulator; it owns time and publishes ``/clock``.

Model: ``model`` = 'ancf' (``elements`` N = 10 by default; velocity actuator, the
command is u = gamma_dot [rad/s] of the root cross-section) or 'two_arm' (torque
actuator, the command is the joint torque [N m]), with every physical parameter of
``params.py`` (``length`` ... ``tip_mass``, ``link1_length`` ..., ``gravity``,
``gravity_angle_deg``; read-only), the plant's own and independent of the solver's.
It starts at rest at ``z0_deg`` (under gravity: the static equilibrium there).

Commands: std_msgs/Float64MultiArray on ``command_topic`` ('' =
``/velocity_controller/commands`` for ANCF, ``/effort_controller/commands`` for the
two-link arm; ros2_control's forward_command_controller convention, one value per
actuated joint). Each command is held until the next (an ideal actuator, zero-order
hold). A command stamped with its sample time (``layout.dim[0].label``
'sample_time_ns:<ns>', the player's ``lead`` mode) is queued and takes effect at the
step that starts at that time; in lockstep the plant then waits only while the
command for the current step has not arrived. An unstamped command applies at once and
voids what was queued (the serial lockstep goes on so after its stamped sample 0).
A command that says which sample of a
stream it is ('sample:<k>/<n>' in the same label, ';'-separated; the player always
does) lets the plant count the stream exactly: k = 0 begins one, a later k of the same
stream resumes it (also after a stall that ended the lockstep), indices skipped are
counted missing, and the lockstep ends at once after the last (k = n - 1). A command
labelled 'stream:end' (the player's ~/stop) is no sample: its u applies at once, what
was sent ahead is dropped, and the lockstep ends. ``~/reset`` keeps a stamped stream
stamped. Non-finite or wrong-length commands are rejected with a warning and the last good
command stays.

Out: ``/clock`` (rosgraph_msgs/Clock, every ``step``; idle: every
``publish_period``), ``/joint_states`` (sensor_msgs/JointState: two-link alpha,
beta; ANCF the actuated root joint gamma), ``~/output`` (sensor_msgs/JointState,
name ``z``, position = the output z [rad], stamped: the tip angle seen from the
joint), ``~/beam`` (visualization_msgs/Marker
LINE_STRIP of the arm's centreline in frame ``frame_id``), ``/diagnostics``
(achieved real-time factor; ``commands_received`` since start and
``stream_commands_received`` since the current stream began, which a complete
run matches to the player's ``samples_sent``, ``stream_commands_missing``,
``stream_commands_late`` (stamped commands that came after their step: applied late or
never) and ``stream_lockstep_timeouts``, which a complete run has at 0; at least every second
and at once when a lockstep stream ends), ``~/arm`` (std_msgs/String, latched: JSON of the
plant's own physical parameters, params.py names, so a recording says which arm
was driven). Service ``~/reset`` (Trigger): back to rest at
``z0_deg`` with a zero command; time keeps running (ROS time never goes back).

Stepping: ``real_time_factor`` 1.0 = real time; 0 = as fast as possible. In
``lockstep`` mode, while commands are arriving, each step waits (at most
``lockstep_timeout`` s of wall time, default 5 s: longer than the 3 s in which
Fast DDS sends again a sample its transport dropped) for the command of that step,
so a player that answers each ``/clock`` tick with one command (player_node with
use_sim_time at rate = 1/``step``) is met exactly however busy the machine is. In
an indexed stream a wait that runs out ends the lockstep (the plant runs on under
the held command, warns, and counts it in ``stream_lockstep_timeouts``); the next
command of the same stream resumes it. An indexed stream ends at its last sample (or
'stream:end'), any other one when no command came for ``lockstep_timeout``: that
end is not counted, and the next command begins a new count.
When a stream begins, the plant first holds time until the commands answering
the ticks it published while running free have all arrived (20 ms of silence),
so that every later command is the answer to the latest tick; pacing goes on from
the end of that hold. In a stream (lockstep, or stamped commands sent ahead) a step
up to LATE_LIMIT_STAMPED late (a lockstep wait, a thread that woke late) is caught
up: the next steps follow at once until sim time is back on the wall clock. Later
than that, and outside a stream later than min(one step, 1 ms), the pacing
restarts from now.

Idle: at rest under a zero command and with no lockstep stream, nothing changes;
the plant does not integrate and ticks only every ``publish_period`` (a command
wakes it at once, still at the tick the player answered). A plant that moves
(after a stream, until it is at rest again) integrates every step.

Commands: the loop thread takes them itself (a hidden node ``_<name>_commands`` in the
same namespace holds the subscription, spun by the loop thread while it waits or
paces), so no hand-off between threads sits in the lockstep's round trip.

Scheduling: ``thread_priority`` (default 0 = ordinary; opt-in) runs the node's
threads in SCHED_FIFO, the loop only while a paced stream runs (a loop that cannot
keep pace must not hold a CPU at FIFO), and the garbage collector's start-up
objects are frozen; see ``stableinv_ros.nodes._rt``.
"""
from __future__ import annotations

import bisect
import json
import math
import sys
import threading
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker

from .. import params as P
from ..errors import StableInvError
from ..params import Param
from ..models.factory import make_model
from ..recording.stream import command_ends_stream, command_sample_index, command_sample_time
from ..recording.views import joint_view, shape_points
from ..simulation import Simulator, default_step
from ._main import EXECUTORS, chosen_executor, executor_param, run_node
from ._params import check_topic_name, declare, freeze_use_sim_time
from ._qos import LATCHED, STREAM
from ._rt import PRIORITY_HELP, realtime_node, set_fifo, set_ordinary

ENTER_SILENCE = 0.02  # [s] wall time without commands that ends the entry hold
LATE_LIMIT = 1e-3     # [s] wall time: later than this (or a step) restarts the pacing
#: in a stream (lockstep or stamped commands) a late step is caught up: sim time is what
#: the commands follow, so a short burst of steps is harmless; only a longer stall
#: restarts the pacing
LATE_LIMIT_STAMPED = 0.05
#: [s] default lockstep_timeout: longer than the 3 s heartbeat period of Fast DDS's
#: reliable writers, after which a sample the transport dropped is sent again; a stream
#: whose player says which sample is its last ends there at once, not after this wait
LOCKSTEP_TIMEOUT = 5.0
#: reliable KEEP_LAST queue of the command subscription: a player sends everything due
#: in one burst (the start of a stream when its first answer came late, a resume after
#: a stall); a burst beyond the queue lost its oldest samples (100: 150 sent, 101 kept)
COMMAND_DEPTH = 20000
STOP_SLICE = 0.1      # [s] longest wait for a command between two looks at the stop flag
#: [s] a stamped command for a sample time further than this after the plant's time is
#: refused (the player sends at most ``lead`` <= 10000 samples ahead, 10 s at 1 kHz);
#: one stamped for 2e9 s had taken the queue's front, so that no later command applied
STAMP_AHEAD_MAX = 60.0
COMMAND_TOPICS = {'velocity': '/velocity_controller/commands',
                  'torque': '/effort_controller/commands'}

PARAMS = (
    Param('model', str, 'ancf', choices=('ancf', 'two_arm'), help='plant model', group='plant'),
    Param('elements', int, 10, '', P.get('elements').min, P.get('elements').max,
          help='number of ANCF elements of the plant', group='plant'),
    Param('step', float, 0.001, 's', 1e-5, 0.1,
          help='time step of the plant loop (clock period; input held over it)', group='plant'),
    Param('substeps', int, 0, '', 0, 100,
          help='integrator steps per plant step; 0 = automatic: the fewest that keep the '
               "integrator step within the model's default (ANCF 5 ms, two-link 1 ms)",
          group='plant'),
    Param('real_time_factor', float, 1.0, '', 0.0, 1000.0,
          help='simulated seconds per wall second; 0 = as fast as possible', group='plant'),
    Param('lockstep', bool, False, help='while commands arrive, wait for one each step',
          group='plant'),
    Param('lockstep_timeout', float, LOCKSTEP_TIMEOUT, 's', 0.0, 60.0,
          help='longest wall-time wait for a command in lockstep mode', group='plant'),
    Param('command_topic', str, '', help="'' = by input kind (velocity/effort controller)",
          group='plant'),
    Param('publish_period', float, 0.01, 's', 1e-4, 10.0,
          help='period of /joint_states and ~/output (sim time)', group='plant'),
    Param('marker_period', float, 0.05, 's', 1e-3, 10.0,
          help='period of the ~/beam marker (sim time)', group='plant'),
    Param('z0_deg', float, 0.0, 'deg', -180.0, 180.0, help='output of the rest state at start',
          group='plant'),
    Param('frame_id', str, 'world', help='frame of the marker', group='plant'),
    Param('thread_priority', int, 0, '', 0, 99, help=PRIORITY_HELP, group='plant'),
    Param('clock_divider', int, 1, '', 1, 1000,
          help='while stamped commands (sent ahead by the player) stream: publish /clock '
               'every this many steps (and whenever it waits for one); below the player '
               'lead it costs no round trip', group='plant'),
    executor_param('plant'),
)
#: the plant's own arm: the physical parameters of params.py (same names as the
#: solver node's, set independently, so a run can invert one arm and drive another)
ARM = tuple(P.get(n) for n in P.ARM_NAMES if n != 'elements')


def _time_msg(seconds: float) -> Time:
    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class PlantNode(Node):
    def __init__(self, **kwargs):
        super().__init__('plant_node', **kwargs)
        ro = ('model', 'elements', 'command_topic', 'step', 'substeps', 'frame_id',
              'thread_priority', 'executor') + tuple(p.name for p in ARM)
        self._table = declare(self, PARAMS + ARM, read_only=ro)
        check_topic_name(self, 'command_topic')
        if self.get_parameter('use_sim_time').value:
            self.get_logger().warn('plant_node owns the clock: use_sim_time is ignored')
            self.set_parameters([rclpy.parameter.Parameter('use_sim_time', value=False)])
        freeze_use_sim_time(self)
        g = self.get_parameter
        self.model = make_model({p: g(p).value for p in ('model', 'elements', *P.ARM_NAMES)})
        self.h = g('step').value
        # held input: it jumps at plant steps only, which are integrator step ends
        substeps = g('substeps').value or math.ceil(self.h / default_step(self.model) - 1e-9)
        self._sim = Simulator(self.model, step=self.h / substeps)
        self._lock = threading.Lock()
        self._cmd_event = threading.Event()
        self._u = np.zeros(self.model.m)
        self.commands_received = 0
        self.stream_commands_received = 0   # since the current (or last) stream began
        self.stream_commands_missing = 0    # indexed streams: samples that never came
        self.stream_commands_late = 0       # stamped: came after their step had passed
        self.stream_lockstep_timeouts = 0   # waits for a sample that ran out (lockstep broken)
        self.commands_rejected = 0
        self._streaming = False
        self._entering = False
        self._seq_total = None     # indexed stream ('sample:<k>/<n>'): n, else None
        self._seq_next = 0         # the index the next command of the stream should have
        self._seq_end = False      # its last sample (k = n - 1) has come
        self._queue = []   # stamped commands (sample time [s], u), sorted by sample time
        self._latest_stamp = -np.inf        # newest stamped sample time of this stream [s]
        self._last_cmd_wall = time.monotonic()
        self._clock_t = None       # sim time of the last /clock tick
        self._reset_state(0.0)
        topic = g('command_topic').value or COMMAND_TOPICS[self.model.input_kind]
        # The commands are taken by the loop thread itself, from a hidden node of its
        # own (README "Executors"): the hand-off from the executor thread cost 0.12 ms
        # of each 1.2 ms lockstep step.
        self._cmd_node = rclpy.create_node(f'_{self.get_name()}_commands',
                                           namespace=self.get_namespace(),
                                           context=self.context)
        self._cmd_node.create_subscription(Float64MultiArray, self.resolve_topic_name(topic),
                                           self._on_command, COMMAND_DEPTH)
        self._cmd_exec = EXECUTORS[g('executor').value](context=self.context)
        self._cmd_exec.add_node(self._cmd_node)
        from ..models.factory import params_of
        self._arm_pub = self.create_publisher(String, '~/arm', LATCHED)
        self._arm_pub.publish(String(data=json.dumps(params_of(self.model))))
        self._clock_pub = self.create_publisher(Clock, '/clock', STREAM)
        self._js_pub = self.create_publisher(JointState, '/joint_states', STREAM)
        self._z_pub = self.create_publisher(JointState, '~/output', STREAM)
        self._marker_pub = self.create_publisher(Marker, '~/beam', STREAM)
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.rtf = float('nan')
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='plant_loop', daemon=True)
        self._thread.start()
        self.get_logger().info(
            f'{self.model.name} plant ({self.model.input_kind} input on {topic}), '
            f'step {self.h:g} s, real-time factor {g("real_time_factor").value:g}')

    # -- state --------------------------------------------------------------------
    def _reset_state(self, t0):
        z0 = np.radians(np.full(self.model.m, self.get_parameter('z0_deg').value))
        q0, mu0 = self.model.static_state(z0)
        # at rest until commands come: a velocity input 0, a torque input the holding
        # torque of the rest (under gravity; with u = 0 the two-link arm fell while the
        # plant waited for the stream)
        self._u = (mu0[self.model.nc:].copy() if self.model.input_kind == 'torque'
                   else np.zeros(self.model.m))
        self._sim.reset(q0, None, t0, u0=self._u)
        self._u_good = self._u      # the command of the last step that worked
        self._queue.clear()    # _latest_stamp stays: a stamped stream goes on stamped
        self._next_pub = t0
        self._next_marker = t0

    @property
    def loop_thread_id(self):
        return self._thread.native_id

    @property
    def t(self) -> float:
        return self._sim.t

    @property
    def z(self):
        with self._lock:
            return self._sim.z.copy()

    def _reject(self, why: str):
        self.commands_rejected += 1
        self.get_logger().warn(f'command rejected ({why}); holding the last good command',
                               throttle_duration_sec=1.0)

    def _on_command(self, msg):
        u = np.asarray(msg.data, dtype=float)
        if u.shape != (self.model.m,) or not np.all(np.isfinite(u)):
            self._reject(f'{len(msg.data)} values, expected {self.model.m}'
                         if u.shape != (self.model.m,) else f'non-finite values {list(msg.data)}')
            return
        stamp = command_sample_time(msg)
        seq = command_sample_index(msg)
        with self._lock:
            if stamp is not None and stamp * 1e-9 > self._sim.t + STAMP_AHEAD_MAX:
                self._reject(f'stamped for t = {stamp * 1e-9:.6g} s, more than '
                             f'{STAMP_AHEAD_MAX:g} s after the plant time {self._sim.t:.6g} s')
                return
            self._last_cmd_wall = time.monotonic()
            self.commands_received += 1
            if command_ends_stream(msg):
                # the player stopped: this command now, nothing sent ahead applies, and
                # the lockstep ends (no wait of lockstep_timeout); it is not a sample
                self._u = u
                self._drop_queued()
                self._seq_end = True
                self._cmd_event.set()
                return
            if not self._streaming:
                # unstamped commands answer ticks: hold until the backlog is answered
                self._entering = stamp is None
            if self._begins_stream(seq):
                self.stream_commands_received = 0
                self.stream_commands_missing = 0
                self.stream_commands_late = 0
                self.stream_lockstep_timeouts = 0
                self._seq_total, self._seq_next, self._seq_end = (
                    seq[1] if seq else None), 0, False
                if seq is not None:   # what an earlier stream sent ahead is void
                    self._drop_queued()
            if stamp is None:
                # now, and what was sent ahead is void: the serial lockstep after its
                # stamped sample 0, or a controller that takes over
                self._u = u
                self._drop_queued()
            else:            # sent ahead (player lead): applied at its sample time
                bisect.insort(self._queue, (stamp * 1e-9, u), key=lambda e: e[0])
                self._latest_stamp = max(self._latest_stamp, stamp * 1e-9)
            if seq is not None:
                k, n = seq
                self.stream_commands_missing += max(0, k - self._seq_next)
                self._seq_next = max(self._seq_next, k + 1)
                self._seq_end = self._seq_end or k == n - 1
            self.stream_commands_received += 1
            self._streaming = True
        self._cmd_event.set()

    def _drop_queued(self):
        """The commands sent ahead are void, and the stream is stamped no more."""
        self._queue.clear()
        self._latest_stamp = -np.inf

    def _begins_stream(self, seq) -> bool:
        """Does a command with index ``seq`` ((k, n) or None) begin a new stream? An
        indexed one does at k = 0, or when it is not the next of the stream known (a
        stream whose start never came); a later sample of the same stream resumes it,
        also after a stall that ended the lockstep, and keeps its counts. Without an
        index, the first command after the end of a stream begins one, and so does
        one that takes over from an indexed stream."""
        if seq is None:
            return not self._streaming or self._seq_total is not None
        k, n = seq
        return k == 0 or not (self._seq_total == n and k >= self._seq_next)

    def _on_reset(self, request, response):
        with self._lock:
            self._reset_state(self._sim.t)
        response.success = True
        response.message = f'reset to rest at z0 = {self.get_parameter("z0_deg").value:g} deg'
        return response

    # -- loop ------------------------------------------------------------------------
    def _wait_command(self, timeout: float) -> bool:
        """Take commands (this thread runs their callback) until one has come since the
        last clear or ``timeout`` s passed; whether one came."""
        end = time.monotonic() + timeout
        while not self._cmd_event.is_set():
            left = end - time.monotonic()
            if left <= 0 or self._stop.is_set() or not self.context.ok():
                return self._cmd_event.is_set()
            # in slices, so that destroy_node is not kept waiting for lockstep_timeout
            self._cmd_exec.spin_once(timeout_sec=min(left, STOP_SLICE))
        return True

    def _sleep_until(self, due: float):
        """Pace to ``due`` (monotonic), taking the commands that arrive meanwhile."""
        while self.context.ok():
            left = due - time.monotonic()
            if left <= 0:
                return
            self._cmd_exec.spin_once(timeout_sec=left)

    def _idle(self, lockstep: bool) -> bool:
        """At rest with no lockstep stream running: nothing changes. A velocity input: under
        u = 0 (any other moves the joint). A torque input: under the command of the last
        step (v and v' ~ 0 there: u = 0, or under gravity the holding torque); a command
        that came since is not at rest until a step has taken it."""
        with self._lock:
            held = (not np.any(self._u) if self._sim.velocity
                    else np.array_equal(self._u, self._u_good))
            return (not (lockstep and self._streaming) and held
                    and not self._queue and self._sim.at_rest())

    def _stamped_due(self) -> bool:
        """Stamped commands: is the one for the step starting now here (or a later one)?"""
        with self._lock:
            return self._latest_stamp >= self._sim.t - 0.5 * self.h

    def _apply_stamped(self):
        """Take the newest queued command whose sample time has come (<= t + h/2). Those
        whose step had passed before they came (< t - h/2) count as late: applied late,
        or never where a newer one is due too."""
        k = bisect.bisect_right(self._queue, self._sim.t + 0.5 * self.h, key=lambda e: e[0])
        if k:
            self.stream_commands_late += bisect.bisect_left(
                self._queue, self._sim.t - 0.5 * self.h, hi=k, key=lambda e: e[0])
            self._u = self._queue[k - 1][1]
            del self._queue[:k]

    def _take_queued(self):
        """Take the commands already delivered. A plant kept off the CPU past the end
        of its wait must not call a stream stalled whose next command waits in its queue."""
        for _ in range(COMMAND_DEPTH):
            seen = self.commands_received + self.commands_rejected
            self._cmd_exec.spin_once(timeout_sec=0.0)
            if self.commands_received + self.commands_rejected == seen:
                return

    def _end_stream(self, timed_out: bool):
        """The lockstep of this stream ends: at its last sample, or (``timed_out``) when
        the next one did not come within ``lockstep_timeout``. Then the plant runs on
        under the held command; a later sample of the same stream resumes it."""
        with self._lock:
            self._streaming = False
            self._latest_stamp = -np.inf
            if timed_out:
                self.stream_lockstep_timeouts += 1
        if timed_out:
            self.get_logger().warn(
                f'no command for sample {self._seq_next} of {self._seq_total} within '
                f'lockstep_timeout = {self.get_parameter("lockstep_timeout").value:g} s: '
                f'running on without it at t = {self._sim.t:.4f} s (the lockstep of this '
                'stream is broken)')
        self._report()   # the stream's final count, at once

    def _idle_span(self) -> float:
        """Sim time between the ticks of an idle plant: publish_period in whole steps."""
        return max(1, round(self.get_parameter('publish_period').value / self.h)) * self.h

    def _loop(self):
        g = self.get_parameter
        anchor_wall, anchor_sim = time.monotonic(), self._sim.t
        rtf_wall, rtf_sim = anchor_wall, anchor_sim
        self._publish(force=True)
        last_rtf, fifo = None, False
        while not self._stop.is_set() and self.context.ok():
            rtf, lockstep = g('real_time_factor').value, g('lockstep').value
            if rtf != last_rtf:   # a new factor counts from now, without a jump
                anchor_wall, anchor_sim, last_rtf = time.monotonic(), self._sim.t, rtf
            # Real-time scheduling only while a paced stream runs: a loop that cannot
            # keep pace (or runs as fast as possible) must not hold a CPU at FIFO.
            want_fifo = rtf > 0 and self._streaming and g('thread_priority').value > 0
            if want_fifo != fifo:
                fifo = set_fifo(g('thread_priority').value, self.get_logger()) \
                    if want_fifo else set_ordinary()
            idle = self._idle(lockstep)
            span = self._idle_span() if idle else self.h
            due = anchor_wall + (self._sim.t + span - anchor_sim) / rtf if rtf > 0 else 0.0
            now = time.monotonic()
            if idle:
                # Nothing moves: no integration, a tick every publish_period. A command
                # wakes the plant at once, still at the tick the player answered.
                wait = due - now if rtf > 0 else span
                if wait > 0 and self._wait_command(wait):
                    self._cmd_event.clear()
                    anchor_wall, anchor_sim = time.monotonic(), self._sim.t
                    continue
            elif rtf > 0 and due - now > 0:
                self._sleep_until(due)
            held = False
            if lockstep and self._streaming:
                if self._entering:
                    # The first commands of a stream answer ticks published while the plant
                    # ran free. Hold time until the player has answered them all, so that
                    # from here on each command is the answer to the latest tick.
                    # 20 ms of silence counted from the last command's arrival (not from
                    # the end of this step's sleep: that made the first period 30 ms at
                    # 100 Hz instead of ~20).
                    self._entering = False
                    held = True       # the hold is not lateness: pace on from its end
                    while True:
                        left = self._last_cmd_wall + ENTER_SILENCE - time.monotonic()
                        if left <= 0:
                            break
                        self._wait_command(left)
                        self._cmd_event.clear()
                elif self._latest_stamp > -np.inf:
                    # stamped commands (sent ahead): wait only while the one for this
                    # step has not arrived, not a round trip per step
                    end = time.monotonic() + g('lockstep_timeout').value
                    while not self._stamped_due():
                        if self._seq_end:      # its last sample is applied: it is over
                            self._end_stream(timed_out=False)
                            break
                        if self._latest_stamp == -np.inf:
                            break     # an unstamped command came: it applies at this step
                        # the tick the player answers with what is due next (with
                        # clock_divider above lead it was never sent: every wait ran out)
                        self._publish_clock()
                        left = end - time.monotonic()
                        if left <= 0 or not self._wait_command(left):
                            if self._stop.is_set() or not self.context.ok():
                                break              # shutting down: no stall
                            self._take_queued()
                            # (a queued unstamped command is the serial lockstep's next)
                            if not self._stamped_due() and self._latest_stamp > -np.inf:
                                self._end_stream(timed_out=self._seq_total is not None
                                                 and not self._seq_end)
                            break
                        self._cmd_event.clear()
                elif self._seq_end:
                    # the serial lockstep's last command is in: this step is its last
                    self._end_stream(timed_out=False)
                elif (not self._wait_command(g('lockstep_timeout').value)
                      and not self._stop.is_set() and self.context.ok()):
                    self._take_queued()
                    if not self._cmd_event.is_set():
                        self._end_stream(timed_out=self._seq_total is not None)
            now = time.monotonic()
            if rtf <= 0:
                anchor_wall, anchor_sim = now, self._sim.t
                # As fast as possible: take what commands are there, and let the
                # executor thread take the GIL, else it cannot even reach spin()
                # (measured: > 8 s).
                self._cmd_exec.spin_once(timeout_sec=0.0)
                time.sleep(0)
            elif held or now - due > (LATE_LIMIT_STAMPED if self._latest_stamp > -np.inf
                                      or (lockstep and self._streaming)
                                      else min(span / rtf, LATE_LIMIT)):
                # Late by more than the limit (or after the entry hold): this step
                # happens now and the next one a step from now. In a stream (lockstep or
                # stamped commands) a step up to LATE_LIMIT_STAMPED late is caught up
                # instead: sim time is what the commands follow, each tick is still
                # answered by its own command, and a lockstep that never caught up
                # drifted behind the wall clock for good (RTF mean 0.92-0.975). Outside
                # a stream a tick is a wall-clock tick: there a late one restarts.
                anchor_wall, anchor_sim = now, self._sim.t + span
            self._cmd_event.clear()
            with self._lock:
                if idle:
                    self._sim.hold(self._sim.t + span)
                else:
                    self._apply_stamped()
                    self._advance()
            self._publish()
            now = time.monotonic()
            if now - rtf_wall >= 1.0:
                self.rtf = (self._sim.t - rtf_sim) / (now - rtf_wall)
                rtf_wall, rtf_sim = now, self._sim.t
                self._report()

    def _advance(self):
        """One plant step under the held command (the lock held). A step that fails
        (a command the arm cannot follow, e.g. 1e6 rad/s: the integrator diverges) is
        undone: the state goes back to before it and the command of the last step that
        worked is held again, the failed one counted as rejected. Only when that one fails
        too does the plant go back to rest (it lost the state before, whatever the cause)."""
        before = self._sim.state()
        try:
            self._sim.advance(self._sim.t + self.h, self._u)
            self._u_good = self._u
            return
        except StableInvError as exc:
            failed = exc
        self._sim.restore(before)
        if not np.array_equal(self._u, self._u_good):
            self._reject(f'the arm cannot follow u = {list(self._u)}: {failed}')
            self._u = self._u_good
            try:
                self._sim.advance(self._sim.t + self.h, self._u)
                return
            except StableInvError as exc:
                failed = exc
        self.get_logger().error(f'simulation failed ({failed}); resetting to rest')
        self._reset_state(self._sim.t + self.h)

    def _publish_clock(self):
        """A /clock tick at the plant's time, unless one went out at that time already."""
        t = self._sim.t
        if t != self._clock_t:
            try:
                self._clock_pub.publish(Clock(clock=_time_msg(t)))
            except Exception:  # noqa: BLE001 - the context went down under us
                if self.context.ok():
                    raise
                return
            self._clock_t = t

    def _publish(self, force=False):
        with self._lock:
            t, q, v, z = self._sim.t, self._sim.q, self._sim.v, self._sim.z
        stamp = _time_msg(t)
        try:
            # every step, except while a stream of stamped commands (sent ahead) runs:
            # then every clock_divider steps is enough for the player to keep its lead
            every = self.get_parameter('clock_divider').value if self._latest_stamp > -np.inf \
                else 1
            self._clock_count = getattr(self, '_clock_count', 0) + 1
            if force or every <= 1 or self._clock_count % every == 0:
                self._publish_clock()
            if force or t >= self._next_pub - 1e-9:
                self._next_pub = t + self.get_parameter('publish_period').value
                names, pos, vel = joint_view(self.model, q, v)
                js = JointState(name=names, position=pos, velocity=vel)
                js.header.stamp = stamp
                self._js_pub.publish(js)
                out = JointState(name=['z'] if self.model.m == 1 else
                                 [f'z{i}' for i in range(self.model.m)],
                                 position=[float(x) for x in z])
                out.header.stamp = stamp
                self._z_pub.publish(out)
            if force or t >= self._next_marker - 1e-9:
                self._next_marker = t + self.get_parameter('marker_period').value
                self._marker_pub.publish(self._marker(q, stamp))
        except Exception:  # noqa: BLE001 - the context went down under us
            if self.context.ok():
                raise

    def _marker(self, q, stamp):
        mk = Marker(ns='beam', id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
        mk.header.frame_id = self.get_parameter('frame_id').value
        mk.header.stamp = stamp
        mk.pose.orientation.w = 1.0
        mk.scale.x = 0.01
        mk.color.r, mk.color.g, mk.color.b, mk.color.a = 0.1, 0.4, 0.9, 1.0
        mk.points = [Point(x=float(x), y=float(y), z=float(zz))
                     for x, y, zz in shape_points(self.model, q)]
        return mk

    def _report(self):
        st = DiagnosticStatus(name='plant_node: simulation', hardware_id='plant_node',
                              level=DiagnosticStatus.OK)
        st.message = f't = {self._sim.t:.3f} s, real-time factor {self.rtf:.3f}'
        st.values = [KeyValue(key='sim_time_s', value=f'{self._sim.t:.6f}'),
                     KeyValue(key='real_time_factor', value=f'{self.rtf:.4f}'),
                     KeyValue(key='commands_received', value=str(self.commands_received)),
                     KeyValue(key='stream_commands_received',
                              value=str(self.stream_commands_received)),
                     KeyValue(key='stream_commands_missing',
                              value=str(self.stream_commands_missing)),
                     KeyValue(key='stream_lockstep_timeouts',
                              value=str(self.stream_lockstep_timeouts)),
                     KeyValue(key='stream_commands_late',
                              value=str(self.stream_commands_late)),
                     KeyValue(key='streaming', value=str(self._streaming).lower()),
                     KeyValue(key='commands_rejected', value=str(self.commands_rejected))]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = _time_msg(self._sim.t)
        try:
            self._diag.publish(msg)
        except Exception:  # noqa: BLE001
            if self.context.ok():
                raise

    def destroy_node(self):
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._cmd_exec.shutdown(timeout_sec=1.0)
        self._cmd_node.destroy_node()
        return super().destroy_node()


def main(args=None):
    def before_spin(node):
        # the executor (this thread) serves services and parameters; the loop thread
        # takes the commands and sets its own policy (ordinary at real_time_factor 0)
        realtime_node(node, exclude=(node.loop_thread_id,))

    # the ``executor`` parameter: EventsExecutor by default (lockstep RTF 0.9-0.95
    # against 0.65-0.83 with the SingleThreadedExecutor), always in spin_once loops
    # (its spin() busy-looped in a node with a second Python thread: README "Executors")
    return run_node('plant_node', PlantNode, chosen_executor, before_spin, args)


if __name__ == '__main__':
    sys.exit(main())
