"""The nodes in one process over DDS: services, parameters, latched result, bad input."""
from __future__ import annotations

import contextlib
import threading
import time

import numpy as np
import pytest
from conftest import wait_until

pytestmark = pytest.mark.timeout(120)


def _call(node, client, timeout=30.0, request=None):
    """Call a service from a node spun elsewhere; bounded wait."""
    from std_srvs.srv import Trigger
    assert client.wait_for_service(timeout_sec=10.0), f'{client.srv_name} not available'
    fut = client.call_async(request or Trigger.Request())
    assert wait_until(fut.done, timeout), f'{client.srv_name}: no answer in {timeout} s'
    return fut.result()


def _solver(ctx, tmp_path, **params):
    from rclpy.parameter import Parameter
    from stableinv_ros.nodes.solver_node import SolverNode
    params.setdefault('model', 'two_arm')
    params.setdefault('cache_dir', str(tmp_path / 'cache'))
    return SolverNode(context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                        for k, v in params.items()])


def _feedforward_file(ros_context, tmp_path):
    """A two-link feedforward solved by a solver node, written to tmp_path/ff.npz."""
    res = _solver(ros_context, tmp_path)
    assert res.compute()[0]
    path = res.last_result.save_npz(tmp_path / 'ff.npz')
    res.destroy_node()
    return path


def _set(node_client, name, value):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return node_client(req).results[0]


def test_solver_parameters_have_ranges_and_refuse_bad_values(ros_context, spinner, tmp_path):
    import rclpy
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import SetParameters
    solver = _solver(ros_context, tmp_path)
    d = solver.describe_parameter('step')
    assert d.type == ParameterType.PARAMETER_DOUBLE
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == \
        (1e-4, 0.2)
    assert solver.describe_parameter('max_iter').integer_range[0].to_value == 500
    assert 'one of' in solver.describe_parameter('bc').additional_constraints
    client = rclpy.create_node('param_client', context=ros_context)
    spinner(solver, client)
    cli = client.create_client(SetParameters, '/solver_node/set_parameters')
    call = lambda req: _call(client, cli, request=req)  # noqa: E731
    bad = [('step', 0.5, 'out of range'), ('step', 'big', 'type'), ('bc', 'other', 'one of'),
           ('max_iter', 0, 'out of range'), ('tol', 1e-14, 'tol must be > 1e-14'),
           ('model', 'three_arm', 'one of')]
    for name, value, why in bad:
        r = _set(call, name, value)
        assert not r.successful and why in r.reason, (name, value, r.reason)
    assert solver.get_parameter('step').value == 0.01        # last good value kept
    r = _set(call, 'z_end_deg', 20.0)
    assert r.successful and solver.get_parameter('z_end_deg').value == 20.0



