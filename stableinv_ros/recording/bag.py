"""Write MCAP files the way rosbag2 (Jazzy, storage plugin ``mcap``) writes them; no rclpy.

What a rosbag2 reader (``ros2 bag play``, ``rosbags``, Foxglove) expects:
  * header profile ``ros2``;
  * one schema per message type: name ``pkg/msg/Type``, encoding ``ros2msg``, the
    ``.msg`` text with its dependencies (``schema.schema_text``);
  * one channel per topic: message encoding ``cdr``, metadata ``offered_qos_profiles``
    (YAML list, rosbag2's format) and ``topic_type_hash`` (RIHS01);
  * messages hold the exact CDR bytes a ``raw=True`` subscription received;
  * a ``rosbag2`` metadata record (``serialized_metadata``: the bag's metadata.yaml)
    and the summary with Statistics, written by ``close()``.

``flush()`` closes the chunk in progress and writes it to the file, so after a
crash (even SIGKILL) the file still reads up to its last flushed chunk.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

import yaml
from mcap.writer import CompressionType, Writer

from ..errors import ParameterError
from ..params import finite_number, whole_number
from .schema import schema_text, type_hash

_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
#: the chunk compressions of rosbag2's mcap plugin ('none' and '' store chunks as they are)
COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE, '': CompressionType.NONE}
#: MCAP stores times as unsigned 64-bit nanoseconds (-1 raised struct.error in the writer)
_TIME_MAX_NS = 2 ** 64 - 1


def qos_profile_dict(history='keep_last', depth=10, reliability='reliable',
                     durability='volatile', liveliness='automatic', deadline=None,
                     lifespan=None, liveliness_lease_duration=None,
                     avoid_ros_namespace_conventions=False) -> dict:
    """One offered QoS profile in rosbag2's YAML vocabulary (Jazzy: policy names as text)."""
    return {
        'history': history, 'depth': int(depth), 'reliability': reliability,
        'durability': durability, 'deadline': dict(deadline or _INFINITE),
        'lifespan': dict(lifespan or _INFINITE), 'liveliness': liveliness,
        'liveliness_lease_duration': dict(liveliness_lease_duration or _INFINITE),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: list[dict]) -> str:
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False)


def rosbag2_metadata(file_name: str, topics: list[dict], counts: dict, first, last,
                     previous: dict | None = None) -> dict:
    """The rosbag2 metadata.yaml content of one MCAP file (``BagWriter``, ``repair``).

    ``topics`` are rosbag2 topic_metadata dicts; ``previous`` (the file's old
    ``rosbag2_bagfile_information``, if any) lends its custom_data, ros_distro
    and compression settings.
    """
    previous = previous or {}
    start = first or 0
    duration = (last - first) if first is not None else 0
    total = sum(counts.values())
    return {'rosbag2_bagfile_information': {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': total,
        'topics_with_message_count': [
            {'topic_metadata': t, 'message_count': counts.get(t['name'], 0)} for t in topics],
        'compression_format': previous.get('compression_format', '') or '',
        'compression_mode': previous.get('compression_mode', '') or '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name,
                   'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration},
                   'message_count': total}],
        'custom_data': dict(previous.get('custom_data') or {}),
        'ros_distro': previous.get('ros_distro') or 'jazzy',
    }}


