"""Recovery of a bag whose writer was killed (bag_recover), and telling one from a closed bag
(mcap_is_closed, bag_is_complete)."""
from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer as McapWriter

from mo2mo_ros.bags.errors import BagError
from mo2mo_ros.bags.metadata import (METADATA_FILE, ROS_DISTRO, _unlink_quietly,
                                     build_metadata, cut_short_labels, cut_short_reason,
                                     dump_yaml, parse_metadata, read_metadata,
                                     write_metadata_file)
from mo2mo_ros.bags.reader import iter_file_messages
from mo2mo_ros.bags.writer import DEFAULT_CHUNK_SIZE
from mo2mo_ros.core.names import LEADER_MOTION


#: the 8 bytes every MCAP file starts and ends with (version 0)
MCAP_MAGIC = b'\x89MCAP0\r\n'
#: what recover_bag appends to the name of a file it replaced: the original, byte for byte
BACKUP_SUFFIX = '.orig'
#: why a recovered bag is labelled cut short: its writer never closed it, so the recording did
#: not end as a trial ends and its last, unflushed chunk is gone (train, evaluate and a resumed
#: transfer or demo never take it for a whole trial: bags/completeness.py)
RECOVERED_WHY = 'recovered by bag recover: its writer never closed it, the last chunk was lost'
_HEADER_OPCODE = 0x01
_MAX_HEADER_LENGTH = 1 << 20   # [bytes] a Header record holds two short strings


@dataclass
class RecoveryReport:
    bag_path: Path
    rebuilt_files: list[str]
    messages: int
    messages_per_topic: dict[str, int]
    backups: list[str] = field(default_factory=list)   # the originals recover_bag kept

    def __str__(self) -> str:
        rebuilt = ', '.join(self.rebuilt_files) or 'none (all files were complete)'
        topics = ', '.join(f'{k}: {v}' for k, v in sorted(self.messages_per_topic.items()))
        kept = (f'; originals kept as {", ".join(self.backups)}' if self.backups else '')
        return (f'recovered {self.bag_path}: {self.messages} messages ({topics}); '
                f'rebuilt files: {rebuilt}{kept}')


def _looks_like_mcap(path: Path) -> tuple[bool, bool]:
    """(is MCAP, its leading magic is intact). MCAP: the leading or the trailing magic is
    intact, a valid Header record follows where the leading magic should be (its 8 bytes were
    overwritten), or the file is a torn prefix of the magic (its writer died at once)."""
    size = path.stat().st_size
    with open(path, 'rb') as stream:
        head = stream.read(8 + 9)
        if head[:8] == MCAP_MAGIC:
            return True, True
        if size < len(MCAP_MAGIC):
            return head == MCAP_MAGIC[:size], False
        stream.seek(size - len(MCAP_MAGIC))
        if stream.read(len(MCAP_MAGIC)) == MCAP_MAGIC:
            return True, False
        if len(head) < 17 or head[8] != _HEADER_OPCODE:
            return False, False
        length = int.from_bytes(head[9:17], 'little')
        if not 8 <= length <= min(_MAX_HEADER_LENGTH, size - 17):
            return False, False
        stream.seek(17)
        body = stream.read(length)
    offset = 0
    for _ in range(2):   # profile, library: uint32 length + UTF-8, filling the record exactly
        if offset + 4 > len(body):
            return False, False
        n = int.from_bytes(body[offset:offset + 4], 'little')
        try:
            body[offset + 4:offset + 4 + n].decode('utf-8')
        except UnicodeDecodeError:
            return False, False
        offset += 4 + n
    return offset == len(body), False