def test_every_arm_and_trajectory_parameter_is_validated_over_dds(ros_context, spinner,
                                                                   tmp_path):
    """ros2 param set of each new parameter: out of range, wrong type and NaN refused
    with the reason, the last good value kept; a good value taken."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from stableinv_ros import params as P
    solver = _solver(ros_context, tmp_path)
    client = rclpy.create_node('arm_param_client', context=ros_context)
    spinner(solver, client)
    cli = client.create_client(SetParameters, '/solver_node/set_parameters')
    call = lambda req: _call(client, cli, request=req)  # noqa: E731
    for name in [n for n in P.ARM_NAMES if n != 'elements']:
        p = P.get(name)
        for value in (p.max * 10 + 1, 'heavy', float('nan')):
            r = _set(call, name, value)
            assert not r.successful and (name in r.reason or 'type' in r.reason
                                         or 'out of range' in r.reason), (name, value, r.reason)
        assert solver.get_parameter(name).value == p.default
        good = p.default + 0.5 * ((p.max if p.max < 1e3 else 2 * p.default + 1) - p.default)
        assert _set(call, name, float(good)).successful, name
    for name, value, why in (('waypoints_deg', [0.0, 400.0], 'waypoints_deg[1]'),
                             ('waypoints_deg', [0.0], '2 to 100 items'),
                             ('segment_durations', [float('nan')], 'segment_durations[0]'),
                             ('dwell_times', [-1.0], 'dwell_times[0]'),
                             ('waypoints_deg', 'up', 'type'),
                             ('trajectory', 'spiral', 'one of')):
        r = _set(call, name, value)
        assert not r.successful and why in r.reason, (name, value, r.reason)
    assert _set(call, 'waypoints_deg', [0.0, 20.0, -10.0]).successful
    assert list(solver.get_parameter('waypoints_deg').value) == [0.0, 20.0, -10.0]
    # whole numbers for float parameters (`ros2 param set ... 20`): taken as floats, and
    # still range-checked with the project's reason (rclpy refused them by type)
    assert _set(call, 'z_end_deg', 20).successful
    v = solver.get_parameter('z_end_deg').value
    assert v == 20.0 and isinstance(v, float)
    assert _set(call, 'waypoints_deg', [0, 10, 5]).successful
    assert list(solver.get_parameter('waypoints_deg').value) == [0.0, 10.0, 5.0]
    r = _set(call, 'z_end_deg', 400)
    assert not r.successful and 'z_end_deg' in r.reason, r.reason
    assert solver.get_parameter('z_end_deg').value == 20.0


def test_plant_is_its_own_arm_and_says_so_on_a_latched_topic(ros_context, spinner):
    import json

    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from std_msgs.msg import String
    from stableinv_ros.nodes.plant_node import PlantNode
    from stableinv_ros.nodes.solver_node import LATCHED
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('elements', value=3), Parameter('tip_mass', value=2.0),
        Parameter('gravity', value=9.81), Parameter('real_time_factor', value=0.0)])
    assert plant.model.tip_mass == 2.0 and plant.model.gravity == 9.81
    client = rclpy.create_node('arm_client', context=ros_context)
    got = []
    client.create_subscription(String, '/plant_node/arm', got.append, LATCHED)
    spinner(plant, client)
    assert wait_until(lambda: got, 10.0)
    arm = json.loads(got[0].data)
    assert (arm['elements'], arm['tip_mass'], arm['gravity']) == (3, 2.0, 9.81)
    cli = client.create_client(SetParameters, '/plant_node/set_parameters')
    r = _set(lambda req: _call(client, cli, request=req), 'tip_mass', 1.0)
    assert not r.successful and 'read-only' in r.reason
    # it rests in its sagged static equilibrium: z stays at z0 = 0
    time.sleep(0.5)
    q = plant._sim.q.copy()
    assert np.abs(q - plant.model.equilibrium(0.0)).max() < 1e-9


def test_a_trajectory_on_desired_output_is_checked_and_used_by_the_next_compute(
        ros_context, spinner, tmp_path):
    import json

    import rclpy
    from builtin_interfaces.msg import Duration
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from stableinv_ros.nodes.solver_node import LATCHED
    from stableinv_ros.trajectories import RestToRest

    def trajectory(t, z):
        msg = JointTrajectory(joint_names=['z'])
        for tk, zk in zip(t, z):
            ns = int(round(tk * 1e9))
            msg.points.append(JointTrajectoryPoint(positions=[float(zk)], time_from_start=
                                                   Duration(sec=ns // 10 ** 9,
                                                            nanosec=ns % 10 ** 9)))
        return msg

    solver = _solver(ros_context, tmp_path)
    client = rclpy.create_node('traj_client', context=ros_context)
    diags, problems = [], []
    client.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 100)
    client.create_subscription(String, '/solver_node/problem', problems.append, LATCHED)
    pub = client.create_publisher(JointTrajectory, '/solver_node/desired_output', LATCHED)
    spinner(solver, client)
    cli = client.create_client(Trigger, '/solver_node/compute')
    t = np.linspace(0.0, 1.2, 121)
    z_d = RestToRest.from_degrees(0.0, 25.0, 1.2)(t)[:, 0]
    pub.publish(trajectory(t[:80], z_d[:80]))          # cut mid-motion: not at rest
    assert wait_until(lambda: any('not at rest' in s.message for d in diags
                                  for s in d.status), 10.0)
    assert solver.get_parameter('trajectory').value == 'rest_to_rest'
    pub.publish(trajectory(t, z_d))
    assert wait_until(lambda: solver.get_parameter('trajectory').value == 'samples', 10.0)
    r = _call(client, cli)
    assert r.success, r.message
    res = solver.last_result
    assert res.meta['trajectory']['kind'] == 'samples'
    assert np.degrees(res.z_d[-1, 0]) == pytest.approx(25.0, abs=1e-9)
    assert wait_until(lambda: problems, 10.0)
    assert json.loads(problems[-1].data)['trajectory'] == 'samples'
    # a different trajectory is a different request: not answered from the cache
    pub.publish(trajectory(t, 0.5 * z_d))
    assert wait_until(lambda: solver._samples is not None
                      and abs(solver._samples.zf[0] - 0.5 * z_d[-1]) < 1e-12, 10.0)
    r = _call(client, cli)
    assert r.success and '(from cache)' not in r.message
    assert np.degrees(solver.last_result.z_d[-1, 0]) == pytest.approx(12.5, abs=1e-9)

def test_compute_publishes_a_latched_feedforward_and_caches_it(ros_context, spinner, tmp_path):
    import rclpy
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory
    from stableinv_ros.nodes.solver_node import LATCHED
    solver = _solver(ros_context, tmp_path)
    client = rclpy.create_node('client', context=ros_context)
    spinner(solver, client)
    cli = client.create_client(Trigger, '/solver_node/compute')
    r = _call(client, cli)
    assert r.success, r.message
    assert 'Newton iterations' in r.message and 'residual' in r.message and 'dT' in r.message
    est = float(r.message.split('error estimate ')[1].split(',')[0])
    assert 0.0 <= est <= 1e-9          # xtol = 10 tol: u_ffw settled (README "Newton")
    assert '(from cache)' not in r.message
    # a subscriber that comes later still gets it (TRANSIENT_LOCAL)
    got = []
    client.create_subscription(JointTrajectory, '/solver_node/feedforward', got.append, LATCHED)
    assert wait_until(lambda: got, 10.0)
    msg = got[0]
    assert msg.joint_names == ['alpha', 'z_d']
    assert len(msg.points) == len(solver.last_result.t)
    assert msg.points[-1].positions[1] == pytest.approx(np.radians(30.0), abs=1e-12)
    # identical request: from the cache, in memory and on disk
    r2 = _call(client, cli)
    assert r2.success and r2.message.endswith('(from cache)') and solver.solves == 1
    assert len(list((tmp_path / 'cache').glob('*.npz'))) == 1
    fresh = _solver(ros_context, tmp_path)
    ok, text = fresh.compute()
    assert ok and text.endswith('(from cache)') and fresh.solves == 0
    fresh.destroy_node()


def test_solver_keeps_freed_memory_for_its_life_unless_told_not_to(ros_context, tmp_path):
    """keep_memory (default true) holds inversion.runtime.keep_freed_memory from the
    node's start to destroy_node: between its solves freed blocks stay in the heap."""
    from stableinv_ros.inversion.runtime import keep_freed_memory
    depth = keep_freed_memory._depth
    keeping = _solver(ros_context, tmp_path)
    assert keep_freed_memory._depth == depth + 1
    ok, text = keeping.compute()
    assert ok, text
    assert keep_freed_memory._depth == depth + 1          # the solve's own context nests
    not_keeping = _solver(ros_context, tmp_path, keep_memory=False)
    assert keep_freed_memory._depth == depth + 1
    assert not_keeping.get_parameter('keep_memory').value is False
    not_keeping.destroy_node()
    keeping.destroy_node()
    assert keep_freed_memory._depth == depth


