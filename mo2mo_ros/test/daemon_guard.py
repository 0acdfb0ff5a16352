"""A pytest plugin: the suite leaves no graph daemon behind (the suite's conftest loads it).

A graph verb of `mo2mo` starts the graph daemon where none runs (cli/daemon.autostart, as
ros2cli's verbs do); a test's `mo2mo status` would leave one on the run's private domain.
- Every test runs with $MO2MO_NO_DAEMON=1, set here when the plugin is imported (before any test
  module is, so every `mo2mo` subprocess a test starts inherits it): a verb neither asks nor
  starts a daemon. A test that passes env= to a subprocess passes {**os.environ, ...}.
- A test that needs a daemon opts in: the daemon_allowed fixture (module scope) takes the
  variable away for its module; such a test stops what it starts.
- Every process of the run inherits $MO2MO_TEST_RUN (this run's token); at the session's end,
  after a failure or Ctrl-C too, every daemon process whose environment carries this run's token
  (whatever its domain: a test's other domain too) is stopped, SIGTERM then SIGKILL, and named.
Stdlib only: no ROS, no mo2mo import.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import time

import pytest

#: the variable of cli/daemon.NO_DAEMON_ENV (not imported: the plugin stays light)
NO_DAEMON_ENV = 'MO2MO_NO_DAEMON'
#: what marks the processes of this test run
RUN_ENV = 'MO2MO_TEST_RUN'
#: the daemon's command line (cli/daemon.spawn, `mo2mo daemon start`)
DAEMON_MODULE = 'mo2mo_ros.cli.daemon_server'
#: [s] a daemon's time to exit on SIGTERM (it leaves its node and domain) before SIGKILL
STOP_S = 15.0

os.environ[NO_DAEMON_ENV] = '1'
os.environ.setdefault(RUN_ENV, f'{os.getpid()}-{time.time_ns()}')
RUN = os.environ[RUN_ENV]


def _environ(pid: int) -> dict[str, str]:
    try:
        raw = Path(f'/proc/{pid}/environ').read_bytes()
    except OSError:
        return {}
    return dict(item.split('=', 1) for item in raw.decode(errors='replace').split('\0')
                if '=' in item)


def _running(pid: int) -> bool:
    """Not exited (a zombie is not: an orphan's parent may never reap it)."""
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] not in 'ZX'
    except (OSError, IndexError):
        return False


def daemon_processes(environ=None, run: str | None = RUN) -> list[int]:
    """The pids of the daemon processes running (starting ones too, and ones that lost the
    lock, about to exit) of this test run (run=None: anyone's), of environ's domain and
    discovery range where environ is given."""
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if DAEMON_MODULE.encode() not in argv or not _running(int(entry.name)):
            continue
        theirs = _environ(int(entry.name))
        if run is not None and theirs.get(RUN_ENV) != run:
            continue
        if environ is not None and any(
                theirs.get(name, '') != environ.get(name, '')
                for name in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')):
            continue
        found.append(int(entry.name))
    return sorted(found)


def stop_processes(pids: list[int]) -> list[int]:
    """SIGTERM, then SIGKILL those still running after STOP_S; the pids that were running."""
    running = [pid for pid in pids if _running(pid)]
    for pid in running:
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + STOP_S
    while any(_running(pid) for pid in running) and time.monotonic() < deadline:
        time.sleep(0.1)
    for pid in running:
        if _running(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return running


@pytest.fixture(scope='module')
def daemon_allowed():
    """The module's verbs may ask and start a daemon ($MO2MO_NO_DAEMON taken away for it)."""
    with pytest.MonkeyPatch.context() as patch:
        patch.delenv(NO_DAEMON_ENV, raising=False)
        yield


def pytest_sessionfinish(session, exitstatus):
    left = stop_processes(daemon_processes())
    if left:
        reporter = session.config.pluginmanager.get_plugin('terminalreporter')
        line = (f'daemon_guard: stopped {len(left)} graph daemon(s) the tests left running '
                f'(pids {" ".join(map(str, left))})')
        if reporter is not None:
            reporter.write_line(line, yellow=True)
        else:
            print(line)
