"""`mo2mo` as a user drives it: the installed console script, in subprocesses, against a real
graph that `mo2mo up` started (one process per node, on the test run's private DDS domain):
write and record, train a small model, translate with it, replay the translation (on a
pseudo-terminal: its progress bar; Ctrl-C cancels); its bags read back by rosbags; Ctrl-C
(SIGINT) of `up` stops every node process it started.
Plus the command line's own errors: one line naming the fix, a non-zero exit, no traceback."""
import fcntl
import os
from pathlib import Path
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time

import pytest

from mo2mo_ros.cli.registry import discover, split_ros_args
from mo2mo_ros.bags import read_labels

from test_bag_io import read_with_rosbags, typestore  # noqa: F401 (fixture)
from test_transfer import SMALL_GAN

MO2MO = Path(sys.executable).parent / 'mo2mo'
#: A hang guard of a subprocess that does not wait on the loop [s] (the CLI's own waits fail
#: first, with their message: discovery within --timeout, answers in loop time, GraphWatch.wait)
HANG_S = 300


def mo2mo(*args, timeout=HANG_S, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([str(MO2MO), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


class OnTerminal:
    """A `mo2mo` run with its stdout on a pseudo-terminal, as in a user's shell (progress bars
    draw on a terminal only); stderr apart. read() takes what it drew so far."""

    def __init__(self, *args):
        master, slave = pty.openpty()
        # a terminal's size: tqdm draws no bar on a 0-column one (a pty's default)
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack('HHHH', 30, 100, 0, 0))
        self.process = subprocess.Popen([str(MO2MO), *map(str, args)], stdout=slave,
                                        stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                                        text=False)
        os.close(slave)
        self.master, self.output = master, ''

    def read(self, wait: float = 0.2) -> str:
        while select.select([self.master], [], [], wait)[0]:
            try:
                data = os.read(self.master, 1 << 16)
            except OSError:                 # EIO: the process closed the terminal
                break
            if not data:
                break
            self.output += data.decode(errors='replace')
            wait = 0.0
        return self.output

    def progress(self) -> list[int]:
        """The percentages its bar drew, in order."""
        return [int(p) for p in re.findall(r'(\d+)%', self.output)]

    def finish(self, timeout: float) -> tuple[int, str, str]:
        """(exit code, what it wrote on the terminal, stderr), once it ended."""
        deadline = time.monotonic() + timeout
        while self.process.poll() is None and time.monotonic() < deadline:
            self.read()
        if self.process.poll() is None:
            self.process.kill()
        code = self.process.wait()
        self.read(0.0)
        os.close(self.master)
        return code, self.output, self.process.stderr.read().decode()


def one_line_error(result: subprocess.CompletedProcess, code: int = 1) -> str:
    assert result.returncode == code, (result.returncode, result.stdout, result.stderr)
    assert 'Traceback' not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('mo2mo'), result.stderr
    return lines[0]


# ----------------------------------------------------------------------------------------------
# The command line itself (no graph)
# ----------------------------------------------------------------------------------------------

def test_every_verb_has_a_help_with_a_working_looking_example():
    verbs = discover()
    names = {v.name for v in verbs}
    assert {'up', 'status', 'write', 'record', 'translate', 'replay', 'estop', 'mode', 'topics',
            'echo', 'hz', 'params', 'bag', 'demo', 'train', 'evaluate', 'transfer',
            'characters'} <= names
    help_text = mo2mo('--help', timeout=60)
    assert help_text.returncode == 0, help_text.stderr
    for verb in verbs:
        assert verb.example.startswith(f'mo2mo {verb.name}'), verb
        assert f'$ {verb.example}' in help_text.stdout, verb.name
    status_help = mo2mo('status', '--help', timeout=60)
    assert status_help.returncode == 0 and 'example:' in status_help.stdout
    assert '--ns' in status_help.stdout and '--timeout' in status_help.stdout
    # a tool's own command line, dispatched as it is
    demo_help = mo2mo('demo', '--help', timeout=60)
    assert demo_help.returncode == 0 and '--expert-trials' in demo_help.stdout, demo_help.stderr


def test_ros_args_are_split_off_as_a_node_splits_them():
    own, ros = split_ros_args(['status', '--ns', '/p', '--ros-args', '--log-level', 'warn', '--',
                               '--wait'])
    assert own == ['status', '--ns', '/p', '--wait']
    assert ros == ['--ros-args', '--log-level', 'warn', '--']


@pytest.mark.parametrize('args, code, says', [
    (['write'], 2, 'CHAR'),
    (['up', '--nodes', 'bogus'], 2, 'bogus'),
    (['mode', 'fast'], 2, 'fast'),
    (['write', 'ei', '--bag', 'x'], 1, '--record'),
    (['record', 'start'], 1, 'NAME'),
    (['params', 'set', '/translator', 'model'], 1, 'NAME VALUE'),
    (['bag', 'info', '/nonexistent/bag'], 1, '/nonexistent/bag'),
    (['translate', '/nonexistent/bag'], 1, 'metadata.yaml'),
])
def test_usage_errors_are_one_line_naming_the_fix(args, code, says):
    assert says in one_line_error(mo2mo(*args, timeout=60), code)


def test_without_a_graph_it_says_what_to_start():
    # a namespace no graph is in: nothing answers, whatever else runs on the domain
    line = one_line_error(mo2mo('status', '--ns', '/nobody_here', '--timeout', '1', timeout=60))
    assert '/nobody_here/bilateral_controller/status' in line
    assert 'mo2mo up --ns /nobody_here' in line and 'ROS_DOMAIN_ID' in line
    # after NO_GRAPH_S, a line that none is seen (the wait goes on: a graph composed in-process
    # or on another host claims nothing on this host)
    waited = mo2mo('status', '--ns', '/nobody_here', '--timeout', '8', timeout=120)
    assert waited.returncode == 1 and 'none seen in 4 s' in waited.stderr, waited.stderr
    assert 'no graph on ROS_DOMAIN_ID=' in waited.stderr, waited.stderr
    assert '/nobody_here/bilateral_controller/status after 8 s' in waited.stderr


# ----------------------------------------------------------------------------------------------
# A real graph, started by `mo2mo up`
# ----------------------------------------------------------------------------------------------

def real_time_factor(status_text: str) -> float:
    found = re.search(r'([\d.]+)x real time', status_text)
    assert found, status_text
    return float(found.group(1))


def test_cli_drives_the_graph_that_up_started(tmp_path, typestore):  # noqa: F811
    out = tmp_path / 'graph'
    up_log = tmp_path / 'up.log'
    with open(up_log, 'w') as log:
        up = subprocess.Popen([str(MO2MO), 'up', '--output-dir', str(out)], stdout=log,
                              stderr=subprocess.STDOUT, start_new_session=True)
    try:
        # start-up is process starts and discovery (wall time, what other graph tests allow)
        status = mo2mo('status', '--wait', '--timeout', 240)
        assert status.returncode == 0, status.stderr + up_log.read_text()
        assert 'graph: ready' in status.stdout and '/bilateral_controller' in status.stdout
        rtf = real_time_factor(status.stdout)
        assert rtf > 0, status.stdout
        assert status.stderr == '', status.stderr   # (its /clock subscription ends cleanly)

        # each run discovers the graph anew (no daemon): listed once discovery has settled
        for _ in range(5):
            topics = mo2mo('topics', '-t')
            assert topics.returncode == 0, topics.stderr
            if '/follower/joint_states [sensor_msgs/msg/JointState]' in topics.stdout:
                break
        assert '/follower/joint_states [sensor_msgs/msg/JointState]' in topics.stdout, topics.stdout

        echo = mo2mo('echo', '/follower/joint_states', '--once')
        assert echo.returncode == 0, echo.stderr
        assert 'position:' in echo.stdout and 'name:' in echo.stdout and '---' in echo.stdout
        assert echo.stderr == '', echo.stderr       # nothing from the client's shutdown

        params = mo2mo('params', 'get', '/bilateral_controller')
        assert params.returncode == 0, params.stderr
        assert re.search(r'^use_sim_time: ', params.stdout, re.M), params.stdout
        one = mo2mo('params', 'get', '/recorder', 'output_dir')
        assert one.stdout.strip() == f'output_dir: {out / "bags"}', one.stdout + one.stderr
        # a name the node does not have: rclpy's answer holds no value at all (was: rc 0, silent)
        two = mo2mo('params', 'get', '/bilateral_controller', 'kp', 'period')
        assert two.returncode == 1 and 'has no parameter period' in two.stderr, two.stdout + two.stderr
        two = mo2mo('params', 'get', '/bilateral_controller', 'kp', 'control_period')
        assert two.stdout.splitlines() == ['kp: 1200.0', 'control_period: 0.001'], two.stdout

        # the write's waits run on loop time (GraphWatch.wait); its hang guard scales with the
        # loop's measured speed: 十 takes a few seconds of sim time
        write = mo2mo('write', '十', '--skill', 'expert', '--seed', '3', '--record',
                      '--bag', 'cli_expert_ju', timeout=HANG_S + 60 / max(rtf, 0.01))
        assert write.returncode == 0, write.stdout + write.stderr
        bag = out / 'bags' / 'cli_expert_ju'
        assert f'bag: {bag}' in write.stdout, write.stdout
        counts, got = read_with_rosbags(typestore, bag)          # an independent reader
        assert counts['/motion/leader'] > 500 and counts['/follower/state'] > 500, counts
        labels = read_labels(bag)
        assert labels['skill'] == 'expert' and labels['task'] == 'ju', labels

        info = mo2mo('bag', 'info', bag)
        assert info.returncode == 0, info.stderr
        assert re.search(rf'/motion/leader\s+{counts["/motion/leader"]}\s+mo2mo_msgs/msg/RobotState',
                         info.stdout), info.stdout

        # a non-expert trial, a model trained on the two (the test's small GAN: seconds), the
        # translation of the non-expert bag with it, its replay: what the README shows
        write = mo2mo('write', '十', '--skill', 'non-expert', '--seed', '103', '--record',
                      '--bag', 'cli_non-expert_ju', timeout=HANG_S + 60 / max(rtf, 0.01))
        assert write.returncode == 0, write.stdout + write.stderr
        non_expert = out / 'bags' / 'cli_non-expert_ju'
        small = [f'{k}={v}' for k, v in SMALL_GAN.items() if k not in ('epochs', 'epochs_decay')]
        train = mo2mo('train', '--translator', 'gan', '--bags', out / 'bags', '--holdout', 0, '--output-dir',
                      tmp_path / 'gan', '--epochs', SMALL_GAN['epochs'], '--epochs-decay', 0,
                      '--no-progress', '--set', *small)
        assert train.returncode == 0, train.stdout + train.stderr
        assert 'expert: 1 for training' in train.stderr, train.stderr
        model = Path(re.search(r'model: (\S+)$', train.stdout.strip()).group(1))
        assert model.is_file(), train.stdout

        translate = mo2mo('translate', non_expert, '--model', model)
        assert translate.returncode == 0, translate.stdout + translate.stderr
        assert f'with {model.name} into ' in translate.stdout, translate.stdout
        for axis in ('x', 'y', 'z', 'fx', 'fy', 'fz'):
            assert re.search(rf'^  {axis}( +-?[\d.e+-]+){{5}}$', translate.stdout, re.M), \
                translate.stdout + translate.stderr
        found = re.search(r'^bag: (\S+) \((\d+) samples\)$', translate.stdout, re.M)
        assert found, translate.stdout
        translation, samples = Path(found.group(1)), int(found.group(2))
        assert translation.parent == out / 'translations', translation
        counts, _ = read_with_rosbags(typestore, translation)
        assert counts == {'/motion/leader': samples}, counts

        # its replay, on a terminal: the bar grows from the action's feedback to the result
        replay = OnTerminal('replay', translation, '--record', 'cli_replay')
        duration_s = samples * 0.001 + 10.0     # the trajectory, the ease-in and out: loop time
        code, shown, errors = replay.finish(HANG_S + duration_s / max(rtf, 0.01))
        assert code == 0, shown + errors
        progress = replay.progress()
        assert progress == sorted(progress) and any(0 < p < 100 for p in progress), shown
        done = re.search(r'replayed ([\d.]+) s: rms position error \[.*\] mm, rms force error '
                         r'\[.*\] N', shown)
        assert done, shown
        assert shown[done.start() - 1] in '\r\n', shown    # on a line of its own, the bar cleared
        assert abs(float(done.group(1)) - samples * 0.001) < 0.01, (done.group(0), samples)
        assert shown.index(done.group(0)) < shown.index(f'bag: {out / "bags" / "cli_replay"}'), shown
        replayed, _ = read_with_rosbags(typestore, out / 'bags' / 'cli_replay')
        assert replayed['/motion/virtual_leader'] > samples // 2, replayed
        assert mo2mo('mode').stdout.strip() == 'idle'        # a replay ends in idle

        # Ctrl-C during a replay cancels its goal: the follower eased out, a clean exit
        replay = OnTerminal('replay', translation)
        deadline = time.monotonic() + HANG_S + duration_s / max(rtf, 0.01)
        while not any(p > 0 for p in replay.progress()) and replay.process.poll() is None \
                and time.monotonic() < deadline:
            replay.read()
        assert replay.process.poll() is None, replay.read()
        replay.process.send_signal(signal.SIGINT)
        code, shown, errors = replay.finish(HANG_S + 20.0 / max(rtf, 0.01))
        assert code == 130, (code, shown, errors)
        assert 'replay cancelled: eased out and lifted' in shown, shown
        assert 'Traceback' not in errors, errors
        assert mo2mo('mode').stdout.strip() == 'idle'
        assert mo2mo('mode', 'bilateral').returncode == 0

        assert mo2mo('mode').stdout.strip() == 'bilateral'
        estop = mo2mo('estop')
        assert estop.returncode == 0 and 'e-stop engaged' in estop.stdout, estop.stderr
        assert mo2mo('mode').stdout.strip() == 'idle'
    finally:
        up.send_signal(signal.SIGINT)          # what Ctrl-C sends
        try:
            code = up.wait(timeout=120)
        except subprocess.TimeoutExpired:
            up.kill()
            code = up.wait()
    text = up_log.read_text()
    pids = [int(p) for p in re.findall(r'started \S+ \(pid (\d+)\)', text)]
    assert len(pids) == 6, text                    # sims, controller, operator, recorder, translator
    assert code == 0, text
    assert 'graph stopped cleanly' in text, text
    time.sleep(0.1)
    alive = [pid for pid in pids if os.path.exists(f'/proc/{pid}')]
    assert not alive, (alive, text)
