"""Turn a cut-short MCAP recording into a complete one (like ``mcap recover``).

A recorder killed with SIGKILL (or a full disk) leaves a file without summary,
footer and end magic: readers that start from the footer (``rosbags``, ``ros2 bag``)
refuse it. ``repair`` reads the file sequentially, as ``read_recording`` does, up to
the first damaged record, and writes every whole record before it (header profile,
schemas, channels with their metadata, messages with their bytes, times and order,
metadata records, attachments) into a new file with a proper summary. The
``rosbag2`` metadata record is always written anew from what was recovered, since
a cut file has none (it is written at close) and one that precedes the damage may
count messages that were lost.
"""
from __future__ import annotations

import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, DataEnd, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from ..errors import ParameterError
from ..results import atomic_write
from .bag import rosbag2_metadata
from .reader import RecordingError

_MAGIC = b'\x89MCAP0\r\n'
_CHUNK_SIZE = 256 * 1024   # BagWriter's default: chunks of the same size as the recorder's


class _Damaged(McapError):
    """A record that parsed but cannot be kept (a message on an unknown channel)."""


@dataclass
class ScanResult:
    """Where a sequential read of a file stopped, and why."""

    size: int
    complete: bool = False          # footer and end magic read
    damage_offset: int | None = None  # byte where the first damaged record begins
    in_summary: bool = False        # the damage lies after DataEnd: every message was whole
    reason: str = ''


def scan(f, result: ScanResult):
    """Yield ``(offset, record)`` of an open MCAP file in order, chunks expanded.

    ``offset`` is the byte where the (top-level) record begins; records inside a
    chunk carry the chunk's offset. A chunk is yielded only once it has been read,
    decompressed and CRC-checked whole. The first record that fails ends the
    iteration and is described in ``result``, which also tells whether the file
    ended with its footer. Damage rules are those of ``read_recording``.
    """
    reader = StreamReader(f, validate_crcs=True, emit_chunks=True, record_size_limit=1 << 30)
    records = reader.records
    channels: set[int] = set()
    offset = 0
    while True:
        try:
            rec = next(records)
        except StopIteration:
            result.complete = True
            return
        except Exception as exc:  # noqa: BLE001 - any failure to parse marks the damage
            _describe(f, result, offset, exc)
            return
        end = f.tell()
        try:
            inner = breakup_chunk(rec, validate_crc=True) if isinstance(rec, Chunk) else [rec]
        except Exception as exc:  # noqa: BLE001 - undecompressable or CRC-failing chunk
            _describe(f, result, offset, exc)
            return
        for r in inner:
            if isinstance(r, Channel):
                channels.add(r.id)
            elif isinstance(r, Message) and r.channel_id not in channels:
                _describe(f, result, offset,
                          _Damaged(f'message on unknown channel {r.channel_id}'))
                return
            yield offset, r
        if isinstance(rec, DataEnd):
            result.in_summary = True
        offset = end


def _describe(f, result: ScanResult, offset: int, exc: Exception):
    """Fill ``result`` with the damage at ``offset``, named by the record found there."""
    result.damage_offset = offset
    if offset >= result.size:
        result.reason = 'the file ends after its last complete record (no summary, no footer)'
        return
    f.seek(offset)
    head = f.read(9)
    if offset == 0 and not head.startswith(_MAGIC[:len(head)]):
        result.reason = 'no MCAP magic at the start'
        return
    if offset == 0:
        offset, head = len(_MAGIC), head[len(_MAGIC):] + f.read(8)
    if len(head) < 9:
        result.reason = f'the file ends inside the record header at byte {offset}'
        return
    try:
        name = Opcode(head[0]).name.title().replace('_', '') + ' record'
    except ValueError:
        name = f'record of unknown opcode 0x{head[0]:02x}'
    length = int.from_bytes(head[1:9], 'little')
    left = result.size - offset - 9
    if length > left:
        result.reason = (f'the {name} at byte {offset} is cut short '
                         f'({length} bytes long, {max(left, 0)} left in the file)')
    else:
        text = str(exc) or type(exc).__name__
        result.reason = f'the {name} at byte {offset} is damaged ({text})'


@dataclass
class RepairResult:
    """What ``repair`` recovered from ``source`` and wrote to ``output``."""

    source: Path
    output: Path
    profile: str
    scan: ScanResult
    counts: dict = field(default_factory=dict)      # topic -> messages kept (0 included)
    schemas: int = 0
    channels: int = 0
    metadata: list = field(default_factory=list)    # names of the metadata records written
    attachments: int = 0

    @property
    def truncated(self) -> bool:
        return not self.scan.complete

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def default_output(path) -> Path:
    """``FILE.mcap`` -> ``FILE.repaired.mcap``, beside the input."""
    path = Path(path)
    base = path.name[:-5] if path.name.endswith('.mcap') else path.name
    return path.with_name(base + '.repaired.mcap')


def _old_rosbag2(meta: dict) -> dict:
    try:
        info = yaml.safe_load(meta.get('serialized_metadata', ''))
        return dict(info['rosbag2_bagfile_information'])
    except Exception:  # noqa: BLE001 - a damaged record only loses the fields it lends
        return {}


