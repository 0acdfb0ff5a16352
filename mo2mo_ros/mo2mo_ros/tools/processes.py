"""Nodes as separate processes, started the way `ros2 run` starts them.

ros2 run looks the package up in the ament index (AMENT_PREFIX_PATH) and executes
<prefix>/lib/<package>/<executable>; ros2_run_path() finds that same file, so the demo and the
tests exercise exactly what a user's `ros2 run mo2mo_ros <node> --ros-args ...` runs.

A node process lives no longer than the process that started it (`mo2mo up`, the demo, a test),
however that one ends, SIGKILL included: each child gets the read end of a pipe (its fd in
$MO2MO_PARENT_FD) whose write end only the parent holds. The kernel closes it when the parent
ends; the child reads end-of-file and stops as on Ctrl-C (watch_parent(), started by every node
process through nodes/common.py). Children run in their own session (Ctrl-C in the terminal
reaches the parent only, which stops them in order).
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from ament_index_python.packages import get_package_prefix

#: The environment variable naming a node process's end of its lifeline to its parent
PARENT_FD_ENV = 'MO2MO_PARENT_FD'
#: Longest a node process whose parent is gone takes to stop cleanly before it exits anyway [s]
ORPHAN_GRACE_S = 30.0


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
        # the lifeline: os.pipe()'s ends are close-on-exec, the child gets only its read end
        child_end, self._lifeline = os.pipe()
        try:
            self.process = subprocess.Popen(
                [str(ros2_run_path(package, executable)), *args, '--ros-args', *ros_args],
                stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True,
                env={**(os.environ if env is None else env), PARENT_FD_ENV: str(child_end)},
                pass_fds=(child_end,))
        except BaseException:
            os.close(self._lifeline)
            self._log.close()
            raise
        finally:
            os.close(child_end)

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout: float = 15.0) -> int:
        """SIGINT (what Ctrl-C sends), then SIGKILL to its process group (it and whatever it
        started) if it does not exit in time."""
        if self.alive():
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.process.pid, signal.SIGKILL)   # its session's group: its pid
                except OSError:
                    self.process.kill()
                self.process.wait()
        self._close_lifeline()
        self._log.close()
        return self.process.returncode

    def _close_lifeline(self) -> None:
        if self._lifeline is not None:
            os.close(self._lifeline)
            self._lifeline = None

    def log_tail(self, lines: int = 20) -> str:
        try:
            return '\n'.join(self.log_path.read_text(errors='replace').splitlines()[-lines:])
        except OSError:
            return ''


def watch_parent(environ=os.environ, grace_s: float = ORPHAN_GRACE_S) -> bool:
    """In a node process NodeProcess started: stop this process as Ctrl-C does (SIGINT to
    itself) once its parent is gone, and exit anyway grace_s later. False where no parent
    watches (a user's `ros2 run`). Takes the variable out of the environment (a process this
    one starts is not watched through it)."""
    value = environ.pop(PARENT_FD_ENV, None)
    if value is None:
        return False
    try:
        fd = int(value)
        os.set_inheritable(fd, False)
    except (ValueError, OSError):
        print(f'[WARN] [{os.path.basename(sys.argv[0])}]: ${PARENT_FD_ENV}={value!r} is no '
              'open file: not watching the parent', file=sys.stderr, flush=True)
        return False

    def watch():
        try:
            while os.read(fd, 1):        # the parent never writes: only end-of-file comes
                pass
        except OSError:
            pass
        print(f'[WARN] [{os.path.basename(sys.argv[0])}]: the process that started this one '
              f'is gone: stopping (exit within {grace_s:.0f} s)', file=sys.stderr, flush=True)
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(grace_s)
        os._exit(1)
    threading.Thread(target=watch, name='parent-watch', daemon=True).start()
    return True
