"""Reading bags: finding them, their messages, and a Motion from a RobotState topic."""
from __future__ import annotations

from array import array
from pathlib import Path
import struct
from typing import Iterable, Iterator

import numpy as np

from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.opcode import Opcode
from mcap.stream_reader import StreamReader, breakup_chunk, get_chunk_data_stream

from mo2mo_ros.bags.codec import ROBOT_STATE_TYPE, decode_frame_id, decode_robot_state
from mo2mo_ros.bags.errors import BagError
from mo2mo_ros.bags.metadata import METADATA_FILE, read_labels, read_metadata, topic_names
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.names import LEADER_MOTION

#: labels read_motion adds from the bag itself (not custom_data: write_motion leaves them out)
READ_LABELS = ('bag', 'topic', 'start_stamp_ns', 'start_time_ns', 'frame_id')
#: [Hz] read_motion(max_duration=) also refuses more messages than max_duration at this rate
#: (twice the paper's 10 kHz): stamps that never advance cannot fill the memory either
MAX_RATE_HZ = 20_000.0


#: [bytes] what read_motion holds per message at its peak: stamp, position and force (8 + 24 + 24)
#: packed as read, then t (8) as the stamps are turned into seconds (bench/bench_memory.py
#: measures it)
READ_BYTES_PER_MESSAGE = 64
#: [bytes] the largest MCAP chunk (uncompressed) a read takes in: the reader holds one chunk at a
#: time, so this bounds its memory beyond the samples (rosbag2 writes 768 KiB chunks)
MAX_CHUNK_BYTES = 256 * 1024 * 1024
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


def iter_file_messages(stream, summary, topics: Iterable[str] | None = None
                       ) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """(schema, channel, message) of an MCAP file's messages on `topics` (None: all), in file
    order, one chunk in memory at a time. (The mcap library's iter_messages(log_time_order=
    False) queues every chunk's messages before it yields the first: a whole file in memory as
    Python objects, ~0.5 kB a message.) A chunk is validated against its CRC when the stream's
    reader was made so; a file without chunk indexes is read linearly, record by record."""
    wanted = None if topics is None else set(topics)
    channels = {cid: c for cid, c in summary.channels.items()
                if wanted is None or c.topic in wanted}
    if not channels:
        return

    def with_schema(record):
        channel = channels[record.channel_id]
        return summary.schemas.get(channel.schema_id), channel, record
    if not summary.chunk_indexes:
        stream.seek(0)
        for record in StreamReader(stream, validate_crcs=True).records:
            if isinstance(record, Message) and record.channel_id in channels:
                yield with_schema(record)
        return
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if index.message_index_offsets and not channels.keys() & index.message_index_offsets:
            continue   # the chunk's message indexes name none of the channels
        stream.seek(index.chunk_start_offset + 1 + 8)   # past the opcode and the length
        chunk = Chunk.read(ReadDataStream(stream))
        records = breakup_chunk(chunk, validate_crc=True)
        del chunk
        for record in records:
            if isinstance(record, Message) and record.channel_id in channels:
                yield with_schema(record)


def iter_bag_messages(bag_path, topics: Iterable[str] | None = None
                      ) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """(schema, channel, message) of every message in the bag's files, file by file, in each
    file's order (iter_file_messages: one chunk in memory at a time)."""
    wanted = None if topics is None else list(topics)
    yield from _iter_bag(bag_path, lambda stream, summary: iter_file_messages(stream, summary,
                                                                               wanted))


def _iter_bag(bag_path, per_file):
    """What per_file(stream, summary) yields for each MCAP file of the bag, in turn; a missing,
    unindexed, oversized or damaged file is a BagError saying what to do."""
    info = read_metadata(bag_path)
    for name in info['relative_file_paths']:
        path = Path(bag_path) / Path(name).name
        if not path.is_file():
            raise BagError(f'bag {bag_path} lists {name}, which is missing')
        try:
            with open(path, 'rb') as stream:
                reader = make_reader(stream, validate_crcs=True)  # a flipped bit is an error
                summary = reader.get_summary()
                if summary is None:
                    raise BagError(f'{path} has no index (was its recorder killed?); '
                                   f'run: bag_recover {bag_path}')
                chunk = max((c.uncompressed_size for c in summary.chunk_indexes), default=0)
                if chunk > MAX_CHUNK_BYTES:   # the reader holds a chunk in memory whole
                    raise BagError(f'{path} has an MCAP chunk of {chunk / 2**20:,.0f} MiB, more '
                                   f'than the {MAX_CHUNK_BYTES / 2**20:g} MiB a read takes in: '
                                   'record it again with a smaller chunk size')
                yield from per_file(stream, summary)
        except BagError:
            raise
        except OSError as err:
            raise BagError(f'cannot read {path}: {err.strerror or err}') from None
        except Exception as err:  # noqa: BLE001 - a damaged file fails in any way: a corrupt
            # lz4 or zstd chunk (RuntimeError, ZstdError), a length field asking for terabytes
            # (MemoryError), a bad CRC or record (McapError, struct.error, UnicodeDecodeError)
            raise BagError(f'{path} is not a readable MCAP file ({type(err).__name__}: {err}); '
                           f'if its recorder was killed, run: bag_recover {bag_path}') from None