def _resolve_output(path: Path, out) -> Path:
    out = default_output(path) if out is None else Path(out)
    if out.is_dir():
        out = out / default_output(path).name
    if out.resolve() == path.resolve() or (out.exists() and os.path.samefile(out, path)):
        raise ParameterError(f'--out {str(out)!r} is the input file itself; repair never '
                             f'overwrites its input: choose another output path')
    if out.exists() and not out.is_file() and not out.is_symlink():
        # the rename at the end would replace it: as root even a device (/dev/full)
        raise ParameterError(f'--out {str(out)!r} exists and is not a regular file: choose '
                             'another output path')
    return out


def repair(path, out=None) -> RepairResult:
    """Write the readable part of MCAP file ``path`` as a complete file (default
    ``FILE.repaired.mcap``); raise RecordingError when ``path`` holds nothing to recover.

    The output is written to a temporary file beside it and renamed at the end, so
    a failed repair never leaves a half-written output.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(f'recording {str(path)!r} does not exist')
    if not path.is_file():
        raise RecordingError(f'recording {str(path)!r} is not a file')
    out = _resolve_output(path, out)
    try:
        src = open(path, 'rb')
    except OSError as exc:
        raise RecordingError(f'recording {str(path)!r} cannot be read: {exc.strerror}') from exc
    with src:
        try:      # the input's own permissions
            with atomic_write(out, stat.S_IMODE(os.fstat(src.fileno()).st_mode)) as dst:
                result = _copy(path, src, dst, out)
        except OSError as exc:
            raise RecordingError(f'cannot write {str(out)!r}: {exc.strerror or exc}') from exc
    return result


def _copy(path: Path, f, dst, out: Path) -> RepairResult:
    """Stream the whole records of ``f`` into a Writer on ``dst``; finish with the summary."""
    sr = ScanResult(size=os.fstat(f.fileno()).st_size)
    records = scan(f, sr)
    header = next(records, (0, None))[1]
    if not isinstance(header, Header):
        why = sr.reason or 'its first record is not a Header'
        if sr.size == 0:
            why = 'the file is empty'
        raise RecordingError(f'{path}: not a readable MCAP file ({why})')
    writer = Writer(dst, chunk_size=_CHUNK_SIZE, compression=CompressionType.ZSTD)
    writer.start(profile=header.profile,
                 library=f'{header.library} (repaired by stableinv repair)'.lstrip())
    res = RepairResult(source=path, output=out, profile=header.profile, scan=sr)
    schema_ids: dict[int, int] = {0: 0}
    channel_ids: dict[int, int] = {}
    channel_topic: dict[int, str] = {}
    schemas: dict[int, Schema] = {}
    topics: dict[str, dict] = {}
    old_rosbag2: dict = {}
    first = last = None
    for _offset, rec in records:
        if sr.in_summary:
            continue   # the summary only repeats what the data section holds
        if isinstance(rec, Schema) and rec.id not in schema_ids:
            schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            schemas[rec.id] = rec
        elif isinstance(rec, Channel) and rec.id not in channel_ids:
            channel_ids[rec.id] = writer.register_channel(
                rec.topic, rec.message_encoding, schema_ids.get(rec.schema_id, 0),
                dict(rec.metadata))
            channel_topic[rec.id] = rec.topic
            schema = schemas.get(rec.schema_id)
            topics.setdefault(rec.topic, {
                'name': rec.topic, 'type': schema.name if schema else '',
                'serialization_format': rec.message_encoding,
                'offered_qos_profiles': rec.metadata.get('offered_qos_profiles', ''),
                'type_description_hash': rec.metadata.get('topic_type_hash', '')})
            res.counts.setdefault(rec.topic, 0)
        elif isinstance(rec, Message):
            writer.add_message(channel_ids[rec.channel_id], rec.log_time, rec.data,
                               rec.publish_time, rec.sequence)
            res.counts[channel_topic[rec.channel_id]] += 1
            first = rec.log_time if first is None else min(first, rec.log_time)
            last = rec.log_time if last is None else max(last, rec.log_time)
        elif isinstance(rec, Metadata):
            if rec.name == 'rosbag2':
                old_rosbag2 = _old_rosbag2(rec.metadata)
            else:
                writer.add_metadata(rec.name, dict(rec.metadata))
                res.metadata.append(rec.name)
        elif isinstance(rec, Attachment):
            writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type,
                                  rec.data)
            res.attachments += 1
    if not sr.complete and not channel_ids and not res.metadata and not res.attachments:
        raise RecordingError(f'{path}: nothing to recover: no complete channel, metadata or '
                             f'attachment record follows its header ({sr.reason})')
    if header.profile == 'ros2' or old_rosbag2:
        meta = rosbag2_metadata(out.name, list(topics.values()), res.counts, first, last,
                                old_rosbag2)
        writer.add_metadata('rosbag2', {
            'serialized_metadata': yaml.safe_dump(meta, sort_keys=False)})
        res.metadata.append('rosbag2')
    writer.finish()
    res.schemas, res.channels = len(schemas), len(channel_ids)
    return res
