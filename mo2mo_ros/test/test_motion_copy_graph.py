"""The motion-copying system as a node graph: real nodes in-process over DDS, lockstep MuJoCo.

The robot loop is composed as motion_copy_system composes it (config/ parameter files). The
operator writes through the leader in bilateral mode (transparency), the saved leader motion is
written to a bag, and the controller's replay action reproduces it with the follower alone.
"""
import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from mo2mo_msgs.action import Replay, WriteCharacter
from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_msgs.srv import SetMode
from mo2mo_ros.bags import write_motion
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.nodes.bilateral_controller import BilateralControllerNode
from mo2mo_ros.nodes.motion_copy_system import compose
from mo2mo_ros.testing import GraphWatch, wait_until

HOME = [0.145, 0.055, 0.02]


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


class StateLog:
    """Collects RobotState messages of one topic as arrays, one row per stamp: a state
    re-announced while its answer is awaited (often, on a loaded machine) repeats its period's
    sample and is kept once."""

    def __init__(self, node, topic):
        self.by_stamp = {}
        self.active = True
        node.create_subscription(RobotState, topic, self._on_msg, 1000)

    def _on_msg(self, msg):
        if self.active:
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            self.by_stamp.setdefault(stamp, np.concatenate([[stamp * 1e-9], msg.position,
                                                            msg.external_force]))

    @property
    def rows(self):
        return [self.by_stamp[k] for k in sorted(self.by_stamp)]

    def clear(self):
        self.by_stamp = {}

    def array(self):
        return np.array(self.rows)

    def motion(self):
        a = self.array()
        return Motion(a[:, 0], a[:, 1:4], a[:, 4:7])


def run_action(ros, client, goal, timeout, watch=None):
    """Send a goal and wait for its result; with a GraphWatch, fail fast on a stalled loop."""
    assert client.wait_for_server(timeout_sec=10)
    wait = watch.wait if watch else lambda future, timeout, what: (
        wait_until(future.done, timeout, what=what), future.result())[1]
    handle = (watch.send_goal(client, goal, 10) if watch else
              wait(client.send_goal_async(goal), 10, 'goal response'))
    assert handle.accepted
    return wait(handle.get_result_async(), timeout, 'action result').result


@pytest.fixture
def graph(ros):
    """The composed robot loop, ready: (probe node, state logs, GraphWatch)."""
    ros.add_nodes(compose(ros.context, overrides={'leader': {'home': HOME},
                                                  'follower': {'home': HOME}}))
    probe = ros.node('graph_probe')
    watch = GraphWatch(probe)
    logs = {topic: StateLog(probe, topic)
            for topic in ('/leader/state', '/follower/state', '/motion/leader',
                          '/motion/virtual_leader')}
    watch.wait_ready(60)
    # ready is latched; the probe's own subscriptions may still be discovering (over 30 s at load 15)
    wait_until(lambda: len(logs['/follower/state'].rows) > 50, 120, what='lockstep to run')
    probe.watch = watch
    return probe, logs


