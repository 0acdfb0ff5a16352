"""BagWriter: already-serialized CDR messages into a rosbag2 MCAP bag folder; write_motion."""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mcap.writer import CompressionType, Writer as McapWriter

from mo2mo_ros.bags.codec import ROBOT_STATE_TYPE, encode_robot_state, robot_frame
from mo2mo_ros.bags.definitions import message_definition, type_description_hash
from mo2mo_ros.bags.errors import BagError
from mo2mo_ros.bags.metadata import build_metadata, dump_yaml, qos_profile, write_metadata_file
from mo2mo_ros.bags.reader import READ_LABELS
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.names import LEADER_MOTION

COMPRESSIONS = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
                'lz4': CompressionType.LZ4}
#: MCAP chunk size of rosbag2's default storage options (mcap C++ McapWriterOptions).
DEFAULT_CHUNK_SIZE = 768 * 1024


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


def write_motion(bag_path, motion: Motion, topic: str = LEADER_MOTION,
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
