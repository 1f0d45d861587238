"""recorder_node as its own process: raw CDR of every topic; SIGINT/SIGTERM/SIGKILL endings."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from conftest import wait_until

from stableinv_ros.recording.reader import read_recording

pytestmark = pytest.mark.timeout(120)


def _start_recorder(ros_env, path, tmp_path, *extra):
    log = open(tmp_path / 'recorder.log', 'wb')
    proc = subprocess.Popen([sys.executable, '-m', 'stableinv_ros.nodes.recorder_node',
                             '--ros-args', '-p', f'output:={path}', '-p', 'flush_period:=0.2',
                             *extra], env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    return proc, log


def _publish(ctx, spinner, n, recorder_wait=15.0, before=None):
    """Publish a latched trajectory and n commands once the recorder subscribed to both.

    The commands go out with the nodes' STREAM profile; ``before()`` runs just before.
    """
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    node = rclpy.create_node('test_publisher', context=ctx)
    latched = node.create_publisher(
        JointTrajectory, '/solver_node/feedforward',
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    from stableinv_ros.nodes._qos import STREAM
    pub = node.create_publisher(Float64MultiArray, '/velocity_controller/commands', STREAM)
    msg = JointTrajectory(joint_names=['gamma', 'z_d'])
    msg.points = [JointTrajectoryPoint(positions=[0.1 * k, 0.2 * k], velocities=[1.0, 2.0])
                  for k in range(3)]
    latched.publish(msg)
    spinner(node)

    def subscribed():
        return (pub.get_subscription_count() >= 1
                and any(i.node_name == 'recorder_node' for i in
                        node.get_subscriptions_info_by_topic('/solver_node/feedforward')))
    assert wait_until(subscribed, recorder_wait), 'recorder did not subscribe'
    time.sleep(0.3)
    if before is not None:
        before()
    for k in range(n):
        pub.publish(Float64MultiArray(data=[float(k), -0.5 * k]))
        time.sleep(0.001)
    return msg


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_recorder_records_everything_and_closes_cleanly(ros_env, ros_context, spinner, tmp_path,
                                                        sig):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    path = tmp_path / 'rec.mcap'
    proc, log = _start_recorder(ros_env, path, tmp_path)
    try:
        sent = _publish(ros_context, spinner, 500)
        time.sleep(0.5)
    finally:
        proc.send_signal(sig)
        rc = proc.wait(timeout=20)
        log.close()
    out = (tmp_path / 'recorder.log').read_text()
    assert rc == 0 and 'Traceback' not in out, out
    rec = read_recording(path)
    assert not rec.truncated and 'rosbag2' in rec.metadata
    assert rec.count('/velocity_controller/commands') == 500
    qos = rec.topics['/solver_node/feedforward'].offered_qos_profiles[0]
    assert qos['durability'] == 'transient_local' and qos['reliability'] == 'reliable'
    # independent readers, message for message and value for value
    cmds = [m.ros_msg for m in
            read_ros2_messages(str(path), topics=['/velocity_controller/commands'])]
    assert [list(m.data) for m in cmds] == [[float(k), -0.5 * k] for k in range(500)]
    with AnyReader([path]) as ar:
        conns = [c for c in ar.connections if c.topic == '/solver_node/feedforward']
        (traj,) = [ar.deserialize(raw, c.msgtype) for c, _, raw in ar.messages(connections=conns)]
        conns = [c for c in ar.connections if c.topic == '/velocity_controller/commands']
        rb = [ar.deserialize(raw, c.msgtype).data.tolist()
              for c, _, raw in ar.messages(connections=conns)]
    assert rb == [[float(k), -0.5 * k] for k in range(500)]
    assert list(traj.joint_names) == list(sent.joint_names)
    assert [p.positions.tolist() for p in traj.points] == [list(p.positions) for p in sent.points]


def test_sigkill_leaves_the_file_readable_up_to_its_last_chunk(ros_env, ros_context, spinner,
                                                               tmp_path):
    path = tmp_path / 'killed.mcap'
    proc, log = _start_recorder(ros_env, path, tmp_path)
    try:
        _publish(ros_context, spinner, 300)
        time.sleep(1.0)          # > flush_period: the chunk with all 300 is on disk
    finally:
        proc.kill()
        proc.wait(timeout=20)
        log.close()
    rec = read_recording(path)
    assert rec.truncated                           # no summary, no footer
    data = [m.data[0] for _, _, m in rec.messages('/velocity_controller/commands')]
    assert data == [float(k) for k in range(300)]


def _recorded_counts(ctx, spinner):
    """{topic: count} from the recorder's /diagnostics, updated as reports arrive."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    seen = {}

    def on_diag(msg):
        for st in msg.status:
            if st.name == 'recorder_node: recording':
                seen.update({kv.key: int(kv.value) for kv in st.values})
    node = rclpy.create_node('diag_listener', context=ctx)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    spinner(node)
    return seen


