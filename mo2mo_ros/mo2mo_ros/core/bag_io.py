"""rosbag2-compatible MCAP bags: a raw-CDR writer, a motion reader/writer and crash recovery.

A bag is a rosbag2 folder as `ros2 bag record -s mcap` on Jazzy writes it: `metadata.yaml`
(version 9) plus `<name>_0.mcap`, `<name>_1.mcap` ... when split. Each MCAP file has profile
`ros2`, one schema per type (encoding `ros2msg`: the .msg text followed, for every dependency, by
a line of 80 `=`, `MSG: pkg/Type` and its text, dependencies in rosbag2's order), one channel per
topic (message encoding `cdr`, metadata `offered_qos_profiles` and `topic_type_hash`), messages
with log time (received) and publish time (sent), and a `rosbag2` metadata record holding the
metadata.yaml text, as rosbag2_storage_mcap writes at close.

Why the `mcap` library plus our own metadata.yaml, and not rosbags' writer:
- rosbags' writer stores a single timestamp per message (log time == publish time) while the
  recorder has both (received and source timestamps from the DDS sample info);
- it names the file `<name>.mcap` and writes one file per bag: no splitting by duration or size,
  which `ros2 bag record -d/-b` users expect, and only zstd chunk compression (no lz4);
- it offers no way to close a chunk on demand, and the recorder must flush every ~0.5 s so that a
  SIGKILL loses at most ~1 s: `mcap.Writer.flush()` does exactly that;
- it writes `ros_distro: rosbags`, and we want the metadata exactly as Jazzy rosbag2 writes it.
rosbags stays what it is best at here: an independent reader the tests check our bags against.

ROS-free: no rclpy. Message definitions and type hashes come from the installed interface
packages' share/ folders (found through ament_index_python), as rosbag2 itself finds them.
"""
from __future__ import annotations

import collections
import json
import os
import re
import shutil
import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np
import yaml

from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer as McapWriter

from mo2mo_ros.core.control import ROBOT_FRAMES
from mo2mo_ros.core.motion import Motion

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
ROBOT_STATE_TYPE = 'mo2mo_msgs/msg/RobotState'
#: labels read_motion adds from the bag itself (not custom_data: write_motion leaves them out)
READ_LABELS = ('bag', 'topic', 'start_stamp_ns', 'start_time_ns', 'frame_id')
COMPRESSIONS = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
                'lz4': CompressionType.LZ4}
#: rmw's "infinite" duration as rosbag2 serialises it (sec 9223372036, nsec 854775807).
DURATION_INFINITE_NS = 2**63 - 1
#: MCAP chunk size of rosbag2's default storage options (mcap C++ McapWriterOptions).
DEFAULT_CHUNK_SIZE = 768 * 1024


class BagError(ValueError):
    """A bag that cannot be read or written as asked; the message says why."""


# --------------------------------------------------------------------------------------------
# QoS profiles, as rosbag2 (metadata version 9) serialises them
# --------------------------------------------------------------------------------------------

