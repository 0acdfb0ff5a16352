"""`mo2mo` verbs as ros2cli's users expect them (issue 30): the pass-through tools say their name
as called (`usage: mo2mo train`) and answer --help without importing torch, rclpy or MuJoCo;
`params list` / `describe`; `record start --topics / --regex`; `bag play` (a bag's topics on
their stamps, --clock, --rate, --loop), the last on a real graph `mo2mo up` started."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from mo2mo_ros.testing.cli_graph import MO2MO, mo2mo, up_graph

PASS_THROUGH = ('train', 'evaluate', 'transfer', 'demo')


@pytest.mark.parametrize('verb', PASS_THROUGH)
def test_a_pass_through_verb_says_its_name_as_called_and_helps_without_heavy_imports(verb):
    shown = mo2mo(verb, '--help', timeout=120)
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout.startswith(f'usage: mo2mo {verb} '), shown.stdout[:200]
    wrong = mo2mo(verb, '--no-such-option', timeout=120)
    assert wrong.returncode == 2 and f'usage: mo2mo {verb} ' in wrong.stderr, wrong.stderr
    # what made --help take 12-15 s on a busy machine: torch (and rclpy, MuJoCo) imported first
    probe = subprocess.run([sys.executable, '-c', (
        'import sys\nfrom mo2mo_ros.cli.main import main\n'
        f'try:\n    main([{verb!r}, "--help"])\nexcept SystemExit:\n    pass\n'
        'print(sorted(m for m in ("torch", "mujoco") if m in sys.modules))')],
        capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip().splitlines()[-1] == '[]', probe.stdout[-300:]


def test_evaluate_says_a_splits_held_out_list_is_empty(tmp_path):
    split = tmp_path / 'split.json'
    split.write_text(json.dumps({'train_expert': ['a'], 'heldout_expert': [],
                                 'train_non-expert': ['b'], 'heldout_non-expert': []}))
    result = mo2mo('evaluate', '--model', tmp_path / 'm.safetensors', '--split', split)
    assert result.returncode == 2, result.stdout + result.stderr
    assert f'--split {split}: its held-out list is empty' in result.stderr, result.stderr
    assert '--holdout 0' in result.stderr and '--bags' in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr
    split.write_text('{"heldout_expert": [')
    result = mo2mo('evaluate', '--model', tmp_path / 'm.safetensors', '--split', split)
    assert result.returncode == 2 and 'is not JSON' in result.stderr, result.stderr


# ----------------------------------------------------------------------------------------------
# bag play's timing, ROS-free
# ----------------------------------------------------------------------------------------------

def test_play_publishes_each_message_when_due_at_the_rate_and_the_clock_never_goes_back():
    from mo2mo_ros.bags.play import play
    wall = [100.0]
    published, clock = [], []

    def sleep(s):
        wall[0] += s
    bag = [('/a', b'1', 5_000_000_000), ('/b', b'2', 5_500_000_000), ('/a', b'3', 7_000_000_000)]
    report = play(lambda: iter(bag), lambda t, d: published.append((wall[0], t, d)), rate=2.0,
                  clock=clock.append, clock_hz=10.0, now=lambda: wall[0], sleep=sleep)
    assert [(t, d) for _, t, d in published] == [('/a', b'1'), ('/b', b'2'), ('/a', b'3')]
    assert [round(w - 100.0, 6) for w, _, _ in published] == [0.0, 0.25, 1.0]   # rate 2
    assert clock == sorted(clock) and len(set(clock)) == len(clock)
    assert clock[0] == 5_000_000_000 and clock[-1] == 7_000_000_000
    assert 5_500_000_000 in clock and len(clock) >= 10            # 10 Hz over 1 s of wall
    assert (report.messages, report.loops) == (3, 1)
    # --loop: the second pass on after the first, on one timeline; Ctrl-C ends it
    published.clear()
    passes = []

    def messages():
        passes.append(1)
        if len(passes) > 2:
            raise KeyboardInterrupt
        return iter(bag)
    with pytest.raises(KeyboardInterrupt):
        play(messages, lambda t, d: published.append(wall[0]), loop=True, now=lambda: wall[0],
             sleep=sleep)
    start = published[0]
    # (1 ns after the first pass's last message: the same stamp never published twice)
    assert [round(w - start, 6) for w in published] == [0.0, 0.5, 2.0, 2.0, 2.5, 4.0]
    with pytest.raises(ValueError, match='rate'):
        play(lambda: iter(bag), lambda t, d: None, rate=0.0)


# ----------------------------------------------------------------------------------------------
# On a graph `mo2mo up` started
# ----------------------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    out = tmp_path_factory.mktemp('verbs_graph')
    with up_graph(out):
        yield out


def test_params_list_and_describe_as_ros2_param_does(graph):
    from test_cli import one_line_error
    listed = mo2mo('params', 'list', '/recorder')
    assert listed.returncode == 0, listed.stderr
    names = listed.stdout.splitlines()
    assert '  topics' in names and '  output_dir' in names and '  use_sim_time' in names, names
    assert names == sorted(names)
    kp = mo2mo('params', 'describe', '/bilateral_controller', 'kp')
    assert kp.returncode == 0, kp.stderr
    lines = kp.stdout.splitlines()
    assert lines[:2] == ['Parameter name: kp', '  Type: double'], lines
    assert lines[2].startswith('  Description: ') and '  Constraints:' in lines, lines
    topics = mo2mo('params', 'describe', '/recorder', 'topics', 'queue_depth')
    text = topics.stdout
    assert 'Parameter name: topics\n  Type: string array' in text, text
    blocks = text.split('Parameter name: ')
    assert 'Read only: false' in blocks[1] and 'Read only: true' in blocks[2], text   # live / not
    assert '    Min value: 1' in blocks[2], text
    line = one_line_error(mo2mo('params', 'describe', '/recorder', 'nope'))
    assert 'has no parameter nope' in line and 'mo2mo params list /recorder' in line, line


def test_record_start_records_the_topics_or_regex_asked_and_joint_states_by_default(graph):
    from mo2mo_ros.bags import topic_names
    out = graph
    default = mo2mo('params', 'get', '/recorder', 'topics').stdout
    for name, choice in (('only_two', ['--topics', '/clock', 'follower/joint_states']),
                         ('by_regex', ['--regex', '/follower/.*']),
                         ('by_default', [])):
        started = mo2mo('record', 'start', name, *choice)
        assert started.returncode == 0, started.stdout + started.stderr
        stopped = mo2mo('record', 'stop')
        assert stopped.returncode == 0, stopped.stdout + stopped.stderr
        recorded = set(topic_names(out / 'bags' / name))
        if name == 'only_two':
            assert recorded == {'/clock', '/follower/joint_states'}, recorded
        elif name == 'by_regex':
            assert recorded and all(t.startswith('/follower/') for t in recorded), recorded
            assert '/follower/state' in recorded and '/follower/joint_states' in recorded
        else:
            assert {'/leader/joint_states', '/follower/joint_states', '/leader/state',
                    '/motion/leader', '/tf'} <= recorded, recorded
        # the recorder's own selection is as it was for the next recording
        assert mo2mo('params', 'get', '/recorder', 'topics').stdout == default, name
    assert mo2mo('params', 'get', '/recorder', 'topic_regex').stdout.strip() == "topic_regex: ''"
    bad = mo2mo('record', 'start', 'bad_regex', '--regex', '(')
    assert bad.returncode == 1 and 'is no regular expression' in bad.stderr, bad.stderr


def test_bag_play_republishes_on_the_stamps_with_a_clock_and_loops_until_ctrl_c(graph, ros,
                                                                               tmp_path):
    import signal
    import threading

    import numpy as np
    from rosgraph_msgs.msg import Clock

    from mo2mo_msgs.msg import RobotState
    from mo2mo_ros.bags import write_motion
    from mo2mo_ros.core.motion import Motion
    from mo2mo_ros.testing import wait_until
    n, start_ns = 200, 1_700_000_000 * 1_000_000_000   # sim time is near 0: told apart
    t = np.arange(n) * 0.005
    position = np.stack([0.1 + 0.01 * t, 0.1 + 0 * t, 0.02 + 0 * t], axis=1)
    bag = tmp_path / 'to_play'
    write_motion(bag, Motion(t, position, np.zeros_like(position), {}), topic='/played/motion',
                 start_time_ns=start_ns)
    probe = ros.node('bag_play_probe')
    lock, got, clock = threading.Lock(), [], []

    def on_state(msg):
        with lock:
            got.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

    def on_clock(msg):
        stamp = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if stamp >= start_ns:        # the bag's clock, not the graph's sim time
            with lock:
                clock.append(stamp)
    probe.create_subscription(RobotState, '/played/motion', on_state, 1000)
    probe.create_subscription(Clock, '/clock', on_clock, 1000)
    played = mo2mo('bag', 'play', bag, '--clock', '--rate', 2, '--delay', 0.1,
                   '--wait-for-subscribers', 120)
    assert played.returncode == 0, played.stdout + played.stderr
    assert f'played {n} messages of 1 topics' in played.stdout, played.stdout
    stamps = [start_ns + round(x * 1e9) for x in t]
    wait_until(lambda: len(got) >= n, 30, what='every played message')
    with lock:
        assert got == stamps, (len(got), got[:3])
        assert clock and clock == sorted(clock), clock[:5]
        assert start_ns <= clock[0] and clock[-1] == stamps[-1], (clock[0], clock[-1])
    # --loop plays it again until Ctrl-C: exit 130, one line
    with lock:
        got.clear()
    looping = subprocess.Popen([str(MO2MO), 'bag', 'play', str(bag), '--loop', '--rate', '4',
                                '--wait-for-subscribers', '120'],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: len(got) > n + 10, 120, what='a second pass of the bag')
    finally:
        looping.send_signal(signal.SIGINT)
        _, errors = looping.communicate(timeout=60)
    assert looping.returncode == 130, (looping.returncode, errors)
    assert errors.strip() == 'mo2mo bag: interrupted', errors
    with lock:
        assert got[:n] == stamps and got[n:n + 10] == stamps[:10], got[n - 2:n + 2]