def test_second_request_during_a_solve_is_busy_and_parameters_still_answer(
        ros_context, spinner, tmp_path):
    import rclpy
    from rcl_interfaces.srv import GetParameters
    from std_srvs.srv import Trigger
    solver = _solver(ros_context, tmp_path, step=0.001, use_cache=False)  # a ~1 s solve
    client = rclpy.create_node('client', context=ros_context)
    spinner(solver, client, threads=6)
    cli = client.create_client(Trigger, '/solver_node/compute')
    pcli = client.create_client(GetParameters, '/solver_node/get_parameters')
    assert cli.wait_for_service(timeout_sec=10) and pcli.wait_for_service(timeout_sec=10)
    first = cli.call_async(Trigger.Request())
    assert wait_until(lambda: solver._busy.locked(), 10.0)
    t0 = time.monotonic()
    second = cli.call_async(Trigger.Request())
    params = pcli.call_async(GetParameters.Request(names=['step']))
    assert wait_until(second.done, 10.0) and wait_until(params.done, 10.0)
    assert not first.done(), 'the solve ended before the busy answer: no test'
    assert time.monotonic() - t0 < 2.0
    assert not second.result().success and second.result().message.startswith('busy')
    assert params.result().values[0].double_value == 0.001
    assert wait_until(first.done, 60.0) and first.result().success


def test_cancel_ends_a_running_solve_and_its_request_is_answered(ros_context, spinner,
                                                                 tmp_path):
    """~/cancel during a long solve (a soft ANCF arm that fails after ~45 s): the solve
    stops at its next Newton iteration and ~/compute answers 'SolveCancelled'; the node
    then solves the next request as usual. Without a solve ~/cancel says so."""
    import rclpy
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger
    solver = _solver(ros_context, tmp_path, model='ancf', elements=4, youngs_modulus=1e5,
                     use_cache=False)
    client = rclpy.create_node('cancel_client', context=ros_context)
    spinner(solver, client, threads=6)
    compute = client.create_client(Trigger, '/solver_node/compute')
    cancel = client.create_client(Trigger, '/solver_node/cancel')
    assert compute.wait_for_service(timeout_sec=10) and cancel.wait_for_service(timeout_sec=10)
    idle = _call(client, cancel)
    assert not idle.success and 'no solve' in idle.message
    first = compute.call_async(Trigger.Request())
    assert wait_until(lambda: solver.busy, 10.0)
    time.sleep(1.0)                        # into its Newton iterations
    t0 = time.monotonic()
    r = _call(client, cancel)
    assert r.success and 'cancel requested' in r.message
    assert wait_until(first.done, 20.0)
    assert not first.result().success and 'SolveCancelled' in first.result().message
    assert time.monotonic() - t0 < 20.0 and not solver.busy
    solver.set_parameters([Parameter('model', value='two_arm')])
    second = _call(client, compute)
    assert second.success, second.message     # the cancel was for that solve only


def test_failing_solve_gives_the_reason_and_the_node_keeps_working(ros_context, spinner,
                                                                   tmp_path):
    import rclpy
    from std_srvs.srv import Trigger
    from rclpy.parameter import Parameter
    solver = _solver(ros_context, tmp_path, max_iter=1, use_cache=False)
    client = rclpy.create_node('client', context=ros_context)
    spinner(solver, client)
    cli = client.create_client(Trigger, '/solver_node/compute')
    r = _call(client, cli)
    assert not r.success and r.message.startswith('ConvergenceError'), r.message
    solver.set_parameters([Parameter('max_iter', value=30)])
    r = _call(client, cli)
    assert r.success, r.message


def test_plant_rejects_bad_commands_and_holds_the_last_good_one(ros_context, spinner):
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger
    from stableinv_ros.nodes.plant_node import PlantNode
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('model', value='two_arm'), Parameter('real_time_factor', value=1.0)])
    client = rclpy.create_node('client', context=ros_context)
    spinner(plant, client)
    pub = client.create_publisher(Float64MultiArray, '/effort_controller/commands', 10)
    assert wait_until(lambda: pub.get_subscription_count() >= 1, 10.0)
    pub.publish(Float64MultiArray(data=[0.01]))
    assert wait_until(lambda: plant.commands_received == 1, 5.0)
    for bad in ([float('nan')], [float('inf')], [0.1, 0.2], []):
        pub.publish(Float64MultiArray(data=bad))
    assert wait_until(lambda: plant.commands_rejected == 4, 5.0)
    assert plant._u.tolist() == [0.01]
    t0 = plant.t
    # a flood: 3000 commands as fast as possible; the plant keeps stepping and answering
    for k in range(3000):
        pub.publish(Float64MultiArray(data=[0.0]))
    assert wait_until(lambda: plant.t > t0 + 0.2, 10.0)
    cli = client.create_client(Trigger, '/plant_node/reset')
    r = _call(client, cli)
    assert r.success and 'rest' in r.message
    assert abs(plant.z[0]) < 1e-12
    assert plant._u.tolist() == [0.0]


def test_player_streams_a_result_file_and_answers_busy(ros_context, spinner, tmp_path):
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger
    from stableinv_ros.nodes.player_node import PlayerNode
    empty = PlayerNode(context=ros_context)
    ok, text = empty.start()
    assert not ok and 'no feedforward' in text
    empty.destroy_node()
    path = _feedforward_file(ros_context, tmp_path)
    player = PlayerNode(context=ros_context, parameter_overrides=[
        Parameter('trajectory_file', value=str(path)), Parameter('rate', value=200.0)])
    client = rclpy.create_node('client', context=ros_context)
    got = []
    client.create_subscription(Float64MultiArray, '/effort_controller/commands', got.append, 1000)
    spinner(player, client)
    assert wait_until(lambda: player._cmd_pub.get_subscription_count() >= 1, 10.0)
    cli = client.create_client(Trigger, '/player_node/start')
    r = _call(client, cli)
    assert r.success and 'streaming' in r.message
    r2 = _call(client, cli)
    assert not r2.success and r2.message.startswith('busy')
    total = len(player._schedule)
    assert wait_until(lambda: not player.streaming, 20.0)
    assert wait_until(lambda: len(got) == player.samples_sent, 5.0)
    assert player.samples_sent + player.samples_skipped == total
    # what arrived is the schedule, in order (a late wall timer skips samples, never reorders)
    sched = list(player._schedule.commands[:, 0])
    pos = -1
    for m in got:
        pos = sched.index(m.data[0], pos + 1)
    # the last is the end command: a torque input holds u(Tf) (0 for a velocity input)
    assert got[-1].data[0] == player._schedule.commands[-1, 0] and pos == len(sched) - 1


