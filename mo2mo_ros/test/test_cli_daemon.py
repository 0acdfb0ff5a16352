"""The graph daemon of `mo2mo` (issue 30; cli/daemon.py, cli/daemon_server.py): a real daemon
process on the tests' private domain and a real graph started by `mo2mo up`. A verb through the
daemon answers as --no-daemon does (and the daemon counts the requests: the test sees it was
asked); a graph verb that finds none starts one, detached, and the next call goes through it;
two verbs at once leave one daemon; --no-daemon and $MO2MO_NO_DAEMON start none; a started
daemon exits once its graph is gone; a killed daemon leaves a stale socket that no verb waits
on; `mo2mo daemon stop` stops it; a daemon of another domain is not asked; a request line is
data: one not JSON, an unknown op or a type that is no installed interface is refused and the
daemon goes on.

The suite runs with $MO2MO_NO_DAEMON=1 (test/daemon_guard.py); this module opts out of it
(daemon_allowed). Every daemon a test starts is stopped by it (the fixture's finally, and the
module's), so none outlives the test; the guard stops any of the run's left at its end."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from daemon_guard import daemon_processes
from mo2mo_ros.cli import daemon
from mo2mo_ros.cli.daemon_server import ALONE_ENV
from mo2mo_ros.testing.cli_graph import MO2MO, mo2mo, up_graph

# the verbs of this module may ask and start a daemon (the suite's $MO2MO_NO_DAEMON=1 lifted)
pytestmark = pytest.mark.usefixtures('daemon_allowed')

#: the graph's nodes, as `mo2mo node list` names them
NODES = ['/bilateral_controller', '/operator', '/recorder', '/translator', '/leader/sim_robot',
         '/follower/sim_robot']


def requests() -> int:
    """How many requests the running daemon has answered (AssertionError when none runs)."""
    answer = daemon.ping(5.0)
    assert answer is not None, f'no daemon answers at {daemon.socket_path()}'
    return answer['requests']


def gone(pid: int, within: float = 30.0) -> bool:
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        if not daemon.alive(pid):
            return True
        time.sleep(0.05)
    return False


def stop_any(environ=os.environ) -> None:
    """No daemon of environ's key runs after this (stopped; SIGKILL where it does not stop),
    nor one still starting (a verb's spawn that has not taken the lock yet: waited for, then
    stopped too)."""
    deadline = time.monotonic() + 60.0
    while True:
        try:
            daemon.stop(timeout=20.0, environ=environ)
        except TimeoutError:
            pid = daemon.holder_pid(environ)
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                gone(pid)
        left = daemon_processes(environ)
        if not left:
            break
        if time.monotonic() > deadline:
            for pid in left:
                os.kill(pid, signal.SIGKILL)
            break
        time.sleep(0.2)
    daemon.remove_stale(environ)
    assert daemon.holder_pid(environ) is None


def answering(environ=os.environ, within: float = 60.0) -> dict:
    """The ping of the daemon of environ's key once it answers (AssertionError naming its log
    when none does within)."""
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        answer = daemon.ping(2.0, environ)
        if answer is not None:
            return answer
        time.sleep(0.1)
    raise AssertionError(f'no daemon answers at {daemon.socket_path(environ)} after {within} s: '
                         f'{daemon.log_path(environ)} says why')


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    stop_any()                      # none of an earlier, crashed run on this domain
    try:                            # its readiness asked directly: it starts no daemon
        with up_graph(tmp_path_factory.mktemp('daemon_graph'),
                      env={**os.environ, daemon.NO_DAEMON_ENV: '1'}) as (_, status):
            yield status
    finally:
        stop_any()


@pytest.fixture
def running(graph):
    """`mo2mo daemon start`'s daemon: its ping; stopped after the test."""
    started = mo2mo('daemon', 'start', timeout=120)
    assert started.returncode == 0 and 'started' in started.stdout, started.stderr
    try:
        answer = daemon.ping(5.0)
        assert answer is not None and answer['key'] == daemon.key(), answer
        yield answer
    finally:
        stop_any()


def until(args, wanted, tries: int = 4, extra=(), env=None):
    """`mo2mo ARGS` until its stdout lines hold every wanted line (discovery on a busy machine
    may list part of the graph; the last try's result is returned either way)."""
    for _ in range(tries):
        result = mo2mo(*args, *extra, env=env)
        if result.returncode == 0 and set(wanted) <= set(result.stdout.splitlines()):
            break
    return result


