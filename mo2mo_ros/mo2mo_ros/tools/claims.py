"""One graph per ROS domain and namespace: a node's fully qualified name (and /clock, which one
follower per domain publishes) is claimed on this host by a lock file, held for the process's life.

A second process that starts a node of a name already claimed on its ROS_DOMAIN_ID is refused at
once and told the pid that holds it: exact on one host (the kernel releases a lock when its
process ends, SIGKILL included: nothing lingers), with no discovery to wait for. Nodes on other
hosts are left to the graph look of nodes/common.py (rclpy's discovery, bounded in time).

ROS-free: names and POSIX record locks (fcntl F_SETLK / F_GETLK, Linux's struct flock)."""
from __future__ import annotations

import fcntl
import math
import os
from pathlib import Path
import struct
import tempfile

#: Linux x86_64 / aarch64 struct flock: l_type, l_whence (short), l_start, l_len (off_t), l_pid
_FLOCK = 'hhqqi4x'


def domain_id(environ=os.environ) -> str:
    return environ.get('ROS_DOMAIN_ID', '').strip() or '0'


def claims_apply(environ=os.environ) -> bool:
    """False where discovery is off (ROS_AUTOMATIC_DISCOVERY_RANGE=OFF): no process on this
    host sees another's nodes, so a same name collides with nothing."""
    return environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().upper() != 'OFF'


def claim_dir() -> Path:
    return Path(tempfile.gettempdir()) / f'mo2mo-graph-{os.getuid()}'


def claim_path(domain: str, name: str) -> Path:
    """The lock file of one name on one domain: /pair2/leader/sim_robot -> d5%pair2%leader%sim_robot."""
    return claim_dir() / f'd{domain}{name.replace("/", "%")}.lock'


def _lock_struct(kind: int) -> bytes:
    return struct.pack(_FLOCK, kind, os.SEEK_SET, 0, 0, 0)


def holder(domain: str, name: str) -> int | None:
    """The pid of the process that holds name's claim on domain (another process), else None.
    Only looks (F_GETLK): takes nothing, so it cannot make a starting node fail."""
    return holder_of_lock_file(claim_path(domain, name))