def test_plant_as_fast_as_possible_steps_freely_and_still_answers(ros_context, spinner):
    """real_time_factor 0: the loop steps without pacing; the executor still serves.

    No wall-clock ratio here (that is machine speed: benchmarks/stream.py): the
    plant must take a command, step on under it without any sleep between steps
    and answer ~/reset while it does.
    """
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger
    from stableinv_ros.nodes.plant_node import PlantNode
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('model', value='two_arm'), Parameter('real_time_factor', value=0.0)])
    client = rclpy.create_node('client_fast', context=ros_context)
    spinner(plant, client)
    pub = client.create_publisher(Float64MultiArray, '/effort_controller/commands', 10)
    assert wait_until(lambda: pub.get_subscription_count() >= 1, 10.0)
    pub.publish(Float64MultiArray(data=[0.05]))
    assert wait_until(lambda: plant.commands_received == 1, 10.0)
    t0, steps0 = plant.t, plant._sim.stats['steps']
    # moving under a torque: every plant step integrates (no idle ticks)
    assert wait_until(lambda: plant.t - t0 >= 0.2, 30.0)
    assert plant._sim.stats['steps'] - steps0 >= 0.2 / plant._sim.h - 1
    assert abs(plant.z[0]) > 0
    r = _call(client, client.create_client(Trigger, '/plant_node/reset'), timeout=10.0)
    assert r.success and plant._u.tolist() == [0.0]


@pytest.mark.parametrize('gravity', [0.0, 9.81])
def test_idle_plant_neither_integrates_nor_ticks_every_step(ros_context, spinner, gravity):
    """At rest under a zero command: no integration, /clock every publish_period. Under
    gravity the torque-driven arm waits under its holding torque: with u = 0 it fell
    while the plant waited for the stream (a pipeline run with gravity: 180 deg)."""
    import rclpy
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    from stableinv_ros.models.two_arm import TwoArm
    from stableinv_ros.nodes.plant_node import PlantNode
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('model', value='two_arm'), Parameter('step', value=0.001),
        Parameter('publish_period', value=0.01), Parameter('gravity', value=gravity)])
    q_rest, mu_rest = TwoArm(gravity=gravity).static_state(0.0)
    assert plant._u == pytest.approx(mu_rest, abs=1e-12)
    from stableinv_ros.nodes._qos import STREAM
    client = rclpy.create_node('client_idle', context=ros_context)
    ticks = []
    # a reader deep enough not to drop ticks itself when its spinner is starved for a
    # while (a KEEP_LAST(100) reader lost 6 of 26 ticks in one fresh-clone run)
    client.create_subscription(Clock, '/clock', lambda m: ticks.append(
        m.clock.sec + 1e-9 * m.clock.nanosec), STREAM)
    spinner(plant, client)
    assert wait_until(lambda: len(ticks) > 30, 10.0)
    steps = plant._sim.stats['steps']
    n0 = len(ticks)
    assert wait_until(lambda: len(ticks) > n0 + 30, 10.0)
    assert plant._sim.stats['steps'] == steps, 'an idle plant integrated'
    assert np.abs(plant._sim.q - q_rest).max() < 1e-12
    dt = np.diff(ticks[n0:])
    assert np.allclose(dt, 0.01, atol=1e-9), dt
    # a command wakes it: it integrates again, one tick per step
    pub = client.create_publisher(Float64MultiArray, '/effort_controller/commands', 10)
    assert wait_until(lambda: pub.get_subscription_count() >= 1, 10.0)
    pub.publish(Float64MultiArray(data=[0.05]))
    assert wait_until(lambda: plant._sim.stats['steps'] > steps + 50, 10.0)
    n1 = len(ticks)
    assert wait_until(lambda: len(ticks) > n1 + 20, 10.0)
    assert np.allclose(np.diff(ticks[n1:n1 + 20]), 0.001, atol=1e-9)


def _two_arm_plant_and_publisher(ros_context, spinner, **params):
    """A two-link plant at real time (and ``params``) and a matched publisher of its
    torque commands."""
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray
    from stableinv_ros.nodes.plant_node import PlantNode
    from stableinv_ros.nodes.solver_node import STREAM
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('model', value='two_arm'), Parameter('real_time_factor', value=1.0),
        *(Parameter(k, value=v) for k, v in params.items())])
    client = rclpy.create_node('command_client', context=ros_context)
    pub = client.create_publisher(Float64MultiArray, '/effort_controller/commands', STREAM)
    spinner(plant, client)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
    return plant, pub


