"""Result <-> JointTrajectory and the stream schedule (message classes, no DDS)."""
from __future__ import annotations

import numpy as np
import pytest

from stableinv_ros.errors import ParameterError
from stableinv_ros.inversion.solve import problem_from_params, solve
from stableinv_ros.models.two_arm import TwoArm
from stableinv_ros.recording.convert import (Feedforward, feedforward_from_msg,
                                             feedforward_from_result, result_to_trajectory,
                                             trajectory_to_result)
from stableinv_ros.recording.stream import StreamSchedule


@pytest.fixture(scope='module')
def two_arm_result():
    return solve(problem_from_params({'model': 'two_arm'}))


def test_two_arm_result_to_trajectory_and_back(two_arm_result):
    res = two_arm_result
    msg = result_to_trajectory(res, TwoArm())
    assert msg.joint_names == ['alpha', 'z_d']
    assert len(msg.points) == len(res.t)
    p = msg.points[-1]
    assert p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec == pytest.approx(
        res.t[-1] - res.t[0], abs=1e-9)
    # torque input: u_ffw is the effort; positions are the joint angle alpha
    assert [pt.effort[0] for pt in msg.points] == pytest.approx(res.u[:, 0].tolist(), abs=0)
    assert [pt.positions[0] for pt in msg.points] == pytest.approx(res.q[:, 0].tolist(), abs=0)
    assert [pt.velocities[0] for pt in msg.points] == pytest.approx(res.v[:, 0].tolist(), abs=0)
    back = trajectory_to_result(msg)
    assert back.meta['input_kind'] == 'torque'
    np.testing.assert_allclose(back.t, res.t - res.t[0], atol=1e-9)
    np.testing.assert_array_equal(back.u, res.u)
    np.testing.assert_array_equal(back.z_d, res.z_d)


def test_velocity_input_puts_u_in_velocities_and_its_derivative_in_accelerations():
    t = np.linspace(0.0, 1.0, 201)
    u = np.sin(2 * np.pi * t)[:, None]
    ff = Feedforward(t=t, u=u, z_d=0.1 * t[:, None], input_kind='velocity',
                     joint_names=['gamma'], positions=(1 - np.cos(2 * np.pi * t))[:, None])
    from stableinv_ros.recording.convert import feedforward_to_msg
    msg = feedforward_to_msg(ff)
    assert msg.joint_names == ['gamma', 'z_d']
    assert all(len(p.effort) == 0 for p in msg.points)
    acc = np.array([p.accelerations[0] for p in msg.points])
    np.testing.assert_allclose(acc[5:-5], 2 * np.pi * np.cos(2 * np.pi * t[5:-5]), atol=2e-3)
    back = feedforward_from_msg(msg)
    assert back.input_kind == 'velocity'
    np.testing.assert_array_equal(back.u, u)


def test_malformed_trajectories_are_refused_with_the_reason():
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=['alpha'])
    msg.points = [JointTrajectoryPoint(positions=[0.0]), JointTrajectoryPoint(positions=[1.0])]
    with pytest.raises(ParameterError, match='feedforward layout'):
        feedforward_from_msg(msg)
    msg = JointTrajectory(joint_names=['alpha', 'z_d'])
    msg.points = [JointTrajectoryPoint(positions=[0.0, 0.0], velocities=[0.0, 0.0])]
    with pytest.raises(ParameterError, match='>= 2'):
        feedforward_from_msg(msg)
    with pytest.raises(ParameterError, match='non-finite'):
        Feedforward(t=[0.0, 1.0], u=[0.0, np.nan], z_d=[0, 0], input_kind='torque',
                    joint_names=['a'])
    for name, bad, why in (('positions', [0.0, np.nan], 'positions holds non-finite'),
                           ('velocities', [0.0, 1.0, 2.0], 'velocities must have one value')):
        with pytest.raises(ParameterError, match=why):
            Feedforward(t=[0.0, 1.0], u=[0.0, 1.0], z_d=[0, 0], input_kind='torque',
                        joint_names=['a'], **{name: bad})