def test_a_recorder_kept_off_the_cpu_loses_nothing(ros_env, ros_context, spinner, tmp_path):
    """The worst starvation: the whole recorder process, its middleware threads
    included, stopped (SIGSTOP) while 800 commands go out at 1 kHz. The writer's
    history (STREAM, 1000 samples) keeps what the recorder has not acknowledged;
    after SIGCONT the reliable protocol repairs it (Fast DDS: within its 3 s
    heartbeat period) and the recorder reports all 800 before it is stopped."""
    path = tmp_path / 'starved.mcap'
    proc, log = _start_recorder(ros_env, path, tmp_path)
    seen = _recorded_counts(ros_context, spinner)
    try:
        _publish(ros_context, spinner, 800, before=lambda: proc.send_signal(signal.SIGSTOP))
        time.sleep(0.2)
        proc.send_signal(signal.SIGCONT)
        assert wait_until(lambda: seen.get('/velocity_controller/commands') == 800, 15.0), seen
    finally:
        proc.send_signal(signal.SIGCONT)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=30)
        log.close()
    out = (tmp_path / 'recorder.log').read_text()
    assert rc == 0 and 'Traceback' not in out, out
    rec = read_recording(path)
    assert not rec.truncated
    data = [m.data[0] for _, _, m in rec.messages('/velocity_controller/commands')]
    assert data == [float(k) for k in range(800)], f'{len(data)} of 800 recorded'


def test_sigint_right_after_a_burst_keeps_every_message(ros_env, ros_context, spinner,
                                                        tmp_path):
    """3000 commands in three bursts as fast as they go out, SIGINT the moment the
    middleware has them all at the recorder (the publisher's wait_for_all_acked: on a
    busy machine a sample dropped in transport is repaired first, by Fast DDS within its
    3 s heartbeat): what the recorder's queues still hold is taken before the file is
    closed. Each burst is the writer's depth (STREAM, 1000 samples, 1 s at 1 kHz): a
    longer burst against a recorder lagging by more than that loses samples at the
    writer (seen with 3000 at once and two CPU hogs: 1-2 missing mid-stream), and the
    report flags such a run incomplete."""
    import rclpy
    from std_msgs.msg import Float64MultiArray
    from stableinv_ros.nodes._qos import STREAM
    path = tmp_path / 'burst.mcap'
    proc, log = _start_recorder(ros_env, path, tmp_path)
    node = rclpy.create_node('burst', context=ros_context)
    pub = node.create_publisher(Float64MultiArray, '/velocity_controller/commands', STREAM)
    spinner(node)
    try:
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 15.0)
        time.sleep(0.5)
        from rclpy.duration import Duration
        depth = STREAM.depth
        for first in range(0, 3000, depth):
            for k in range(first, min(first + depth, 3000)):
                pub.publish(Float64MultiArray(data=[float(k)]))
            assert pub.wait_for_all_acked(Duration(seconds=15.0))
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=30)
        log.close()
    out = (tmp_path / 'recorder.log').read_text()
    assert rc == 0 and 'Traceback' not in out, out
    data = [m.data[0] for _, _, m in read_recording(path).messages(
        '/velocity_controller/commands')]
    missing = sorted(set(range(3000)) - {int(x) for x in data})
    assert data == [float(k) for k in range(3000)], (f"{len(data)} of 3000 recorded; missing "
                                                     f"{missing[:10]}")


