"""Reading bags: finding them, their messages, and a Motion from a RobotState topic."""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema

from mo2mo_ros.core.bag.codec import ROBOT_STATE_TYPE, decode_frame_id, decode_robot_state
from mo2mo_ros.core.bag.errors import BagError
from mo2mo_ros.core.bag.metadata import METADATA_FILE, read_labels, read_metadata, topic_names
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.names import LEADER_MOTION

#: labels read_motion adds from the bag itself (not custom_data: write_motion leaves them out)
READ_LABELS = ('bag', 'topic', 'start_stamp_ns', 'start_time_ns', 'frame_id')
#: [Hz] read_motion(max_duration=) also refuses more messages than max_duration at this rate
#: (twice the paper's 10 kHz): stamps that never advance cannot fill the memory either
MAX_RATE_HZ = 20_000.0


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