def test_bilateral_writing_is_transparent_then_motion_copy_reproduces_it(ros, graph, tmp_path):
    probe, logs = graph
    for log in logs.values():
        log.clear()
    result = run_action(ros, ActionClient(probe, WriteCharacter, '/operator/write'),
                        WriteCharacter.Goal(character='ju', skill='expert', seed=3), timeout=120,
                        watch=probe.watch)
    assert result.success, result.message
    for log in logs.values():
        log.active = False
    leader, follower = logs['/leader/state'].array(), logs['/follower/state'].array()
    # lockstep: both robots report the same periods
    _, in_leader, in_follower = np.intersect1d(leader[:, 0], follower[:, 0], return_indices=True)
    assert len(in_leader) > 0.99 * max(len(leader), len(follower)) > 4000
    leader, follower = leader[in_leader], follower[in_follower]
    n = len(follower)
    position_rms = np.sqrt(np.mean((leader[:, 1:4] - follower[:, 1:4]) ** 2, axis=0))
    assert follower[:, 6].max() > 1.0, 'the follower never pressed on the paper'
    assert position_rms.max() < 1e-3, position_rms       # follower tracks the leader (< 1 mm rms)
    # Action = reaction while writing: the hand's force balances the paper's. (In free pen-up
    # travel f_l + f_f is the force that accelerates both robots' nominal masses.)
    writing = follower[:, 6] > 0.1
    force_rms = np.sqrt(np.mean((leader[writing, 4:7] + follower[writing, 4:7]) ** 2, axis=0))
    print('position rms [mm]', position_rms * 1e3, 'force rms while writing [N]', force_rms)
    assert force_rms[2] < 0.5, force_rms
    # laterally the hand also accelerates 2 x 1.2 kg (x) and 2 x 0.7 kg (y) of nominal mass
    assert force_rms[:2].max() < 1.5, force_rms

    saved = logs['/motion/leader'].motion()
    bag = write_motion(tmp_path / 'demo', saved)
    for topic in ('/follower/state', '/motion/virtual_leader'):
        logs[topic].clear()
        logs[topic].active = True
    replay = run_action(ros, ActionClient(probe, Replay, '/bilateral_controller/replay'),
                        Replay.Goal(trajectory_bag=str(bag)), timeout=120, watch=probe.watch)
    assert replay.success, replay.message
    assert replay.duration == pytest.approx(saved.duration, abs=0.01)
    print('replay rms position [mm]', np.asarray(replay.rms_position_error) * 1e3,
          'rms |f_saved + f_follower| [N]', replay.rms_force_error)
    assert max(replay.rms_position_error) < 2e-3, replay.rms_position_error
    # In free travel the saved leader force is the hand's push on both robots' masses, which the
    # follower alone does not balance: the force error is bounded loosely laterally, tightly in z.
    assert replay.rms_force_error[2] < 0.6, replay.rms_force_error
    assert max(replay.rms_force_error) < 3.0, replay.rms_force_error

    # The follower's replay, aligned to the bilateral recording from the first period of the
    # saved trajectory (the first virtual leader sample), then one saved sample per period
    logs['/follower/state'].active = False
    replayed = logs['/follower/state'].array()
    first = logs['/motion/virtual_leader'].array()[0, 0]
    replayed = replayed[replayed[:, 0] >= first - 1e-6][:n]
    m = min(len(replayed), n)
    position_rms = np.sqrt(np.mean((replayed[:m, 1:4] - follower[:m, 1:4]) ** 2, axis=0))
    fz_rms = np.sqrt(np.mean((replayed[:m, 6] - follower[:m, 6]) ** 2))
    assert position_rms.max() < 1e-3, position_rms
    assert fz_rms < 0.5, fz_rms
    # ends at rest, lifted, with zero force (the last 100 readings: 0.02 N sensor noise each)
    assert abs(np.mean(np.array(logs['/follower/state'].rows[-100:])[:, 6])) < 0.01


def test_controller_refuses_bad_requests_and_keeps_serving(ros, graph, tmp_path):
    probe, logs = graph
    set_mode = probe.create_client(SetMode, '/bilateral_controller/set_mode')
    answer = ros.call(set_mode, SetMode.Request(mode='dance'))
    assert not answer.success and 'unknown mode' in answer.message

    replay = run_action(ros, ActionClient(probe, Replay, '/bilateral_controller/replay'),
                        Replay.Goal(trajectory_bag=str(tmp_path / 'missing')), timeout=30)
    assert not replay.success and 'missing' in replay.message

    stop = ros.call(probe.create_client(Trigger, '/bilateral_controller/estop'), Trigger.Request())
    assert stop.success
    answer = ros.call(set_mode, SetMode.Request(mode='bilateral'))   # latched: resume first
    assert not answer.success and answer.message.startswith('e-stop latched'), answer.message
    resume = ros.call(probe.create_client(Trigger, '/bilateral_controller/resume'),
                      Trigger.Request())
    assert resume.success and 'e-stop released' in resume.message, resume.message
    answer = ros.call(set_mode, SetMode.Request(mode='bilateral'))
    assert answer.success and answer.mode == 'bilateral'
    count = len(logs['/follower/state'].rows)
    wait_until(lambda: len(logs['/follower/state'].rows) > count + 100, 20,
               what='the loop to keep running after e-stop and resume')


