"""The whole job as separate processes: solve -> stream -> plant -> record -> report, replay."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from stableinv_ros.recording.analysis import run_data
from stableinv_ros.recording.reader import read_recording

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope='module')
def demo(ros_env, tmp_path_factory):
    from stableinv_ros.pipeline import run_pipeline
    tmp = tmp_path_factory.mktemp('run')
    rep = run_pipeline(output=tmp / 'run.mcap', model='two_arm', cache_dir=str(tmp / 'cache'),
                       log_dir=tmp / 'logs', domain_id=int(ros_env['ROS_DOMAIN_ID']),
                       settle=0.5, verbose=False)
    return rep, tmp


def test_closed_loop_reproduces_the_offline_simulation(demo):
    from stableinv_ros.inversion.solve import problem_from_params, solve
    from stableinv_ros.models.two_arm import TwoArm
    from stableinv_ros.simulation import simulate
    rep, tmp = demo
    assert rep['samples_sent'] == rep['samples_recorded'] > 2000
    assert rep['exit_codes'] and all(c == 0 for c in rep['exit_codes'].values()), rep
    run = run_data(rep['output'])
    res = solve(problem_from_params({'model': 'two_arm'}))
    off = simulate(TwoArm(), res.t, res.u, res.t[-1] + 0.5, interpolation='linear', step=1e-3)
    # recorded times -> the solver's time axis: the first streamed sample is at T0
    t = run.t_z - run.t_zd[0] + res.t[0]
    keep = (t >= off.t[0]) & (t <= off.t[-1])
    assert keep.sum() > 200
    diff = np.degrees(np.abs(run.z[keep, 0] - np.interp(t[keep], off.t, off.z[:, 0])))
    # measured 1e-4 deg; 0.033 deg while the plant's integrator took each new torque
    # alpha_f h = 0.47 ms late (Simulator.advance)
    assert diff.max() < 0.005, diff.max()
    # and the plant really moved: 30 deg, tracked
    assert np.degrees(run.z[-1, 0]) == pytest.approx(30.0, abs=0.005)
    assert rep['max_abs_error_deg'] < 0.005 and rep['residual_oscillation_deg'] < 0.005
    # the streamed samples are the recorded ones, in order
    assert len(run.t_cmd) == rep['samples_sent']
    assert run.feedforward is not None and run.feedforward.input_kind == 'torque'


def test_recording_reads_back_with_rosbags_message_for_message(demo):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    rep, _ = demo
    path = rep['output']
    rec = read_recording(path)
    assert not rec.truncated
    assert {'/clock', '/joint_states', '/plant_node/output', '/plant_node/beam',
            '/player_node/desired_output', '/solver_node/feedforward',
            '/effort_controller/commands', '/diagnostics'} <= set(rec.topics)
    ours = [m.ros_msg for m in read_ros2_messages(path, topics=['/plant_node/output'])]
    from pathlib import Path
    with AnyReader([Path(path)]) as ar:
        counts = {c.topic: c.msgcount for c in ar.connections}
        conns = [c for c in ar.connections if c.topic == '/plant_node/output']
        theirs = [ar.deserialize(raw, c.msgtype) for c, _, raw in ar.messages(connections=conns)]
        conns = [c for c in ar.connections if c.topic == '/solver_node/feedforward']
        (traj,) = [ar.deserialize(raw, c.msgtype) for c, _, raw in ar.messages(connections=conns)]
    assert counts == {t: rec.count(t) for t in rec.topics}
    assert [list(m.position) for m in ours] == [m.position.tolist() for m in theirs]
    assert [m.header.stamp.nanosec for m in ours] == [m.header.stamp.nanosec for m in theirs]
    assert len(traj.points) == len(run_data(path).feedforward.t)


def test_report_cli_on_the_recording(demo):
    import json
    rep, tmp = demo
    proc = subprocess.run([sys.executable, '-c', 'import sys; from stableinv_ros.cli import main;'
                           ' sys.exit(main())', 'report', rep['output'], '--json'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out['samples_sent'] == out['samples_recorded'] == rep['samples_sent']
    assert out['max_abs_error_deg'] == pytest.approx(rep['max_abs_error_deg'])


def test_replay_republishes_with_timing_and_qos(demo, ros_env, tmp_path):
    rep, _ = demo
    out = tmp_path / 'replayed.mcap'
    log = open(tmp_path / 'rec.log', 'wb')
    topics = "['/effort_controller/commands','/solver_node/feedforward','/plant_node/output']"
    rec_proc = subprocess.Popen(
        [sys.executable, '-m', 'stableinv_ros.nodes.recorder_node', '--ros-args',
         '-p', f'output:={out}', '-p', f'topics:={topics}'],
        env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    try:
        time.sleep(1.0)
        proc = subprocess.run(
            [sys.executable, '-c', 'import sys; from stableinv_ros.cli import main; '
             'sys.exit(main())', 'replay', rep['output'], '--rate', '2', '--wait', '3.0',
             '--topics', '/effort_controller/commands', '/solver_node/feedforward',
             '/plant_node/output'],
            env=ros_env, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        time.sleep(0.5)
    finally:
        rec_proc.send_signal(signal.SIGINT)
        rec_proc.wait(timeout=20)
        log.close()
    orig, again = read_recording(rep['output']), read_recording(out)
    for topic in ('/effort_controller/commands', '/plant_node/output'):
        a = [r[3] for r in orig.raw if r[0] == topic]
        b = [r[3] for r in again.raw if r[0] == topic]
        assert b == a, f'{topic}: {len(b)} of {len(a)} replayed messages recorded'
    assert again.count('/solver_node/feedforward') == 1
    assert again.topics['/solver_node/feedforward'].offered_qos_profiles[0]['durability'] == \
        'transient_local'
    # timing: the spacing of the output samples is kept, divided by --rate
    t_a = np.array([r[1] for r in orig.raw if r[0] == '/plant_node/output']) * 1e-9
    t_b = np.array([r[1] for r in again.raw if r[0] == '/plant_node/output']) * 1e-9
    ratio = (t_a[-1] - t_a[0]) / (t_b[-1] - t_b[0])
    assert ratio == pytest.approx(2.0, rel=0.1)


def test_ancf_closed_loop_reproduces_the_offline_simulation(ros_env, tmp_path):
    """The velocity-controlled ANCF arm (N = 4 for plant and inverse model, to stay quick)."""
    from stableinv_ros.models.ancf.manipulator import AncfManipulator
    from stableinv_ros.pipeline import run_pipeline
    from stableinv_ros.recording.cache import ResultCache
    from stableinv_ros.simulation import simulate
    rep = run_pipeline(output=tmp_path / 'ancf.mcap', model='ancf', problem={'elements': 4},
                       cache_dir=str(tmp_path / 'cache'), log_dir=tmp_path / 'logs',
                       domain_id=int(ros_env['ROS_DOMAIN_ID']), settle=0.5, verbose=False)
    assert rep['samples_sent'] == rep['samples_recorded'] > 1000
    run = run_data(rep['output'])
    assert run.feedforward.input_kind == 'velocity'
    assert run.topics['commands'] == '/velocity_controller/commands'
    from stableinv_ros import params as P
    values = P.defaults()
    values.update(model='ancf', elements=4)
    res = ResultCache(tmp_path / 'cache').get(values)
    assert res is not None, 'the solver cached its result under the parameter hash'
    off = simulate(AncfManipulator(elements=4), res.t, res.u, res.t[-1] + 0.5,
                   interpolation='linear')
    t = run.t_z - run.t_zd[0] + res.t[0]
    keep = (t >= off.t[0]) & (t <= off.t[-1])
    diff = np.degrees(np.abs(run.z[keep, 0] - np.interp(t[keep], off.t, off.z[:, 0])))
    assert diff.max() < 0.05, diff.max()
    from stableinv_ros.recording.analysis import offline_difference
    again = offline_difference(run, res, AncfManipulator(elements=4))
    assert again['closed_loop_vs_offline_max_deg'] == pytest.approx(diff.max(), abs=1e-3)
    assert np.degrees(run.z[-1, 0]) == pytest.approx(30.0, abs=0.05)
    assert len(run.shapes) > 10 and run.shapes[-1].shape == (4 * 4 + 1, 3)


def test_a_run_inverts_one_arm_and_drives_another_and_the_recording_says_both(ros_env,
                                                                               tmp_path):
    """Two-link arm: inverse model with k = 0.5 N m/rad, plant with k = 0.6 N m/rad."""
    from stableinv_ros.pipeline import run_pipeline
    rep = run_pipeline(output=tmp_path / 'mismatch.mcap', model='two_arm',
                       plant_params={'joint_stiffness': 0.6}, offline=True,
                       cache_dir=str(tmp_path / 'cache'), log_dir=tmp_path / 'logs',
                       domain_id=int(ros_env['ROS_DOMAIN_ID']), settle=0.5, verbose=False)
    assert rep['complete'], _why_incomplete(rep)
    assert rep['plant_arm']['joint_stiffness'] == 0.6
    assert rep['inverse_model_arm']['joint_stiffness'] == 0.5
    assert rep['arm_mismatch'] == {'joint_stiffness': (0.5, 0.6)}
    # the offline reference is the plant's own arm: the closed loop still reproduces it
    assert rep['closed_loop_vs_offline_max_deg'] < 0.05
    # and the mismatch shows: worse than the matched run of the demo (< 0.05 deg)
    assert rep['max_abs_error_deg'] > 0.1
    from stableinv_ros.recording.analysis import format_report
    assert 'differ in joint_stiffness (0.5 vs 0.6)' in format_report(rep)


def _why_incomplete(rep) -> str:
    """The reasons, what the client saw when it stopped, and the warnings of the nodes."""
    from pathlib import Path
    logs = []
    for log in sorted(Path(rep['log_dir']).glob('*.log')):
        lines = [ln for ln in log.read_text(errors='replace').splitlines()
                 if 'WARN' in ln or 'ERROR' in ln or 'stream done' in ln]
        logs += [f'{log.name}: {ln}' for ln in lines[-8:]]
    return '\n'.join([*rep['incomplete_reasons'], f"counts: {rep.get('waited_for_counts')}",
                      *logs])


@pytest.mark.parametrize('lead, divider, executor', [(0, 1, 'events'),
                                                     (20, 5, 'single_threaded')])
def test_lockstep_and_lead_protocols_lose_nothing_and_match_offline(lead, divider, executor,
                                                                   ros_env, tmp_path):
    """lead 0: one sample per tick (the serial lockstep; sample 0 stamped, sent ahead); lead 20 +
    clock_divider 5 (the pipeline's default): samples sent ahead with their sample time,
    queued by the plant. Nothing lost either way, the same closed loop. Plant and player
    spin the EventsExecutor (their default) in one case, the SingleThreadedExecutor in
    the other."""
    from stableinv_ros.pipeline import run_pipeline
    from stableinv_ros.recording.reader import read_recording
    from stableinv_ros.recording.stream import command_sample_time
    rep = run_pipeline(output=tmp_path / 'run.mcap', model='ancf', problem={'elements': 4},
                       offline=True, cache_dir=str(tmp_path / 'cache'),
                       log_dir=tmp_path / 'logs', domain_id=int(ros_env['ROS_DOMAIN_ID']),
                       settle=0.5, verbose=False, lead=lead, clock_divider=divider,
                       node_params={'plant_node': {'executor': executor},
                                    'player_node': {'executor': executor}})
    assert rep['complete'], _why_incomplete(rep)
    assert rep['samples_sent'] == rep['samples_recorded'] == rep['plant_commands_received']
    assert rep['closed_loop_vs_offline_max_deg'] < 0.05
    run = run_data(rep['output'])
    rec = read_recording(rep['output'])
    stamps = [command_sample_time(m) for _, _, m in rec.messages(run.topics['commands'])]
    if lead:
        # the recorded commands carry their sample times: 1 ms apart, in order
        assert None not in stamps and stamps == sorted(stamps)
        dt = np.diff(run.t_cmd)
        assert np.allclose(dt, 1e-3, atol=1e-6), (dt.min(), dt.max())
    else:
        # sample 0 goes out ahead, stamped (START_MARGIN); each later one answers its tick
        assert stamps[0] is not None and set(stamps[1:]) == {None}
        assert stamps[0] * 1e-9 == pytest.approx(run.t_zd[0], abs=1e-9)


def test_player_takes_the_feedforward_from_a_recording_and_ignores_malformed_ones(
        demo, ros_context, spinner):
    import rclpy
    from rclpy.parameter import Parameter
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from conftest import wait_until
    from stableinv_ros.nodes.player_node import LATCHED, PlayerNode
    rep, _ = demo
    player = PlayerNode(context=ros_context, parameter_overrides=[
        Parameter('trajectory_file', value=rep['output'])])
    recorded = run_data(rep['output']).feedforward
    assert player.feedforward is not None
    np.testing.assert_array_equal(player.feedforward.u, recorded.u)
    np.testing.assert_array_equal(player.feedforward.z_d, recorded.z_d)
    # a malformed trajectory on ~/feedforward: warned about, the good one stays
    pub_node = rclpy.create_node('bad_solver', context=ros_context)
    pub = pub_node.create_publisher(JointTrajectory, '/player_node/feedforward', LATCHED)
    bad = JointTrajectory(joint_names=['alpha', 'z_d'])
    bad.points = [JointTrajectoryPoint(positions=[0.0, float('nan')], velocities=[0.0, 0.0],
                                       effort=[0.0, 0.0]),
                  JointTrajectoryPoint(positions=[0.0, 0.0], velocities=[0.0, 0.0],
                                       effort=[0.0, 0.0])]
    bad.points[1].time_from_start.nanosec = 1000
    pub.publish(bad)
    spinner(player, pub_node)
    assert wait_until(lambda: pub.get_subscription_count() >= 1, 10.0)
    assert wait_until(lambda: player.feedforwards_rejected == 1, 10.0)
    np.testing.assert_array_equal(player.feedforward.u, recorded.u)
    with pytest.raises(Exception, match='no trajectory_msgs/JointTrajectory'):
        PlayerNode(context=ros_context, parameter_overrides=[
            Parameter('trajectory_file', value=str(_empty_recording(rep)))])


def _empty_recording(rep):
    """A valid MCAP with no trajectory in it."""
    from pathlib import Path
    from stableinv_ros.recording.bag import BagWriter
    path = Path(rep['log_dir']) / 'empty.mcap'
    BagWriter(path).close()
    return path


def test_failing_solve_ends_the_pipeline_with_the_reason_and_stops_every_node(ros_env, tmp_path):
    from pathlib import Path
    from stableinv_ros.pipeline import PipelineError, run_pipeline
    out = tmp_path / 'failed.mcap'
    t0 = time.monotonic()
    with pytest.raises(PipelineError, match='ConvergenceError'):
        run_pipeline(output=out, model='two_arm', problem={'max_iter': 1},
                     cache_dir=str(tmp_path / 'cache'), log_dir=tmp_path / 'logs',
                     domain_id=int(ros_env['ROS_DOMAIN_ID']), verbose=False)
    assert time.monotonic() - t0 < 90
    # no process of this run is left (the recorder's command line names the output file)
    left = []
    for proc in Path('/proc').iterdir():
        try:
            if proc.name.isdigit() and str(out) in (proc / 'cmdline').read_bytes().decode(
                    errors='replace'):
                left.append(proc.name)
        except OSError:
            continue
    assert not left, f'processes left: {left}'
    assert read_recording(out).topics                 # the recorder closed its file


@pytest.mark.parametrize('argv, says', [
    (['--rate', '0'], 'rate must be >= 1 and <= 20000 Hz, got 0.0'),
    (['--rate', 'nan'], 'rate must be >= 1'),
    (['--rtf', '-1'], 'rtf must be >= 0 and <= 1000'),
    (['--timeout', 'nan'], 'timeout must be > 0'),
    (['--settle', '-1'], 'settle must be >= 0 and <= 600 s'),
    (['--lead', '-1'], 'lead must be >= 0 and <= 10000 samples'),
    (['--clock-divider', '0'], 'clock_divider must be >= 1'),
    (['--thread-priority', '200'], 'thread_priority must be >= 0 and <= 99'),
    (['--plant-elements', '0'], 'elements must be >= 1'),
    (['--output', ''], 'output must name an .mcap file'),
    (['--output', '.'], 'output must be a file'),
])
def test_bad_pipeline_settings_are_refused_before_any_node_starts(argv, says, tmp_path, capsys,
                                                                  monkeypatch):
    """--rate 0 was a ZeroDivisionError, an output folder an IsADirectoryError, --timeout
    nan a client traceback; --rate nan and the others failed only once the nodes had
    started (exit 7, 5 s in) and had deleted the previous recording by then."""
    from stableinv_ros import pipeline
    monkeypatch.chdir(tmp_path)
    keep = tmp_path / 'keep.mcap'
    keep.write_bytes(b'the last run')
    started = []
    monkeypatch.setattr(pipeline.Processes, 'start', lambda *a: started.append(a))
    args = ['--model', 'two_arm', '--output', str(keep), *argv]
    t0 = time.monotonic()
    assert pipeline.main(args) == 2
    assert time.monotonic() - t0 < 5.0 and not started
    err = capsys.readouterr().err
    assert says in err and 'Traceback' not in err, err
    assert keep.read_bytes() == b'the last run'


def _processes_of_domain(domain: str) -> list[str]:
    """Live processes started with ROS_DOMAIN_ID=domain that run a stableinv_ros module."""
    from pathlib import Path
    found = []
    for proc in Path('/proc').iterdir():
        try:
            if not proc.name.isdigit():
                continue
            env = (proc / 'environ').read_bytes().split(b'\0')
            cmd = (proc / 'cmdline').read_bytes()
        except OSError:
            continue
        if f'ROS_DOMAIN_ID={domain}'.encode() in env and b'stableinv_ros' in cmd:
            found.append(proc.name + ': ' + cmd.replace(b'\0', b' ').decode(errors='replace'))
    return found


def test_a_pipeline_stopped_at_once_reports_no_figures_of_an_earlier_run(ros_env, tmp_path):
    """SIGTERM 0.3 s after the start, with a complete recording of an earlier run at
    --output: its figures were printed as this run's 'partial' recording (a review). Now
    exit 143 and no figures."""
    import shutil
    from pathlib import Path
    out = tmp_path / 'old.mcap'
    shutil.copy(Path(__file__).resolve().parent.parent / 'bags' / 'demo_run.mcap', out)
    proc = subprocess.Popen([sys.executable, '-m', 'stableinv_ros.pipeline', '--model',
                             'two_arm', '--output', str(out), '--log-dir', str(tmp_path / 'l'),
                             '--cache-dir', str(tmp_path / 'cache')],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 143, (stdout, stderr)
    assert 'max |z - z_d|' not in stdout and 'Traceback' not in stdout + stderr, stdout


@pytest.mark.parametrize('how', ['SIGTERM to the pipeline', 'Ctrl-C to its process group'])
def test_a_stopped_pipeline_stops_its_nodes_and_reports_the_partial_run(how, ros_env,
                                                                        tmp_path):
    """SIGTERM left all four nodes and the client running under init (the recording kept
    growing); Ctrl-C ended in KeyboardInterrupt tracebacks (-2) without a word on the
    run. Now both stop every node, report the partial recording as incomplete, and exit
    143 / 130 (a robustness review found both)."""
    from conftest import wait_until
    out, logs = tmp_path / 'stopped.mcap', tmp_path / 'logs'
    proc = subprocess.Popen([sys.executable, '-m', 'stableinv_ros.pipeline', '--model',
                             'two_arm', '--output', str(out), '--log-dir', str(logs),
                             '--cache-dir', str(tmp_path / 'cache')],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        # into the stream: the player has said so and the recording holds commands
        assert wait_until(lambda: (logs / 'player_node.log').exists() and 'streaming' in
                          (logs / 'player_node.log').read_text(errors='replace'), 120.0)
        time.sleep(0.5)
        if how.startswith('SIGTERM'):
            proc.send_signal(signal.SIGTERM)
        else:
            os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == (143 if how.startswith('SIGTERM') else 130), (stdout, stderr)
    assert 'interrupted' in stderr and 'Traceback' not in stdout + stderr, stderr[-2000:]
    assert 'INCOMPLETE' in stdout and 'partial' in stdout, stdout[-2000:]
    for log in logs.glob('*.log'):
        assert 'Traceback' not in log.read_text(errors='replace'), log.name
    assert wait_until(lambda: not _processes_of_domain(ros_env['ROS_DOMAIN_ID']), 10.0), \
        _processes_of_domain(ros_env['ROS_DOMAIN_ID'])
    assert not read_recording(out).truncated          # the recorder closed its file


def _ancf_pipeline_under_load(ros_env, tmp_path, priority):
    from stableinv_ros.pipeline import run_pipeline
    rep = run_pipeline(output=tmp_path / 'loaded.mcap', model='ancf', problem={'elements': 4},
                       cache_dir=str(tmp_path / 'cache'), log_dir=tmp_path / 'logs',
                       domain_id=int(ros_env['ROS_DOMAIN_ID']), settle=0.5, offline=True,
                       thread_priority=priority, verbose=False)
    assert rep['complete'], _why_incomplete(rep)
    assert rep['samples_sent'] == rep['samples_recorded'] == rep['plant_commands_received'] \
        > 1000
    assert all(c == 0 for c in rep['exit_codes'].values()), rep['exit_codes']
    assert rep['closed_loop_vs_offline_max_deg'] < 0.05, rep['closed_loop_vs_offline_max_deg']
    return rep


def test_ancf_pipeline_with_both_cores_busy_loses_nothing(ros_env, tmp_path, cpu_hogs):
    """Two CPU-burning processes on the two cores during the whole run."""
    _ancf_pipeline_under_load(ros_env, tmp_path, priority=0)


def test_ancf_pipeline_with_both_cores_busy_at_fifo_50_loses_nothing(ros_env, tmp_path,
                                                                     cpu_hogs):
    """The opt-in real-time case: plant and player at SCHED_FIFO 50, cores busy."""
    from conftest import fifo_permitted
    why = fifo_permitted()
    if why:
        pytest.skip(why)
    _ancf_pipeline_under_load(ros_env, tmp_path, priority=50)


def test_recorder_killed_mid_stream_gives_an_incomplete_report_and_a_repairable_file(
        ros_env, tmp_path):
    """SIGKILL of the recorder halfway through a lockstep stream (two-link arm)."""
    import json
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    from stableinv_ros.inversion.solve import problem_from_params, solve
    from stableinv_ros.nodes.orchestrator import run_session
    from stableinv_ros.pipeline import Processes
    ff = solve(problem_from_params({'model': 'two_arm'})).save_npz(tmp_path / 'ff.npz')
    out = tmp_path / 'killed.mcap'
    procs = Processes(ros_env, tmp_path / 'logs')
    rec = procs.start('recorder_node', ['-m', 'stableinv_ros.nodes.recorder_node', '--ros-args',
                                        '-p', f'output:={out}', '-p', 'use_sim_time:=true',
                                        '-p', 'flush_period:=0.2'])
    procs.start('plant_node', ['-m', 'stableinv_ros.nodes.plant_node', '--ros-args', '-p',
                               'model:=two_arm', '-p', 'lockstep:=true'])
    procs.start('player_node', ['-m', 'stableinv_ros.nodes.player_node', '--ros-args', '-p',
                                'use_sim_time:=true', '-p', f'trajectory_file:={ff}',
                                '-p', 'min_subscribers:=2'])

    def steps(c):
        c.wait_recording({'/effort_controller/commands', '/player_node/desired_output',
                          '/plant_node/output'}, timeout=30.0)
        c.start_stream(timeout=30.0)
        c.wait_for(lambda: int(c.player_state().get('samples_sent', 0)) > 1000, 60.0,
                   'half of the stream')
        rec.kill()
        return c.wait_stream_done(timeout=60.0)
    try:
        state = run_session(steps)
    finally:
        codes = procs.stop()
    assert codes['recorder_node'] == -9 and codes['plant_node'] == codes['player_node'] == 0
    assert int(state['samples_sent']) > 2000

    def report(path):
        return subprocess.run([sys.executable, '-c', 'import sys; from stableinv_ros.cli import '
                               'main; sys.exit(main())', 'report', str(path), '--json'],
                              capture_output=True, text=True, timeout=120)
    cut = report(out)
    assert cut.returncode == 8, cut.stderr
    rep = json.loads(cut.stdout)
    assert rep['complete'] is False and rep['max_abs_error_deg'] is None
    assert rep['incomplete_reasons'][0].startswith('the file is truncated')
    with pytest.raises(Exception):
        with AnyReader([Path(out)]) as ar:
            list(ar.messages())
    fixed = tmp_path / 'fixed.mcap'
    proc = subprocess.run([sys.executable, '-c', 'import sys; from stableinv_ros.cli import '
                           'main; sys.exit(main())', 'repair', str(out), '--out', str(fixed)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    with AnyReader([fixed]) as ar:
        n = sum(1 for c, _, _ in ar.messages() if c.topic == '/effort_controller/commands')
    assert n == read_recording(out).count('/effort_controller/commands') > 0
    again = json.loads(report(fixed).stdout)
    # whole again, yet still a run with holes: what came after the kill is missing
    assert again['complete'] is False and again['samples_recorded'] == n
    assert any('before the player reported its stream done' in r
               for r in again['incomplete_reasons']), again


@pytest.mark.parametrize('node, args, words', [
    ('solver_node', ['--params-file', '{tmp}/missing.yaml'],
     ['the ROS arguments are not valid', 'missing.yaml']),
    ('solver_node', ['--params-file', '{tmp}/malformed.yaml'],
     ['the ROS arguments are not valid', 'malformed.yaml']),
    ('plant_node', ['-p', 'command_topic:=bad topic!'],
     ['command_topic must be a valid ROS topic name', "'bad topic!'"]),
    ('player_node', ['-p', 'command_topic:=bad topic!'],
     ['command_topic must be a valid ROS topic name']),
    ('player_node', ['-p', 'trajectory_file:={tmp}/ff.csv'],
     ['trajectory_file must be a .npz result or a .mcap recording']),
    ('recorder_node', ['-p', 'output:={tmp}/a_file/run.mcap'],
     ['output: cannot write the MCAP file', 'a_file/run.mcap']),
    ('recorder_node', ['-p', 'output:={tmp}'], ['output: cannot write', 'Is a directory']),
    ('recorder_node', ['-p', 'output:=/dev/full'], ['output: cannot write', 'No space left']),
    ('recorder_node', ['--params-file', '{tmp}/empty_topics.yaml', '-p', 'output:={tmp}/x.mcap'],
     ['topics has no value', "write ['']"]),
])
def test_a_node_started_with_bad_arguments_says_why_in_one_line(ros_env, tmp_path, node, args,
                                                                 words):
    """A params file rcl cannot read, an invalid topic name, an output it cannot write:
    one line naming the cause, exit code 2, no traceback (each was a traceback, exit 1;
    the player with a bad command_topic died only when its first feedforward came)."""
    (tmp_path / 'malformed.yaml').write_text('solver_node:\n  ros__parameters:\n    step: [0.01\n')
    (tmp_path / 'empty_topics.yaml').write_text(
        'recorder_node:\n  ros__parameters:\n    topics: []\n')
    (tmp_path / 'a_file').write_text('')
    (tmp_path / 'ff.csv').write_text('t,u\n')
    cmd = [sys.executable, '-m', f'stableinv_ros.nodes.{node}', '--ros-args'] + [
        a.format(tmp=tmp_path) for a in args]
    proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    line = [ln for ln in proc.stderr.splitlines() if ': error: ' in ln]
    assert len(line) == 1 and line[0].startswith(f'{node}: error: '), proc.stderr
    for w in words:
        assert w in line[0], (w, line[0])
    assert f'{node}: error: {node}:' not in line[0]          # its name once


def test_sigterm_during_a_solve_answers_the_request_and_exits_cleanly(ros_env, ros_context,
                                                                      spinner, tmp_path):
    """SIGTERM while solver_node runs a long solve (a soft arm that fails after ~45 s):
    the solve is cancelled at its next iteration, the pending ~/compute is answered
    (success false, SolveCancelled), and the node exits 0 with nothing but its own lines
    (it used to leave the request unanswered and print 'exception was never retrieved')."""
    import rclpy
    from std_srvs.srv import Trigger
    from conftest import wait_until
    proc = subprocess.Popen(
        [sys.executable, '-m', 'stableinv_ros.nodes.solver_node', '--ros-args',
         '-p', 'model:=ancf', '-p', 'elements:=4', '-p', 'youngs_modulus:=100000.0',
         '-p', 'use_cache:=false', '-p', f'cache_dir:={tmp_path}'],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        client = rclpy.create_node('sigterm_client', context=ros_context)
        spinner(client)
        cli = client.create_client(Trigger, '/solver_node/compute')
        assert cli.wait_for_service(timeout_sec=30.0)
        fut = cli.call_async(Trigger.Request())
        time.sleep(3.0)                       # into the solve
        assert not fut.done()
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0, out
        assert wait_until(fut.done, 10.0), 'the pending request was not answered'
        assert not fut.result().success and 'SolveCancelled' in fut.result().message
        assert 'never retrieved' not in out and 'Traceback' not in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize('node', ['plant_node', 'recorder_node'])
@pytest.mark.parametrize('started', ['entry point', 'python -m stableinv_ros.nodes'])
def test_a_signal_while_a_node_still_imports_ends_it_with_exit_code_0(started, node, sig,
                                                                      ros_env, tmp_path):
    """Ctrl-C or SIGTERM while the node's modules still import: the console entry point
    (nodes/entry.py, what ros2 run starts) and ``python -m stableinv_ros.nodes <node>``
    (what the pipeline starts) end with exit code 0 and no traceback. Before, the
    module's own main died of the signal there (-2 with a KeyboardInterrupt traceback,
    or -15): the colcon test stopped a plant that way in a fresh-clone run, and the
    pipeline started ``python -m stableinv_ros.nodes.<node>``, which still does. The
    signal goes out when ``-X importtime`` reports numpy imported, which only the
    node's module imports."""
    code = f'import sys; from stableinv_ros.nodes.entry import {node}; sys.exit({node}())'
    how = (['-c', code] if started == 'entry point' else ['-m', 'stableinv_ros.nodes', node])
    args = ['--ros-args', '-p', f'output:={tmp_path / "x.mcap"}'] if node == 'recorder_node' \
        else []
    for attempt in range(3):
        proc = subprocess.Popen([sys.executable, '-X', 'importtime', *how, *args],
                                env=ros_env, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        err = []
        watchdog = threading.Timer(60.0, proc.kill)    # a node that never saw it: no hang
        watchdog.start()
        try:
            for line in proc.stderr:
                err.append(line)
                if line.split('|')[-1].strip() == 'numpy':
                    proc.send_signal(sig)
                    break
            err += proc.stderr.readlines()
            proc.wait(timeout=30)
        finally:
            watchdog.cancel()
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        err = ''.join(err)
        # a reader that lagged behind the child's import lines signals too late: again
        if f'[{node}]' not in err:
            break
    assert f'[{node}]' not in err, 'the node had started before the signal 3 times: no test'
    assert proc.returncode == 0, (proc.returncode, err[-2000:])
    assert 'Traceback' not in err and 'KeyboardInterrupt' not in err, err[-2000:]
