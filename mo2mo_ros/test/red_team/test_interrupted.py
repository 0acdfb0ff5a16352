"""Issue 29, item 3 (and item 10's `replay --ease-in nan`): the command line owns what it starts.

Ctrl-C (SIGINT) or SIGTERM of `mo2mo write --record` / `mo2mo replay --record` cancels the goal
and waits, bounded and saying so, for the robots to come to rest (the leader stops moving once
the CLI has exited); the bag of a trial that did not end is labelled cut short (custom_data
complete: "false", interrupted: <why>), which bags.bag_is_complete, the trial reader of a
resumed transfer / demo (client.console.trials_to_record) and train / evaluate all honour: a
resumed run records that trial again, training skips it saying why. The recorder labels a bag
so when ~/abandon stops it or it shuts down under a recording that ~/start began.
`mo2mo replay --ease-in` nan, inf or a negative duration is refused in one line (exit 2), not
replaced by the controller's default.

Real parts throughout: `mo2mo up`'s graph in its own processes, the installed `mo2mo` console
script on a pseudo-terminal, real signals, the recorder node over DDS, MCAP bags read back by
rosbags (an independent reader).
"""
import signal
import time

import numpy as np
import pytest

from diagnostic_msgs.msg import KeyValue
from mo2mo_msgs.msg import RobotState
from mo2mo_msgs.srv import StartRecording, StopRecording
from mo2mo_ros.client.console import Trial, trials_to_record
from mo2mo_ros.bags import (COMPLETE_LABEL, INTERRUPTED_LABEL, bag_cut_short, bag_is_complete,
                            cut_short_labels, cut_short_reason, read_labels, write_motion)
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.testing import wait_until
from mo2mo_ros.testing.cli_graph import up_graph

from test_bag_io import read_with_rosbags, typestore  # noqa: F401 (fixture)
from test_cli import HANG_S, OnTerminal, mo2mo, real_time_factor

#: [m] the leader at rest: its x moves less than this once the interrupted CLI has exited (the
#: issue's uncancelled hand drove it 5.5 cm in 6 s)
REST_SPAN_M = 0.003
#: [s of the leader's stamps] how long after the CLI's exit the leader is watched
WATCH_AFTER_S = 2.0


def a_motion(n: int = 300, rate_hz: float = 100.0) -> Motion:
    t = np.arange(n) / rate_hz
    position = np.stack([0.1 + 0.01 * np.sin(t), 0.1 + 0.01 * np.cos(t), 0.02 + 0 * t], axis=1)
    return Motion(t, position, np.zeros_like(position), {})


# ----------------------------------------------------------------------------------------------
# ROS-free: the label, the completeness check, the resume decision, training
# ----------------------------------------------------------------------------------------------

def test_a_bag_cut_short_is_no_trial_and_a_resumed_run_records_it_again(tmp_path, typestore,  # noqa: F811
                                                                       capsys):
    """A real MCAP bag labelled as the recorder labels one cut short: closed and readable by
    rosbags, yet bag_is_complete says False, trials_to_record (a resumed transfer or demo)
    returns its trial to record again, and training skips it with the reason."""
    from mo2mo_ros.tools.train import load_demonstrations
    bags = tmp_path / 'bags'
    whole, cut = Trial('expert', 1, 'ei'), Trial('non-expert', 1, 'ei')
    write_motion(bags / whole.bag_name, a_motion(), custom_data={'skill': 'expert', 'task': 'ei',
                                                                 'trial': '1'})
    write_motion(bags / cut.bag_name, a_motion(116), custom_data={
        'skill': 'non-expert', 'task': 'ei', 'trial': '1',
        **cut_short_labels('stopped by ~/abandon before its trial ended')})
    counts, _ = read_with_rosbags(typestore, bags / cut.bag_name)   # a closed, readable bag
    assert counts == {'/motion/leader': 116}, counts

    assert bag_is_complete(bags / whole.bag_name)
    assert not bag_is_complete(bags / cut.bag_name)
    assert 'stopped by ~/abandon' in bag_cut_short(bags / cut.bag_name)
    assert bag_cut_short(bags / whole.bag_name) is None
    assert trials_to_record([whole, cut], bags, redo=False) == [cut]

    found = load_demonstrations([bags / whole.bag_name, bags / cut.bag_name])
    assert len(found['expert']) == 1 and found['non-expert'] == [], found
    assert f'skipping {bags / cut.bag_name}: cut short (stopped by ~/abandon' in \
        capsys.readouterr().err

    # the label read as every reader reads custom_data: strings; anything but true is cut short
    assert cut_short_reason({}) is None and cut_short_reason({COMPLETE_LABEL: 'true'}) is None
    assert cut_short_reason({COMPLETE_LABEL: 'False'})
    assert cut_short_reason({COMPLETE_LABEL: 'maybe'})
    assert cut_short_reason({INTERRUPTED_LABEL: 'Ctrl-C'})   # a reason alone is enough


