"""The graph daemon's address and its client (ROS-free): as ros2cli's daemon, one long-lived
process per ROS_DOMAIN_ID (and discovery range) holds one node that has discovered the graph
already, so a verb asks it over a local socket instead of joining the domain and waiting for
discovery (0.5-4 s a call, more at load) itself.

Where: a Unix socket in the per-user directory of the name claims (tools/claims.claim_dir(),
mode 0700), named by a key of the environment that decides what the DDS participant sees
(ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS, ROS_LOCALHOST_ONLY,
RMW_IMPLEMENTATION); beside it a lock file the daemon holds for its life (one daemon per key,
two starting at once: one stays) and its log.

What: one request per connection, one line of JSON each way ({"op": ..., ...} ->
{"ok": true, ...} or {"ok": false, "error": ..., "kind": ...}); data only, never code (no pickle).
The server is cli/daemon_server.py; `mo2mo daemon start|stop|status` the verb. As ros2cli's, a
graph verb that finds none running for its key starts one (autostart: detached, in a session of
its own, its output to its log) and answers that call itself; the next calls ask it. Never with
--no-daemon or $MO2MO_NO_DAEMON=1 (docs/cli.md).
"""
from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
from pathlib import Path
import socket
import subprocess
import sys
import time

#: environment variables that decide which graph a DDS participant of this host discovers
KEY_ENV = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
           'ROS_LOCALHOST_ONLY', 'RMW_IMPLEMENTATION')
#: $MO2MO_NO_DAEMON=1: as --no-daemon on every verb (each call discovers the graph itself)
NO_DAEMON_ENV = 'MO2MO_NO_DAEMON'
#: [B] the longest request or answer line taken (a node's whole info is ~10 kB)
MAX_LINE = 8 * 1024 * 1024
#: [s] over a wait the request names: what an answer may take on a busy machine
ANSWER_MARGIN_S = 10.0
#: the daemon node's name, _mo2mo_daemon_<pid> (hidden: a token starting with '_')
NAME_PREFIX = '_mo2mo_daemon'
#: [s] how long `mo2mo daemon start` waits for the daemon to answer
START_TIMEOUT_S = 30.0
#: [B] a log over this is started anew by the next spawn (it is appended to otherwise)
MAX_LOG = 1024 * 1024


class DaemonUnavailable(ConnectionError):
    """No daemon answered the connection (none runs, or a stale socket): nothing was sent."""


class DaemonLost(RuntimeError):
    """The daemon took the request but gave no answer (it died, or is stuck)."""


class DaemonRefused(RuntimeError):
    """The daemon answered with an error: its kind ('timeout', 'missing', 'bad', 'error')."""

    def __init__(self, message: str, kind: str = 'error'):
        super().__init__(message)
        self.kind = kind


def key(environ=os.environ) -> str:
    """'d77-localhost-1a2b3c4d': the domain, the discovery range and a hash of the rest."""
    from mo2mo_ros.tools.claims import domain_id
    values = '\0'.join(f'{name}={environ.get(name, "").strip()}' for name in KEY_ENV)
    digest = hashlib.sha256(values.encode()).hexdigest()[:8]
    scope = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().lower() or 'default'
    return f'd{domain_id(environ)}-{"".join(c for c in scope if c.isalnum())}-{digest}'


def directory() -> Path:
    from mo2mo_ros.tools.claims import claim_dir
    return claim_dir()


def socket_path(environ=os.environ) -> Path:
    return directory() / f'daemon-{key(environ)}.sock'


def lock_path(environ=os.environ) -> Path:
    return directory() / f'daemon-{key(environ)}.lock'


def log_path(environ=os.environ) -> Path:
    return directory() / f'daemon-{key(environ)}.log'


def disabled(args=None, environ=os.environ) -> bool:
    """--no-daemon, or $MO2MO_NO_DAEMON set to anything but '' / 0."""
    if args is not None and getattr(args, 'no_daemon', False):
        return True
    return environ.get(NO_DAEMON_ENV, '').strip() not in ('', '0')


def holder_pid(environ=os.environ) -> int | None:
    """The pid of the daemon holding the key's lock (F_GETLK: takes nothing), else None."""
    from mo2mo_ros.tools.claims import holder_of_lock_file
    return holder_of_lock_file(lock_path(environ))


def request(op: str, timeout: float, environ=os.environ, /, **fields) -> dict:
    """The daemon's answer to {op, **fields} within timeout [s] (the whole exchange; a field
    may be named timeout too: the op's own).
    DaemonUnavailable when none took the connection (nothing sent: the caller may go direct),
    DaemonLost when it took the request and did not answer, DaemonRefused for its error."""
    path = socket_path(environ)
    deadline = time.monotonic() + timeout
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.settimeout(max(0.01, min(timeout, 2.0)))
        try:
            sock.connect(str(path))
        except OSError as error:       # no file, ECONNREFUSED (stale: its process died), ...
            raise DaemonUnavailable(f'no daemon at {path} ({error.strerror or error})') from None
        line = json.dumps({'op': op, **fields}).encode() + b'\n'
        try:
            sock.sendall(line)
        except OSError as error:
            raise DaemonUnavailable(f'the daemon at {path} closed ({error})') from None
        answer = bytearray()
        while not answer.endswith(b'\n'):
            left = deadline - time.monotonic()
            if left <= 0:
                raise DaemonLost(f'the daemon ({path}) did not answer {op} within {timeout:.1f} s')
            sock.settimeout(left)
            try:
                chunk = sock.recv(65536)
            except socket.timeout:
                continue
            except OSError as error:
                raise DaemonLost(f'the daemon ({path}) dropped {op}: {error}') from None
            if not chunk:
                raise DaemonLost(f'the daemon ({path}) closed without answering {op}')
            answer += chunk
            if len(answer) > MAX_LINE:
                raise DaemonLost(f'the daemon answered {op} with over {MAX_LINE} bytes')
    finally:
        sock.close()
    try:
        reply = json.loads(answer)
    except ValueError:
        raise DaemonLost(f'the daemon answered {op} with no JSON') from None
    if not isinstance(reply, dict):
        raise DaemonLost(f'the daemon answered {op} with no JSON object')
    if not reply.get('ok'):
        raise DaemonRefused(str(reply.get('error', 'no reason given')),
                            str(reply.get('kind', 'error')))
    return reply