def test_watchdog_zeroes_the_force_when_the_states_stop(ros):
    # on sim time, as shipped: /clock stops with the states, and the watchdog must still fire
    ros.add(BilateralControllerNode, parameter_overrides=params(watchdog_periods=100,
                                                                use_sim_time=True))
    probe = ros.node('watchdog_probe')
    clock = probe.create_publisher(Clock, '/clock', 10)
    commands = []
    probe.create_subscription(RobotCommand, '/follower/command',
                              lambda m: commands.append((m.header.stamp.sec, m.header.stamp.nanosec,
                                                         list(m.force))), 100)
    publishers = {role: probe.create_publisher(RobotState, f'/{role}/state', 100)
                  for role in ('leader', 'follower')}
    ros.wait_for_subscribers(probe, '/follower/state')
    ros.wait_for_publishers(probe, '/follower/command')
    for k in range(1, 50):
        for publisher in publishers.values():
            state = RobotState()
            state.header.stamp.nanosec = k * 1_000_000
            state.position = [0.1, 0.1, 0.02]
            publisher.publish(state)
        clock.publish(Clock(clock=state.header.stamp))
    wait_until(lambda: any(c[1] > 0 for c in commands), 10, what='bilateral commands')
    # the robots go silent: after 100 periods (0.1 s) the controller zeroes the force and idles
    wait_until(lambda: commands and commands[-1] == (0, 0, [0.0, 0.0, 0.0]), 10,
               what='the watchdog zero-force command')
    answer = ros.call(probe.create_client(SetMode, '/bilateral_controller/set_mode'),
                      SetMode.Request(mode='idle'))
    assert answer.mode == 'idle'


def test_every_mode_change_keeps_the_robots_in_step_and_writing_works_after_each(ros, graph,
                                                                                 tmp_path):
    """idle, bilateral, e-stop, bilateral, motion copy, bilateral: both robots stay at the same
    period (they used to drift apart in idle and stall bilateral for good), and the operator
    writes after each return to bilateral."""
    probe, logs = graph
    watch = probe.watch
    set_mode = probe.create_client(SetMode, '/bilateral_controller/set_mode')
    estop = probe.create_client(Trigger, '/bilateral_controller/estop')
    resume = probe.create_client(Trigger, '/bilateral_controller/resume')   # ends an e-stop's latch
    write = ActionClient(probe, WriteCharacter, '/operator/write')
    replay_client = ActionClient(probe, Replay, '/bilateral_controller/replay')
    short = Motion(np.arange(0, 1.0, 1e-3), np.tile(HOME, (1000, 1)), np.zeros((1000, 3)))
    bag = write_motion(tmp_path / 'still', short)

    def periods_advance(n=300):
        start = len(logs['/follower/state'].rows)
        wait_until(lambda: len(logs['/follower/state'].rows) > start + n, 60,
                   what=f'{n} more periods')
        watch.check()

    def in_step():
        leader = logs['/leader/state'].array()[-1, 0]
        follower = logs['/follower/state'].array()[-1, 0]
        return abs(leader - follower) <= 1.5e-3   # at most the period in flight

    steps = [
        ('idle', lambda: ros.call(set_mode, SetMode.Request(mode='idle')).success),
        ('e-stop', lambda: ros.call(estop, Trigger.Request()).success),
        ('motion copy', lambda: run_action(ros, replay_client, Replay.Goal(trajectory_bag=str(bag)),
                                           120, watch=watch).success),
    ]
    for seed, (name, leave_bilateral) in enumerate(steps):
        assert leave_bilateral(), name
        periods_advance()
        assert ros.call(resume, Trigger.Request()).success
        assert ros.call(set_mode, SetMode.Request(mode='bilateral')).mode == 'bilateral'
        periods_advance()
        wait_until(in_step, 10, what=f'leader and follower at the same period after {name}')
        result = run_action(ros, write, WriteCharacter.Goal(character='ju', skill='expert',
                                                            seed=seed), 180, watch=watch)
        assert result.success, (name, result.message)
    assert watch.ready and not watch.pending   # (a starved machine may pause it; it ran again)


def test_an_estop_during_the_ease_in_reports_no_replayed_time(ros, graph, tmp_path):
    probe, logs = graph
    still = Motion(np.arange(0, 0.5, 1e-3), np.tile(HOME, (500, 1)), np.zeros((500, 3)))
    client = ActionClient(probe, Replay, '/bilateral_controller/replay')
    assert client.wait_for_server(timeout_sec=10)
    goal = Replay.Goal(trajectory_bag=str(write_motion(tmp_path / 'still', still)),
                       ease_in_duration=3.0)
    handle = probe.watch.send_goal(client, goal, 10)
    assert handle.accepted
    wait_until(lambda: len(logs['/follower/state'].rows) > 0, 10, what='states')
    start = len(logs['/follower/state'].rows)
    wait_until(lambda: len(logs['/follower/state'].rows) > start + 200, 30, what='the ease-in')
    estop = probe.create_client(Trigger, '/bilateral_controller/estop')
    assert ros.call(estop, Trigger.Request()).success
    result = probe.watch.wait(handle.get_result_async(), 30, 'replay result').result
    assert not result.success and 'interrupted' in result.message
    assert result.duration == 0.0