# ----------------------------------------------------------------------------------------------
# The recorder labels what it cut short
# ----------------------------------------------------------------------------------------------

def test_the_recorder_labels_a_bag_it_abandons_or_shuts_down_under(ros, tmp_path):
    """~/abandon stops the recording and labels its bag cut short; a recorder shut down under a
    recording that ~/start began does the same; its own labels cannot be given at ~/start."""
    from rclpy.parameter import Parameter
    from mo2mo_ros.nodes.recorder import ABANDONED_CUT, SHUTDOWN_CUT, RecorderNode
    recorder = ros.add(RecorderNode, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path)), Parameter('graph_scan_period', value=0.1),
        Parameter('topics', value=['/leader/state'])])
    probe = ros.node('probe')
    start = probe.create_client(StartRecording, '/recorder/start')
    abandon = probe.create_client(StopRecording, '/recorder/abandon')
    publisher = probe.create_publisher(RobotState, '/leader/state', 100)

    def record(name: str) -> None:
        answer = ros.call(start, StartRecording.Request(bag_name=name, skill='expert', task='ei',
                                                        trial=1))
        assert answer.success, answer.message
        ros.wait_for_subscribers(probe, '/leader/state')
        for i in range(50):
            msg = RobotState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1, i * 1_000_000
            publisher.publish(msg)
            time.sleep(0.002)
        wait_until(lambda: sum(recorder._bag.received.values()) >= 50, 30,
                   what='the recorder to take the states')

    record('abandoned')
    answer = ros.call(abandon, StopRecording.Request())
    assert answer.success and 'labelled cut short' in answer.message, answer.message
    labels = read_labels(tmp_path / 'abandoned')
    assert labels == {'skill': 'expert', 'task': 'ei', 'trial': 1, COMPLETE_LABEL: 'false',
                      INTERRUPTED_LABEL: ABANDONED_CUT}, labels
    assert not bag_is_complete(tmp_path / 'abandoned', '/leader/state')

    refused = ros.call(start, StartRecording.Request(bag_name='faked', trial=-1, labels=[
        KeyValue(key=COMPLETE_LABEL, value='true')]))
    assert not refused.success and "recorder's own" in refused.message, refused.message

    record('shut_down')
    recorder.close()            # what SIGINT / SIGTERM of the recorder's process runs
    assert read_labels(tmp_path / 'shut_down')[INTERRUPTED_LABEL] == SHUTDOWN_CUT
    assert not bag_is_complete(tmp_path / 'shut_down', '/leader/state')


# ----------------------------------------------------------------------------------------------
# The command line: no graph needed
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize('value', ['nan', 'inf', '-1'])
def test_replay_refuses_an_ease_in_that_is_no_finite_duration(tmp_path, value):
    bag = tmp_path / 'trajectory'
    write_motion(bag, a_motion())
    result = mo2mo('replay', bag, f'--ease-in={value}', '--timeout', 1, timeout=60)
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and '--ease-in' in lines[0] and 'finite' in lines[0], result.stderr


# ----------------------------------------------------------------------------------------------
# A real graph, real signals
# ----------------------------------------------------------------------------------------------

class LeaderTrace:
    """(stamp [s], x [m]) of every leader state, from a subscription in the test's harness."""

    def __init__(self, ros):
        self.samples = []
        node = ros.node('leader_watch')
        node.create_subscription(RobotState, '/leader/state', self._on_state, 1000)

    def _on_state(self, msg) -> None:
        self.samples.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                             msg.position[0]))

    def latest(self) -> float:
        return self.samples[-1][0] if self.samples else float('nan')

    def x_span(self, since: float) -> float:
        xs = [x for t, x in list(self.samples) if t >= since]
        return max(xs) - min(xs)