def holder_of_lock_file(path: Path) -> int | None:
    """The pid of another process holding a write lock on the file at path, else None."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        answer = fcntl.fcntl(fd, fcntl.F_GETLK, _lock_struct(fcntl.F_WRLCK))
    except OSError:
        return None
    finally:
        os.close(fd)
    kind, _, _, _, pid = struct.unpack(_FLOCK, answer)
    return None if kind == fcntl.F_UNLCK else pid


def holders(domain: str, names) -> dict[str, int]:
    """{name: pid} of the names another process holds on domain."""
    found = {name: holder(domain, name) for name in names}
    return {name: pid for name, pid in found.items() if pid is not None}


def holders_under(domain: str, namespace: str) -> dict[str, int]:
    """{name: pid} of the names in namespace (and below it) another process holds on domain."""
    prefix = claim_path(domain, namespace.rstrip('/') + '/').name[:-len('.lock')]
    try:
        paths = list(claim_dir().glob(f'{prefix}*.lock'))
    except OSError:
        return {}
    start = len(f'd{domain}')
    return holders(domain, [p.name[start:-len('.lock')].replace('%', '/') for p in paths])


class Claims:
    """The names this process holds on its domain (released when it ends, however it ends)."""

    def __init__(self):
        self._fds: dict[str, int] = {}

    def take(self, domain: str, names) -> dict[str, int]:
        """Claim every name on domain, or none: {name: pid of its holder} of those another
        process holds (then this process keeps none of the names just asked for)."""
        try:
            claim_dir().mkdir(mode=0o700, exist_ok=True)
        except OSError:
            return {}                  # no place for claims: the graph look alone decides
        taken, taken_now = {}, []
        for name in names:
            if name in self._fds:
                continue
            try:
                fd = os.open(claim_path(domain, name), os.O_RDWR | os.O_CREAT, 0o600)
            except OSError:
                continue
            try:
                fcntl.fcntl(fd, fcntl.F_SETLK, _lock_struct(fcntl.F_WRLCK))
            except OSError:
                os.close(fd)
                pid = holder(domain, name)
                taken[name] = pid if pid is not None else -1
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f'{os.getpid()}\n'.encode())
            self._fds[name] = fd
            taken_now.append(name)
        if taken:
            for name in taken_now:
                os.close(self._fds.pop(name))
        return taken

    def release(self) -> None:
        for fd in self._fds.values():
            os.close(fd)
        self._fds.clear()


def describe_pid(pid: int | None) -> str:
    """'pid 123: python mo2mo up' from /proc (what ps shows), or 'pid 123'."""
    if pid is None or pid < 0:
        return 'a process of this host'
    try:
        argv = Path(f'/proc/{pid}/cmdline').read_bytes().decode(errors='replace').split('\0')
    except OSError:
        return f'pid {pid}'
    words = [os.path.basename(a) for a in argv[:3] if a and not a.startswith('-')]
    return f'pid {pid}: {" ".join(words)}' if words else f'pid {pid}'


#: How long a starting graph looks for a node of its names on the DDS graph, from its process's
#: joining the domain [s] (another host's node, or one that claims nothing: one of this host is
#: refused at once by its claim). On one host, discovery took 0.2-0.7 s or, about half the time,
#: 1.8-2.7 s (the peer's next participant announcement, every 3 s), at load 0.3 and 7.5 alike.
#: A node's look overlaps its construction (0.3-0.6 s), so a start pays ~3 s: where discovery
#: stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the tests') the claims alone
#: decide and nothing is waited for. $MO2MO_GRAPH_LOOK_S sets it either way (0: claims only).
GRAPH_LOOK_S = 3.5
GRAPH_LOOK_ENV = 'MO2MO_GRAPH_LOOK_S'
#: How long a node of the same name must stay on the graph to refuse the start [s]: one leaving
#: (an earlier process's, a moment after it ended) drops out first
GRAPH_CONFIRM_S = 1.0


def graph_look_s(environ=os.environ) -> float:
    value = environ.get(GRAPH_LOOK_ENV, '').strip()
    if not value:
        local = (environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().upper() == 'LOCALHOST'
                 or environ.get('ROS_LOCALHOST_ONLY', '').strip() == '1')
        return 0.0 if local else GRAPH_LOOK_S
    try:
        seconds = float(value)
    except ValueError:
        seconds = math.nan
    if not 0 <= seconds <= 600:
        raise ValueError(f'${GRAPH_LOOK_ENV}={value!r}: give the seconds to look on the graph '
                         f'for a node of the same name, 0 to 600 (default {GRAPH_LOOK_S})')
    return seconds


#: the topic one follower per domain publishes (sim_robot publish_clock), claimed as a name
CLOCK = '/clock'


def refusal(name: str, domain: str, where: str) -> str:
    """One line: what is there, on which domain, and how to start elsewhere."""
    if name == CLOCK:
        return (f'{CLOCK} is already published on ROS_DOMAIN_ID={domain} ({where}): one graph per '
                'domain; start this one on another domain (ROS_DOMAIN_ID=<n>), or a second pair '
                'without a clock (robot_loop --no-clock, sim_robot -p publish_clock:=false)')
    namespace = name.rsplit('/', 1)[0] or '/'
    return (f'node {name} already runs on ROS_DOMAIN_ID={domain} in namespace {namespace} '
            f'({where}): one graph per domain and namespace; stop it, or start this one on '
            'another domain (ROS_DOMAIN_ID=<n>) or namespace (mo2mo up --ns /<name>, '
            'ros2 run ... --ros-args -r __ns:=/<name>)')


def confirmed(seen, until: float, confirm_s: float, poll_s: float = 0.05, clock=None,
              sleep=None) -> set[str]:
    """The names seen() keeps reporting for confirm_s on end, looked at until the monotonic
    time until (and while a name seen late awaits its confirm_s): a node that is leaving the
    graph (an earlier process's, a moment after its end) drops out, one that runs stays.
    Returns as soon as every name seen is confirmed; an empty set after until when none is."""
    import time
    clock, sleep = clock or time.monotonic, sleep or time.sleep
    since: dict[str, float] = {}
    while True:
        now = clock()
        names = set(seen())
        since = {name: since.get(name, now) for name in names}
        sure = {name for name, first in since.items() if now - first >= confirm_s}
        if since and sure == set(since):
            return sure
        if now >= until and not since:
            return set()
        if since and now >= until + confirm_s:
            return sure
        sleep(poll_s)
