"""The habits a ROS user brings (issue 30): `source scripts/setup.sh` leaves the shell as it was,
`mo2mo topics` hides the hidden topics, `echo --field`, `hz` on the stamps' clock, `node list` /
`node info`, as ros2cli's verbs behave; on a real graph started by `mo2mo up`.

setup.sh is sourced by an interactive bash in a copy of the repository's setup inputs (the
requirements, the interface sources, the package's manifests and the venv's stamps; the venv's
bin/ linked), so nothing it could do reaches this venv; where a setup would redo a step there
(`setup.sh --check`) the test says so and does not run."""
from __future__ import annotations

import os
import re
from pathlib import Path
import shutil
import subprocess

import pytest

from mo2mo_ros.testing.cli_graph import mo2mo, up_graph

ROOT = Path(__file__).resolve().parents[2]          # the repository
SETUP = ROOT / 'scripts' / 'setup.sh'


def setup_copy(tmp_path: Path) -> Path:
    """A root holding setup.sh and its inputs; .venv/ has the stamps and the real bin/."""
    root = tmp_path / 'root'
    (root / 'scripts').mkdir(parents=True)
    shutil.copy(SETUP, root / 'scripts' / 'setup.sh')
    shutil.copy(ROOT / 'requirements.txt', root)
    for folder in ('mo2mo_msgs', 'vendor'):
        shutil.copytree(ROOT / folder, root / folder)
    (root / 'mo2mo_ros').mkdir()
    for name in ('setup.py', 'setup.cfg', 'package.xml'):
        shutil.copy(ROOT / 'mo2mo_ros' / name, root / 'mo2mo_ros')
    (root / '.venv').mkdir()
    for stamp in (ROOT / '.venv').glob('.stamp-*'):
        shutil.copy(stamp, root / '.venv')
    (root / '.venv' / 'bin').symlink_to(ROOT / '.venv' / 'bin')
    check = subprocess.run(['bash', str(root / 'scripts' / 'setup.sh'), '--check'],
                           capture_output=True, text=True, timeout=120)
    if check.returncode != 0:
        pytest.skip(f'the venv is not up to date ({check.stdout.strip()}): run scripts/setup.sh')
    return root


#: what an interactive shell holds that a sourced file could change, written to the file $1 by
#: the shell itself (a command substitution's subshell would not show set -e)
SHELL_STATE = '{ echo "flags $-"; set +o; shopt -p; trap -p; declare -F; umask; } > '