def test_sigterm_right_after_an_unacknowledged_burst_waits_for_the_repair(ros_env, ros_context,
                                                                          spinner, tmp_path):
    """5000 messages on each of two topics as fast as they go out (KEEP_ALL, reliable),
    SIGTERM at once, with no wait for the acknowledgements: what the transport dropped
    comes again at the writer's heartbeat (Fast DDS: every 3 s), after the stop. The
    drain waits DRAIN_REPAIR s after a reliable topic's last message while its publisher
    is there; it used to end at 0.2 s of quiet and lost the tail of the burst in 1 stop
    of 3 (3054-3882 of 5000 kept; a robustness review)."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray, Int64
    path = tmp_path / 'unacked.mcap'
    proc, log = _start_recorder(ros_env, path, tmp_path)
    node = rclpy.create_node('unacked_burst', context=ros_context)
    qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                     reliability=ReliabilityPolicy.RELIABLE)
    seq = node.create_publisher(Int64, '/seq', qos)
    arr = node.create_publisher(Float64MultiArray, '/seq_arr', qos)
    spinner(node)
    try:
        assert wait_until(lambda: seq.get_subscription_count() >= 1
                          and arr.get_subscription_count() >= 1, 15.0)
        time.sleep(0.5)
        for k in range(5000):
            seq.publish(Int64(data=k))
            arr.publish(Float64MultiArray(data=[float(k)] * 8))
    finally:
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=40)      # the publisher stays until the file is closed
        log.close()
    out = (tmp_path / 'recorder.log').read_text()
    assert rc == 0 and 'Traceback' not in out, out
    rec = read_recording(path)
    got = [m.data for _, _, m in rec.messages('/seq')]
    assert got == list(range(5000)), f'/seq: {len(got)} of 5000'
    got = [int(m.data[0]) for _, _, m in rec.messages('/seq_arr')]
    assert got == list(range(5000)), f'/seq_arr: {len(got)} of 5000'


def test_recorder_exits_0_with_a_closed_file_on_every_stop(ros_env, ros_context, spinner,
                                                            tmp_path):
    """Three starts, each stopped by SIGINT or SIGTERM while messages flow: exit 0 and
    a file with its summary every time (it once ended with SIGSEGV on shutdown)."""
    import rclpy
    from std_msgs.msg import Float64MultiArray
    from stableinv_ros.nodes._qos import STREAM
    node = rclpy.create_node('flow', context=ros_context)
    pub = node.create_publisher(Float64MultiArray, '/velocity_controller/commands', STREAM)
    node.create_timer(0.002, lambda: pub.publish(Float64MultiArray(data=[1.0])))
    spinner(node)
    for i, sig in enumerate([signal.SIGINT, signal.SIGTERM, signal.SIGINT]):
        path = tmp_path / f'r{i}.mcap'
        proc, log = _start_recorder(ros_env, path, tmp_path)
        try:
            assert wait_until(lambda: pub.get_subscription_count() >= 1, 15.0)
            time.sleep(0.3)
        finally:
            proc.send_signal(sig)
            rc = proc.wait(timeout=30)
            log.close()
        assert wait_until(lambda: pub.get_subscription_count() == 0, 10.0)
        out = (tmp_path / 'recorder.log').read_text()
        assert rc == 0 and 'Traceback' not in out, (i, sig, rc, out)
        rec = read_recording(path)
        assert not rec.truncated and rec.count('/velocity_controller/commands') > 0, i


def test_drain_takes_a_backlog_whole_and_ends_when_each_topic_caught_up(ros_context,
                                                                        tmp_path):
    """After a stop the recorder takes what is queued topic by topic: a burst of 3000
    queued while it was not spun is recorded whole, and a topic that keeps publishing
    at 1 kHz (the plant's /clock) ends its drain by catching up with the stop, not at
    the limit (the old drain waited for 0.2 s of quiet over all topics, which never
    came, and always ran its 1 s limit)."""
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    from stableinv_ros.nodes._qos import STREAM
    from stableinv_ros.nodes.recorder_node import RecorderNode
    path = tmp_path / 'drain.mcap'
    rec = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('output', value=str(path)), Parameter('flush_period', value=0.2)])
    pub_node = rclpy.create_node('drain_publisher', context=ros_context)
    burst = pub_node.create_publisher(Float64MultiArray, '/burst', STREAM)
    clock = pub_node.create_publisher(Clock, '/clock_1khz', STREAM)
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            clock.publish(Clock())
            time.sleep(1e-3)
    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(rec)
    try:
        assert wait_until(lambda: (ex.spin_once(timeout_sec=0.05) or True) and
                          {'/burst', '/clock_1khz'} <= set(rec.matched_topics()), 15.0)
        for k in range(3000):            # queued: the recorder is not spun now
            burst.publish(Float64MultiArray(data=[float(k)]))
        rec.request_stop()
        out = rec.drain()
        assert out['ended']['/burst'] == 'quiet'
        assert out['ended']['/clock_1khz'] == 'caught up'
        assert 'limit' not in out['ended'].values()
        rec.close()
    finally:
        stop.set()
        ticker.join(5.0)
        ex.shutdown()
        rec.destroy_node()
        pub_node.destroy_node()
    data = [m for m in read_recording(path).messages('/burst')]
    assert len(data) == 3000