def _file_chunks(stream, summary, topic: str):
    """(records, channel ids) of an MCAP file: the uncompressed, CRC-checked bytes of each chunk
    that may hold messages on `topic` (a sequence of opcode, uint64 length, record), and the
    ids of the topic's channels. A file without chunk indexes: its message records, in groups."""
    channels = {cid for cid, c in summary.channels.items() if c.topic == topic}
    if not channels:
        return
    if not summary.chunk_indexes:
        group = []
        for _schema, _channel, m in iter_file_messages(stream, summary, [topic]):
            group.append(_MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(m.data), m.channel_id,
                                            m.sequence, m.log_time, m.publish_time) + m.data)
            if len(group) == 4096:
                yield b''.join(group), channels
                group = []
        if group:
            yield b''.join(group), channels
        return
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if index.message_index_offsets and not channels & index.message_index_offsets.keys():
            continue
        stream.seek(index.chunk_start_offset + 1 + 8)   # past the opcode and the length
        records, length = get_chunk_data_stream(Chunk.read(ReadDataStream(stream)),
                                                validate_crc=True)
        yield records.read(length), channels


#: a Message record's opcode, length, channel id, sequence, log time and publish time
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')
_RECORD_HEAD = struct.Struct('<BQ')
_STATE_HEAD = struct.Struct('<iII')   # after the CDR encapsulation: sec, nanosec, frame_id length
_LOG_TIME = struct.Struct('<Q')


def read_motion(bag_path, topic: str = LEADER_MOTION, rate_hz: float | None = None, *,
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
    max_messages: likewise refuse more messages on the topic than this, as they are read.
    Memory: each MCAP chunk is parsed where it lies and each sample's stamp, position and force
    packed into growing buffers (56 bytes a message) that become the Motion's arrays without a
    copy: no Python object per message survives it. The read's peak is about
    READ_BYTES_PER_MESSAGE a message, plus one MCAP chunk (at most MAX_CHUNK_BYTES).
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
    span_ns = None if max_duration is None else int(max_duration * 1e9)
    most = None if max_duration is None else int(max_duration * MAX_RATE_HZ) + 1
    # the samples, packed as they are read: stamps (int64), position and force (3 float64 each)
    stamps, positions, forces = array('q'), bytearray(), bytearray()
    first = None   # (stamp, log time, message data) of the earliest stamp
    newest = None
    for data, channels in _iter_bag(bag_path, lambda stream, summary: _file_chunks(
            stream, summary, topic)):
        at, size = 0, len(data)
        while at + 9 <= size:
            opcode, length = _RECORD_HEAD.unpack_from(data, at)
            body, at = at + 9, at + 9 + length
            if at > size:
                raise BagError(f'a record of {length} bytes runs past the end of its MCAP chunk '
                               f'of {size} bytes in {bag_path}')
            if opcode != Opcode.MESSAGE or length < 22 or \
                    int.from_bytes(data[body:body + 2], 'little') not in channels:
                continue
            base = body + 22   # the CDR RobotState
            if length < 22 + 16 or data[base] != 0 or data[base + 1] not in (0, 1):
                raise BagError('not a little- or big-endian CDR RobotState message')
            if data[base + 1] == 1:   # little endian, as every ROS 2 machine writes
                sec, nanosec, strlen = _STATE_HEAD.unpack_from(data, base + 4)
                values = base + 4 + ((12 + strlen + 7) & ~7)
                if values + 72 > at:
                    raise BagError(f'RobotState message of {length - 22} bytes is too short for '
                                   f'its frame_id of {strlen} bytes and 9 doubles (truncated '
                                   'or not a RobotState)')
                stamp = sec * 1_000_000_000 + nanosec
                position, force = data[values:values + 24], data[values + 48:values + 72]
            else:
                stamp, row = decode_robot_state(data[base:at])
                position, force = row[0:3].astype('<f8').tobytes(), row[6:9].astype('<f8').tobytes()
            if first is None or stamp < first[0]:
                first = (stamp, _LOG_TIME.unpack_from(data, body + 6)[0], bytes(data[base:at]))
            if newest is None or stamp > newest:
                newest = stamp
            n = len(stamps)
            if span_ns is not None and (newest - first[0] > span_ns or n > most):
                raise BagError(f'topic {topic} of bag {bag_path} holds more than max_duration '
                               f'({max_duration:g} s at up to {MAX_RATE_HZ:g} Hz; refused after '
                               f'reading {n + 1} messages): cut it, or raise the limit')
            if max_messages is not None and n >= max_messages:
                raise BagError(f'topic {topic} of bag {bag_path} holds more than max_messages '
                               f'({max_messages:,}; refused after reading {n + 1:,} '
                               'messages): cut it, or raise the limit')
            stamps.append(stamp)
            positions += position
            forces += force
    if not stamps:
        raise BagError(f'topic {topic} of bag {bag_path} has no messages')
    # views of what was packed, no copy (a big-endian machine reads the little-endian bytes)
    position = np.frombuffer(positions, '<f8').reshape(-1, 3)
    force = np.frombuffer(forces, '<f8').reshape(-1, 3)
    stamps = np.frombuffer(stamps, np.int64)
    steps = np.diff(stamps)
    if (steps < 0).any():   # recorded out of order (rare): put in stamp order
        order = np.argsort(stamps, kind='stable')
        stamps, position, force = stamps[order], position[order], force[order]
        del order
        steps = np.diff(stamps)
    if not (steps > 0).all():   # a repeated stamp keeps its first sample
        keep = np.concatenate([[True], steps > 0])
        stamps, position, force = stamps[keep], position[keep], force[keep]
        del keep
    del steps
    t = (stamps - stamps[0]) * 1e-9
    labels.update(bag=str(bag_path), topic=topic, start_stamp_ns=int(stamps[0]),
                  start_time_ns=int(first[1]), frame_id=decode_frame_id(first[2]))
    del stamps
    motion = Motion(t, position, force, labels)
    return motion.resampled(rate_hz) if rate_hz else motion