def test_a_graph_verb_with_no_daemon_starts_one_and_the_next_call_goes_through_it(graph):
    stop_any()
    try:
        first = until(['node', 'list'], NODES)           # answered by this call itself
        assert first.returncode == 0 and set(NODES) <= set(first.stdout.splitlines()), \
            first.stdout + first.stderr
        assert daemon.NAME_PREFIX not in first.stdout, first.stdout   # the new one: hidden
        started = answering()
        pid = started['pid']
        assert started['key'] == daemon.key()
        assert os.getsid(pid) == pid and os.getpgid(pid) == pid    # detached: its own session
        log = daemon.log_path().read_text()
        assert f'pid {pid}] serving {daemon.key()}' in log, log[-2000:]
        assert daemon.log_path().parent == daemon.socket_path().parent

        asked = requests()
        second = until(['node', 'list'], NODES)
        assert set(NODES) <= set(second.stdout.splitlines()), second.stdout + second.stderr
        assert requests() >= asked + 3       # (requests' own ping) the verb's ping and nodes
        assert daemon.ping(5.0)['pid'] == pid and settled_processes() == [pid]   # no second
    finally:
        stop_any()


def test_two_verbs_at_once_leave_one_daemon(graph):
    stop_any()
    try:
        verbs = [subprocess.Popen([str(MO2MO), 'node', 'list'], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for _ in range(2)]
        for verb in verbs:
            _, err = verb.communicate(timeout=120)
            assert verb.returncode == 0, err
        pid = answering()['pid']
        assert settled_processes() == [pid], daemon.log_path().read_text()[-2000:]

        # the lock under a closer race: three daemons started at once, one serves
        stop_any()
        racers = [subprocess.Popen([sys.executable, '-m', 'mo2mo_ros.cli.daemon_server'],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                   start_new_session=True) for _ in range(3)]
        pid = answering()['pid']
        assert pid in [racer.pid for racer in racers]
        for racer in racers:
            if racer.pid != pid:
                out, _ = racer.communicate(timeout=60)
                assert racer.returncode == 0 and 'runs already' in out, out
        assert settled_processes() == [pid]
    finally:
        stop_any()


def settled_processes(environ=os.environ, within: float = 30.0) -> list[int]:
    """The daemon processes of environ's key once only the lock's holder is left (one that
    lost the lock exits at once), or as they are after within."""
    deadline = time.monotonic() + within
    while True:
        left = daemon_processes(environ)
        if left == [daemon.holder_pid(environ)] or time.monotonic() > deadline:
            return left
        time.sleep(0.1)


def test_no_daemon_and_its_variable_start_none(graph):
    stop_any()
    for extra, env in (([], {**os.environ, daemon.NO_DAEMON_ENV: '1'}), (['--no-daemon'], None)):
        result = until(['node', 'list'], NODES, extra=extra, env=env)
        assert result.returncode == 0 and set(NODES) <= set(result.stdout.splitlines()), \
            (extra, result.stdout + result.stderr)
        assert daemon_processes(os.environ) == [], extra    # none spawned (nor starting)
        time.sleep(2.0)
        assert daemon_processes(os.environ) == [] and daemon.holder_pid() is None, extra
        assert not daemon.socket_path().exists(), extra


def test_a_started_daemon_exits_once_its_graph_is_gone():
    """On a domain of its own: one node, a verb that starts the daemon (its alone time cut to
    ALONE s by $MO2MO_DAEMON_ALONE_S), the daemon staying while the node is up, and exiting
    once it has left (no request meanwhile: nothing pings it while it is waited on)."""
    alone = 3
    other = {**os.environ, 'ROS_DOMAIN_ID': str((int(os.environ['ROS_DOMAIN_ID']) + 30) % 101 + 1),
             ALONE_ENV: str(alone)}
    stop_any(other)
    probe = subprocess.Popen([sys.executable, '-c', PROBE], stdout=subprocess.PIPE, text=True,
                             env=other)
    try:
        assert probe.stdout.readline().strip() == 'up'
        first = until(['node', 'list'], ['/daemon_probe'], env=other)
        assert '/daemon_probe' in first.stdout.splitlines(), first.stdout + first.stderr
        started = answering(other)
        second = mo2mo('node', 'list', env=other)
        assert second.stdout.splitlines() == ['/daemon_probe'], second.stdout + second.stderr
        assert daemon.ping(5.0, other)['requests'] >= started['requests'] + 3   # through it
        pid = started['pid']
        time.sleep(alone + 3.0)                  # past its alone time: the node holds it
        assert daemon.holder_pid(other) == pid and daemon.alive(pid)
    finally:
        probe.send_signal(signal.SIGINT)
        probe.wait(timeout=30)
    try:
        assert gone(pid, within=alone + 60.0), f'the daemon {pid} outlived its graph'
        log = daemon.log_path(other).read_text()
        assert f'pid {pid}] exiting: no node on the domain but this one for {alone} s' in log, \
            log[-2000:]
        assert not daemon.socket_path(other).exists() and daemon.holder_pid(other) is None
    finally:
        stop_any(other)


def test_a_verb_through_the_daemon_answers_as_without_it(running):
    before = requests()
    nodes = until(['node', 'list'], NODES)
    assert set(NODES) <= set(nodes.stdout.splitlines()), nodes.stdout + nodes.stderr
    assert daemon.NAME_PREFIX not in nodes.stdout, nodes.stdout       # its own node: hidden
    assert requests() > before                         # it was asked, not passed by
    direct = until(['node', 'list'], nodes.stdout.splitlines(), extra=['--no-daemon'])
    assert direct.stdout == nodes.stdout, (direct.stdout, nodes.stdout)

    verbs = {'topics': ['topics', '-t'], 'info': ['node', 'info', '/operator'],
             'params': ['params', 'get', '/bilateral_controller', 'kp'],
             'list': ['params', 'list', '/recorder'], 'mode': ['mode'], 'status': ['status']}

    def answer(name, extra):
        result = mo2mo(*verbs[name], *extra)
        assert result.returncode == 0, (name, extra, result.stderr)
        if name == 'status':           # ready and mode; the nodes (not the rate: it varies)
            lines = result.stdout.splitlines()
            return [lines[0], lines[-1]]
        return result.stdout

    listed = {'daemon': {}, 'direct': {}}
    asked = requests()
    for name in verbs:
        listed['daemon'][name] = answer(name, [])
    # through the daemon: six verbs, each a ping and at least one request
    assert requests() - asked > 12, requests() - asked
    asked = requests()
    for name in verbs:
        for _ in range(4):   # a process discovering the graph itself may see part of it at first
            listed['direct'][name] = answer(name, ['--no-daemon'])
            if listed['direct'][name] == listed['daemon'][name]:
                break
    assert requests() == asked + 1                      # direct: no request (this ping alone)
    assert listed['daemon'] == listed['direct']
    assert listed['daemon']['params'].strip() and listed['daemon']['mode'] == 'bilateral\n'
    assert set(NODES) <= set(listed['daemon']['status'][1].split()), listed['daemon']['status']
    assert daemon.NAME_PREFIX not in listed['daemon']['status'][1], listed['daemon']['status']

    # $MO2MO_NO_DAEMON=1: as --no-daemon on every verb
    asked = requests()
    off = mo2mo('mode', env={**os.environ, daemon.NO_DAEMON_ENV: '1'})
    assert off.returncode == 0 and off.stdout == 'bilateral\n', off.stderr
    assert requests() == asked + 1                      # this ping alone


def test_a_change_through_the_daemon_is_made_and_a_node_gone_is_not_listed(running, tmp_path):
    asked = requests()
    idle = mo2mo('mode', 'idle')
    assert idle.returncode == 0, idle.stderr
    assert mo2mo('mode', '--no-daemon').stdout == 'idle\n'       # seen by the graph itself
    back = mo2mo('mode', 'bilateral')
    assert back.returncode == 0, back.stderr
    assert mo2mo('mode', '--no-daemon').stdout == 'bilateral\n'
    assert requests() - asked >= 4

    # a node that joins is listed, and once it has left (its process stopped), it is not
    probe = subprocess.Popen([sys.executable, '-c', PROBE], stdout=subprocess.PIPE, text=True)
    try:
        assert probe.stdout.readline().strip() == 'up'
        joined = until(['node', 'list'], ['/daemon_probe'], tries=10)
        assert '/daemon_probe' in joined.stdout.splitlines(), joined.stdout
    finally:
        probe.send_signal(signal.SIGINT)
        probe.wait(timeout=30)
    for _ in range(20):
        left = mo2mo('node', 'list')
        if '/daemon_probe' not in left.stdout.splitlines():
            break
        time.sleep(0.5)
    assert left.returncode == 0 and '/daemon_probe' not in left.stdout.splitlines(), left.stdout
    assert set(NODES) <= set(left.stdout.splitlines()), left.stdout


#: a node of its own process, up until SIGINT
PROBE = '''
import rclpy
from rclpy.executors import ExternalShutdownException
rclpy.init()
node = rclpy.create_node('daemon_probe')
print('up', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
node.destroy_node()
rclpy.try_shutdown()
'''


#: a controller's latched status alone, of a pair in /daemon_probe_pair, up until SIGINT
STATUS_PROBE = '''
import rclpy
from rclpy.executors import ExternalShutdownException
from mo2mo_msgs.msg import LoopStatus
from mo2mo_ros.nodes.common import LATCHED_QOS
rclpy.init()
node = rclpy.create_node('bilateral_controller', namespace='/daemon_probe_pair')
publisher = node.create_publisher(LoopStatus, '~/status', LATCHED_QOS)
publisher.publish(LoopStatus(ready=True, mode='idle', message='the probe'))
print('up', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
node.destroy_node()
rclpy.try_shutdown()
'''


def test_a_status_whose_controller_left_is_not_answered_from_what_the_daemon_held(running):
    probe = subprocess.Popen([sys.executable, '-c', STATUS_PROBE], stdout=subprocess.PIPE,
                             text=True)
    try:
        assert probe.stdout.readline().strip() == 'up'
        seen = mo2mo('mode', '--ns', '/daemon_probe_pair')
        assert seen.returncode == 0 and seen.stdout == 'idle\n', seen.stdout + seen.stderr
    finally:
        probe.send_signal(signal.SIGINT)
        probe.wait(timeout=30)
    asked = requests()
    for _ in range(20):          # its leaving reaches the daemon's graph within moments
        after = mo2mo('mode', '--ns', '/daemon_probe_pair', '--timeout', '2')
        if after.returncode != 0:
            break
        time.sleep(0.5)
    assert requests() > asked + 1                          # the daemon was asked
    assert after.returncode == 1, after.stdout
    assert 'no /daemon_probe_pair/bilateral_controller/status after 2 s' in after.stderr, \
        after.stderr


def test_a_killed_daemon_leaves_a_stale_socket_the_verbs_go_direct_and_a_start_replaces(running):
    pid = running['pid']
    os.kill(pid, signal.SIGKILL)
    assert gone(pid)
    assert daemon.socket_path().exists()                # stale: no process serves it
    start = time.monotonic()
    nodes = until(['node', 'list'], NODES)
    assert set(NODES) <= set(nodes.stdout.splitlines()), nodes.stdout + nodes.stderr
    mode = mo2mo('mode', 'bilateral')                    # a change: made directly
    assert mode.returncode == 0, mode.stderr
    assert time.monotonic() - start < 120, 'a verb waited on the dead daemon'
    # and the first of them started a daemon in the dead one's place (its socket replaced)
    second = answering()
    assert second['pid'] != pid

    # killed again: `mo2mo daemon status` (which starts none) removes the stale socket
    os.kill(second['pid'], signal.SIGKILL)
    assert gone(second['pid']) and daemon.socket_path().exists()
    status = mo2mo('daemon', 'status')
    assert status.returncode == 0, status.stderr
    assert 'no daemon running on ROS_DOMAIN_ID=' in status.stdout, status.stdout
    assert 'its stale socket removed' in status.stdout, status.stdout
    assert not daemon.socket_path().exists()

    # killed again: the next start takes the stale socket's place
    again = mo2mo('daemon', 'start', timeout=120)
    assert again.returncode == 0 and 'started' in again.stdout, again.stderr
    third = daemon.ping(5.0)
    os.kill(third['pid'], signal.SIGKILL)
    assert gone(third['pid']) and daemon.socket_path().exists()
    fourth = mo2mo('daemon', 'start', timeout=120)
    assert fourth.returncode == 0 and 'started' in fourth.stdout, fourth.stderr
    assert daemon.ping(5.0)['pid'] not in (pid, second['pid'], third['pid'])


def test_daemon_stop_stops_it_and_status_says_so(running):
    status = mo2mo('daemon', 'status')
    assert status.returncode == 0 and f'pid {running["pid"]}' in status.stdout, status.stdout
    assert 'already running' in mo2mo('daemon', 'start').stdout
    stopped = mo2mo('daemon', 'stop')
    assert stopped.returncode == 0, stopped.stderr
    assert f'the daemon (pid {running["pid"]}) stopped' in stopped.stdout, stopped.stdout
    assert gone(running['pid'])
    assert daemon.holder_pid() is None and not daemon.socket_path().exists()
    none = mo2mo('daemon', 'stop')
    assert none.returncode == 0 and 'no daemon running' in none.stdout, none.stdout
    # the verbs go on without it (and the first starts one again: stopped by the fixture)
    mode = mo2mo('mode')
    assert mode.returncode == 0 and mode.stdout == 'bilateral\n', mode.stderr
    assert answering()['pid'] != running['pid']


def test_a_daemon_of_another_domain_is_not_asked(running):
    other = {**os.environ, 'ROS_DOMAIN_ID': str((int(os.environ['ROS_DOMAIN_ID']) + 50) % 101 + 1)}
    assert daemon.socket_path(other) != daemon.socket_path()
    try:
        started = mo2mo('daemon', 'start', env=other, timeout=120)
        assert started.returncode == 0 and 'started' in started.stdout, started.stderr
        theirs = daemon.ping(5.0, environ=other)
        assert theirs['pid'] != running['pid'] and theirs['key'] == daemon.key(other)
        asked = theirs['requests']
        nodes = until(['node', 'list'], NODES)
        assert set(NODES) <= set(nodes.stdout.splitlines()), nodes.stdout + nodes.stderr
        assert daemon.ping(5.0, environ=other)['requests'] == asked + 1   # the ping above only
        # on the other domain, where no graph is, its daemon answers that none is seen
        empty = mo2mo('node', 'list', '--timeout', '3', env=other)
        assert empty.returncode == 1 and 'no node in the graph after 3 s' in empty.stderr, \
            empty.stderr
    finally:
        stop_any(other)


def ask_raw(line: bytes) -> dict:
    """The daemon's answer to one raw line on its socket."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(30)
        sock.connect(str(daemon.socket_path()))
        sock.sendall(line)
        answer = b''
        while not answer.endswith(b'\n'):
            chunk = sock.recv(65536)
            assert chunk, f'the daemon closed without answering {line[:60]!r}'
            answer += chunk
    return json.loads(answer)


def test_a_bad_request_line_is_refused_and_the_daemon_goes_on(running):
    import pickle
    refused = {
        b'not json\n': 'one line of JSON',
        pickle.dumps({'op': 'ping'}) + b'\n': 'one line of JSON',
        b'["ping"]\n': 'a JSON object with an "op"',
        b'{"op": "__init__"}\n': "unknown op '__init__'",
        b'{"op": "look"}\n': "unknown op 'look'",
        b'{"op": "nodes", "settle": "1"}\n': 'settle: give seconds',
        b'{"op": "nodes", "timeout": -1}\n': 'timeout: give seconds',
        b'{"op": "node_info", "name": 3}\n': 'name: give a non-empty string',
        # an import by name would run a module: only an installed interface's service type
        b'{"op": "call", "service": "/x", "type": "antigravity/srv/X"}\n':
            'antigravity is no installed interface package',
        b'{"op": "call", "service": "/x", "type": "os.path/srv/X"}\n': 'give package/srv/Name',
        b'{"op": "call", "service": "/x", "type": "std_srvs/srv/NoSuch"}\n':
            'std_srvs has no service NoSuch',
        b'{"op": "call", "service": "/x", "type": "std_srvs/msg/Trigger"}\n':
            'give package/srv/Name',
        b'{"op": "call", "service": "/bilateral_controller/estop", "type": '
        b'"std_srvs/srv/Trigger", "request": {"sneaky": 1}, "wait": 1}\n':
            "has no field 'sneaky'",
    }
    for line, reason in refused.items():
        answer = ask_raw(line)
        assert answer['ok'] is False and reason in answer['error'], (line, answer)
        assert answer.get('kind') == 'bad', (line, answer)
    # a connection that sends no line is dropped in time; the daemon answers on
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as idle:
        idle.connect(str(daemon.socket_path()))
        assert ask_raw(b'{"op": "ping"}\n')['pid'] == running['pid']
    mode = mo2mo('mode')
    assert mode.returncode == 0 and mode.stdout == 'bilateral\n', mode.stderr