def qos_profile(history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
                durability: str = 'volatile', deadline_ns: int = DURATION_INFINITE_NS,
                lifespan_ns: int = DURATION_INFINITE_NS, liveliness: str = 'automatic',
                liveliness_lease_duration_ns: int = DURATION_INFINITE_NS,
                avoid_ros_namespace_conventions: bool = False) -> dict:
    """One offered QoS profile in rosbag2's v9 form: policy names as strings, durations sec/nsec.

    Policy strings are rmw's (`keep_last`, `keep_all`, `unknown`, `reliable`, `best_effort`,
    `volatile`, `transient_local`, `automatic`, `manual_by_topic`, `system_default`).
    """
    def duration(ns: int) -> dict:
        return {'sec': int(ns) // 1_000_000_000, 'nsec': int(ns) % 1_000_000_000}
    return {
        'history': history,
        'depth': int(depth),
        'reliability': reliability,
        'durability': durability,
        'deadline': duration(deadline_ns),
        'lifespan': duration(lifespan_ns),
        'liveliness': liveliness,
        'liveliness_lease_duration': duration(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


# --------------------------------------------------------------------------------------------
# metadata.yaml in yaml-cpp's layout (what rosbag2 writes), emitted by PyYAML: block style,
# sequences indented under their key, `~` for null, double quotes where a string needs them.
# A string that a YAML 1.1 (PyYAML) or 1.2 (rosbags' ruamel) reader would take for another type,
# or that holds YAML syntax (`a: b`, `- x`, `{x}`, `#k`, a newline), is quoted, so every reader
# sees the string rosbag2's yaml-cpp reader sees. UTF-8, unicode beyond the BMP written as is.
# --------------------------------------------------------------------------------------------

class _MetadataDumper(yaml.SafeDumper):

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)  # yaml-cpp indents a sequence in a mapping

    def choose_scalar_style(self):
        style = super().choose_scalar_style()
        return '"' if style == "'" else style  # yaml-cpp quotes with double quotes


_MetadataDumper.add_representer(type(None), lambda d, _: d.represent_scalar(
    'tag:yaml.org,2002:null', '~'))
_MetadataDumper.add_multi_representer(np.integer, lambda d, v: d.represent_int(int(v)))
# YAML 1.2 core schema numbers that PyYAML (1.1) would leave plain: 1e3, 0o17, +.5 ...
_MetadataDumper.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$'),
    list('-+.0123456789'))
_MetadataDumper.add_implicit_resolver(
    'tag:yaml.org,2002:int', re.compile(r'^(?:0o[0-7]+|0x[0-9a-fA-F]+)$'), list('0'))


def dump_yaml(value) -> str:
    try:
        text = yaml.dump(value, Dumper=_MetadataDumper, default_flow_style=False,
                         sort_keys=False, allow_unicode=True, width=float('inf'), indent=2)
    except yaml.YAMLError as err:  # a type YAML cannot represent
        raise BagError(f'cannot write bag metadata: {err}') from None
    return text.rstrip('\n')


# --------------------------------------------------------------------------------------------
# Message definitions and type hashes from the installed share/ folders
# --------------------------------------------------------------------------------------------

_TYPE_NAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
# rosbag2_storage_mcap's MSG_FIELD_TYPE_REGEX: the type at the start of each field line
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
_DELIMITER = '=' * 80 + '\n'
_definition_cache: dict[str, tuple[str, str]] = {}
_definition_lock = threading.Lock()


def _interface_file(type_name: str, extension: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise BagError(f'message type name {type_name!r} is not of the form pkg/msg/Type')
    package, namespace, name = match.group(1), match.group(2) or 'msg', match.group(3)
    try:
        share = get_package_share_directory(package)
    except (PackageNotFoundError, ValueError, LookupError):
        raise BagError(f'interface package {package!r} of {type_name} is not installed '
                       '(AMENT_PREFIX_PATH)') from None
    return Path(share) / namespace / f'{name}{extension}'


def message_definition(type_name: str) -> str:
    """Full `ros2msg` schema text of a type, dependencies appended as rosbag2_storage_mcap does.

    Depth-first over each definition's dependencies (sorted, as its std::set), each once.
    """
    with _definition_lock:
        if type_name in _definition_cache:
            return _definition_cache[type_name][0]
    seen: set[str] = set()

    def text_of(name: str) -> str:
        path = _interface_file(name, '.msg')
        try:
            return path.read_text()
        except OSError:
            raise BagError(f'no message definition for {name} at {path}') from None

    def append_recursive(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'message definition of {type_name} nests too deep')
        text = text_of(name)
        package = _TYPE_NAME.match(name).group(1)
        dependencies = set()
        for field_type in _MSG_FIELD_TYPE.findall(text):
            if field_type in _PRIMITIVES:
                continue
            dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
        result = text
        for dependency in sorted(dependencies):
            if dependency not in seen:
                seen.add(dependency)
                result += '\n' + _DELIMITER + f'MSG: {dependency}\n'
                result += append_recursive(dependency, depth - 1)
        return result

    definition = append_recursive(type_name, 50)
    with _definition_lock:
        _definition_cache[type_name] = (definition, '')
    return definition


def type_description_hash(type_name: str) -> str:
    """RIHS01 hash of a type from its installed type description (.json), '' if unavailable."""
    try:
        description = json.loads(_interface_file(type_name, '.json').read_text())
    except (OSError, ValueError, BagError):
        return ''
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == type_name:
            return entry.get('hash_string', '')
    return ''


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

@dataclass
class TopicInfo:
    name: str
    type: str
    offered_qos_profiles: list = field(default_factory=list)
    type_description_hash: str = ''
    serialization_format: str = 'cdr'
    message_count: int = 0

    def metadata_entry(self, message_count: int) -> dict:
        return {
            'topic_metadata': {
                'name': self.name,
                'type': self.type,
                'serialization_format': self.serialization_format,
                'offered_qos_profiles': list(self.offered_qos_profiles),
                'type_description_hash': self.type_description_hash,
            },
            'message_count': int(message_count),
        }


@dataclass
class _FileInfo:
    path: str
    starting_time_ns: int = 0
    end_time_ns: int = 0
    message_count: int = 0


def _check_new_bag_path(bag_path: Path) -> None:
    if bag_path.exists():
        raise FileExistsError(f'bag {bag_path} already exists; refusing to overwrite it')


class BagWriter:
    """Writes already-serialized CDR messages into a rosbag2 MCAP bag folder.

        with BagWriter('/data/demo_001', compression='zstd', custom_data={'skill': 'expert'}) as bag:
            bag.add_topic('/leader/state', 'mo2mo_msgs/msg/RobotState', [qos_profile()])
            bag.write('/leader/state', cdr_bytes, log_time_ns, publish_time_ns)

    Not thread-safe: one thread writes (the recorder's writer thread). metadata.yaml is written
    at open (so a crashed bag keeps its labels and QoS), at every split and at close.
    """

    def __init__(self, bag_path, *, compression: str = 'none', max_bag_duration_s: float = 0.0,
                 max_bag_size_bytes: int = 0, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 custom_data: dict | None = None):
        self.path = Path(bag_path).expanduser().absolute()
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}, "
                             f"not {compression!r}")
        self.compression = compression
        self.max_bag_duration_ns = int(max(0.0, float(max_bag_duration_s)) * 1e9)
        # rosbag2_storage_mcap's minimum split size
        self.max_bag_size_bytes = max(int(max_bag_size_bytes), 1024) if max_bag_size_bytes else 0
        self.chunk_size = int(chunk_size)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        for text in (*self.custom_data, *self.custom_data.values()):
            try:
                text.encode('utf-8')
            except UnicodeError:  # a lone surrogate: no UTF-8 reader could take it back
                raise BagError(f'cannot write bag metadata: label {text!r:.80} is not valid '
                               'unicode text') from None
        self.topics: dict[str, TopicInfo] = {}
        self._channel_ids: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._files: list[_FileInfo] = []
        self._closed = False
        _check_new_bag_path(self.path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise PermissionError(f'cannot create the folder {self.path.parent} for bag '
                                  f'{self.path.name}: {err.strerror or err}') from None
        try:
            self.path.mkdir()  # fails if another writer created it meanwhile
        except FileExistsError:
            raise FileExistsError(f'bag {self.path} already exists; refusing to overwrite it') \
                from None
        except OSError as err:
            raise PermissionError(f'cannot create bag folder {self.path}: {err.strerror}') \
                from None
        try:
            if not os.access(self.path, os.W_OK):
                raise PermissionError(f'bag folder {self.path} is not writable')
            self._open_file()
            self._write_metadata()
        except BaseException:  # a full disk: leave no half-made bag behind (we made the folder)
            if getattr(self, '_stream', None) is not None:
                self._stream.close()
            shutil.rmtree(self.path, ignore_errors=True)
            raise

    # -- files --------------------------------------------------------------------------------
    def _open_file(self) -> None:
        name = f'{self.path.name}_{len(self._files)}.mcap'
        self._stream = open(self.path / name, 'wb')
        self._mcap = McapWriter(self._stream, chunk_size=self.chunk_size,
                                compression=COMPRESSIONS[self.compression])
        self._mcap.start(profile='ros2', library='mo2mo_ros bag_io (python mcap)')
        self._files.append(_FileInfo(name))
        self._schema_ids: dict[str, int] = {}
        self._channel_ids = {}
        for topic in self.topics.values():
            self._register(topic)

    def _register(self, topic: TopicInfo) -> None:
        if topic.type not in self._schema_ids:
            self._schema_ids[topic.type] = self._mcap.register_schema(
                topic.type, 'ros2msg', message_definition(topic.type).encode())
        self._channel_ids[topic.name] = self._mcap.register_channel(
            topic.name, topic.serialization_format, self._schema_ids[topic.type],
            {'offered_qos_profiles': dump_yaml(topic.offered_qos_profiles)
             if topic.offered_qos_profiles else '',
             'topic_type_hash': topic.type_description_hash})

    def _finish_file(self) -> None:
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': self._metadata_text()})
        self._mcap.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()

    def _split(self) -> None:
        self._finish_file()
        self._open_file()
        self._write_metadata()

    # -- public API ---------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list | None = None,
                  type_hash: str | None = None) -> None:
        """Declare a topic before writing its first message (again: ignored)."""
        if self._closed:
            raise BagError(f'bag {self.path} is closed')
        if name in self.topics:
            return
        topic = TopicInfo(name, type_name, list(offered_qos_profiles or []),
                          type_description_hash(type_name) if type_hash is None else type_hash)
        self._register(topic)  # raises for an unknown type before anything is recorded
        self.topics[name] = topic
        self._counts[name] = 0
        self._write_metadata()

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized message; log time = reception, publish time = source stamp."""
        channel_id = self._channel_ids.get(topic)
        if channel_id is None:
            raise BagError(f'topic {topic!r} was not added to bag {self.path}')
        current = self._files[-1]
        if current.message_count:
            if (self.max_bag_duration_ns
                    and log_time_ns - current.starting_time_ns >= self.max_bag_duration_ns) or \
                    (self.max_bag_size_bytes and self._stream.tell() >= self.max_bag_size_bytes):
                self._split()
                current = self._files[-1]
                channel_id = self._channel_ids[topic]
        if current.message_count == 0:
            current.starting_time_ns = current.end_time_ns = log_time_ns
        else:
            current.starting_time_ns = min(current.starting_time_ns, log_time_ns)
            current.end_time_ns = max(current.end_time_ns, log_time_ns)
        current.message_count += 1
        self._counts[topic] += 1
        self._mcap.add_message(channel_id, log_time_ns, data,
                               log_time_ns if publish_time_ns is None else publish_time_ns,
                               sequence & 0xFFFFFFFF)

    def flush(self, fsync: bool = False) -> None:
        """Close the chunk in progress and hand it to the OS: survives a SIGKILL of this process
        (fsync: also a power loss)."""
        if self._closed:
            return
        self._mcap.flush()
        if fsync:
            os.fsync(self._stream.fileno())

    @property
    def message_counts(self) -> dict[str, int]:
        return dict(self._counts)

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    def close(self) -> Path:
        if not self._closed:
            try:
                self._finish_file()
            finally:
                self._closed = True
                try:
                    self._stream.close()  # after a failed finish (a full disk): no fd leaks
                except OSError:
                    pass
            self._write_metadata()
        return self.path

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- metadata.yaml ------------------------------------------------------------------------
    def _metadata(self) -> dict:
        return build_metadata(
            [topic.metadata_entry(self._counts[name]) for name, topic in self.topics.items()],
            [(f.path, f.starting_time_ns, f.end_time_ns, f.message_count) for f in self._files],
            self.custom_data)

    def _metadata_text(self) -> str:
        return dump_yaml(self._metadata())

    def _write_metadata(self) -> None:
        write_metadata_file(self.path, self._metadata())


@dataclass
class RecordingSummary:
    bag_path: Path
    received: dict[str, int]   # handed to put()
    written: dict[str, int]    # in the bag
    dropped: dict[str, int]    # refused by a full queue or lost to a write error
    error: str = ''            # the writer's failure, if it failed

    @property
    def messages_received(self) -> int:
        return sum(self.received.values())

    @property
    def messages_written(self) -> int:
        return sum(self.written.values())

    @property
    def messages_dropped(self) -> int:
        return sum(self.dropped.values())

    def describe(self) -> str:
        topics = '; '.join(f'{t}: {self.written.get(t, 0)}/{n}'
                           + (f' ({self.dropped[t]} dropped)' if self.dropped.get(t) else '')
                           for t, n in sorted(self.received.items()))
        text = (f'{self.messages_written} of {self.messages_received} messages written to '
                f'{self.bag_path}' + (f' [{topics}]' if topics else ''))
        if self.messages_dropped:
            text += f'; DROPPED {self.messages_dropped}'
        if self.error:
            text += (f'; writer failed: {self.error} (what reached the bag is kept: once the '
                     f'disk has room, run: bag_recover {self.bag_path})')
        return text


class BagRecording:
    """A BagWriter on its own thread, fed through a queue: put() never waits for the disk.

    put() is called from one producer thread (the recorder's DDS take loop); add_topic() may come
    from another: both only append to a deque (atomic under the GIL), and a topic added before
    its first message is written before it, since the writer thread keeps the order.
    Every flush_period_s the chunk in progress goes to the file, so a SIGKILL loses at most
    about that much (plus what waits in the queue).
    """

    def __init__(self, bag_path, *, flush_period_s: float = 0.5, max_queue: int = 1_000_000,
                 **writer_kwargs):
        self.writer = BagWriter(bag_path, **writer_kwargs)  # refusals raise in the caller
        self.path = self.writer.path
        self.flush_period_s = float(flush_period_s)
        self.max_queue = int(max_queue)
        self.received: dict[str, int] = {}
        self.dropped: dict[str, int] = {}
        self._queue: collections.deque = collections.deque()
        self._closing = False
        self._error = ''
        self._summary: RecordingSummary | None = None
        self._thread = threading.Thread(target=self._run, name=f'bag-writer {self.path.name}',
                                        daemon=True)
        self._thread.start()

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list | None = None,
                  type_hash: str | None = None) -> None:
        message_definition(type_name)  # an unknown type fails here, in the caller's thread
        self.received.setdefault(name, 0)
        self._queue.append((None, (name, type_name, offered_qos_profiles, type_hash)))

    def put(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int,
            sequence: int = 0) -> bool:
        """Queue one message; False (and counted as dropped) if the queue is full or the writer
        has failed."""
        self.received[topic] = self.received.get(topic, 0) + 1
        if len(self._queue) >= self.max_queue or self._error or self._closing:
            self.dropped[topic] = self.dropped.get(topic, 0) + 1
            return False
        self._queue.append((topic, data, log_time_ns, publish_time_ns, sequence))
        return True

    @property
    def queued(self) -> int:
        return len(self._queue)

    @property
    def error(self) -> str:
        """The writer's failure ('' while it works)."""
        return self._error

    @property
    def written(self) -> dict[str, int]:
        return self.writer.message_counts

    def _run(self) -> None:
        queue, writer = self._queue, self.writer
        next_flush = time.monotonic() + self.flush_period_s
        while True:
            try:
                item = queue.popleft()
            except IndexError:
                if self._closing:
                    break
                time.sleep(0.002)  # polling: an Event per message would cost the producer
                item = None
            if item is not None:
                try:
                    if item[0] is None:
                        writer.add_topic(*item[1])
                    else:
                        writer.write(*item)
                except Exception as err:  # noqa: BLE001 - disk full, I/O error: stop, report
                    self._error = f'{type(err).__name__}: {err}'
                    self._count_lost(item)
                    while queue:
                        self._count_lost(queue.popleft())
                    break
            now = time.monotonic()
            if now >= next_flush:
                try:
                    writer.flush()
                except Exception as err:  # noqa: BLE001
                    self._error = f'{type(err).__name__}: {err}'
                    break
                next_flush = now + self.flush_period_s

    def _count_lost(self, item) -> None:
        if item[0] is not None:
            self.dropped[item[0]] = self.dropped.get(item[0], 0) + 1

    def close(self) -> RecordingSummary:
        """Write what is queued, close the bag (idempotent); the counts."""
        if self._summary is None:
            self._closing = True
            self._thread.join()
            try:
                self.writer.close()
            except Exception as err:  # noqa: BLE001
                self._error = self._error or f'{type(err).__name__}: {err}'
            self._summary = RecordingSummary(self.path, dict(self.received),
                                             self.writer.message_counts, dict(self.dropped),
                                             self._error)
        return self._summary


def build_metadata(topics_with_message_count: list[dict],
                   files: list[tuple[str, int, int, int]], custom_data: dict | None,
                   ros_distro: str = ROS_DISTRO) -> dict:
    """metadata.yaml content in rosbag2's key order. files: (name, start_ns, end_ns, count)."""
    counted = [f for f in files if f[3]]
    start = min((f[1] for f in counted), default=0)
    end = max((f[2] for f in counted), default=0)
    return {'rosbag2_bagfile_information': {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f[3] for f in files),
        'topics_with_message_count': topics_with_message_count,
        # MCAP chunk compression is storage-internal: rosbag2 then leaves both empty
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f[0] for f in files],
        'files': [{'path': f[0],
                   'starting_time': {'nanoseconds_since_epoch': f[1]},
                   'duration': {'nanoseconds': f[2] - f[1]},
                   'message_count': f[3]} for f in files],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }}


