"""``stableinv repair``: cut-short MCAP recordings made whole, read back by rosbags (no ROS)."""
from __future__ import annotations

import io
import shutil
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from mcap_ros2._dynamic import serialize_dynamic
from rosbags.highlevel import AnyReader, AnyReaderError

from stableinv_ros.cli import main
from stableinv_ros.recording.bag import BagWriter, qos_profile_dict
from stableinv_ros.recording.reader import read_recording
from stableinv_ros.recording.repair import default_output, repair
from stableinv_ros.recording.schema import schema_text, type_hash

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / 'bags' / 'demo_run.mcap'
F64 = 'std_msgs/msg/Float64MultiArray'
JS = 'sensor_msgs/msg/JointState'


def encoder(type_name):
    return serialize_dynamic(type_name, schema_text(type_name))[type_name]


def write_bag(path, n=300, flush_every=100, extra=0):
    """A BagWriter file of real CDR: n commands and n outputs, a chunk per ``flush_every``.

    ``extra`` more samples are written but not flushed (lost to a SIGKILL). The
    writer is returned open: its file on disk is what a killed recorder leaves.
    """
    enc_f, enc_j = encoder(F64), encoder(JS)
    w = BagWriter(path, chunk_size=1 << 20, flush_period=1e9)
    w.add_topic('/effort_controller/commands', F64)
    w.add_topic('/plant_node/output', JS, [qos_profile_dict(depth=100, durability='transient_local')])
    for k in range(n + extra):
        ns = 1_000_000_000 + k * 1_000_000
        w.write('/effort_controller/commands',
                enc_f({'layout': {'dim': [], 'data_offset': 0}, 'data': [k * 0.5]}), ns)
        w.write('/plant_node/output', enc_j({
            'header': {'stamp': {'sec': 1, 'nanosec': k * 1_000_000}, 'frame_id': ''},
            'name': ['z'], 'position': [1e-3 * k], 'velocity': [], 'effort': []}),
            ns + 250_000, publish_time_ns=ns + 100)
        if (k + 1) % flush_every == 0 and k < n:
            w.flush()
    return w


def top_records(path):
    """(offset, record) of each whole top-level record, chunks not expanded."""
    out = []
    with open(path, 'rb') as f:
        offset = 0
        try:
            for rec in StreamReader(f, emit_chunks=True).records:
                out.append((offset, rec))
                offset = f.tell()
        except Exception:  # noqa: BLE001 - the cut
            pass
    return out


def file_messages(path):
    """Messages in file order as (topic, log, publish, sequence, bytes), up to the damage."""
    channels, out = {}, []
    with open(path, 'rb') as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    out.append((channels[rec.channel_id], rec.log_time, rec.publish_time,
                                rec.sequence, rec.data))
        except Exception:  # noqa: BLE001 - the cut
            pass
    return out


def channels_of(path):
    """topic -> (schema name, schema encoding, schema bytes, message encoding, metadata)."""
    schemas, out = {}, {}
    with open(path, 'rb') as f:
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    s = schemas[rec.schema_id]
                    out[rec.topic] = (s.name, s.encoding, s.data, rec.message_encoding,
                                      dict(rec.metadata))
        except Exception:  # noqa: BLE001 - the cut
            pass
    return out


def cut(src, dst, size):
    dst.write_bytes(Path(src).read_bytes()[:size])
    return dst


