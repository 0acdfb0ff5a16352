"""Message definitions and type hashes of interface types, from the installed share/ folders
(found through ament_index_python, as rosbag2 itself finds them)."""
from __future__ import annotations

import json
import re
import threading
from pathlib import Path

from mo2mo_ros.bags.errors import BagError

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