def interactive(script: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """bash -i -c script (a user's terminal: job control messages aside)."""
    return subprocess.run(['bash', '-i', '-c', script], cwd=cwd, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL,
                          env={**os.environ, **(env or {})})


def test_sourced_setup_leaves_the_shell_options_as_they_were(tmp_path):
    root = setup_copy(tmp_path)
    env = {'PATH': os.environ['PATH'].replace(f'{ROOT}/.venv/bin:', '')}
    result = interactive(
        f'unset AMENT_PREFIX_PATH ROS_LOG_DIR MO2MO_ROOT; {SHELL_STATE} before; '
        'source scripts/setup.sh; echo "sourced: $?"; '
        f'{SHELL_STATE} after; cmp -s before after && echo same-state || diff before after; '
        'source scripts/setup.sh; echo "PATH=$PATH"; echo "AMENT=$AMENT_PREFIX_PATH"; '
        'echo "ROOT=$MO2MO_ROOT"; echo "LOG=$ROS_LOG_DIR"; '
        'false; echo still-here', root, env)
    out = result.stdout
    assert 'sourced: 0' in out, out + result.stderr
    assert 'same-state' in out, out               # set -e / pipefail would show in the diff
    assert out.rstrip().endswith('still-here'), out   # a failing command leaves the shell open
    assert result.returncode == 0, result.stderr
    lines = dict(line.split('=', 1) for line in out.splitlines() if '=' in line)
    assert lines['PATH'].split(':').count(f'{root}/.venv/bin') == 1, lines['PATH']   # twice: once
    assert lines['AMENT'] == f'{root}/.venv', lines['AMENT']
    assert lines['ROOT'] == str(root) and lines['LOG'] == f'{root}/log/ros', lines
    assert (root / 'log' / 'ros').is_dir()
    assert 'environment ready' in result.stderr, result.stderr


def test_a_failed_setup_fails_fast_executed_and_leaves_a_sourcing_shell_unchanged(tmp_path):
    root = tmp_path / 'bare'                       # no venv: setup would create one ...
    (root / 'scripts').mkdir(parents=True)
    shutil.copy(SETUP, root / 'scripts' / 'setup.sh')
    broken = {'MO2MO_PYTHON': str(tmp_path / 'no-such-python')}   # ... with a missing python
    executed = subprocess.run(['bash', str(root / 'scripts' / 'setup.sh')], capture_output=True,
                              text=True, timeout=120, env={**os.environ, **broken})
    assert executed.returncode != 0, executed.stderr
    assert 'environment ready' not in executed.stderr, executed.stderr
    assert 'no-such-python' in executed.stderr, executed.stderr

    result = interactive(
        f'{SHELL_STATE} before; path=$PATH; source scripts/setup.sh; echo "sourced: $?"; '
        f'{SHELL_STATE} after; cmp -s before after && [ "$path" = "$PATH" ] && '
        'echo same-state; false; echo still-here', root, broken)
    assert 'sourced: 1' in result.stdout, result.stdout + result.stderr
    assert 'same-state' in result.stdout and 'still-here' in result.stdout, result.stdout
    assert 'your shell is unchanged' in result.stderr, result.stderr
    assert not (root / '.venv').exists()

    usage = subprocess.run(['bash', str(root / 'scripts' / 'setup.sh'), '--bogus'],
                           capture_output=True, text=True, timeout=60)
    assert usage.returncode == 2 and '--check' in usage.stderr, usage.stderr


# ----------------------------------------------------------------------------------------------
# The graph verbs' ROS-free parts
# ----------------------------------------------------------------------------------------------

def test_the_test_command_takes_pytests_arguments_not_setups(tmp_path):
    """`bash scripts/test.sh test/test_dtw.py` (the README's one-file run) hands its arguments to
    pytest: setup, sourced by it, takes none of its caller's (it once refused '--durations')."""
    run = subprocess.run(['bash', str(ROOT / 'scripts' / 'test.sh'), '--collect-only', '-q',
                          'test/test_dtw.py'], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert 'unknown option' not in run.stderr and 'test_dtw.py' in run.stdout, run.stdout


def test_hidden_names_are_ros2clis():
    from mo2mo_ros.cli.introspect import is_hidden
    assert is_hidden('/operator/write/_action/feedback') and is_hidden('/_live_view_taps')
    assert is_hidden('/pair/_private/x')
    assert not is_hidden('/follower/joint_states') and not is_hidden('/a_b/c_')


def test_a_field_path_selects_and_refuses_naming_what_is_there():
    from sensor_msgs.msg import JointState

    from mo2mo_ros.cli.introspect import check_field, field_path, select_field
    msg = JointState(name=['x', 'y'], position=[0.5, 0.25])
    msg.header.stamp.sec = 7
    assert select_field(msg, field_path('header.stamp.sec')) == 7
    assert select_field(msg, field_path('position.1')) == 0.25
    assert list(select_field(msg, field_path('name'))) == ['x', 'y']
    check_field(JointState, field_path('position.3'), 'sensor_msgs/msg/JointState')  # per message
    for path, says in (('header.stam', "header has no field 'stam' (has: stamp, frame_id)"),
                       ('nam', 'sensor_msgs/msg/JointState has no field'),
                       ('position.x', 'position is a sequence'),
                       ('header.frame_id.x', 'is a value, not a message')):
        with pytest.raises(ValueError, match=re.escape(says)):
            check_field(JointState, field_path(path), 'sensor_msgs/msg/JointState')
    with pytest.raises(ValueError, match=r'has 2 elements, no \[2\]'):
        select_field(msg, field_path('position.2'))
    with pytest.raises(ValueError, match='joined by dots'):
        field_path('a..b')


def test_a_stamp_is_read_from_the_cdr_bytes_and_the_rate_is_on_that_clock():
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from mo2mo_ros.cli.introspect import Window, cdr_stamp_ns, stamp_field
    msg = JointState(position=[1.0, 2.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    assert cdr_stamp_ns(serialize_message(msg)) == 12_000_000_345
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 3, 1_000_000
    assert cdr_stamp_ns(serialize_message(clock)) == 3_001_000_000
    assert stamp_field(JointState.get_fields_and_field_types())
    assert stamp_field(Clock.get_fields_and_field_types())
    from std_msgs.msg import String
    assert not stamp_field(String.get_fields_and_field_types())

    window = Window(100, skip_repeats=True)
    for k in range(11):
        window.add(k * 0.001)
        window.add(k * 0.001)                 # re-announced: not a message more
    rate = window.rate()
    assert rate.hz == pytest.approx(1000.0) and rate.min_s == pytest.approx(0.001)
    assert window.repeats == 11 and rate.window == 11
    window.add(0.0)                           # the clock went back: a new window
    assert window.resets == 1 and window.rate() is None


# ----------------------------------------------------------------------------------------------
# On a real graph, started by `mo2mo up` (one process per node, the test run's DDS domain)
# ----------------------------------------------------------------------------------------------

def one_line_error(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 1, (result.returncode, result.stdout, result.stderr)
    assert 'Traceback' not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('mo2mo'), result.stderr
    return lines[0]


def until_listed(args, wanted, tries=5) -> subprocess.CompletedProcess:
    """A listing verb run until its output holds every line of wanted (discovery of a busy
    graph may take longer than one run's --settle; each run discovers anew)."""
    for _ in range(tries):
        result = mo2mo(*args)
        assert result.returncode == 0, result.stderr
        if set(wanted) <= set(result.stdout.splitlines()):
            break
    return result


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    with up_graph(tmp_path_factory.mktemp('habits_graph')) as (_, status):
        yield status


def test_topics_leaves_out_the_hidden_action_topics_unless_asked(graph):
    hidden = ['/operator/write/_action/status', '/bilateral_controller/replay/_action/feedback']
    every = until_listed(['topics', '--include-hidden-topics'],
                         hidden + ['/follower/joint_states'])
    assert set(hidden) <= set(every.stdout.splitlines()), every.stdout
    plain = until_listed(['topics'], ['/follower/joint_states', '/clock'])
    listed = plain.stdout.splitlines()
    assert '/follower/joint_states' in listed and '/clock' in listed, plain.stdout
    assert not [t for t in listed if '/_' in t], plain.stdout
    count = mo2mo('topics', '-c')
    assert count.returncode == 0 and int(count.stdout) >= len(listed) - 2, count.stdout


def test_echo_field_prints_one_field_and_refuses_a_path_the_type_has_not(graph):
    one = mo2mo('echo', '/follower/joint_states', '--once', '--field', 'position.0')
    assert one.returncode == 0, one.stderr
    value, end = one.stdout.split()
    assert end == '---' and -1.0 < float(value) < 1.0, one.stdout
    stamp = mo2mo('echo', '/follower/joint_states', '--once', '--field', 'header.stamp')
    assert stamp.returncode == 0, stamp.stderr
    assert re.fullmatch(r'\{sec: \d+, nanosec: \d+\}\n---\n', stamp.stdout), stamp.stdout
    names = mo2mo('echo', '/follower/joint_states', '--count', '2', '--field', 'name')
    assert names.stdout == '[x, y, z]\n---\n[x, y, z]\n---\n', names.stdout
    line = one_line_error(mo2mo('echo', '/follower/joint_states', '--once', '--field',
                                'header.stam', '--timeout', 60))
    assert "header has no field 'stam' (has: stamp, frame_id)" in line, line


def test_hz_measures_on_the_stamps_sim_clock_and_on_the_wall_clock_when_asked(graph):
    sim = mo2mo('hz', '/follower/joint_states', '--duration', 3)
    assert sim.returncode == 0, sim.stderr
    last = sim.stdout.strip().splitlines()[-1]
    assert last.endswith('(their stamps, sim time)'), sim.stdout
    # the sims publish a state every 1 ms period of sim time, however fast the loop runs on the
    # wall clock here: no gap shorter than a period, no rate above it (a message the busy
    # machine dropped is a longer gap: a lower rate)
    found = re.match(r'/follower/joint_states: ([\d.]+) Hz  min ([\d.]+) ms', last)
    assert found and float(found.group(2)) == 1.0, last
    assert 0 < float(found.group(1)) <= 1000.0, last
    wall = mo2mo('hz', '/follower/joint_states', '--duration', 3, '--use-wtime')
    assert wall.returncode == 0, wall.stderr
    assert wall.stdout.strip().splitlines()[-1].endswith('(arrivals, wall clock)'), wall.stdout
    clock = mo2mo('hz', '/motion/leader', '--duration', 2, '--use-sim-time')
    assert clock.stdout.strip().splitlines()[-1].endswith('(arrivals on /clock, sim time)'), \
        clock.stdout + clock.stderr


def test_node_list_hides_hidden_nodes_unless_all_and_info_lists_a_nodes_interfaces(graph, ros):
    ros.node('_habits_hidden_probe')                  # a hidden node, in this test's process
    nodes = ['/bilateral_controller', '/operator', '/recorder', '/translator',
             '/leader/sim_robot', '/follower/sim_robot']
    listed = until_listed(['node', 'list'], nodes)
    assert set(nodes) <= set(listed.stdout.splitlines()), listed.stdout
    assert '_habits_hidden_probe' not in listed.stdout, listed.stdout
    assert 'mo2mo_node_' not in listed.stdout, listed.stdout        # its own node
    every = until_listed(['node', 'list', '--all'], nodes + ['/_habits_hidden_probe'])
    assert '/_habits_hidden_probe' in every.stdout.splitlines(), every.stdout

    info = mo2mo('node', 'info', '/operator')
    assert info.returncode == 0, info.stderr
    text = info.stdout
    for section in ('Subscribers', 'Publishers', 'Service Servers', 'Service Clients',
                    'Action Servers', 'Action Clients'):
        assert f'\n  {section}:' in text, text
    actions = text.split('  Action Servers:\n')[1].split('  Action Clients:')[0]
    assert '    /operator/write: mo2mo_msgs/action/WriteCharacter' in actions, text
    assert '    /leader/hand_wrench: geometry_msgs/msg/WrenchStamped' in text, text
    assert '_action' not in text, text
    hidden = mo2mo('node', 'info', '/operator', '--include-hidden')
    assert '/operator/write/_action/send_goal: mo2mo_msgs/action/WriteCharacter_SendGoal' in \
        hidden.stdout, hidden.stdout

    line = one_line_error(mo2mo('node', 'info', '/nobody', '--timeout', 5))
    assert 'no node /nobody in the graph' in line and '/operator' in line, line