def _salvage_into(path: Path, tmp: Path, intact_magic: bool) -> int:
    """Stream the schemas, channels, messages and metadata records the (torn) MCAP file at
    `path` holds, up to its first incomplete or damaged record, into a new MCAP file at `tmp`
    (fsynced): one chunk in memory at a time, whatever the file's size. A leading magic that
    was overwritten is skipped. Returns the number of messages written."""
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    messages = 0
    with open(path, 'rb') as source, open(tmp, 'wb') as stream:
        writer = McapWriter(stream, chunk_size=DEFAULT_CHUNK_SIZE,
                            compression=CompressionType.NONE)
        writer.start(profile='ros2', library='mo2mo_ros bag_recover (python mcap)')
        if not intact_magic:
            source.seek(len(MCAP_MAGIC))
        try:
            for record in StreamReader(source, skip_magic=not intact_magic,
                                       validate_crcs=True).records:
                if isinstance(record, Schema):
                    if record.id not in schema_ids:
                        schema_ids[record.id] = writer.register_schema(
                            record.name, record.encoding, record.data)
                elif isinstance(record, Channel):
                    if record.id not in channel_ids:
                        channel_ids[record.id] = writer.register_channel(
                            record.topic, record.message_encoding,
                            schema_ids.get(record.schema_id, 0), dict(record.metadata))
                elif isinstance(record, Message):
                    if record.channel_id in channel_ids:
                        writer.add_message(channel_ids[record.channel_id], record.log_time,
                                           record.data, record.publish_time, record.sequence)
                        messages += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
        except OSError:
            raise
        except Exception:  # noqa: BLE001 - a torn tail can fail in any way; keep what came before
            pass
        writer.finish()
        stream.flush()
        os.fsync(stream.fileno())
    return messages


def mcap_is_closed(path: Path) -> bool:
    """True when the MCAP file at `path` starts with its magic and ends in its summary (its
    writer closed it, and nothing overwrote its start)."""
    try:
        with open(path, 'rb') as stream:
            if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                return False
            stream.seek(0)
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
    """Make a bag whose writer was killed readable again, losing no byte of what was there.

    Every MCAP file of the folder without a valid summary (or whose leading magic was
    overwritten) is rebuilt from the records it holds up to its torn tail (the last, unflushed
    chunk is lost); the original is kept beside it as `<name>.orig` (BACKUP_SUFFIX), byte for
    byte. metadata.yaml is rebuilt from the files' contents, keeping custom_data and ros_distro
    from the metadata.yaml written at start (or, if that is unreadable, from the `rosbag2`
    record of a file closed at a split); the metadata.yaml it replaces is kept as
    metadata.yaml.orig. A bag its writer never closed is labelled cut short (RECOVERED_WHY):
readable, never taken for a whole trial. Idempotent: a complete bag is left as it is, apart from metadata.yaml
    when the rebuilt one differs.

    Refused with a BagError, every file left as it was and no temporary file behind: a path
    that is not a bag folder, a .mcap file that is not MCAP (no MCAP magic at its start or end
    and no MCAP header record), a bag from which no message can be recovered, and a failure (a
    full disk); the error says what to do.
    """
    bag_path = Path(bag_path).absolute()
    if bag_path.is_file():
        raise BagError(f'{bag_path} is a file: give the bag folder that holds it (recover '
                       'rebuilds its MCAP files and metadata.yaml); nothing was changed')
    if not bag_path.is_dir():
        raise BagError(f'no bag folder at {bag_path}')
    files = sorted((p for p in bag_path.glob('*.mcap')), key=lambda p: _split_index(p.name))
    if not files:
        raise BagError(f'bag {bag_path} has no .mcap file to recover')
    intact = {}
    for path in files:   # every file checked before any is touched
        is_mcap, intact[path] = _looks_like_mcap(path)
        if not is_mcap:
            raise BagError(f'{path} is not an MCAP file (no MCAP magic at its start or end, no '
                           f'MCAP header record): refused, nothing in {bag_path} was changed; '
                           'recover only mends the .mcap files of a rosbag2 bag (storage mcap)')
    old: dict = {}
    try:
        old = read_metadata(bag_path)
    except BagError:
        pass

    torn = [path for path in files if not (intact[path] and mcap_is_closed(path))]
    salvaged: dict[Path, Path] = {}   # torn file -> its rebuilt temporary file
    try:
        for path in torn:
            tmp = path.with_name(path.name + '.recovering')
            salvaged[path] = tmp
            _salvage_into(path, tmp, intact[path])
        report = _contents(bag_path, [salvaged.get(p, p) for p in files], [p.name for p in files],
                           old, torn=bool(torn))
    except OSError as err:
        for tmp in salvaged.values():
            _unlink_quietly(tmp)
        raise BagError(f'cannot rebuild {bag_path}: {err.strerror or err}; the bag is unchanged: '
                       f'free space (about {sum(p.stat().st_size for p in torn)} bytes) and '
                       'rerun') from None
    except BaseException:
        for tmp in salvaged.values():
            _unlink_quietly(tmp)
        raise
    counts, metadata = report
    if not sum(counts.values()):
        for tmp in salvaged.values():
            _unlink_quietly(tmp)
        raise BagError(f'recovered 0 messages from {bag_path}: its files hold no readable '
                       'message (damaged past their first records?); refused, nothing was '
                       'changed')
    rebuilt, backups = [], []
    for path, tmp in salvaged.items():   # the original kept, then replaced: path always exists
        backup = _backup_name(path)
        try:
            _keep(path, backup)
            os.replace(tmp, path)
        except OSError as err:
            for left in salvaged.values():
                _unlink_quietly(left)
            raise BagError(f'cannot replace {path}: {err.strerror or err}; rebuilt so far: '
                           f'{", ".join(rebuilt) or "none"} (originals kept as '
                           f'{", ".join(backups) or "-"}): free space and rerun') from None
        rebuilt.append(path.name)
        backups.append(backup.name)
    meta_file = bag_path / METADATA_FILE
    text = (dump_yaml(metadata) + '\n').encode('utf-8')
    meta_backup = None
    try:
        if not (meta_file.is_file() and meta_file.read_bytes() == text):
            if meta_file.is_file():
                meta_backup = _backup_name(meta_file)
                _keep(meta_file, meta_backup)
            write_metadata_file(bag_path, metadata)
    except OSError as err:
        if meta_backup is not None:   # metadata.yaml is as it was: no second copy of it
            _unlink_quietly(meta_backup)
        raise BagError(f'cannot write {meta_file}: {err.strerror or err}; the bag is unchanged '
                       f'apart from the rebuilt files ({", ".join(rebuilt) or "none"}; originals '
                       f'kept as {", ".join(backups) or "-"}): free space and rerun') from None
    if meta_backup is not None:
        backups.append(meta_backup.name)
    return RecoveryReport(bag_path, rebuilt, sum(counts.values()), counts, backups)