class BagWriter:
    """A rosbag2-compatible MCAP file; thread-safe ``write``.

    ``chunk_size`` bytes (uncompressed) end a chunk by themselves; ``flush_period``
    seconds of wall time end one at the next write (and ``flush()`` any time).
    """

    def __init__(self, path, chunk_size=256 * 1024, compression='zstd', flush_period=0.5):
        if not isinstance(compression, str) or compression not in COMPRESSIONS:
            raise ParameterError(f"compression must be one of 'zstd', 'lz4', 'none', got "
                                 f'{compression!r}')
        whole_number('chunk_size', chunk_size, 1, 2 ** 31)
        if finite_number('flush_period', flush_period, 's') < 0.0:
            raise ParameterError(f'flush_period must be >= 0 s, got {flush_period!r}')
        self.path = Path(path)
        comp = COMPRESSIONS[compression]
        self._compression = '' if comp == CompressionType.NONE else compression
        self._file = None
        try:     # the header reaches the disk here: a full disk shows now, not mid-run
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, 'wb')
            self._writer = Writer(self._file, chunk_size=chunk_size, compression=comp)
            self._writer.start(profile='ros2',
                               library='stableinv_ros recorder (rosbag2 mcap layout)')
            self._writer.flush()
            self._file.flush()
        except OSError as exc:
            if self._file is not None:
                try:
                    self._file.close()
                except OSError:
                    pass
            raise ParameterError(f'cannot write the MCAP file {str(self.path)!r}: '
                                 f'{exc.strerror or exc}') from None
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, dict] = {}
        self._counts: dict[str, int] = {}
        self._sequence = 0
        self._first = None
        self._last = None
        self._flush_period = float(flush_period)
        self._last_flush = time.monotonic()
        self._closed = False

    @property
    def closed(self) -> bool:
        return self._closed

    def add_topic(self, topic: str, type_name: str, offered_qos: list[dict] | None = None) -> int:
        """Register ``topic`` of ``type_name`` ('pkg/msg/Type'); returns the channel id."""
        with self._lock:
            if topic in self._channels:
                return self._channels[topic]
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    type_name, 'ros2msg', schema_text(type_name).encode())
            profiles = qos_yaml(offered_qos or [qos_profile_dict()])
            thash = type_hash(type_name)
            cid = self._writer.register_channel(
                topic, 'cdr', self._schemas[type_name],
                metadata={'offered_qos_profiles': profiles, 'topic_type_hash': thash})
            self._channels[topic] = cid
            self._topics[topic] = {'name': topic, 'type': type_name,
                                   'serialization_format': 'cdr',
                                   'offered_qos_profiles': profiles,
                                   'type_description_hash': thash}
            self._counts[topic] = 0
            return cid

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None):
        """Append one serialized (CDR) message of a registered topic. ParameterError for
        an unregistered topic, data that is not bytes-like, or a time outside MCAP's
        uint64 nanoseconds."""
        log_time_ns = whole_number('log_time_ns', log_time_ns, 0, _TIME_MAX_NS)
        publish_time_ns = (log_time_ns if publish_time_ns is None
                           else whole_number('publish_time_ns', publish_time_ns, 0, _TIME_MAX_NS))
        if not isinstance(data, (bytes, bytearray, memoryview)):
            # bytes(5) would be five zero bytes
            raise ParameterError(f'data must be the serialized message as bytes, got '
                                 f'{type(data).__name__}')
        payload = bytes(data)
        with self._lock:
            if self._closed:
                return
            if topic not in self._channels:
                raise ParameterError(f'topic {topic!r} is not registered (add_topic first); '
                                     f'registered: {sorted(self._channels)}')
            self._sequence += 1
            self._writer.add_message(
                channel_id=self._channels[topic], log_time=log_time_ns,
                publish_time=publish_time_ns, data=payload, sequence=self._sequence)
            self._counts[topic] += 1
            self._first = log_time_ns if self._first is None else min(self._first, log_time_ns)
            self._last = log_time_ns if self._last is None else max(self._last, log_time_ns)
            now = time.monotonic()
            if now - self._last_flush >= self._flush_period:
                self._flush_locked()

    def _flush_locked(self):
        self._writer.flush()
        self._file.flush()  # into the OS: survives SIGKILL of this process (no fsync: slow)
        self._last_flush = time.monotonic()

    def flush(self):
        with self._lock:
            if not self._closed:
                self._flush_locked()

    @property
    def message_counts(self) -> dict:
        with self._lock:
            return dict(self._counts)

    def metadata(self) -> dict:
        """The rosbag2 metadata (what ``metadata.yaml`` would hold)."""
        return rosbag2_metadata(self.path.name, [self._topics[t] for t in self._topics],
                                self._counts, self._first, self._last)

    def close(self):
        """Write the rosbag2 metadata record and the summary; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._writer.add_metadata('rosbag2', {
                'serialized_metadata': yaml.safe_dump(self.metadata(), sort_keys=False)})
            self._writer.finish()
            self._file.close()
            self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
