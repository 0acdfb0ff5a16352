"""The graph daemon of `mo2mo` (issue 30; cli/daemon.py, cli/daemon_server.py): a real daemon
process on the tests' private domain and a real graph started by `mo2mo up`. A verb through the
daemon answers as --no-daemon does (and the daemon counts the requests: the test sees it was
asked); a killed daemon leaves a stale socket that no verb waits on; `mo2mo daemon stop` stops
it; a daemon of another domain is not asked; a request line is data: one not JSON, an unknown
op or a type that is no installed interface is refused and the daemon goes on.

Every daemon a test starts is stopped by it (the fixture's finally, and the module's), so none
outlives the test; one left by a crashed run exits by itself a minute after its domain's last
node left."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from mo2mo_ros.cli import daemon
from mo2mo_ros.testing.cli_graph import mo2mo, up_graph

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
    """No daemon of environ's key runs after this (stopped; SIGKILL where it does not stop)."""
    try:
        daemon.stop(timeout=20.0, environ=environ)
    except TimeoutError:
        pid = daemon.holder_pid(environ)
        if pid is not None:
            os.kill(pid, signal.SIGKILL)
            gone(pid)
    daemon.remove_stale(environ)
    assert daemon.holder_pid(environ) is None


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    stop_any()                      # none of an earlier, crashed run on this domain
    try:
        with up_graph(tmp_path_factory.mktemp('daemon_graph')) as (_, status):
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


def until(args, wanted, tries: int = 4, extra=()):
    """`mo2mo ARGS` until its stdout lines hold every wanted line (discovery on a busy machine
    may list part of the graph; the last try's result is returned either way)."""
    for _ in range(tries):
        result = mo2mo(*args, *extra)
        if result.returncode == 0 and set(wanted) <= set(result.stdout.splitlines()):
            break
    return result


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
    status = mo2mo('daemon', 'status')
    assert status.returncode == 0, status.stderr
    assert 'no daemon running on ROS_DOMAIN_ID=' in status.stdout, status.stdout
    assert 'its stale socket removed' in status.stdout, status.stdout
    assert not daemon.socket_path().exists()

    # killed again: the next start takes the stale socket's place
    again = mo2mo('daemon', 'start', timeout=120)
    assert again.returncode == 0 and 'started' in again.stdout, again.stderr
    second = daemon.ping(5.0)
    os.kill(second['pid'], signal.SIGKILL)
    assert gone(second['pid']) and daemon.socket_path().exists()
    third = mo2mo('daemon', 'start', timeout=120)
    assert third.returncode == 0 and 'started' in third.stdout, third.stderr
    assert daemon.ping(5.0)['pid'] not in (pid, second['pid'])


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
    # the verbs go on without it
    mode = mo2mo('mode')
    assert mode.returncode == 0 and mode.stdout == 'bilateral\n', mode.stderr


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