def write_metadata_file(bag_path: Path, metadata: dict) -> None:
    """Replace metadata.yaml atomically: a crash never leaves half a file."""
    _replace_file(bag_path / METADATA_FILE, (dump_yaml(metadata) + '\n').encode('utf-8'))


def _replace_file(path: Path, data: bytes) -> None:
    """Write through `<name>.tmp` and rename; on failure (a full disk) no .tmp is left."""
    tmp = path.with_name(path.name + '.tmp')
    try:
        with open(tmp, 'wb') as stream:
            stream.write(data)
        os.replace(tmp, path)
    except BaseException:
        _unlink_quietly(tmp)
        raise


def _unlink_quietly(path: Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

def read_metadata(bag_path) -> dict:
    """The `rosbag2_bagfile_information` mapping of a bag folder (BagError if unreadable)."""
    bag_path = Path(bag_path)
    if not bag_path.is_dir():
        raise BagError(f'no bag at {bag_path} (not a folder)')
    meta_file = bag_path / METADATA_FILE
    if not meta_file.is_file():
        raise BagError(f'bag {bag_path} has no {METADATA_FILE}; '
                       'if its recorder was killed, run: bag_recover ' + str(bag_path))
    try:
        text = meta_file.read_text(encoding='utf-8')
    except UnicodeError as err:
        raise BagError(f'{meta_file} is not rosbag2 metadata: {err}') from None
    except OSError as err:
        raise BagError(f'cannot read {meta_file}: {err.strerror or err}') from None
    info = parse_metadata(text, meta_file)
    if info.get('storage_identifier') != 'mcap':
        raise BagError(f'bag {bag_path} uses storage {info.get("storage_identifier")!r}; '
                       'only mcap is supported')
    return info


def parse_metadata(text: str, where='metadata') -> dict:
    """The `rosbag2_bagfile_information` mapping of a metadata.yaml text (BagError naming
    `where` if it is not one); custom_data as yaml-cpp reads it (see _custom_data_as_text)."""
    try:
        info = yaml.safe_load(text)['rosbag2_bagfile_information']
        info['relative_file_paths']
        custom = _custom_data_as_text(yaml.compose(text, Loader=yaml.SafeLoader))
    except (yaml.YAMLError, TypeError, KeyError) as err:
        raise BagError(f'{where} is not rosbag2 metadata: {err}') from None
    if custom is not None:
        info['custom_data'] = custom
    _check_metadata_types(info, where)
    return info


def _check_metadata_types(info, meta_file) -> None:
    """The fields this module reads have the types rosbag2 writes (BagError naming the first)."""
    def fail(what: str):
        raise BagError(f'{meta_file} is not rosbag2 metadata: {what}')
    if not isinstance(info, dict):
        fail('rosbag2_bagfile_information is not a mapping')
    paths = info.get('relative_file_paths')
    if not isinstance(paths, list) or not all(isinstance(p, str) for p in paths):
        fail('relative_file_paths is not a list of file names')
    topics = info.get('topics_with_message_count') or []
    if not isinstance(topics, list):
        fail('topics_with_message_count is not a list')
    for entry in topics:
        meta = entry.get('topic_metadata') if isinstance(entry, dict) else None
        if not isinstance(meta, dict) or not isinstance(meta.get('name'), str) \
                or not isinstance(meta.get('type'), str):
            fail(f'a topics_with_message_count entry has no topic_metadata name and type: '
                 f'{entry!r:.200}')
        if not isinstance(meta.get('offered_qos_profiles', []), (list, str)):
            fail(f'offered_qos_profiles of {meta["name"]} is not a list')
    custom = info.get('custom_data')
    if custom is not None and not isinstance(custom, dict):
        fail('custom_data is not a mapping')
    if not isinstance(info.get('ros_distro', ''), (str, type(None))):
        fail('ros_distro is not a string')


def _custom_data_as_text(root) -> dict | None:
    """custom_data as yaml-cpp (rosbag2) reads it: every key and value the text written, so that
    a plain `true` or `1e3` stays a string; a null value is ''. None if there is no mapping."""
    def child(node, key):
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if isinstance(k, yaml.ScalarNode) and k.value == key:
                    return v
        return None
    node = child(child(root, 'rosbag2_bagfile_information'), 'custom_data')
    if not isinstance(node, yaml.MappingNode):
        return None
    custom = {}
    for k, v in node.value:
        if not isinstance(k, yaml.ScalarNode) or not isinstance(v, yaml.ScalarNode):
            raise TypeError('custom_data must map strings to strings')
        custom[k.value] = '' if v.tag == 'tag:yaml.org,2002:null' else v.value
    return custom


def find_bags(paths) -> list[Path]:
    """Bag folders (holding metadata.yaml) named directly or found below the given folders, each
    once. Raises FileNotFoundError for a path that is neither, and when no bag is found."""
    bags = []
    for path in map(Path, paths):
        if (path / METADATA_FILE).is_file():
            bags.append(path)
        elif path.is_dir():
            bags += sorted(p.parent for p in path.rglob(METADATA_FILE))
        else:
            raise FileNotFoundError(f'{path} is neither a bag nor a folder of bags')
    unique = list(dict.fromkeys(p.resolve() for p in bags))
    if not unique:
        raise FileNotFoundError(f'no bag (folder with {METADATA_FILE}) under {list(map(str, paths))}')
    return unique


def read_labels(bag_path) -> dict:
    """The bag's custom_data (skill, task, trial ...); trial as int when it is one."""
    labels = dict(read_metadata(bag_path).get('custom_data') or {})
    labels = {str(k): ('' if v is None else str(v)) for k, v in labels.items()}
    if 'trial' in labels:
        try:
            labels['trial'] = int(labels['trial'])
        except ValueError:
            pass
    return labels


def iter_bag_messages(bag_path, topics: Iterable[str] | None = None
                      ) -> Iterator[tuple[Schema, Channel, Message]]:
    """(schema, channel, message) of every message in the bag's files, file by file."""
    info = read_metadata(bag_path)
    wanted = None if topics is None else list(topics)
    for name in info['relative_file_paths']:
        path = Path(bag_path) / Path(name).name
        if not path.is_file():
            raise BagError(f'bag {bag_path} lists {name}, which is missing')
        try:
            with open(path, 'rb') as stream:
                reader = make_reader(stream, validate_crcs=True)  # a flipped bit is an error
                if reader.get_summary() is None:
                    raise BagError(f'{path} has no index (was its recorder killed?); '
                                   f'run: bag_recover {bag_path}')
                yield from reader.iter_messages(topics=wanted, log_time_order=False)
        except BagError:
            raise
        except OSError as err:
            raise BagError(f'cannot read {path}: {err.strerror or err}') from None
        except Exception as err:  # noqa: BLE001 - a damaged file fails in any way: a corrupt
            # lz4 or zstd chunk (RuntimeError, ZstdError), a length field asking for terabytes
            # (MemoryError), a bad CRC or record (McapError, struct.error, UnicodeDecodeError)
            raise BagError(f'{path} is not a readable MCAP file ({type(err).__name__}: {err}); '
                           f'if its recorder was killed, run: bag_recover {bag_path}') from None


def topic_names(bag_path) -> dict[str, str]:
    """{topic: type} from metadata.yaml."""
    return {t['topic_metadata']['name']: t['topic_metadata']['type']
            for t in read_metadata(bag_path).get('topics_with_message_count') or []}


_HEADER = struct.Struct('<iII')  # after the 4-byte encapsulation header: sec, nanosec, strlen
_NINE_DOUBLES = struct.Struct('<9d')


def decode_robot_state(data: bytes) -> tuple[int, np.ndarray]:
    """(stamp_ns, [position, velocity, external_force] as (9,)) of a RobotState CDR message.

    A fixed layout after the frame_id string, so a struct unpack instead of a generic decoder.
    """
    if len(data) < 16 or data[0] != 0 or data[1] not in (0, 1):
        raise BagError('not a little- or big-endian CDR RobotState message')
    endian = '<' if data[1] == 1 else '>'
    sec, nanosec, strlen = struct.unpack_from(endian + 'iII', data, 4)
    offset = 16 + strlen  # CDR alignment is relative to the end of the 4-byte header
    offset = 4 + ((offset - 4 + 7) & ~7)
    if offset + _NINE_DOUBLES.size > len(data):
        raise BagError(f'RobotState message of {len(data)} bytes is too short for its frame_id '
                       f'of {strlen} bytes and 9 doubles (truncated or not a RobotState)')
    values = struct.unpack_from(endian + '9d', data, offset)
    return sec * 1_000_000_000 + nanosec, np.asarray(values)


def decode_frame_id(data: bytes) -> str:
    """header.frame_id of a CDR RobotState message (of any message starting with a Header)."""
    endian = '<' if len(data) > 1 and data[1] == 1 else '>'
    if len(data) < 16:
        raise BagError('message too short for a std_msgs/Header')
    strlen = struct.unpack_from(endian + 'I', data, 12)[0]   # with its NUL
    if 16 + strlen > len(data):
        raise BagError(f'frame_id length {strlen} does not fit a message of {len(data)} bytes')
    return data[16:16 + max(strlen - 1, 0)].decode(errors='replace')


def robot_frame(topic: str) -> str:
    """The frame the robot loop stamps on a RobotState topic ('leader' for /motion/leader and
    /leader/state), '' where no robot of ROBOT_FRAMES is named in it."""
    return next((part for part in topic.strip('/').split('/') if part in ROBOT_FRAMES), '')


#: [Hz] read_motion(max_duration=) also refuses more messages than max_duration at this rate
#: (twice the paper's 10 kHz): stamps that never advance cannot fill the memory either
MAX_RATE_HZ = 20_000.0


def read_motion(bag_path, topic: str = '/motion/leader', rate_hz: float | None = None, *,
                max_duration: float | None = None, max_messages: int | None = None) -> Motion:
    """A demonstration's motion (position, external force) on one RobotState topic of a bag.

    t [s] comes from the header stamps, relative to the first one (t[0] == 0); samples are put in
    stamp order and a repeated stamp keeps its first sample. labels: the bag's custom_data
    (read_labels) plus READ_LABELS: 'bag', 'topic', 'start_stamp_ns' (the first stamp, to align
    topics), 'start_time_ns' (log time of the first sample: when it was recorded) and
    'frame_id' (of the first sample).
    rate_hz: resample linearly onto a uniform grid.
    max_duration [s]: refuse a motion whose stamps span more than this, judged on the messages as
    they are read (not on metadata.yaml's claim), so the read stops there: its time and memory are
    bounded by what max_duration of samples costs, whatever the bag holds.
    max_messages: likewise refuse more messages on the topic than this, as they are read (a
    bound on the memory the read takes: ~0.6 kB a message).
    Raises BagError (a ValueError) for a missing or corrupt bag, a missing or empty topic, or a
    motion longer than max_duration or max_messages.
    """
    bag_path = Path(bag_path)
    labels = read_labels(bag_path)
    types = topic_names(bag_path)
    if topic not in types:
        raise BagError(f'bag {bag_path} has no topic {topic!r} (it has: '
                       f'{", ".join(sorted(types)) or "no topics"})')
    if types[topic] != ROBOT_STATE_TYPE:
        raise BagError(f'topic {topic} of bag {bag_path} is {types[topic]}, not '
                       f'{ROBOT_STATE_TYPE}')
    stamps, rows, log_times, first = [], [], [], None
    span_ns = None if max_duration is None else int(max_duration * 1e9)
    newest = None
    for _schema, _channel, message in iter_bag_messages(bag_path, [topic]):
        stamp, values = decode_robot_state(message.data)
        if first is None or stamp < first[0]:
            first = (stamp, message.data)
        newest = stamp if newest is None else max(newest, stamp)
        if span_ns is not None and (newest - first[0] > span_ns
                                    or len(stamps) > max_duration * MAX_RATE_HZ + 1):
            raise BagError(f'topic {topic} of bag {bag_path} holds more than max_duration '
                           f'({max_duration:g} s at up to {MAX_RATE_HZ:g} Hz; refused after '
                           f'reading {len(stamps) + 1} messages): cut it, or raise the limit')
        if max_messages is not None and len(stamps) >= max_messages:
            raise BagError(f'topic {topic} of bag {bag_path} holds more than max_messages '
                           f'({max_messages:,}; refused after reading {len(stamps) + 1:,} '
                           'messages): cut it, or raise the limit')
        stamps.append(stamp)
        rows.append(values)
        log_times.append(message.log_time)
    if not stamps:
        raise BagError(f'topic {topic} of bag {bag_path} has no messages')
    stamps = np.asarray(stamps, dtype=np.int64)
    rows = np.asarray(rows)
    order = np.argsort(stamps, kind='stable')
    stamps, rows = stamps[order], rows[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0])
    stamps, rows = stamps[keep], rows[keep]
    t = (stamps - stamps[0]) * 1e-9
    labels.update(bag=str(bag_path), topic=topic, start_stamp_ns=int(stamps[0]),
                  start_time_ns=int(log_times[order[0]]), frame_id=decode_frame_id(first[1]))
    motion = Motion(t, rows[:, 0:3], rows[:, 6:9], labels)
    return motion.resampled(rate_hz) if rate_hz else motion


