"""Issue 30, "every refusal reaches the user with its reason and the fix": what the CLI can check
it checks before the call, naming what is allowed (a skill: expert | non-expert, non_expert too;
a character the operator knows; a bag folder that is a bag, holding the topic asked for); a goal
the graph refuses anyway is said with the server's reason (the operator logs it on /rosout: a
rejection carries none), not the goal's repr; a refused or failed `replay --record` (and a refused
`write --record`) prints no `bag:` and leaves no bag, so that the retry under the same name is
not refused because the bag exists; `translate` without a model names the CLI's --model.

Real parts: `mo2mo up`'s graph in its own processes on the test run's private DDS domain, the
installed `mo2mo` console script in subprocesses, a goal of this test's own sent over DDS, MCAP
bags written by mo2mo_ros.bags and read back from disk."""
from __future__ import annotations


import numpy as np
import pytest

from mo2mo_msgs.action import WriteCharacter
from rclpy.action import ActionClient

from mo2mo_ros.cli.reasons import logger_name, reason_in
from mo2mo_ros.cli.verbs.write import skill_name
from mo2mo_ros.bags import write_motion
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.robots.robot_model import HOME
from mo2mo_ros.testing import wait_until
from mo2mo_ros.testing.cli_graph import up_graph

from test_cli import HANG_S, mo2mo, one_line_error, real_time_factor


# ----------------------------------------------------------------------------------------------
# ROS-free: the skill's spellings, the reason found in a log
# ----------------------------------------------------------------------------------------------

def test_a_skill_is_taken_in_either_spelling_and_anything_else_names_the_allowed():
    assert skill_name('expert') == 'expert'
    assert skill_name('non-expert') == skill_name('non_expert') == 'non-expert'
    assert skill_name('ideal_expert') == 'ideal-expert'     # the ceiling's writer, never a skill label
    with pytest.raises(Exception, match="unknown skill 'novice': give expert, non-expert, ideal-expert"):
        skill_name('novice')


def test_the_servers_own_reason_is_found_in_its_log():
    logs = [('operator', 'write refused: old'), ('pair2.operator', 'write refused: other pair'),
            ('bilateral_controller', 'write refused: not the operator'),
            ('operator', 'writing x'), ('operator', 'write refused: already writing')]
    assert logger_name('/', 'operator') == 'operator'
    assert logger_name('/pair2', 'operator') == 'pair2.operator'
    assert reason_in(logs, 'operator', ('write refused:',)) == 'already writing'
    assert reason_in(logs, 'pair2.operator', ('write refused:',)) == 'other pair'
    assert reason_in(logs, 'recorder', ('write refused:',)) is None


def test_bad_input_is_refused_before_any_graph_is_looked_for(tmp_path):
    non_expert = mo2mo('write', '木', '--skill', 'novice', timeout=120)
    line = one_line_error(non_expert, code=2)
    assert "unknown skill 'novice': give expert, non-expert, ideal-expert" in line, line
    assert 'WriteCharacter_Goal' not in non_expert.stderr
    for verb in ('replay', 'translate'):
        line = one_line_error(mo2mo(verb, tmp_path / 'nothing', '--timeout', 1, timeout=120))
        assert f'no bag {tmp_path / "nothing"}' in line, line
    (tmp_path / 'folder').mkdir()
    line = one_line_error(mo2mo('replay', tmp_path / 'folder', '--timeout', 1, timeout=120))
    assert 'is no rosbag2 folder (no metadata.yaml)' in line, line


# ----------------------------------------------------------------------------------------------
# On a graph `mo2mo up` started
# ----------------------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    out = tmp_path_factory.mktemp('refusals_graph')
    with up_graph(out) as (_, status):
        yield out, real_time_factor(status)


def forceful_trajectory(path) -> None:
    """A leader trajectory the controller refuses: 50 N pressed, above replay_max_force (10 N)."""
    t = np.arange(1000) * 1e-3
    position = np.tile(HOME, (len(t), 1))
    force = np.zeros_like(position)
    force[:, 2] = -50.0
    write_motion(path, Motion(t, position, force, {'skill': 'generated'}))


def test_an_unknown_character_is_refused_naming_where_to_look(graph):
    line = one_line_error(mo2mo('write', 'zzz', '--record', '--bag', 'zzz_bag'))
    assert "cannot write 'zzz': unknown character 'zzz'" in line, line
    assert '`mo2mo characters` lists them' in line, line
    out, _ = graph
    assert not (out / 'bags' / 'zzz_bag').exists()


def test_a_write_the_operator_refuses_says_its_reason_and_leaves_no_bag(graph, ros):
    out, rtf = graph
    probe = ros.node('refusals_probe')
    writer = ActionClient(probe, WriteCharacter, '/operator/write')
    assert writer.wait_for_server(timeout_sec=60)
    sent = writer.send_goal_async(WriteCharacter.Goal(character='ei', skill='expert', seed=1))
    wait_until(sent.done, 60, what='the operator to answer this test\'s goal')
    handle = sent.result()
    assert handle.accepted
    try:
        # the operator is writing this test's goal: a second one is rejected, 'already writing'
        refused = mo2mo('write', '十', '--record', '--bag', 'refused_write',
                        timeout=HANG_S + 30 / max(rtf, 0.01))
        line = one_line_error(refused)
        assert line == "mo2mo write: write of '十' refused: already writing", line
        assert 'bag' not in refused.stdout, refused.stdout
        assert not (out / 'bags' / 'refused_write').exists()
    finally:
        cancelled = handle.cancel_goal_async()
        wait_until(cancelled.done, 60, what='the cancel of this test\'s goal')
        ended = handle.get_result_async()
        wait_until(ended.done, HANG_S, what='the end of this test\'s goal')


def test_a_failed_replay_says_the_controllers_reason_prints_no_bag_and_leaves_none(
        graph, tmp_path):
    out, rtf = graph
    trajectory = tmp_path / 'forceful'
    forceful_trajectory(trajectory)
    for attempt in (1, 2):   # the retry under the same name is refused for the same reason
        replay = mo2mo('replay', trajectory, '--record', 'refused_replay',
                       timeout=HANG_S + 30 / max(rtf, 0.01))
        line = one_line_error(replay)
        assert line.startswith(f"mo2mo replay: replay failed: cannot replay '{trajectory}': "), \
            (attempt, line)
        assert 'force' in line and 'bag already exists' not in line, (attempt, line)
        assert 'bag' not in replay.stdout, (attempt, replay.stdout)
        assert not (out / 'bags' / 'refused_replay').exists(), attempt
    line = one_line_error(mo2mo('replay', trajectory, '--topic', 'motion/follower'))
    assert f'{trajectory} has no topic motion/follower (--topic; it has: /motion/leader)' in line


def test_translate_without_a_model_names_the_clis_model_option(graph, tmp_path):
    bag = tmp_path / 'forceful'
    forceful_trajectory(bag)
    line = one_line_error(mo2mo('translate', bag))
    assert line.startswith('mo2mo translate: translator: no model: give one with --model '), line
    assert 'mo2mo up --model' in line, line
