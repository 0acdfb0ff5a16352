"""Where the package's files are found: the one home of the config/ folder lookup. ROS-free."""
from __future__ import annotations

import os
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