# --------------------------------------------------------------------------------------------
# Writing a Motion
# --------------------------------------------------------------------------------------------

def encode_robot_state(stamp_ns: int, position, velocity, external_force,
                       frame_id: str = '') -> bytes:
    """CDR (little endian) of a mo2mo_msgs/RobotState, zero padding."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    frame = frame_id.encode() + b'\0'
    head = b'\x00\x01\x00\x00' + _HEADER.pack(sec, nanosec, len(frame)) + frame
    head += b'\0' * ((-(len(head) - 4)) % 8)
    return head + _NINE_DOUBLES.pack(*position, *velocity, *external_force)


def write_motion(bag_path, motion: Motion, topic: str = '/motion/leader',
                 custom_data: dict | None = None, compression: str = 'none', *,
                 start_time_ns: int = 0, frame_id: str | None = None) -> Path:
    """Write a motion as RobotState messages (velocity by finite differences) into a new bag.

    Header stamps and log times are start_time_ns + motion.t (t must be >= 0): a translation
    passes its source's start_time_ns label, so it sits where the recording did on a timeline
    (0 is 1970 to Foxglove). frame_id: None for robot_frame(topic). labels are motion.labels
    (less READ_LABELS) updated with custom_data, stored as the bag's custom_data. Refuses an
    existing path. A write that fails part-way (a full disk, no message definitions without the
    ROS environment) removes what it made, the bag folder and any parent folder it created,
    never anything that was there before, so that "skip if it exists" never takes it as done.
    """
    if len(motion) == 0:
        raise ValueError('refusing to write an empty motion')
    if np.any(motion.t < 0) or not motion.is_finite():
        raise ValueError('motion times must be >= 0 and all values finite')
    if start_time_ns < 0:
        raise ValueError(f'start_time_ns {start_time_ns} is before the epoch')
    bag_path = Path(bag_path)
    _check_new_bag_path(bag_path)
    labels = {k: v for k, v in motion.labels.items() if k not in READ_LABELS}
    labels.update(custom_data or {})
    frame_id = robot_frame(topic) if frame_id is None else frame_id
    velocity = (np.gradient(motion.position, motion.t, axis=0) if len(motion) > 1
                else np.zeros_like(motion.position))
    stamps = int(start_time_ns) + np.round(motion.t * 1e9).astype(np.int64)
    absolute = bag_path.expanduser().absolute()
    new_parents = [folder for folder in absolute.parents if not folder.exists()]  # deepest first
    writer = None
    try:
        writer = BagWriter(bag_path, compression=compression, custom_data=labels)
        with writer as bag:
            bag.add_topic(topic, ROBOT_STATE_TYPE, [qos_profile()])
            for stamp, p, v, f in zip(stamps, motion.position, velocity, motion.force):
                bag.write(topic, encode_robot_state(stamp, p, v, f, frame_id), int(stamp),
                          int(stamp))
    except BaseException:
        if writer is not None:  # BagWriter made the folder (it refuses an existing one): ours
            shutil.rmtree(absolute, ignore_errors=True)
        for folder in new_parents:
            try:
                folder.rmdir()  # only while empty: another writer's files there stay
            except OSError:
                break
        raise
    return bag_path


# --------------------------------------------------------------------------------------------
# Recovery after the writer was killed
# --------------------------------------------------------------------------------------------

@dataclass
class RecoveryReport:
    bag_path: Path
    rebuilt_files: list[str]
    messages: int
    messages_per_topic: dict[str, int]

    def __str__(self) -> str:
        rebuilt = ', '.join(self.rebuilt_files) or 'none (all files were complete)'
        topics = ', '.join(f'{k}: {v}' for k, v in sorted(self.messages_per_topic.items()))
        return (f'recovered {self.bag_path}: {self.messages} messages ({topics}); '
                f'rebuilt files: {rebuilt}')


def _salvage_records(path: Path):
    """Schemas, channels, messages and metadata records that a (truncated) MCAP file holds:
    everything up to the first incomplete or damaged record."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    metadata: list[Metadata] = []
    with open(path, 'rb') as stream:
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
                elif isinstance(record, Metadata):
                    metadata.append(record)
        except Exception:  # noqa: BLE001 - a torn tail can fail in any way; keep what came before
            pass
    return schemas, channels, messages, metadata


