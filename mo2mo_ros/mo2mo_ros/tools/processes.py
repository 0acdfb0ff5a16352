"""Nodes as separate processes, started the way `ros2 run` starts them.

ros2 run looks the package up in the ament index (AMENT_PREFIX_PATH) and executes
<prefix>/lib/<package>/<executable>; ros2_run_path() finds that same file, so the demo and the
tests exercise exactly what a user's `ros2 run mo2mo_ros <node> --ros-args ...` runs.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess

from ament_index_python.packages import get_package_prefix


def ros2_run_path(package: str, executable: str) -> Path:
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise FileNotFoundError(f'no executable {executable!r} in package {package!r} ({path})')
    return path


class NodeProcess:
    """One node executable running in its own process, its output going to a log file."""

    def __init__(self, executable: str, ros_args: list[str], log_path: Path,
                 package: str = 'mo2mo_ros', env: dict | None = None, args: list[str] = ()):
        self.name = executable
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, 'ab')
        self.process = subprocess.Popen(
            [str(ros2_run_path(package, executable)), *args, '--ros-args', *ros_args],
            stdout=self._log, stderr=subprocess.STDOUT, env=env, start_new_session=True)

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout: float = 15.0) -> int:
        """SIGINT (what Ctrl-C sends), then SIGKILL if it does not exit in time."""
        if self.alive():
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()
        return self.process.returncode

    def log_tail(self, lines: int = 20) -> str:
        try:
            return '\n'.join(self.log_path.read_text(errors='replace').splitlines()[-lines:])
        except OSError:
            return ''
