"""Where the package's files are found: the one home of the config/ folder lookup. ROS-free."""
from __future__ import annotations

import hashlib
import os
import stat
import sys
from pathlib import Path

import yaml


def config_dir() -> Path:
    """The package's config/ folder: $MO2MO_CONFIG_DIR if set, else the source tree's, else the
    installed share/mo2mo_ros/config (the ament index's, else under sys.prefix)."""
    env = os.environ.get('MO2MO_CONFIG_DIR')
    if env:
        return Path(env)
    source = Path(__file__).resolve().parents[2] / 'config'
    if (source / 'characters.yaml').exists():
        return source
    try:  # installed with colcon / ament
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('mo2mo_ros')) / 'config'
    except Exception:  # noqa: BLE001 - no ament index: fall back to the prefix's share/
        return Path(sys.prefix) / 'share' / 'mo2mo_ros' / 'config'


def read_config_yaml(path: str | os.PathLike | None, default_name: str) -> dict:
    """The YAML file at path, or config_dir()'s default_name when path is None or ''."""
    with open(Path(path) if path else config_dir() / default_name, encoding='utf-8') as f:
        return yaml.safe_load(f)


def urdf_path() -> Path:
    """The robot's URDF (urdf/brush_robot.urdf): the installed share/mo2mo_ros/urdf/ (the ament
    index's), else the source tree's."""
    try:  # installed with colcon / ament (setup.sh links the source's urdf/ there)
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory('mo2mo_ros')) / 'urdf' / 'brush_robot.urdf'
        if installed.is_file():
            return installed
    except Exception:  # noqa: BLE001 - no ament index: the source tree's
        pass
    return Path(__file__).resolve().parents[2] / 'urdf' / 'brush_robot.urdf'


def not_a_regular_file(path) -> str | None:
    """What path is when it exists but is not a regular file ('a folder', 'a character device'
    ...), else None. Checked before opening: /dev/zero reads forever, a named pipe blocks."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    for test, kind in ((stat.S_ISREG, None), (stat.S_ISDIR, 'a folder'),
                       (stat.S_ISCHR, 'a character device'), (stat.S_ISBLK, 'a block device'),
                       (stat.S_ISFIFO, 'a named pipe'), (stat.S_ISSOCK, 'a socket')):
        if test(mode):
            return kind
    return 'not a regular file'


def file_sha256(path) -> str:
    """SHA-256 of a file (a model: recorded by the translator beside its outputs)."""
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for block in iter(lambda: stream.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()