def check_repaired(damaged, fixed):
    """rosbags refuses ``damaged``, opens ``fixed``; both hold the same messages and channels."""
    with pytest.raises(AnyReaderError):
        with AnyReader([damaged]):
            pass
    assert file_messages(fixed) == file_messages(damaged)       # bytes, times, order
    before, after = read_recording(damaged), read_recording(fixed)
    assert before.truncated and not after.truncated
    assert after.raw == before.raw and after.profile == 'ros2'
    assert channels_of(fixed) == channels_of(damaged)
    with AnyReader([fixed]) as ar:
        theirs = sorted((c.topic, ns, bytes(raw)) for c, ns, raw in ar.messages())
        types = {c.topic: (c.msgtype, c.ext.serialization_format,
                           [q.durability.name for q in c.ext.offered_qos_profiles])
                 for c in ar.connections}
    assert theirs == sorted((t, ns, data) for t, ns, _pub, data in before.raw)
    assert types == {t: (i.type, 'cdr', [q['durability'].upper() for q in i.offered_qos_profiles])
                     for t, i in before.topics.items()}
    with open(fixed, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        assert reader.get_summary().statistics.message_count == len(before.raw)
    info = yaml.safe_load(after.metadata['rosbag2']['serialized_metadata'])
    info = info['rosbag2_bagfile_information']
    counts = {e['topic_metadata']['name']: e['message_count']
              for e in info['topics_with_message_count']}
    assert counts == {t: before.count(t) for t in before.topics}
    assert info['message_count'] == len(before.raw)
    assert info['relative_file_paths'] == [fixed.name]
    return info


def test_killed_recorder_file_is_made_whole(tmp_path):
    """The file a SIGKILL leaves: three flushed chunks, the last samples only in memory."""
    w = write_bag(tmp_path / 'rec.mcap', n=300, flush_every=100, extra=20)
    killed = cut(w.path, tmp_path / 'killed.mcap', w.path.stat().st_size)
    w.close()
    res = repair(killed)
    assert res.output == tmp_path / 'killed.repaired.mcap' == default_output(killed)
    assert res.truncated and res.scan.damage_offset == killed.stat().st_size
    assert 'ends after its last complete record' in res.scan.reason
    assert res.counts == {'/effort_controller/commands': 300, '/plant_node/output': 300}
    info = check_repaired(killed, res.output)
    topic = {e['topic_metadata']['name']: e['topic_metadata']
             for e in info['topics_with_message_count']}['/plant_node/output']
    assert topic['type'] == JS and topic['type_description_hash'] == type_hash(JS)
    assert yaml.safe_load(topic['offered_qos_profiles'])[0]['durability'] == 'transient_local'
    assert set(info) == set(w.metadata()['rosbag2_bagfile_information'])


def test_bag_cut_inside_a_chunk_keeps_the_whole_chunks_before_it(tmp_path):
    w = write_bag(tmp_path / 'rec.mcap', n=400, flush_every=100)
    w.close()
    chunks = [(off, rec) for off, rec in top_records(w.path) if isinstance(rec, Chunk)]
    assert len(chunks) == 4
    off, chunk = chunks[2]
    damaged = cut(w.path, tmp_path / 'cut.mcap', off + len(chunk.data) // 2)
    res = repair(damaged, tmp_path / 'out' / 'fixed.mcap')
    assert res.scan.damage_offset == off and 'Chunk record' in res.scan.reason
    assert res.counts == {'/effort_controller/commands': 200, '/plant_node/output': 200}
    check_repaired(damaged, res.output)


def test_damaged_chunk_in_a_full_length_file_ends_the_recovery(tmp_path):
    """A flipped byte inside a chunk: that chunk and all after it are dropped."""
    w = write_bag(tmp_path / 'rec.mcap', n=300, flush_every=100)
    w.close()
    off, chunk = [(o, r) for o, r in top_records(w.path) if isinstance(r, Chunk)][1]
    data = bytearray(w.path.read_bytes())
    data[off + 60 + len(chunk.data) // 2] ^= 0xFF
    bad = tmp_path / 'flipped.mcap'
    bad.write_bytes(bytes(data))
    res = repair(bad)
    assert res.truncated and res.scan.damage_offset == off and 'damaged' in res.scan.reason
    assert res.message_count == 200
    assert file_messages(res.output) == file_messages(bad)
    with AnyReader([res.output]) as ar:
        assert sum(1 for _ in ar.messages()) == 200


def test_demo_recording_cut_mid_chunk_through_the_cli(tmp_path, capsys):
    chunks = [(off, rec) for off, rec in top_records(DEMO) if isinstance(rec, Chunk)]
    off, chunk = chunks[len(chunks) // 2]
    damaged = cut(DEMO, tmp_path / 'demo_cut.mcap', off + len(chunk.data) // 2)
    assert main(['repair', str(damaged)]) == 0
    text = capsys.readouterr().out
    fixed = tmp_path / 'demo_cut.repaired.mcap'
    assert 'truncated' in text and 'not truncated' not in text
    assert f'damage begins at byte {off} of {damaged.stat().st_size}' in text
    assert f'wrote {fixed}' in text
    before = read_recording(damaged)
    for topic in before.topics:
        line = next(ln for ln in text.splitlines() if ln.split()[:1] == [topic])
        assert int(line.split()[1]) == before.count(topic)
    assert 'rosbag2' not in before.metadata           # written at close: lost with the tail
    check_repaired(damaged, fixed)


def test_report_of_a_cut_recording_writes_no_plots(tmp_path, capsys):
    """report --plot of an incomplete run: exit 8, 'no plots', and no figure written (the
    tracking plot was written unmarked, a figure of a broken run; a robustness review);
    the intact recording still gets its plots."""
    chunks = [(off, rec) for off, rec in top_records(DEMO) if isinstance(rec, Chunk)]
    off, chunk = chunks[len(chunks) // 2]
    damaged = cut(DEMO, tmp_path / 'demo_cut.mcap', off + len(chunk.data) // 2)
    assert main(['report', str(damaged), '--plot', str(tmp_path / 'cut')]) == 8
    assert 'no plots: the run is incomplete' in capsys.readouterr().err
    assert not list((tmp_path / 'cut').glob('*.png'))
    assert main(['report', str(DEMO), '--plot', str(tmp_path / 'whole')]) == 0
    assert list((tmp_path / 'whole').glob('*.png'))


def test_intact_file_round_trips_message_for_message(tmp_path, capsys):
    src = shutil.copy(DEMO, tmp_path / 'demo.mcap')
    assert main(['repair', str(src), '--out', str(tmp_path / 'copy.mcap')]) == 0
    assert 'not truncated' in capsys.readouterr().out
    fixed = tmp_path / 'copy.mcap'
    assert file_messages(fixed) == file_messages(DEMO)
    assert channels_of(fixed) == channels_of(DEMO)
    a, b = read_recording(DEMO), read_recording(fixed)
    assert not b.truncated and a.raw == b.raw and a.topics == b.topics
    old = yaml.safe_load(a.metadata['rosbag2']['serialized_metadata'])
    new = yaml.safe_load(b.metadata['rosbag2']['serialized_metadata'])
    for info in (old, new):
        del info['rosbag2_bagfile_information']['relative_file_paths']
        for f in info['rosbag2_bagfile_information']['files']:
            del f['path']
    assert new == old
    with AnyReader([fixed]) as ar:
        assert sum(1 for _ in ar.messages()) == len(a.raw)


def test_damage_in_the_summary_loses_no_message(tmp_path, capsys):
    damaged = cut(DEMO, tmp_path / 'tail.mcap', DEMO.stat().st_size - 100)
    (tmp_path / 'out').mkdir()
    assert main(['repair', str(damaged), '--out', str(tmp_path / 'out')]) == 0
    assert 'in the summary section, after every message' in capsys.readouterr().out
    fixed = tmp_path / 'out' / 'tail.repaired.mcap'
    assert file_messages(fixed) == file_messages(DEMO)
    with AnyReader([fixed]) as ar:
        assert ar.message_count == len(read_recording(DEMO).raw)


def test_other_metadata_records_and_attachments_are_kept(tmp_path):
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile='ros2', library='test')
    sid = w.register_schema(F64, 'ros2msg', schema_text(F64).encode())
    cid = w.register_channel('/cmd', 'cdr', sid, {'offered_qos_profiles': '', 'x': 'y'})
    w.add_metadata('calibration', {'gain': '2.5'})
    w.add_attachment(1, 2, 'notes.txt', 'text/plain', b'hello')
    enc = encoder(F64)
    for k in range(50):
        w.add_message(cid, 10 + k, enc({'layout': {'dim': [], 'data_offset': 0},
                                        'data': [float(k)]}), 10 + k, k)
    w.flush()
    damaged = tmp_path / 'raw.mcap'
    damaged.write_bytes(buf.getvalue())
    res = repair(damaged)
    assert res.metadata == ['calibration', 'rosbag2'] and res.attachments == 1
    with open(res.output, 'rb') as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        att = [(a.name, a.media_type, a.data, a.create_time, a.log_time)
               for a in reader.iter_attachments()]
    assert meta['calibration'] == {'gain': '2.5'}
    assert att == [('notes.txt', 'text/plain', b'hello', 1, 2)]
    assert file_messages(res.output) == file_messages(damaged)
    assert channels_of(res.output)['/cmd'][4] == {'offered_qos_profiles': '', 'x': 'y'}


@pytest.mark.parametrize('content,why', [
    (None, 'does not exist'), (b'', 'the file is empty'),
    (b'garbage' * 10, 'no MCAP magic'),
    (b'\x89MCAP0\r\n\x01\x30\x00', 'not a readable MCAP file'),
])
def test_missing_or_non_mcap_file_is_a_clear_error(tmp_path, capsys, content, why):
    path = tmp_path / 'bad.mcap'
    if content is not None:
        path.write_bytes(content)
    assert main(['repair', str(path)]) == 6
    err = capsys.readouterr().err
    assert err.startswith('stableinv repair: error:') and str(path) in err and why in err
    assert 'Traceback' not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if content is None else ['bad.mcap'])


def test_header_only_file_has_nothing_to_recover(tmp_path, capsys):
    buf = io.BytesIO()
    Writer(buf).start(profile='ros2', library='test')
    path = tmp_path / 'empty.mcap'
    path.write_bytes(buf.getvalue())
    assert main(['repair', str(path)]) == 6
    assert 'nothing to recover' in capsys.readouterr().err
    assert not default_output(path).exists()


def test_repair_refuses_to_overwrite_its_input(tmp_path, capsys):
    src = Path(shutil.copy(DEMO, tmp_path / 'demo.mcap'))
    damaged = cut(src, tmp_path / 'cut.mcap', 100_000)
    data = damaged.read_bytes()
    (tmp_path / 'sub').mkdir()
    for out in (damaged, tmp_path / 'sub' / '..' / 'cut.mcap'):
        assert main(['repair', str(damaged), '--out', str(out)]) == 2
        err = capsys.readouterr().err
        assert 'never overwrites its input' in err and 'Traceback' not in err
    assert damaged.read_bytes() == data
    assert sorted(p.name for p in tmp_path.iterdir()) == ['cut.mcap', 'demo.mcap', 'sub']
