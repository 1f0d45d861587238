"""The MCAP layout rosbag2 writes, read back by independent readers (no rclpy here)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2._dynamic import serialize_dynamic

from stableinv_ros.recording.analysis import metrics, run_data
from stableinv_ros.recording.bag import BagWriter, qos_profile_dict
from stableinv_ros.recording.reader import RecordingError, read_recording
from stableinv_ros.recording.schema import SEPARATOR, schema_text, type_hash

REPO = Path(__file__).resolve().parent.parent
F64 = 'std_msgs/msg/Float64MultiArray'
JS = 'sensor_msgs/msg/JointState'
DIAG = 'diagnostic_msgs/msg/DiagnosticArray'


def encoder(type_name):
    return serialize_dynamic(type_name, schema_text(type_name))[type_name]


def js(t, pos):
    sec = int(np.floor(t))
    return {'header': {'stamp': {'sec': sec, 'nanosec': int(round((t - sec) * 1e9))},
                       'frame_id': ''}, 'name': ['z'], 'position': list(pos), 'velocity': [],
            'effort': []}


def diagnostics(t, **values):
    """A DiagnosticArray with one status holding ``values`` (as the nodes report)."""
    sec = int(np.floor(t))
    return encoder(DIAG)({'header': {'stamp': {'sec': sec, 'nanosec': 0}, 'frame_id': ''},
                          'status': [{'level': 0, 'name': 'synthetic', 'message': '',
                                      'hardware_id': '',
                                      'values': [{'key': k, 'value': str(v)}
                                                 for k, v in values.items()]}]})


def write_run(path, n=200, flush_every=None, sent=False, plant=None, drop=(), plant_extra=None):
    """A synthetic run: commands, z_d and z at 1 kHz, z = z_d + a known error.

    ``sent``: the player's samples_sent on /diagnostics at the end (True: n; False,
    the default: no /diagnostics); ``plant``: the plant's stream_commands_received;
    ``plant_extra``: further plant counts (stream_commands_missing, ...); ``drop``:
    sample indices whose command and z_d are left out (lost samples).
    """
    enc_f, enc_j = encoder(F64), encoder(JS)
    w = BagWriter(path, chunk_size=1 << 20, flush_period=1e9)
    w.add_topic('/effort_controller/commands', F64)
    w.add_topic('/player_node/desired_output', JS,
                [qos_profile_dict(depth=100)])
    w.add_topic('/plant_node/output', JS, [qos_profile_dict(depth=100)])
    if sent is not False:
        w.add_topic('/diagnostics', DIAG)
    t = 1.0 + 1e-3 * np.arange(n)
    zd = np.radians(10.0) * np.clip((t - 1.0) / (0.5 * n * 1e-3), 0, 1)
    err = np.radians(0.01) * np.sin(40 * t)
    for k in range(n):
        ns = int(round(t[k] * 1e9))
        if k not in drop:
            w.write('/effort_controller/commands',
                    enc_f({'layout': {'dim': [], 'data_offset': 0}, 'data': [float(k)]}), ns)
            w.write('/player_node/desired_output', enc_j(js(t[k], [zd[k]])), ns)
        w.write('/plant_node/output', enc_j(js(t[k], [zd[k] + err[k]])), ns)
        if flush_every and (k + 1) % flush_every == 0:
            w.flush()
    counts = {} if sent is False else {'samples_sent': n if sent is True else sent}
    if plant is not None:
        counts['stream_commands_received'] = plant
    counts.update(plant_extra or {})
    if counts:
        w.write('/diagnostics', diagnostics(t[-1], **counts), int(round(t[-1] * 1e9)) + 1)
    return w, t, zd, err


def test_schema_text_lists_each_dependency_once_depth_first():
    text = schema_text('trajectory_msgs/msg/JointTrajectory')
    blocks = text.split(SEPARATOR + '\n')
    names = [b.splitlines()[0] for b in blocks[1:]]
    assert names == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time',
                     'MSG: trajectory_msgs/JointTrajectoryPoint',
                     'MSG: builtin_interfaces/Duration']
    assert type_hash(F64).startswith('RIHS01_') and len(type_hash(F64)) == 7 + 64


def test_file_has_the_rosbag2_layout(tmp_path):
    path = tmp_path / 'run.mcap'
    w, *_ = write_run(path, n=50)
    w.close()
    with open(path, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == 150
        assert summary.statistics.channel_count == 3
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg' and schema.name.count('/msg/') == 1
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
            qos = yaml.safe_load(ch.metadata['offered_qos_profiles'])
            assert qos[0]['reliability'] == 'reliable' and qos[0]['history'] == 'keep_last'
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    info = yaml.safe_load(meta['rosbag2']['serialized_metadata'])['rosbag2_bagfile_information']
    assert info['storage_identifier'] == 'mcap' and info['message_count'] == 150
    counts = {e['topic_metadata']['name']: e['message_count']
              for e in info['topics_with_message_count']}
    assert counts == {'/effort_controller/commands': 50, '/player_node/desired_output': 50,
                      '/plant_node/output': 50}


def test_independent_readers_agree_value_for_value(tmp_path):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    path = tmp_path / 'run.mcap'
    w, t, zd, err = write_run(path, n=120)
    w.close()
    ours = [(topic, ns, msg) for topic, ns, msg in read_recording(path).messages()]
    theirs = [(m.channel.topic, m.log_time_ns, m.ros_msg)
              for m in read_ros2_messages(str(path))]
    with AnyReader([path]) as ar:
        rb = [(c.topic, ns, ar.deserialize(raw, c.msgtype)) for c, ns, raw in ar.messages()]
    assert len(ours) == len(theirs) == len(rb) == 360
    ours.sort(key=lambda r: (r[1], r[0]))
    theirs.sort(key=lambda r: (r[1], r[0]))
    rb.sort(key=lambda r: (r[1], r[0]))
    for (a, b, c) in zip(ours, theirs, rb):
        assert a[0] == b[0] == c[0] and a[1] == b[1] == c[1]
        if a[0].endswith('/commands'):
            assert list(a[2].data) == list(b[2].data) == list(c[2].data)
        else:
            assert list(a[2].position) == list(b[2].position) == list(c[2].position)
            assert a[2].header.stamp.nanosec == c[2].header.stamp.nanosec


def test_metrics_of_a_known_run(tmp_path):
    path = tmp_path / 'run.mcap'
    w, t, zd, err = write_run(path, n=400, sent=True)
    w.close()
    rep = metrics(run_data(path))
    assert rep['max_abs_error_deg'] == pytest.approx(np.degrees(np.abs(err)).max(), rel=1e-9)
    assert rep['rms_error_deg'] == pytest.approx(np.sqrt(np.mean(np.degrees(err) ** 2)),
                                                 rel=1e-9)
    after = t > t[200]
    assert rep['residual_oscillation_deg'] == pytest.approx(
        np.degrees(np.abs(err[after])).max(), rel=1e-9)
    assert rep['samples_recorded'] == rep['samples_sent'] == 400
    assert rep['complete'] and rep['incomplete_reasons'] == []


def test_samples_the_player_skipped_are_said_as_skipped_not_as_lost(tmp_path):
    """lead 0: a late tick makes the player skip samples (samples_skipped); the plant
    sees the same gap in the indices. The run is incomplete for the skip (the plant
    never got those samples), and nothing is reported lost on the way."""
    path = tmp_path / 'run.mcap'
    w, *_ = write_run(path, n=400, sent=True, plant=400,
                      plant_extra={'stream_commands_missing': 9, 'samples_skipped': 9})
    w.close()
    rep = metrics(run_data(path))
    assert rep['incomplete_reasons'] == [
        'the player skipped 9 samples (their ticks came late: samples_skipped on its '
        '/diagnostics): the plant never got them, and the closed loop is not the one of '
        'the feedforward']


@pytest.mark.parametrize('kwargs,why', [
    ({'drop': (17, 18, 19)}, '3 of the 400 commands the player sent are missing'),
    ({'sent': False}, "the player's count of sent samples"),
    ({'plant': 398}, 'the plant received 398 of the 400 commands'),
    ({'plant': 400, 'plant_extra': {'stream_commands_missing': 2}},
     '2 samples of the stream never reached the plant'),
    ({'plant': 400, 'plant_extra': {'stream_commands_missing': 5, 'samples_skipped': 3}},
     '2 samples of the stream never reached the plant'),
    ({'plant': 400, 'plant_extra': {'stream_commands_late': 4}},
     '4 stamped samples reached the plant after their step'),
    ({'plant': 400, 'plant_extra': {'stream_lockstep_timeouts': 1}},
     'the plant waited in vain for a command 1 time(s)'),
])
def test_a_run_with_holes_is_incomplete_and_has_no_figures(tmp_path, kwargs, why):
    import json
    path = tmp_path / 'run.mcap'
    w, *_ = write_run(path, n=400, **{'sent': True, **kwargs})
    w.close()
    rep = metrics(run_data(path))
    assert not rep['complete'] and any(why in r for r in rep['incomplete_reasons']), rep
    proc = subprocess.run([sys.executable, '-c', 'import sys; from stableinv_ros.cli import main;'
                           ' sys.exit(main())', 'report', str(path), '--json'],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 8, proc.stderr
    out = json.loads(proc.stdout)
    assert out['complete'] is False and any(why in r for r in out['incomplete_reasons'])
    assert out['max_abs_error_deg'] is None and out['residual_oscillation_deg'] is None
    proc = subprocess.run([sys.executable, '-c', 'import sys; from stableinv_ros.cli import main;'
                           ' sys.exit(main())', 'report', str(path)],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 8 and 'INCOMPLETE RUN' in proc.stdout and why in proc.stdout
    assert 'max |z - z_d|' not in proc.stdout and 'residual after tf' not in proc.stdout


def test_a_plant_output_gap_makes_the_run_incomplete(tmp_path):
    path = tmp_path / 'gap.mcap'
    w, t, zd, err = write_run(path, n=300, sent=True)
    w.close()
    rec = read_recording(path)
    # rewrite without 50 plant output samples in the middle
    out = tmp_path / 'holes.mcap'
    w2 = BagWriter(out, flush_period=1e9)
    for topic, info in rec.topics.items():
        w2.add_topic(topic, info.type)
    for k, (topic, log_ns, _pub, data) in enumerate(rec.raw):
        if topic == '/plant_node/output' and 1.1 <= log_ns * 1e-9 < 1.15:
            continue
        w2.write(topic, data, log_ns)
    w2.close()
    rep = metrics(run_data(out))
    assert not rep['complete']
    assert any('the plant output has a gap of 0.051 s' in r for r in rep['incomplete_reasons'])


def test_killed_writer_leaves_a_file_readable_up_to_its_last_chunk(tmp_path):
    """A child writes, flushes twice, writes more, then is SIGKILLed."""
    path = tmp_path / 'killed.mcap'
    code = f'''
import os, signal, sys
sys.path.insert(0, {str(REPO)!r}); sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_mcap_bag import write_run
w, *_ = write_run({str(path)!r}, n=250, flush_every=100)
os.kill(os.getpid(), signal.SIGKILL)
'''
    proc = subprocess.run([sys.executable, '-c', code], timeout=60)
    assert proc.returncode == -9
    rec = read_recording(path)
    assert rec.truncated
    # 2 flushes x 100 samples x 3 topics reached the file; the last 50 samples did not
    assert rec.count('/effort_controller/commands') == 200
    assert len(rec.raw) == 600
    data = [m.data[0] for _, _, m in rec.messages('/effort_controller/commands')]
    assert data == [float(k) for k in range(200)]
    rep = metrics(run_data(path))
    assert not rep['complete'] and rep['incomplete_reasons'][0].startswith(
        'the file is truncated')


@pytest.mark.parametrize('content,why', [(None, 'does not exist'), (b'', 'not a readable MCAP'),
                                         (b'garbage' * 10, 'invalid magic')])
def test_missing_or_corrupt_file_is_a_clear_error(tmp_path, content, why):
    path = tmp_path / 'bad.mcap'
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(RecordingError, match=why):
        read_recording(path)
    proc = subprocess.run([sys.executable, '-c', 'import sys; from stableinv_ros.cli import main;'
                           ' sys.exit(main())', 'report', str(path), '--json'],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 6
    assert 'stableinv report: error:' in proc.stderr and why in proc.stderr
    assert 'Traceback' not in proc.stderr
    proc = subprocess.run([sys.executable, '-c', 'import sys; from stableinv_ros.cli import main;'
                           ' sys.exit(main())', 'replay', str(path)],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 6 and 'stableinv replay: error:' in proc.stderr
    assert why in proc.stderr and 'Traceback' not in proc.stderr


def test_report_json_has_exactly_the_contract_keys(tmp_path):
    import json
    path = tmp_path / 'run.mcap'
    w, *_ = write_run(path, n=100, sent=True)
    w.close()
    proc = subprocess.run([sys.executable, '-c', 'import sys; from stableinv_ros.cli import main;'
                           ' sys.exit(main())', 'report', str(path), '--json', '--plot',
                           str(tmp_path / 'plots')],
                          capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout)
    assert list(rep) == ['complete', 'incomplete_reasons', 'max_abs_error_deg',
                         'rms_error_deg', 'residual_oscillation_deg', 'samples_sent',
                         'samples_recorded']
    assert rep['samples_recorded'] == 100 and rep['complete'] is True
    assert sorted(p.name for p in (tmp_path / 'plots').iterdir()) == [
        'run_error.png', 'run_input.png', 'run_output.png', 'run_shapes.png']


@pytest.mark.parametrize('kwargs, name', [
    ({'compression': 'gzip'}, 'compression'), ({'compression': None}, 'compression'),
    ({'chunk_size': 0}, 'chunk_size'), ({'chunk_size': 1.5}, 'chunk_size'),
    ({'flush_period': -1.0}, 'flush_period'), ({'flush_period': float('nan')}, 'flush_period'),
])
def test_writer_settings_out_of_range_are_refused_by_name(tmp_path, kwargs, name):
    from stableinv_ros.errors import ParameterError
    with pytest.raises(ParameterError, match=name):
        BagWriter(tmp_path / 'x.mcap', **kwargs)
    assert not (tmp_path / 'x.mcap').exists()      # refused before the file is opened


@pytest.mark.parametrize('args, name', [
    (('/a', b'\x00\x01\x00\x00', -1), 'log_time_ns'),
    (('/a', b'\x00\x01\x00\x00', 2 ** 70), 'log_time_ns'),
    (('/a', b'\x00\x01\x00\x00', 1.5), 'log_time_ns'),
    (('/a', b'\x00\x01\x00\x00', 10, -5), 'publish_time_ns'),
    (('/a', 5, 10), 'data'),
    (('/not_registered', b'\x00\x01\x00\x00', 10), 'not registered'),
])
def test_writer_refuses_bad_messages_and_keeps_the_good_ones(tmp_path, args, name):
    from stableinv_ros.errors import ParameterError
    path = tmp_path / 'x.mcap'
    w = BagWriter(path, flush_period=1e9)
    w.add_topic('/a', F64)
    good = encoder(F64)({'layout': {'dim': [], 'data_offset': 0}, 'data': [1.0]})
    w.write('/a', good, 1)
    with pytest.raises(ParameterError, match=name):
        w.write(*args)
    w.write('/a', good, 2)
    w.close()
    with open(path, 'rb') as f:
        msgs = [(m.log_time, m.data) for _, _, m in make_reader(f).iter_messages()]
    assert msgs == [(1, good), (2, good)]     # the bad one left no trace, sequence intact


def test_the_demo_draws_no_figures_of_an_incomplete_run(tmp_path, monkeypatch):
    """make demo: an incomplete ROS run ends with exit 8 and no run figures (they were
    drawn before the completeness check). The offline parts are stubbed here."""
    import stableinv_ros.demo as demo
    import stableinv_ros.pipeline as pipeline
    import stableinv_ros.plots.run as plots_run
    monkeypatch.setattr(demo, 'two_arm_part', lambda out: [])
    monkeypatch.setattr(demo, 'ancf_part', lambda out: [])
    monkeypatch.setattr(pipeline, 'run_pipeline', lambda output: {
        'complete': False, 'incomplete_reasons': ['3 of 1701 samples lost'],
        'output': str(tmp_path / 'run.mcap')})

    def no_plot(*a, **k):
        raise AssertionError('plotted an incomplete run')
    monkeypatch.setattr(plots_run, 'plot_run', no_plot)
    assert demo.main(['--out', str(tmp_path / 'demo'), '--bag', str(tmp_path / 'run.mcap')]) == 8
