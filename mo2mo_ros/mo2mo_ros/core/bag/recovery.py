"""Recovery of a bag whose writer was killed (bag_recover), and telling one from a closed bag
(mcap_is_closed, bag_is_complete)."""
from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml

from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer as McapWriter

from mo2mo_ros.core.bag.errors import BagError
from mo2mo_ros.core.bag.metadata import (METADATA_FILE, ROS_DISTRO, _unlink_quietly,
                                         build_metadata, parse_metadata, read_metadata,
                                         write_metadata_file)
from mo2mo_ros.core.bag.writer import DEFAULT_CHUNK_SIZE
from mo2mo_ros.core.names import LEADER_MOTION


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


def bag_is_complete(path: Path, topic: str = LEADER_MOTION) -> bool:
    """A bag its writer closed: the metadata counts messages on `topic` and every file it lists
    ends in an MCAP summary (a recording that was killed has none). Reads no message, so
    checking the 100 bags of a transfer costs seconds, not minutes."""
    try:
        info = read_metadata(path)
    except (BagError, OSError):
        return False
    counts = {t.get('topic_metadata', {}).get('name'): t.get('message_count', 0)
              for t in info.get('topics_with_message_count') or []}
    files = info.get('relative_file_paths') or []
    return bool(counts.get(topic)) and bool(files) and all(
        mcap_is_closed(Path(path) / name) for name in files)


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