def test_schedule_holds_midpoint_samples(two_arm_result):
    ff = feedforward_from_result(two_arm_result, TwoArm())
    s = StreamSchedule.build(ff, rate=1000.0)
    n = int(np.ceil(ff.duration * 1000 - 1e-9))
    assert len(s) == n + 1
    np.testing.assert_allclose(s.times[:-1], 1e-3 * np.arange(n), atol=1e-12)
    assert s.times[-1] == pytest.approx(ff.duration)
    mid = np.interp(s.times[:-1] + 5e-4, ff.t, ff.u[:, 0])
    np.testing.assert_allclose(s.commands[:-1, 0], mid, atol=0)
    # a torque input holds u(Tf) after the last sample (under gravity the holding torque;
    # u = 0 let the arm fall), a velocity input stops: u = 0
    assert s.commands[-1, 0] == ff.u[-1, 0]
    vel = Feedforward(t=ff.t, u=ff.u + 0.1, z_d=ff.z_d, input_kind='velocity',
                      joint_names=['a'])
    assert StreamSchedule.build(vel, rate=1000.0).commands[-1, 0] == 0.0
    assert s.index_due(0.0) == 0 and s.index_due(0.0015) == 1 and s.index_due(99.0) == n
    for rate in (0.0, 0.5, 1e8, float('nan'), True, '1000'):
        with pytest.raises(ParameterError, match=r'rate must be in \[1, 20000\] Hz'):
            StreamSchedule.build(ff, rate=rate)
    long = Feedforward(t=[0.0, 1e4], u=[0.0, 0.0], z_d=[0, 0], input_kind='torque',
                       joint_names=['a'])
    with pytest.raises(ParameterError, match='samples'):
        StreamSchedule.build(long, rate=20000.0)     # 2e8 samples: refused, not built


def test_command_labels_carry_the_sample_time_and_the_index_and_old_labels_still_read():
    """'sample_time_ns:<ns>;sample:<k>/<n>': both fields, either alone, in any order;
    the label of recordings made before the index (time only) reads as before; an
    impossible index (k outside 0..n-1, not numbers) reads as none, not as a sample."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from stableinv_ros.recording.stream import (command_ends_stream, command_label,
                                                command_sample_index, command_sample_time)

    def _labelled(label):
        m = Float64MultiArray(data=[0.0])
        m.layout.dim = [MultiArrayDimension(label=label, size=1, stride=1)]
        return m
    assert command_label(1_500_000_000, 3, 10) == 'sample_time_ns:1500000000;sample:3/10'
    assert command_label(None, 0, 1) == 'sample:0/1' and command_label(7) == 'sample_time_ns:7'
    with pytest.raises(ValueError, match='outside 0..9'):
        command_label(5, 10, 10)
    both = _labelled(command_label(1_500_000_000, 3, 10))
    assert command_sample_time(both) == 1_500_000_000 and command_sample_index(both) == (3, 10)
    swapped = _labelled('sample:9/10;sample_time_ns:42')
    assert command_sample_time(swapped) == 42 and command_sample_index(swapped) == (9, 10)
    old = _labelled('sample_time_ns:1234000000')
    assert command_sample_time(old) == 1_234_000_000 and command_sample_index(old) is None
    unstamped = _labelled('sample:0/5')
    assert command_sample_time(unstamped) is None and command_sample_index(unstamped) == (0, 5)
    for bad in ('sample:5/5', 'sample:-1/5', 'sample:1/0', 'sample:a/5', 'sample:3',
                'sample_time_ns:x', ''):
        m = _labelled(bad)
        assert command_sample_index(m) is None and command_sample_time(m) is None, bad
    end = _labelled(command_label(end=True))
    assert end.layout.dim[0].label == 'stream:end' and command_ends_stream(end)
    assert command_sample_index(end) is None and command_sample_time(end) is None
    assert not command_ends_stream(both) and not command_ends_stream(Float64MultiArray())
    assert command_sample_time(Float64MultiArray(data=[1.0])) is None
    assert command_sample_index(Float64MultiArray(data=[1.0])) is None


def test_a_results_file_that_is_no_npz_is_refused_with_what_it_is(tmp_path):
    """A folder is 'a directory' (it was 'does not exist'); a text file is 'not a .npz
    archive' (numpy's own text advised allow_pickle=True)."""
    from stableinv_ros.results import Result
    (tmp_path / 'text.npz').write_text('t,u\n0,0\n')
    for path, why in ((tmp_path, 'is a directory'), (tmp_path / 'gone.npz', 'does not exist'),
                      (tmp_path / 'text.npz', 'not a .npz archive')):
        with pytest.raises(ParameterError, match=why) as e:
            Result.load_npz(path)
        assert 'allow_pickle' not in str(e.value)