def _backup_name(path: Path) -> Path:
    """`<name>.orig`, or `<name>.orig.1`, ... : the first that does not exist."""
    backup = path.with_name(path.name + BACKUP_SUFFIX)
    n = 0
    while backup.exists() or backup.is_symlink():
        n += 1
        backup = path.with_name(f'{path.name}{BACKUP_SUFFIX}.{n}')
    return backup


def _keep(path: Path, backup: Path) -> None:
    """`backup` holds what `path` holds, byte for byte: a hard link (no space needed, `path` may
    then be replaced), else a copy."""
    try:
        os.link(path, backup)
    except OSError:
        _unlink_quietly(backup)
        try:
            shutil.copy2(path, backup)
        except BaseException:   # a full disk: no half copy left
            _unlink_quietly(backup)
            raise


def _contents(bag_path: Path, paths: list[Path], names: list[str], old: dict,
              torn: bool = False):
    """(messages per topic, the rebuilt metadata.yaml mapping) of the bag's files `paths` (the
    rebuilt temporary files in place of the torn ones), listed in it as `names`. torn: a file
    was rebuilt; unless the metadata.yaml its writer wrote at closing counts every message
    recovered (a closed bag damaged later), the labels say it was cut short (RECOVERED_WHY)."""
    topics: dict[str, dict] = {}
    counts: dict[str, int] = {}
    file_rows = []
    recorded: list[str] = []  # metadata.yaml texts of the files' rosbag2 records
    for path, name in zip(paths, names):
        start = end = count = 0
        with open(path, 'rb') as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            for _schema, channel, message in iter_file_messages(stream, summary):  # a chunk at a time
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
        file_rows.append((name, start, end, count))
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
    labels = old.get('custom_data')
    closed_count = sum(int(t.get('message_count') or 0)
                       for t in old.get('topics_with_message_count') or [])
    if torn and closed_count != sum(counts.values()) and cut_short_reason(labels) is None:
        labels = {**(labels or {}), **cut_short_labels(RECOVERED_WHY)}
    return counts, build_metadata(entries, file_rows, labels, old.get('ros_distro') or ROS_DISTRO)


def _qos_from_text(text: str) -> list:
    try:
        qos = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return qos if isinstance(qos, list) else []