def ping(timeout: float = 1.0, environ=os.environ) -> dict | None:
    """The daemon's self-description (pid, key, since, requests), or None when none answers."""
    try:
        return request('ping', timeout, environ)
    except (DaemonUnavailable, DaemonLost, DaemonRefused):
        return None


def spawn(environ=os.environ) -> subprocess.Popen | None:
    """Start the daemon in the background, detached (its own session and process group, so a
    Ctrl-C or a hang-up of the caller's terminal does not reach it; no fd of the caller's but
    its log: a caller capturing its output is not held open), unless one holds the key's lock
    already (running, or starting). Returns the process. Two spawned at once: the lock keeps
    one (the other says so in the log and exits)."""
    if holder_pid(environ) is not None:
        return None
    directory().mkdir(mode=0o700, exist_ok=True)
    log = log_path(environ)
    try:
        fresh = log.stat().st_size > MAX_LOG
    except OSError:
        fresh = False
    with open(log, 'wb' if fresh else 'ab') as out:
        return subprocess.Popen([sys.executable, '-m', 'mo2mo_ros.cli.daemon_server'],
                                stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True, close_fds=True, env=dict(environ),
                                cwd=directory())


def autostart(args=None, environ=os.environ) -> subprocess.Popen | None:
    """A graph verb's habit (ros2cli's): where no daemon answered, start one for the next calls
    unless --no-daemon / $MO2MO_NO_DAEMON says not to or one holds the key's lock (starting, or
    stuck: it is not doubled). Returns at once (a fork and exec: the caller goes on directly,
    never waiting on the daemon's start); the process, or None where none was started. A spawn
    that fails (the claims directory not writable) is no error of the verb: None."""
    if disabled(args, environ):
        return None
    try:
        return spawn(environ)
    except OSError:
        return None


def start(timeout: float = START_TIMEOUT_S, environ=os.environ) -> dict:
    """A daemon that answers: the one running, else one started now; its ping.
    TimeoutError naming its log when none answers within timeout."""
    answer = ping(environ=environ)
    if answer is not None:
        return answer
    process = spawn(environ)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        answer = ping(environ=environ)
        if answer is not None:
            return answer
        if process is not None and process.poll() is not None:
            if holder_pid(environ) is None:      # it failed (not: lost the race to another)
                raise RuntimeError(f'the daemon exited ({process.returncode}) without serving: '
                                   f'its log {log_path(environ)} says why')
            process = None                       # another one starts: wait for its answer
        time.sleep(0.1)
    raise TimeoutError(f'the daemon did not answer within {timeout:.0f} s: its log is '
                       f'{log_path(environ)}')


def stop(timeout: float = 15.0, environ=os.environ) -> int | None:
    """Ask the daemon to exit and wait until its lock is released; its pid, None if none ran.
    A daemon that does not answer is sent SIGTERM (it exits cleanly on it)."""
    import signal
    pid = holder_pid(environ)
    answer = ping(environ=environ)
    if answer is not None:
        pid = answer.get('pid', pid)
        try:
            request('shutdown', 5.0, environ)
        except (DaemonUnavailable, DaemonLost, DaemonRefused):
            pass
    elif pid is not None:
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    if pid is None:
        remove_stale(environ)
        return None
    deadline = time.monotonic() + timeout
    while holder_pid(environ) is not None or alive(pid):     # its lock released, then its exit
        if time.monotonic() > deadline:
            raise TimeoutError(f'daemon pid {pid} still runs {timeout:.0f} s after it was asked '
                               f'to stop: kill {pid}')
        time.sleep(0.05)
    remove_stale(environ)
    return pid


def alive(pid: int) -> bool:
    """Whether process pid runs: a zombie (exited, not yet reaped: an orphaned daemon's parent
    may be a PID 1 that never reaps) does not; a child of this process is reaped here."""
    try:
        if os.waitpid(pid, os.WNOHANG) != (0, 0):
            return False                 # start()'s child, exited: reaped now
    except ChildProcessError:
        pass
    try:
        with open(f'/proc/{pid}/stat') as stat:
            return stat.read().rsplit(')', 1)[1].split()[0] not in ('Z', 'X')
    except FileNotFoundError:
        return False
    except OSError:                      # no /proc: the signal test
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        return True


def remove_stale(environ=os.environ) -> bool:
    """Remove the socket of a daemon that is gone (no process holds the lock); whether one was."""
    path = socket_path(environ)
    if holder_pid(environ) is None and path.exists():
        try:
            path.unlink()
            return True
        except OSError:
            return False
    return False


def take_lock(environ=os.environ) -> int | None:
    """The daemon's lock (an fd to hold for its life), or None when another process holds it."""
    directory().mkdir(mode=0o700, exist_ok=True)
    fd = os.open(lock_path(environ), os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as error:
        os.close(fd)
        if error.errno in (errno.EACCES, errno.EAGAIN):
            return None
        raise
    os.ftruncate(fd, 0)
    os.write(fd, f'{os.getpid()}\n'.encode())
    return fd