def test_plant_applies_a_stamped_command_at_its_sample_time(ros_context, spinner):
    """A command stamped with a future sample time (player lead mode) waits in the queue
    and takes effect at the step that starts at that time, not when it arrives."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from stableinv_ros.recording.stream import command_label, command_sample_time
    msg = Float64MultiArray(data=[0.02])
    assert command_sample_time(msg) is None
    msg.layout.dim = [MultiArrayDimension(label=command_label(1_234_000_000), size=1,
                                          stride=1)]
    assert command_sample_time(msg) == 1_234_000_000
    plant, pub = _two_arm_plant_and_publisher(ros_context, spinner)
    t_apply = plant.t + 0.5
    msg.layout.dim[0].label = command_label(int(round(t_apply * 1e9)))
    pub.publish(msg)
    assert wait_until(lambda: plant.commands_received == 1, 5.0)
    assert plant.t < t_apply - 0.2 and not np.any(plant._u)     # queued, not yet applied
    assert wait_until(lambda: plant.t > t_apply + 0.05, 5.0)
    assert plant._u[0] == 0.02 and not plant._queue


def test_a_command_the_arm_cannot_follow_is_undone_and_the_good_one_held(ros_context,
                                                                         spinner):
    """1e6 rad/s on the ANCF arm: the integrator diverges in that step. The plant goes
    back to the state before it and holds the last good command (it used to reset to
    rest, dropping the state and the good command), and counts the bad one as rejected."""
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray
    from stableinv_ros.nodes.plant_node import PlantNode
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('elements', value=2), Parameter('real_time_factor', value=1.0)])
    client = rclpy.create_node('huge_client', context=ros_context)
    pub = client.create_publisher(Float64MultiArray, '/velocity_controller/commands', 10)
    spinner(plant, client)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
    pub.publish(Float64MultiArray(data=[0.3]))
    assert wait_until(lambda: plant.commands_received == 1 and plant.z[0] > 0.05, 10.0)
    pub.publish(Float64MultiArray(data=[1e6]))
    assert wait_until(lambda: plant.commands_rejected == 1, 10.0)
    z_after = plant.z[0]
    assert plant._u.tolist() == [0.3]                 # the good command is held again
    assert wait_until(lambda: plant.z[0] > z_after + 0.02, 10.0)   # and the arm goes on
    assert z_after > 0.05                             # not back at rest


def test_stamped_commands_apply_in_sample_time_order_and_far_future_ones_are_refused(
        ros_context, spinner):
    """Stamps out of order are sorted; one stamped far in the future (it used to take
    the queue's front, so that no later command applied) is refused and counted."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from stableinv_ros.nodes.plant_node import STAMP_AHEAD_MAX
    from stableinv_ros.recording.stream import command_label

    def stamped(u, t):
        m = Float64MultiArray(data=[u])
        m.layout.dim = [MultiArrayDimension(label=command_label(int(round(t * 1e9))),
                                            size=1, stride=1)]
        return m
    plant, pub = _two_arm_plant_and_publisher(ros_context, spinner)
    t = plant.t
    pub.publish(stamped(9.0, t + STAMP_AHEAD_MAX + 100.0))      # refused
    pub.publish(stamped(0.03, t + 0.6))
    pub.publish(stamped(0.02, t + 0.4))                         # earlier, sent later
    assert wait_until(lambda: plant.commands_received == 2 and plant.commands_rejected == 1,
                      5.0)
    assert [e[1][0] for e in plant._queue] == [0.02, 0.03]
    assert wait_until(lambda: plant.t > t + 0.45, 5.0)
    assert plant._u[0] == 0.02
    assert wait_until(lambda: plant.t > t + 0.65, 5.0)
    assert plant._u[0] == 0.03 and not plant._queue


def test_an_indexed_stream_resumes_after_a_stall_and_ends_at_its_last_sample(
        ros_context, spinner):
    """Samples 'sample:<k>/<n>' (what the player sends). A stall longer than
    lockstep_timeout after sample 19 ends the lockstep (counted, warned); the rest of
    the same stream resumes it and keeps its count (the count used to restart there:
    'the plant received 1720 of the 1721 commands' in CI). The stream ends at its last
    sample at once, not after another lockstep_timeout. A new stream (k = 0) starts a
    new count, and a skipped index is counted missing."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from stableinv_ros.recording.stream import command_label
    timeout = 1.0
    plant, pub = _two_arm_plant_and_publisher(ros_context, spinner, lockstep=True,
                                              lockstep_timeout=timeout)
    h = plant.h

    def send(ks, n, t0):
        for k in ks:
            m = Float64MultiArray(data=[1e-3])
            m.layout.dim = [MultiArrayDimension(
                label=command_label(int(round((t0 + k * h) * 1e9)), k, n), size=1, stride=1)]
            pub.publish(m)

    t0 = plant.t + 0.05
    send(range(20), 40, t0)
    assert wait_until(lambda: plant.stream_commands_received == 20, 5.0)
    # the plant waits at sample 20 (sim time held), then runs on without it
    assert wait_until(lambda: plant.stream_lockstep_timeouts == 1, 5.0)
    assert not plant._streaming and plant.t > t0 + 19.5 * h
    time.sleep(0.3)
    # the end is told from a timeout by a long one (a 1.1 s hold-up was seen in CI)
    timeout = 10.0
    assert plant.set_parameters([Parameter('lockstep_timeout', value=timeout)])[0].successful
    send(range(20, 40), 40, t0)
    assert wait_until(lambda: plant.stream_commands_received == 40, 5.0)
    ended = time.monotonic()
    assert wait_until(lambda: not plant._streaming, 0.6 * timeout)
    assert time.monotonic() - ended < 0.5 * timeout   # at the last sample, not on a timeout
    assert (plant.stream_lockstep_timeouts, plant.stream_commands_missing) == (1, 0)
    assert plant.stream_commands_late == 20       # 20..39 came after their steps
    assert plant.commands_received == 40
    # a new stream: a new count; index 2 never comes
    t1 = plant.t + 0.05
    send([0, 1, 3, 4], 5, t1)
    assert wait_until(lambda: plant.commands_received == 44, 5.0)
    assert wait_until(lambda: not plant._streaming, 5.0)
    assert (plant.stream_commands_received, plant.stream_commands_missing,
            plant.stream_lockstep_timeouts) == (4, 1, 0)


def test_a_stamped_lockstep_publishes_the_tick_it_waits_for(ros_context, spinner):
    """clock_divider 5 with a player 2 samples ahead: the tick the player needed was
    never published, so every wait ran out (a helper's experiment: 12 timeouts in 100
    samples). Waiting, the plant now ticks at its own time, and the stream goes
    through in lockstep."""
    import rclpy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from stableinv_ros.recording.stream import command_label
    plant, pub = _two_arm_plant_and_publisher(ros_context, spinner, lockstep=True,
                                              clock_divider=5, lockstep_timeout=2.0)
    n, lead, state = 100, 2, {'start': None, 'next': 0}

    def on_clock(msg):          # a player with lead 2, stamped and indexed samples
        now = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        first = state['start'] is None
        if first:               # as player_node: START_MARGIN ahead, lead samples at once
            state['start'] = now + 200_000_000
        k = min(n - 1, (now - state['start']) // 1_000_000 + lead)
        if first:
            k = lead
        for j in range(state['next'], k + 1):
            m = Float64MultiArray(data=[1e-3])
            m.layout.dim = [MultiArrayDimension(
                label=command_label(state['start'] + j * 1_000_000, j, n), size=1, stride=1)]
            pub.publish(m)
        state['next'] = max(state['next'], k + 1)
    player = rclpy.create_node('lead2_player', context=ros_context)
    player.create_subscription(Clock, '/clock', on_clock, 1)
    spinner(player)
    assert wait_until(lambda: plant.stream_commands_received == n, 10.0), \
        plant.stream_commands_received
    assert wait_until(lambda: not plant._streaming, 5.0)
    assert (plant.stream_lockstep_timeouts, plant.stream_commands_late,
            plant.stream_commands_missing) == (0, 0, 0)


def test_a_burst_of_commands_is_taken_whole(ros_context, spinner):
    """3000 stamped samples published at once (a player whose first answer came late, or
    one that resumes after a stall, sends everything due since in one go) all reach
    the plant. With the old queue of 100 a burst of 150 lost 44-49 of them, the oldest."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from stableinv_ros.recording.stream import command_label
    plant, pub = _two_arm_plant_and_publisher(ros_context, spinner, lockstep=True)
    n, t0 = 3000, plant.t + 0.01
    for k in range(n):
        m = Float64MultiArray(data=[0.0])
        m.layout.dim = [MultiArrayDimension(
            label=command_label(int(round((t0 + k * plant.h) * 1e9)), k, n), size=1, stride=1)]
        pub.publish(m)
    assert wait_until(lambda: plant.commands_received == n, 20.0), plant.commands_received
    assert (plant.stream_commands_received, plant.stream_commands_missing) == (n, 0)


def test_the_serial_lockstep_of_an_indexed_stream_ends_at_its_last_sample(ros_context,
                                                                          spinner):
    """Unstamped commands 'sample:<k>/<n>' (lead 0): after the last one the plant ends its
    lockstep at once; before, every stream ended by waiting out lockstep_timeout."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from stableinv_ros.recording.stream import command_label
    timeout = 10.0   # long: the end is told from a timeout (a 1.1 s hold-up was seen in CI)
    plant, pub = _two_arm_plant_and_publisher(ros_context, spinner, lockstep=True,
                                              lockstep_timeout=timeout)
    for k in range(10):
        m = Float64MultiArray(data=[1e-3])
        m.layout.dim = [MultiArrayDimension(label=command_label(None, k, 10), size=1,
                                            stride=1)]
        pub.publish(m)
    assert wait_until(lambda: plant.stream_commands_received == 10, 5.0)
    came = time.monotonic()
    assert wait_until(lambda: not plant._streaming, 0.6 * timeout)
    assert time.monotonic() - came < 0.5 * timeout
    assert (plant.stream_lockstep_timeouts, plant.stream_commands_missing) == (0, 0)


def _player_on_a_fake_clock(ros_context, spinner, tmp_path, *params):
    """A started player_node on sim time (with ``params``), the list of the commands it
    sends and ``tick(t)``, which publishes /clock at t [s] as the plant would."""
    import rclpy
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    from stableinv_ros.nodes.player_node import PlayerNode
    path = _feedforward_file(ros_context, tmp_path)
    player = PlayerNode(context=ros_context, parameter_overrides=[
        Parameter('trajectory_file', value=str(path)), Parameter('use_sim_time', value=True),
        *params])
    node = rclpy.create_node('fake_plant', context=ros_context)
    got = []
    node.create_subscription(Float64MultiArray, '/effort_controller/commands', got.append, 1000)
    clock = node.create_publisher(Clock, '/clock', 10)
    spinner(player, node)
    # the player reads /clock twice: its TimeSource and its own tick subscription
    assert wait_until(lambda: player._cmd_pub.get_subscription_count() >= 1
                      and clock.get_subscription_count() >= 2, 10.0)
    assert player.start()[0]

    def tick(t):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = int(t), int(round((t - int(t)) * 1e9))
        clock.publish(msg)
    return player, got, tick


def test_a_lead_stream_starts_its_margin_after_the_first_tick_and_sends_lead_samples_then(
        ros_context, spinner, tmp_path):
    """With lead 20 the first tick (ROS time T) sends samples 0..20 stamped T + 0.2 s + k h
    at once (START_MARGIN: a first answer that reaches the idle plant late is still
    ahead of its time); later ticks send only what is due lead samples ahead."""
    from rclpy.parameter import Parameter
    from stableinv_ros.nodes.player_node import START_MARGIN
    from stableinv_ros.recording.stream import command_sample_index, command_sample_time
    player, got, tick = _player_on_a_fake_clock(ros_context, spinner, tmp_path,
                                                Parameter('lead', value=20))
    T = 5.0
    tick(T)
    assert wait_until(lambda: len(got) == 21, 5.0), len(got)
    stamps = [command_sample_time(m) * 1e-9 for m in got]
    np.testing.assert_allclose(stamps, T + START_MARGIN + 1e-3 * np.arange(21), atol=1e-9)
    assert [command_sample_index(m)[0] for m in got] == list(range(21))
    tick(T + 0.1)                                # still inside the margin: nothing new
    tick(T + START_MARGIN + 0.005)               # due up to sample 25
    assert wait_until(lambda: len(got) == 26, 5.0), len(got)
    assert command_sample_index(got[-1])[0] == 25 and player.samples_skipped == 0


def test_a_serial_stream_sends_sample_0_ahead_and_skips_nothing_after_idle_ticks(
        ros_context, spinner, tmp_path):
    """lead 0 (the serial lockstep): the first tick (T) sends sample 0 stamped T + 0.2 s
    (START_MARGIN), the idle plant's ticks before it send nothing, and from then on each
    tick is answered by its own sample, unstamped. Before, sample 0 answered T itself,
    and an idle tick 10 ms on (the first answer still on its way) made the player skip
    samples 1-9."""
    from stableinv_ros.nodes.player_node import START_MARGIN
    from stableinv_ros.recording.stream import command_sample_index, command_sample_time
    player, got, publish = _player_on_a_fake_clock(ros_context, spinner, tmp_path)

    def tick(t, expect):
        publish(t)
        assert wait_until(lambda: len(got) == expect, 5.0), len(got)
        time.sleep(0.05)          # nothing more comes
        assert len(got) == expect
    T = 5.0
    tick(T, 1)
    assert command_sample_index(got[0]) == (0, len(player._schedule))
    assert abs(command_sample_time(got[0]) * 1e-9 - (T + START_MARGIN)) < 1e-9
    for t in (T + 0.01, T + 0.02, T + START_MARGIN):   # idle ticks, then sample 0's own
        tick(t, 1)
    for k in (1, 2, 3):
        tick(T + START_MARGIN + k * 1e-3, 1 + k)
        assert command_sample_index(got[-1])[0] == k and command_sample_time(got[-1]) is None
    assert player.samples_skipped == 0 and player.samples_sent == 4


@contextlib.contextmanager
def _spun_alone(ros_context, node):
    """Spin ``node`` alone on a SingleThreadedExecutor thread, an executor of its own as
    in its own process (the test spinner's MultiThreadedExecutor takes ~50 ms a tick:
    too slow to answer a serial lockstep tick by tick); destroyed at the end."""
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    try:
        yield
    finally:
        ex.shutdown(timeout_sec=5.0)
        spin.join(timeout=5.0)
        node.destroy_node()


@pytest.mark.parametrize('stall_at', ['stamped_wait', 'serial_wait'])
def test_a_plant_kept_off_the_cpu_past_its_timeout_takes_the_serial_answer_waiting(
        ros_context, spinner, stall_at):
    """The plant's loop is held up past lockstep_timeout while the answer is already
    delivered: at the wait for sample 1 (the serial lockstep's first unstamped sample,
    which the plant awaits in its stamped wait since sample 0 was stamped) and at a
    later serial wait. The answer is taken, no timeout is counted and nothing is lost
    (a helper's review: at the stamped wait the plant took sample 1 and still ended
    the stream, 9 of 10 received, 1 timeout, 1 missing)."""
    import rclpy
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from stableinv_ros.nodes.plant_node import PlantNode
    from stableinv_ros.nodes.solver_node import STREAM
    from stableinv_ros.recording.stream import command_label
    timeout, n = 0.5, 10
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('model', value='two_arm'), Parameter('lockstep', value=True),
        Parameter('lockstep_timeout', value=timeout)])
    h, wait, stalled = plant.h, plant._wait_command, []

    def held_up(left):
        due = (plant._latest_stamp > -np.inf and plant._sim.t > plant._latest_stamp + h / 4
               if stall_at == 'stamped_wait' else
               plant._latest_stamp == -np.inf and plant._seq_next == 3)
        if plant._streaming and not stalled and due:
            stalled.append(plant._sim.t)
            time.sleep(timeout + 0.1)
            # the answer is sent meanwhile (waited for: a busy machine may hold it up)
            assert wait_until(lambda: state['next'] > plant._seq_next, 10.0)
            time.sleep(0.05)
            return False
        return wait(left)
    plant._wait_command = held_up
    # a player as player_node with lead 0: sample 0 stamped 0.2 s ahead, then one a tick
    node = rclpy.create_node('fake_player', context=ros_context)
    pub = node.create_publisher(Float64MultiArray, '/effort_controller/commands', STREAM)
    state = {'t0': None, 'next': 0}

    def command(k, ns):
        m = Float64MultiArray(data=[1e-3 * (k + 1)])
        m.layout.dim = [MultiArrayDimension(label=command_label(ns, k, n), size=1, stride=1)]
        pub.publish(m)

    def on_clock(msg):
        t_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if state['t0'] is None:
            state['t0'], state['next'] = t_ns + 200_000_000, 1
            command(0, state['t0'])
            return
        k = int(round((t_ns - state['t0']) * 1e-9 / h))
        if state['next'] <= k < n:
            if k == 1:
                # so that the plant is in its stamped wait when sample 1 comes (an answer
                # taken while it paced its step ended that wait before it began)
                time.sleep(0.02)
            command(k, None)
            state['next'] = k + 1
    spinner(plant)
    with _spun_alone(ros_context, node):
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 10.0)
        node.create_subscription(Clock, '/clock', on_clock, 1)
        assert wait_until(lambda: plant.stream_commands_received == n and not plant._streaming,
                          10.0), (plant.stream_commands_received, plant.stream_lockstep_timeouts)
        assert stalled, 'the loop was never held up: no test'
        assert (plant.stream_lockstep_timeouts, plant.stream_commands_missing) == (0, 0)


def test_a_serial_lockstep_whose_first_answer_comes_late_loses_nothing(ros_context, spinner,
                                                                         tmp_path):
    """The player's first answer held up 50 ms (five idle ticks of the plant): the serial
    lockstep still gets every sample, none late, skipped or waited for in vain (before,
    the player skipped the samples due at the idle ticks that came meanwhile: of 2061,
    2012 sent and 49 skipped, in each of 3 runs)."""
    from rclpy.parameter import Parameter
    from stableinv_ros.nodes.plant_node import PlantNode
    from stableinv_ros.nodes.player_node import PlayerNode
    path = _feedforward_file(ros_context, tmp_path)
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('model', value='two_arm'), Parameter('lockstep', value=True)])
    player = PlayerNode(context=ros_context, parameter_overrides=[
        Parameter('trajectory_file', value=str(path)), Parameter('use_sim_time', value=True)])
    send = player._send

    def late_first(s, k, stamped):
        if k == 0:
            time.sleep(0.05)
        send(s, k, stamped)
    player._send = late_first
    spinner(plant)
    with _spun_alone(ros_context, player):
        assert wait_until(lambda: player._cmd_pub.get_subscription_count() >= 1, 10.0)
        assert player.start()[0]
        n = len(player._schedule)
        assert wait_until(lambda: not player.streaming, 30.0), (
            player.samples_sent, n, plant.stream_commands_received)
        assert wait_until(lambda: plant.stream_commands_received == n
                          and not plant._streaming, 10.0)
        assert (player.samples_sent, player.samples_skipped) == (n, 0)
        assert (plant.stream_commands_missing, plant.stream_commands_late,
                plant.stream_lockstep_timeouts) == (0, 0, 0)


def test_stop_mid_stream_ends_the_plants_lockstep_at_once_with_u_zero(ros_context, spinner,
                                                                       tmp_path):
    """The player's ~/stop sends u = 0 labelled 'stream:end': the lockstep plant stops
    the arm and runs on at once, with no lockstep wait counted (before: it waited
    lockstep_timeout for the next sample, holding the last command)."""
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger
    from stableinv_ros.nodes.plant_node import PlantNode
    from stableinv_ros.nodes.player_node import PlayerNode
    path = _feedforward_file(ros_context, tmp_path)
    # long, so that the end marker (even one held up in CI for 1.1 s, or lost by the
    # transport and sent again at Fast DDS's 3 s heartbeat) is told from the timeout
    timeout = 10.0
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('model', value='two_arm'), Parameter('lockstep', value=True),
        Parameter('lockstep_timeout', value=timeout)])
    player = PlayerNode(context=ros_context, parameter_overrides=[
        Parameter('trajectory_file', value=str(path)), Parameter('use_sim_time', value=True),
        Parameter('lead', value=20)])
    spinner(plant, player)
    assert wait_until(lambda: player._cmd_pub.get_subscription_count() >= 1, 10.0)
    assert player.start()[0]
    assert wait_until(lambda: plant.stream_commands_received > 300, 20.0)
    player._on_stop(Trigger.Request(), Trigger.Response())
    stopped = time.monotonic()
    assert wait_until(lambda: not plant._streaming, 0.6 * timeout)
    assert time.monotonic() - stopped < 0.5 * timeout
    assert plant._u.tolist() == [0.0] and not plant._queue
    assert plant.stream_lockstep_timeouts == 0 and plant.stream_commands_late == 0
    assert plant.stream_commands_received == player.samples_sent   # the end is no sample


def test_parameters_read_once_at_start_up_are_read_only(ros_context):
    """lead (player), discovery_period and flush_period (recorder) are used only when the
    node is built: a change at run time is refused, not accepted and ignored."""
    from rclpy.parameter import Parameter
    from stableinv_ros.nodes.player_node import PlayerNode
    from stableinv_ros.nodes.recorder_node import RecorderNode
    import tempfile
    player = PlayerNode(context=ros_context)
    with tempfile.TemporaryDirectory() as d:
        recorder = RecorderNode(context=ros_context, parameter_overrides=[
            Parameter('output', value=f'{d}/x.mcap')])
        try:
            for node, name, value in ((player, 'lead', 5), (recorder, 'discovery_period', 1.0),
                                      (recorder, 'flush_period', 2.0)):
                r = node.set_parameters([Parameter(name, value=value)])[0]
                assert not r.successful and 'read-only' in r.reason, (name, r.reason)
        finally:
            recorder.destroy_node()
            player.destroy_node()


def test_use_sim_time_and_bad_topic_names_are_refused_at_run_time(ros_context):
    """use_sim_time is read once by the player (its /clock subscription), the plant (it
    owns the clock) and the recorder (the clock of its log times): a change at run time
    was accepted, and the recorder wrote log time 0 from then on. The recorder took
    'bad topic!!' in topics and recorded nothing new, silently (a robustness review)."""
    import tempfile

    from rclpy.parameter import Parameter
    from stableinv_ros.errors import ParameterError
    from stableinv_ros.nodes.plant_node import PlantNode
    from stableinv_ros.nodes.player_node import PlayerNode
    from stableinv_ros.nodes.recorder_node import RecorderNode
    with tempfile.TemporaryDirectory() as d:
        nodes = [PlayerNode(context=ros_context),
                 PlantNode(context=ros_context, parameter_overrides=[
                     Parameter('model', value='two_arm')]),
                 RecorderNode(context=ros_context, parameter_overrides=[
                     Parameter('output', value=f'{d}/x.mcap')])]
        try:
            for node in nodes:
                was = node.get_parameter('use_sim_time').value
                r = node.set_parameters([Parameter('use_sim_time', value=not was)])[0]
                assert not r.successful and 'use_sim_time once at start-up' in r.reason, \
                    (node.get_name(), r.reason)
                assert node.get_parameter('use_sim_time').value == was
            rec = nodes[2]
            for name in ('topics', 'exclude'):
                r = rec.set_parameters([Parameter(name, value=['/ok', 'bad topic!!'])])[0]
                assert not r.successful and "valid ROS topic names, got 'bad topic!!'" in \
                    r.reason, r.reason
            assert rec.set_parameters([Parameter('topics', value=['/ok', 'rel/ok'])])[0].successful
            with pytest.raises(ParameterError, match="topics must hold valid ROS topic names"):
                RecorderNode(context=ros_context, parameter_overrides=[
                    Parameter('output', value=f'{d}/y.mcap'),
                    Parameter('topics', value=['bad topic!!'])])
        finally:
            for node in nodes:
                node.destroy_node()


def test_plant_commands_are_taken_by_a_hidden_node_on_the_plants_resolved_topic(
        ros_context, spinner):
    """The loop thread takes the commands from a hidden node in the plant's namespace; a
    relative (and a private) command_topic resolves as it would on the plant node."""
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray
    from stableinv_ros.nodes.plant_node import PlantNode
    plant = PlantNode(context=ros_context, namespace='/arm1', parameter_overrides=[
        Parameter('model', value='two_arm'), Parameter('command_topic', value='~/torque')])
    client = rclpy.create_node('client_hidden', context=ros_context)
    spinner(plant, client)
    topic = '/arm1/plant_node/torque'
    assert wait_until(lambda: len(client.get_subscriptions_info_by_topic(topic)) == 1, 10.0)
    info = client.get_subscriptions_info_by_topic(topic)[0]
    assert (info.node_name, info.node_namespace) == ('_plant_node_commands', '/arm1')
    pub = client.create_publisher(Float64MultiArray, topic, 10)
    assert wait_until(lambda: pub.get_subscription_count() >= 1, 10.0)
    pub.publish(Float64MultiArray(data=[0.01]))
    assert wait_until(lambda: plant.commands_received == 1, 10.0)
    pub.publish(Float64MultiArray(data=[float('nan')]))
    assert wait_until(lambda: plant.commands_rejected == 1, 10.0)
