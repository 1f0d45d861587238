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


def _publish(ctx, spinner, n, recorder_wait=15.0):
    """Publish a latched trajectory and n commands once the recorder subscribed to both."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    node = rclpy.create_node('test_publisher', context=ctx)
    latched = node.create_publisher(
        JointTrajectory, '/solver_node/feedforward',
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    pub = node.create_publisher(Float64MultiArray, '/velocity_controller/commands', 10)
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