@pytest.mark.hang_guard(600)   # a graph's bring-up, three writings, a replay: ~200 s here
def test_an_interrupted_write_or_replay_cancels_its_goal_and_labels_its_bag_cut_short(
        ros, tmp_path, typestore):  # noqa: F811
    """SIGINT of `mo2mo write --record` about 1 s into the writing, SIGTERM of `mo2mo replay
    --record` once it runs: each cancels its goal, waits for the robots at rest (the leader's x
    then moves < REST_SPAN_M), exits 130, and leaves a bag labelled cut short."""
    out = tmp_path / 'graph'
    with up_graph(out) as (_, status):
        rtf = max(real_time_factor(status), 0.01)
        trace = LeaderTrace(ros)
        bags = out / 'bags'
        trial = Trial('expert', 1, 'ei')

        # 永 (about 8 s of writing): SIGINT once its bar says about 1 s of it is written
        write = OnTerminal('write', '永', '--skill', 'expert', '--record', '--bag', trial.bag_name)
        deadline = time.monotonic() + HANG_S + 20 / rtf
        while not any(p >= 12 for p in write.progress()) and write.process.poll() is None \
                and time.monotonic() < deadline:
            write.read()
        assert write.process.poll() is None, write.read()
        interrupted_at = trace.latest()
        write.process.send_signal(signal.SIGINT)
        code, shown, errors = write.finish(HANG_S + 60 / rtf)
        exited_at = trace.latest()
        assert code == 130, (code, shown, errors)
        assert 'Traceback' not in errors, errors
        assert 'cancelling the writing' in shown and 'writing cancelled' in shown, shown
        assert 'the robots are at rest' in shown, shown
        assert 'cut short' in shown, shown
        print('\n'.join(line for line in shown.splitlines() if '%' not in line))

        # the goal was cancelled: the leader stays where the hand held it after the CLI exited
        wait_until(lambda: trace.latest() >= exited_at + WATCH_AFTER_S, HANG_S + 10 / rtf,
                   what=f'{WATCH_AFTER_S} s of leader states after the exit')
        span = trace.x_span(exited_at)
        print(f'SIGINT at leader stamp {interrupted_at:.2f} s, exit at {exited_at:.2f} s '
              f'({exited_at - interrupted_at:.2f} s of loop time later), x moved '
              f'{span * 1e3:.2f} mm in the {WATCH_AFTER_S} s after the exit')
        assert span < REST_SPAN_M, f'the leader moved {span * 1e3:.1f} mm after the exit'

        # the bag: closed and readable, labelled cut short, never taken for the trial
        bag = bags / trial.bag_name
        counts, _ = read_with_rosbags(typestore, bag)
        assert counts['/motion/leader'] > 100, counts
        labels = read_labels(bag)
        assert labels['skill'] == 'expert' and labels[COMPLETE_LABEL] == 'false', labels
        assert labels[INTERRUPTED_LABEL], labels
        assert not bag_is_complete(bag)
        assert trials_to_record([trial], bags, redo=False) == [trial]
        # and the next write goes on as usual: nothing left running (no recording, no goal)
        again = mo2mo('write', '十', '--skill', 'expert', '--record', '--bag', 'after',
                      timeout=HANG_S + 60 / rtf)
        assert again.returncode == 0, again.stdout + again.stderr
        assert bag_is_complete(bags / 'after')

        # SIGTERM (what a process manager sends) of a recorded replay: the goal is cancelled,
        # the controller eases the follower out, the replay's bag is labelled cut short
        replay = OnTerminal('replay', bags / 'after', '--record', 'cut_replay')
        deadline = time.monotonic() + HANG_S + 30 / rtf
        while not any(0 < p for p in replay.progress()) and replay.process.poll() is None \
                and time.monotonic() < deadline:
            replay.read()
        assert replay.process.poll() is None, replay.read()
        replay.process.send_signal(signal.SIGTERM)
        code, shown, errors = replay.finish(HANG_S + 60 / rtf)
        assert code == 130, (code, shown, errors)
        assert 'Traceback' not in errors, errors
        assert 'replay cancelled: eased out and lifted' in shown, shown
        assert 'the robots are at rest' in shown and 'cut short' in shown, shown
        labels = read_labels(bags / 'cut_replay')
        assert labels['skill'] == 'generated' and labels[COMPLETE_LABEL] == 'false', labels
        assert not bag_is_complete(bags / 'cut_replay', '/motion/follower')
        assert mo2mo('mode').stdout.strip() == 'idle'      # a cancelled replay ends in idle

        # an e-stop latched: write and replay refused in one line with the controller's reason
        assert mo2mo('estop').returncode == 0
        for refused in (mo2mo('write', '十', '--skill', 'expert', timeout=HANG_S + 30 / rtf),
                        mo2mo('replay', bags / 'after', timeout=HANG_S + 30 / rtf)):
            lines = refused.stderr.strip().splitlines()
            assert refused.returncode == 1 and len(lines) == 1, (refused.returncode,
                                                                 refused.stderr)
            assert 'latched' in lines[0] and 'mo2mo mode bilateral' in lines[0], lines
        assert mo2mo('mode', 'bilateral').returncode == 0
