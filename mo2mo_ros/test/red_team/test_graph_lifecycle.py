"""`mo2mo up` owns the graph it starts, and a domain holds one graph (issue 29, items 4 and 5).

4. Closing the terminal stops the graph: SIGKILL of `mo2mo up` (which it cannot catch), SIGTERM,
   or the hang-up of its terminal (SIGHUP), ends every node process it started within
   ORPHAN_BOUND_S, the recorder (a main() of its own) included. Was: they kept running, the loop
   at 0.21x.
5. One graph per ROS domain and namespace: a second `mo2mo up` on a domain that has one exits 1
   naming the node there (its pid, the domain, how to choose another); so does a second
   controller or robot loop started as `ros2 run` starts it, and a node of the same name seen
   only on the graph (another host's). The first graph keeps running, ready.

Real processes and signals: the installed `mo2mo`, each graph on a private ROS_DOMAIN_ID of its
own (not the test run's: nothing else of the suite sees it).
"""
import os
from pathlib import Path
import pty
import random
import re
import select
import signal
import subprocess
import sys
import time

import pytest

from mo2mo_ros.testing import wait_until
from mo2mo_ros.tools.claims import GRAPH_LOOK_ENV, GRAPH_LOOK_S
from mo2mo_ros.tools.processes import ORPHAN_GRACE_S, NodeProcess

MO2MO = Path(sys.executable).parent / 'mo2mo'
CONFIG = Path(__file__).resolve().parents[2] / 'config'
#: start-up is process starts and discovery, on a busy 2-core machine (what test_cli allows) [s]
READY_S = 240
#: every node process gone after up is: a clean stop of each (seconds under load), well inside
#: the orphans' own hard limit (ORPHAN_GRACE_S, 30 s) plus scheduling [s]
ORPHAN_BOUND_S = ORPHAN_GRACE_S + 15
#: a refused start: process start, imports, the claim (at once) [s]
REFUSED_S = 120


def private_domain() -> dict:
    """An environment on a ROS domain of its own (1..101 is the test run's range)."""
    domain = random.Random(os.getpid() ^ time.time_ns()).randint(120, 200)
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


