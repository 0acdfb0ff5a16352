"""metadata.yaml of a rosbag2 bag (version 9): QoS profiles, building, writing and reading it."""
from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import yaml

from mo2mo_ros.bags.errors import BagError

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
#: rmw's "infinite" duration as rosbag2 serialises it (sec 9223372036, nsec 854775807).
DURATION_INFINITE_NS = 2**63 - 1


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


# --------------------------------------------------------------------------------------------
# A bag cut short: the recording ended before its trial did
# --------------------------------------------------------------------------------------------

#: custom_data of a bag whose recording ended before its trial did (its client was interrupted
#: and stopped it through the recorder's ~/abandon, or the recorder shut down before the ~/stop
#: of a recording that ~/start began): `complete: "false"` and `interrupted: <why>`. A whole
#: bag has neither. Such a bag is never a trial: bag_is_complete says False (a resumed
#: transfer or demo records it again) and train / evaluate skip it, saying why.
COMPLETE_LABEL = 'complete'
INTERRUPTED_LABEL = 'interrupted'


def cut_short_labels(why: str) -> dict[str, str]:
    """The labels that mark a bag cut short (COMPLETE_LABEL), saying why."""
    return {COMPLETE_LABEL: 'false', INTERRUPTED_LABEL: why or 'cut short'}


def cut_short_reason(labels) -> str | None:
    """Why a bag with these labels (its custom_data, or a Motion's labels) holds no whole trial,
    or None for a whole one. Anything but no label or `complete: true` is cut short."""
    labels = labels or {}
    complete = labels.get(COMPLETE_LABEL)
    why = str(labels.get(INTERRUPTED_LABEL) or '').strip()
    if not why and (complete is None or str(complete).strip().lower() == 'true'):
        return None
    return (f'cut short ({why})' if why
            else f'labelled {COMPLETE_LABEL}: {complete!s:.40} (not a whole trial)')


def topic_names(bag_path) -> dict[str, str]:
    """{topic: type} from metadata.yaml."""
    return {t['topic_metadata']['name']: t['topic_metadata']['type']
            for t in read_metadata(bag_path).get('topics_with_message_count') or []}