def mcap_is_closed(path: Path) -> bool:
    """True when the MCAP file at `path` ends in its summary (its writer closed it)."""
    try:
        with open(path, 'rb') as stream:
            return make_reader(stream).get_summary() is not None
    except Exception:  # noqa: BLE001
        return False


def _split_index(name: str) -> int:
    match = re.search(r'_(\d+)\.mcap$', name)
    return int(match.group(1)) if match else 0


def recover_bag(bag_path) -> RecoveryReport:
    """Make a bag whose writer was killed readable again.

    Every MCAP file of the folder without a valid summary is rewritten from the records it holds
    up to its torn tail (the last, unflushed chunk is lost); metadata.yaml is rebuilt from the
    files' contents, keeping custom_data and ros_distro from the metadata.yaml written at start
    (or, if that is unreadable, from the `rosbag2` record of a file closed at a split; the
    unreadable file is kept as metadata.yaml.unreadable). Idempotent: a complete bag is left as
    it is, apart from a fresh metadata.yaml. A failure (a full disk) leaves every file as it was
    and no temporary file behind; the BagError says what to do.
    """
    bag_path = Path(bag_path).absolute()
    if not bag_path.is_dir():
        raise BagError(f'no bag folder at {bag_path}')
    files = sorted((p for p in bag_path.glob('*.mcap')), key=lambda p: _split_index(p.name))
    if not files:
        raise BagError(f'bag {bag_path} has no .mcap file to recover')
    old: dict = {}
    unreadable = False
    try:
        old = read_metadata(bag_path)
    except BagError:
        unreadable = (bag_path / METADATA_FILE).is_file()

    rebuilt: list[str] = []
    topics: dict[str, dict] = {}
    counts: dict[str, int] = {}
    file_rows = []
    recorded: list[str] = []  # metadata.yaml texts of the files' rosbag2 records
    for path in files:
        if not mcap_is_closed(path):
            _rewrite_salvaged(path)
            rebuilt.append(path.name)
        start = end = count = 0
        with open(path, 'rb') as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                start = message.log_time if not count else min(start, message.log_time)
                end = max(end, message.log_time)
                count += 1
            if not old:
                recorded += [m.metadata.get('serialized_metadata', '')
                             for m in reader.iter_metadata() if m.name == 'rosbag2']
            for channel in summary.channels.values():
                if channel.topic in topics:
                    continue
                schema = summary.schemas.get(channel.schema_id)
                qos_text = channel.metadata.get('offered_qos_profiles', '')
                topics[channel.topic] = {
                    'name': channel.topic,
                    'type': schema.name if schema else '',
                    'serialization_format': channel.message_encoding,
                    'offered_qos_profiles': _qos_from_text(qos_text),
                    'type_description_hash': channel.metadata.get('topic_type_hash', ''),
                }
        file_rows.append((path.name, start, end, count))
    for text in reversed(recorded):  # the last split's record is the newest
        try:
            old = parse_metadata(text, f'the rosbag2 record of {bag_path}')
            break
        except BagError:
            continue
    old_topics = {t['topic_metadata']['name']: t['topic_metadata']
                  for t in old.get('topics_with_message_count') or []}
    for name, meta in topics.items():  # what a channel lacks, from what metadata.yaml said
        known = old_topics.get(name, {})
        meta['type'] = meta['type'] or known.get('type', '')
        known_qos = known.get('offered_qos_profiles') or []
        meta['offered_qos_profiles'] = meta['offered_qos_profiles'] or (
            _qos_from_text(known_qos) if isinstance(known_qos, str) else list(known_qos))
        meta['type_description_hash'] = meta['type_description_hash'] or known.get(
            'type_description_hash', '')
    entries = [{'topic_metadata': meta, 'message_count': counts.get(name, 0)}
               for name, meta in topics.items()]
    metadata = build_metadata(entries, file_rows, old.get('custom_data'),
                              old.get('ros_distro') or ROS_DISTRO)
    try:
        if unreadable:
            shutil.copyfile(bag_path / METADATA_FILE, bag_path / (METADATA_FILE + '.unreadable'))
        write_metadata_file(bag_path, metadata)
    except OSError as err:
        raise BagError(f'cannot write {bag_path / METADATA_FILE}: {err.strerror or err}; '
                       f'the bag is unchanged apart from the rebuilt files '
                       f'({", ".join(rebuilt) or "none"}): free space and rerun') from None
    return RecoveryReport(bag_path, rebuilt, sum(counts.values()), counts)