def gone(pid: int) -> bool:
    """Ended: no such process, or a zombie nobody reaped yet (reparented to a container's init)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return True
    return stat.rsplit(')', 1)[1].split()[0] == 'Z'


def children_of(pid: int) -> set[int]:
    found = set()
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.add(int(entry.name))
    return found


class Up:
    """`mo2mo up` in a subprocess; on_terminal: its stdin/out/err a pseudo-terminal it controls
    (a user's shell window), else a log file."""

    def __init__(self, tmp_path: Path, env: dict, *args, on_terminal: bool = False, name='up'):
        self.log_path, self.name = tmp_path / f'{name}.log', name
        self.output, self.master = '', None
        command = [str(MO2MO), 'up', '--output-dir', str(tmp_path / name), *args]
        if on_terminal:
            self.master, slave = pty.openpty()
            # a session of its own with the terminal as its controlling one: closing the
            # terminal (its master) hangs up the session, SIGHUP to up, as a window closing does
            self.process = subprocess.Popen(command, env=env, preexec_fn=lambda: os.login_tty(slave))
            os.close(slave)
        else:
            with open(self.log_path, 'w') as log:
                self.process = subprocess.Popen(command, env=env, stdout=log,
                                                stderr=subprocess.STDOUT, start_new_session=True)

    def text(self) -> str:
        if self.master is None:
            return self.log_path.read_text(errors='replace')
        while self.master is not None and select.select([self.master], [], [], 0.05)[0]:
            try:
                data = os.read(self.master, 1 << 16)
            except OSError:
                break
            if not data:
                break
            self.output += data.decode(errors='replace')
        return self.output

    def wait_ready(self) -> list[int]:
        """The pids of its node processes, once it says the graph is ready and each node said
        it started (the translator, importing torch, comes last: a Ctrl-C before it is up is
        a KeyboardInterrupt out of its imports, exit 1, as before)."""
        wait_until(lambda: 'graph ready' in self.text() or self.process.poll() is not None,
                   READY_S, what='mo2mo up to say the graph is ready')
        text = self.text()
        assert 'graph ready' in text, text
        logs = list((self.log_path.parent / self.name / 'logs').glob('*.log'))
        wait_until(lambda: all(re.search(r'robot up|controller up|ready', log.read_text())
                               for log in logs) or self.process.poll() is not None,
                   READY_S, what='every node to say it started')
        pids = [int(pid) for pid in re.findall(r'^\[mo2mo up [\d:]+\] started \S+ \(pid (\d+)\)',
                                                text, re.M)]
        assert pids and set(pids) == children_of(self.process.pid), (pids, text)
        return pids

    def close_terminal(self) -> None:
        os.close(self.master)
        self.master = None

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(60)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.master is not None:
            self.close_terminal()


def wait_gone(pids, since: float) -> float:
    """Seconds from since until every pid has ended; fails naming those left after the bound."""
    deadline = since + ORPHAN_BOUND_S
    while time.monotonic() < deadline:
        if all(gone(pid) for pid in pids):
            return time.monotonic() - since
        time.sleep(0.1)
    left = [pid for pid in pids if not gone(pid)]
    for pid in left:                       # not left behind for the rest of the suite
        os.kill(pid, signal.SIGKILL)
    raise AssertionError(f'node processes {left} of {pids} still run {ORPHAN_BOUND_S:.0f} s after '
                         'mo2mo up ended')


@pytest.mark.parametrize('signum', [signal.SIGKILL, signal.SIGTERM], ids=['SIGKILL', 'SIGTERM'])
def test_sigkill_or_sigterm_of_up_stops_every_node_process(tmp_path, signum):
    up = Up(tmp_path, private_domain())
    try:
        pids = up.wait_ready()
        assert len(pids) == 6, up.text()        # the two sims, controller, operator, recorder, translator
        up.process.send_signal(signum)          # SIGKILL cannot be caught: the children must see it
        sent = time.monotonic()
        try:
            code = up.process.wait(ORPHAN_BOUND_S)
        finally:
            took = wait_gone(pids, sent)
        print(f'{signal.Signals(signum).name} of up: its {len(pids)} node processes ended '
              f'{took:.2f} s later')
        logs = list((tmp_path / 'up' / 'logs').glob('*.log'))
        if signum == signal.SIGKILL:
            for log in logs:
                assert 'is gone: stopping' in log.read_text(), log
        else:                                   # as Ctrl-C: stopped in order, each cleanly
            assert code == 0 and 'graph stopped cleanly' in up.text(), up.text()
    finally:
        up.stop()


def test_closing_the_terminal_of_up_stops_every_node_process(tmp_path):
    up = Up(tmp_path, private_domain(), on_terminal=True)
    try:
        pids = up.wait_ready()
        up.close_terminal()                     # the window closes: SIGHUP to up's session
        closed = time.monotonic()
        # up stops the graph in order, as on Ctrl-C (its say()s into the dead terminal fail)
        try:
            code = up.process.wait(ORPHAN_BOUND_S)
        finally:
            took = wait_gone(pids, closed)
        assert code == 0, f'mo2mo up exited {code} when its terminal closed (-1: SIGHUP killed it)'
        print(f'terminal closed: up exited 0, its {len(pids)} node processes ended {took:.2f} s later')
    finally:
        up.stop()


def test_a_second_graph_on_the_domain_is_refused_naming_the_first(tmp_path):
    env = private_domain()
    domain = env['ROS_DOMAIN_ID']
    first = Up(tmp_path, env, '--nodes', 'leader', 'follower', 'controller', 'operator', name='first')
    try:
        pids = first.wait_ready()
        # a second mo2mo up: refused before it starts anything, naming what runs there
        started = time.monotonic()
        second = subprocess.Popen([str(MO2MO), 'up', '--output-dir', str(tmp_path / 'second')],
                                  env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, start_new_session=True)
        try:
            out, err = second.communicate(timeout=REFUSED_S)
        except subprocess.TimeoutExpired:
            second.send_signal(signal.SIGINT)        # it stops what it started
            second.communicate(timeout=60)
            raise AssertionError(f'a second mo2mo up on ROS_DOMAIN_ID={domain} ran '
                                 f'{REFUSED_S} s beside the first') from None
        took = time.monotonic() - started
        assert second.returncode == 1, out + err
        line = err.strip()
        assert len(line.splitlines()) == 1 and 'Traceback' not in line, line
        found = re.search(r'node (\S+) already runs on ROS_DOMAIN_ID=(\d+) .*\(pid (\d+)', line)
        assert found, line
        assert found.group(1) in ('/leader/sim_robot', '/follower/sim_robot',
                                  '/bilateral_controller', '/operator'), line
        assert found.group(2) == domain and int(found.group(3)) in pids, (line, pids)
        assert '--ns' in line and 'ROS_DOMAIN_ID=<n>' in line, line
        assert not (tmp_path / 'second' / 'logs').exists(), 'the refused up started node processes'
        print(f'second mo2mo up refused in {took:.2f} s: {line}')

        # a second controller and a second robot loop, as `ros2 run` starts them
        for executable, ros_args, name in (
                ('bilateral_controller', ['--params-file', str(CONFIG / 'bilateral_controller.yaml')],
                 '/bilateral_controller'),
                ('robot_loop', [], None)):
            process = NodeProcess(executable, ros_args, tmp_path / f'second_{executable}.log', env=env)
            try:
                assert process.process.wait(REFUSED_S) == 1, process.log_tail()
            finally:
                process.stop()
            last = process.log_tail(1)
            assert last.startswith(f'[FATAL] [{executable}]: cannot start: node '), process.log_tail()
            assert f'ROS_DOMAIN_ID={domain}' in last and 'pid ' in last, last
            if name:
                assert f'node {name} already runs' in last, last

        # the first graph runs on, ready, its loop advancing
        assert all(not gone(pid) for pid in pids) and first.process.poll() is None, first.text()
        status = subprocess.run([str(MO2MO), 'status', '--wait', '--timeout', '60'], env=env,
                                capture_output=True, text=True, timeout=REFUSED_S)
        assert status.returncode == 0 and 'graph: ready' in status.stdout, status.stdout + status.stderr
        rate = re.search(r'loop: +(\d+) periods/s', status.stdout)
        assert rate and int(rate.group(1)) > 0, status.stdout
        assert 'exited' not in first.text(), first.text()
    finally:
        first.stop()
    assert first.process.returncode == 0, first.text()


def test_a_node_seen_only_on_the_graph_refuses_a_start(ros, tmp_path):
    """A node of the same name that claims nothing on this host (here: the test's own, in
    process; in use: another host's) is seen on the graph within the look and refuses the start."""
    ros.node('operator')                          # /operator, on the test run's domain
    # (the test run's discovery stays on this host, where the claims alone decide: look anyway)
    operator = NodeProcess('operator', ['--params-file', str(CONFIG / 'operator.yaml')],
                           tmp_path / 'operator.log',
                           env=dict(os.environ, **{GRAPH_LOOK_ENV: str(GRAPH_LOOK_S)}))
    try:
        assert operator.process.wait(REFUSED_S) == 1, operator.log_tail()
    finally:
        operator.stop()
    last = operator.log_tail(1)
    assert 'cannot start: node /operator already runs on ROS_DOMAIN_ID=' in last, last
    assert 'seen on the graph' in last, last

    # mo2mo up looks the same way before it starts anything
    up = subprocess.Popen([str(MO2MO), 'up', '--nodes', 'operator', '--output-dir', str(tmp_path / 'up')],
                          env=dict(os.environ, **{GRAPH_LOOK_ENV: str(GRAPH_LOOK_S)}),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          start_new_session=True)
    try:
        out, err = up.communicate(timeout=REFUSED_S)
    except subprocess.TimeoutExpired:
        up.send_signal(signal.SIGINT)
        up.communicate(timeout=60)
        raise AssertionError('mo2mo up started beside a node of its graph seen on the graph') from None
    assert up.returncode == 1, out + err
    assert 'node /operator already runs on ROS_DOMAIN_ID=' in err and 'seen on the graph' in err, err
    assert not (tmp_path / 'up' / 'logs').exists(), 'the refused up started node processes'


def test_a_second_recorder_on_the_domain_is_refused_naming_the_first(tmp_path):
    """The recorder has a main() of its own (it closes its bag on a stop): it claims its name
    as run_node's nodes do."""
    env = private_domain()
    config = ['--params-file', str(CONFIG / 'recorder.yaml'), '-p', f'output_dir:={tmp_path}']
    first = NodeProcess('recorder', config, tmp_path / 'first.log', env=env)
    try:
        wait_until(lambda: 'ready to record' in first.log_tail(50)
                   or first.process.poll() is not None, REFUSED_S, what='the first recorder')
        assert first.alive(), first.log_tail()
        second = NodeProcess('recorder', config, tmp_path / 'second.log', env=env)
        try:
            assert second.process.wait(REFUSED_S) == 1, second.log_tail()
        finally:
            second.stop()
        last = second.log_tail(1)
        assert last.startswith('[FATAL] [recorder]: cannot start: node /recorder already runs'), last
        assert f'pid {first.process.pid}' in last, last
        assert first.alive(), first.log_tail()
    finally:
        first.stop()
