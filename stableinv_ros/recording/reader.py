"""Read a run back from an MCAP file: decoded messages and numpy arrays (no rclpy).

The file is read sequentially, record by record, so a file that was cut short
(a recorder killed with SIGKILL, a full disk) still yields every message up to
its last complete chunk; ``Recording.truncated`` says so. Decoding uses the
schemas stored in the file (``mcap_ros2``), never the installed interfaces.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from ..errors import StableInvError


class RecordingError(StableInvError):
    """An MCAP file is missing, empty, not MCAP, or unreadable."""

    exit_code = 6


@dataclass
class TopicInfo:
    name: str
    type: str
    offered_qos_profiles: list
    type_hash: str
    message_encoding: str


@dataclass
class Recording:
    """Messages of one file, in log-time order, with what the file says about itself."""

    path: Path
    profile: str
    topics: dict                       # name -> TopicInfo
    raw: list                          # (topic, log_time_ns, publish_time_ns, bytes)
    metadata: dict = field(default_factory=dict)  # name -> dict of strings
    truncated: bool = False
    error: str = ''
    _decoders: dict = field(default_factory=dict, repr=False)
    _schemas: dict = field(default_factory=dict, repr=False)

    def messages(self, topic: str | None = None):
        """Yield (topic, log_time_ns, decoded message) for one topic or all."""
        for name, log_ns, _pub, data in self.raw:
            if topic is None or name == topic:
                yield name, log_ns, self.decode(name, data)

    def decode(self, topic: str, data: bytes):
        dec = self._decoders.get(topic)
        if dec is None:
            schema = self._schemas[topic]
            dec = DecoderFactory().decoder_for('cdr', schema)
            if dec is None:
                raise RecordingError(f'{self.path}: cannot decode topic {topic}')
            self._decoders[topic] = dec
        return dec(data)

    def count(self, topic: str) -> int:
        return sum(1 for r in self.raw if r[0] == topic)

    def topics_of_type(self, type_name: str) -> list[str]:
        return [t for t, info in self.topics.items() if info.type == type_name]


def read_recording(path) -> Recording:
    """Read ``path``; raise RecordingError with the reason when it is not a usable MCAP."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f'recording {str(path)!r} does not exist')
    if not path.is_file():
        raise RecordingError(f'recording {str(path)!r} is not a file')
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    raw = []
    metadata = {}
    profile = ''
    truncated = False
    error = ''
    try:
        f = open(path, 'rb')
    except OSError as exc:          # unreadable (permissions): a traceback before
        raise RecordingError(f'recording {str(path)!r} cannot be read: '
                             f'{exc.strerror or exc}') from None
    with f:
        try:
            reader = StreamReader(f, validate_crcs=True, record_size_limit=1 << 30)
            records = reader.records
            first = next(records)
            profile = getattr(first, 'profile', '')
            for rec in records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        raise McapError(f'message on unknown channel {rec.channel_id}')
                    raw.append((ch.topic, rec.log_time, rec.publish_time, rec.data))
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = dict(rec.metadata)
        except StopIteration:
            truncated, error = True, 'file ends before its first record'
        except Exception as exc:  # noqa: BLE001 - any decode failure means a damaged tail
            truncated, error = True, f'{type(exc).__name__}: {exc}'
    if not raw and truncated and not channels:
        raise RecordingError(f'{path}: not a readable MCAP file ({error})')
    topics = {}
    by_topic_schema = {}
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        qos = ch.metadata.get('offered_qos_profiles', '')
        try:
            qos_list = yaml.safe_load(qos) if qos else []
        except yaml.YAMLError:
            qos_list = []
        topics[ch.topic] = TopicInfo(ch.topic, schema.name if schema else '',
                                     qos_list or [], ch.metadata.get('topic_type_hash', ''),
                                     ch.message_encoding)
        by_topic_schema[ch.topic] = schema
    raw.sort(key=lambda r: r[1])
    return Recording(path=path, profile=profile, topics=topics, raw=raw, metadata=metadata,
                     truncated=truncated, error=error, _schemas=by_topic_schema)