def _qos_from_text(text: str) -> list:
    try:
        qos = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return qos if isinstance(qos, list) else []


def _rewrite_salvaged(path: Path) -> None:
    """Rewrite a torn MCAP file through `<name>.recovering`: on failure (a full disk) the torn
    file is kept as it was and the temporary file removed."""
    schemas, channels, messages, metadata = _salvage_records(path)
    tmp = path.with_name(path.name + '.recovering')
    try:
        with open(tmp, 'wb') as stream:
            writer = McapWriter(stream, chunk_size=DEFAULT_CHUNK_SIZE,
                                compression=CompressionType.NONE)
            writer.start(profile='ros2', library='mo2mo_ros bag_recover (python mcap)')
            schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data)
                          for sid, s in schemas.items()}
            channel_ids = {cid: writer.register_channel(c.topic, c.message_encoding,
                                                        schema_ids.get(c.schema_id, 0),
                                                        dict(c.metadata))
                           for cid, c in channels.items()}
            for message in messages:
                if message.channel_id in channel_ids:
                    writer.add_message(channel_ids[message.channel_id], message.log_time,
                                       message.data, message.publish_time, message.sequence)
            for record in metadata:
                writer.add_metadata(record.name, dict(record.metadata))
            writer.finish()
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except OSError as err:
        _unlink_quietly(tmp)
        raise BagError(f'cannot rewrite {path}: {err.strerror or err}; the file is unchanged: '
                       f'free space (about {path.stat().st_size} bytes) and rerun') from None
    except BaseException:
        _unlink_quietly(tmp)
        raise


__all__ = [
    'BagError', 'BagRecording', 'BagWriter', 'RecordingSummary', 'RecoveryReport', 'TopicInfo',
    'decode_robot_state', 'encode_robot_state', 'iter_bag_messages', 'message_definition',
    'parse_metadata', 'qos_profile', 'read_labels', 'read_metadata', 'read_motion', 'recover_bag',
    'topic_names', 'type_description_hash', 'write_motion',
]
