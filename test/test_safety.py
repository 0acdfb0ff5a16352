"""Safety: the controller's ~/replay refuses a trajectory that would hurt the robot (issue 13, item 2).

A trajectory that leaves the workspace, presses deeper into the paper than a brush compresses,
carries an implausible writing force, or moves implausibly fast (itself or in its ease-in) is
aborted before it starts, with a message naming the first offending sample, the axis and the
limit; nothing moves, and the controller keeps serving: a plausible stroke replays afterwards.
The graph is the shipped one (config/ parameter files): follower sim_robot and controller.
"""
from action_msgs.msg import GoalStatus
import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.parameter import Parameter

from mo2mo_msgs.action import Replay
from mo2mo_msgs.msg import RobotState
from mo2mo_ros.core.bag_io import write_motion
from mo2mo_ros.core.control import ControllerConfig
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.replay import TrajectoryLimits, build_replay_plan, check_trajectory
from mo2mo_ros.nodes.bilateral_controller import BilateralControllerNode
from mo2mo_ros.nodes.motion_copy_system import COMPONENTS, CONFIG_DIR
from mo2mo_ros.testing import wait_until

HOME = [0.1, 0.1, 0.02]
PERIOD = 1e-3
CONFIG = ControllerConfig()
LIMITS = TrajectoryLimits(CONFIG.workspace_min, CONFIG.workspace_max, max_force=10.0, max_speed=1.0)


def stroke(n=400, speed=0.05, z=-0.001, fz=-1.5):
    """A plausible stroke: pressed 1 mm into the paper with 1.5 N, along x at 5 cm/s."""
    t = np.arange(n) * PERIOD
    position = np.tile([HOME[0], HOME[1], z], (n, 1))
    position[:, 0] += speed * t
    force = np.tile([0.0, 0.0, fz], (n, 1))
    return Motion(t, position, force)


def with_sample(motion, index, position=None, force=None, hold=False):
    """motion with sample index (and, with hold, every later one) changed."""
    position_array, force_array = motion.position.copy(), motion.force.copy()
    rows = slice(index, None) if hold else slice(index, index + 1)
    for array, values in ((position_array, position), (force_array, force)):
        if values is not None:
            for axis, value in enumerate(values):
                if value is not None:
                    array[rows, axis] = value
    return Motion(motion.t, position_array, force_array)


def beyond_the_edge():
    """Slides out of the workspace at 0.5 m/s, slow enough for the speed limit."""
    motion = stroke(speed=0.5)
    first = int(np.flatnonzero(motion.position[:, 0] > CONFIG.workspace_max[0])[0])
    return motion, first


# (name, motion, goal ease-in [s] or 0, words the refusal must contain)
def bad_cases():
    edge, first = beyond_the_edge()
    return [
        ('far away', Motion(np.arange(300) * PERIOD, np.tile([10.0, 10.0, 0.02], (300, 1)),
                            np.zeros((300, 3))), 0.0,
         ['sample 0 ', 'x = 10 m', 'workspace maximum 0.21 m']),
        ('off the edge', edge, 0.0,
         [f'sample {first} ', 'x = ', 'workspace maximum 0.21 m']),
        ('through the paper', with_sample(stroke(), 200, position=(None, None, -0.5), hold=True), 0.0,
         ['sample 200 ', 'z = -0.5 m', 'workspace minimum -0.015 m', 'paper']),
        ('crushing force', with_sample(stroke(), 300, force=(None, None, -1e6)), 0.0,
         ['sample 300 ', 'force z = -1e+06 N', 'replay force limit 10 N']),
        ('a jump', with_sample(stroke(), 250, position=(HOME[0] + 0.05, None, None), hold=True), 0.0,
         ['sample 250 ', 'speed x = ', 'replay speed limit 1 m/s']),
        ('a rushed ease-in', stroke(), 0.01,
         ['ease-in of 0.01 s', 'speed z', 'replay speed limit 1 m/s', 'ease_in_duration']),
    ]


# --- the check itself (ROS-free) --------------------------------------------------------------
def test_a_plausible_stroke_passes_and_each_bad_trajectory_is_refused_naming_its_sample():
    check_trajectory(stroke(), LIMITS)
    build_replay_plan(stroke(), HOME, PERIOD, limits=LIMITS)
    for name, motion, ease_in, words in bad_cases():
        with pytest.raises(ValueError) as refused:
            build_replay_plan(motion, HOME, PERIOD, ease_in=ease_in or 1.0, limits=LIMITS)
        for word in words:
            assert word in str(refused.value), (name, str(refused.value))


def test_the_earliest_offending_sample_is_named_whatever_its_kind():
    motion = with_sample(with_sample(stroke(), 120, force=(12.0, None, None)), 80,
                         position=(None, 0.3, None))
    with pytest.raises(ValueError, match='sample 80 .*y = 0.3 m is above the workspace maximum'):
        check_trajectory(motion, LIMITS)
    with pytest.raises(ValueError, match='sample 120 .*force x = 12 N exceeds'):
        check_trajectory(with_sample(stroke(), 120, force=(12.0, None, None)), LIMITS)
    with pytest.raises(ValueError, match='force z = nan N is not finite'):
        check_trajectory(with_sample(stroke(), 5, force=(None, None, np.nan)), LIMITS)


def test_the_ease_out_lift_stays_inside_the_workspace():
    top = CONFIG.workspace_max[2]
    motion = with_sample(stroke(), 0, position=(None, None, top - 0.002), hold=True)
    plan = build_replay_plan(motion, [HOME[0], HOME[1], top - 0.002], PERIOD, lift=0.01, limits=LIMITS)
    assert plan.position[:, 2].max() <= top + 1e-12
    assert plan.position[-1, 2] == pytest.approx(top)


def test_limits_must_be_possible():
    for values in (dict(max_force=0.0), dict(max_speed=-1.0), dict(max_force=np.inf)):
        with pytest.raises(ValueError):
            TrajectoryLimits(CONFIG.workspace_min, CONFIG.workspace_max, **values)
    with pytest.raises(ValueError, match='workspace_min'):
        TrajectoryLimits(CONFIG.workspace_max, CONFIG.workspace_min)


# --- over ROS: the shipped controller and follower -------------------------------------------
def shipped(ros, component, **overrides):
    """One node of the robot loop from its parameters file in config/, as motion_copy_system
    builds it, spinning on the harness."""
    name, node_class, params_file, namespace = next(c for c in COMPONENTS if c[0] == component)
    node = node_class(context=ros.context,
                      cli_args=['--ros-args', '--params-file', str(CONFIG_DIR / params_file),
                                '-r', f'__ns:={namespace}'],
                      parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    ros.add_nodes([node])
    return node


def send(probe, client, goal, timeout):
    """(final status, result) of one replay goal."""
    assert client.wait_for_server(timeout_sec=10)
    future = client.send_goal_async(goal)
    wait_until(future.done, 10, what='goal response')
    handle = future.result()
    assert handle.accepted
    result = handle.get_result_async()
    wait_until(result.done, timeout, what='replay result')
    return result.result().status, result.result().result


def test_replay_refuses_what_would_hurt_the_robot_nothing_moves_and_it_keeps_serving(ros, tmp_path):
    shipped(ros, 'follower', home=HOME)
    controller = shipped(ros, 'controller', robots=['follower'], mode='idle')
    assert controller.get_parameter('replay_max_force').value == 10.0    # config/, as shipped
    probe = ros.node('safety_probe')
    states, virtual_leader = [], []
    probe.create_subscription(RobotState, '/follower/state',
                              lambda m: states.append(np.array(m.position)), 10000)
    probe.create_subscription(RobotState, '/motion/virtual_leader', virtual_leader.append, 10000)
    client = ActionClient(probe, Replay, '/bilateral_controller/replay')
    wait_until(lambda: len(states) > 200, 30, what='the follower loop to run')
    rest = states[-1]

    for name, motion, ease_in, words in bad_cases():
        bag = write_motion(tmp_path / name.replace(' ', '_'), motion)
        status, result = send(probe, client, Replay.Goal(trajectory_bag=str(bag),
                                                         ease_in_duration=ease_in), 30)
        assert status == GoalStatus.STATUS_ABORTED, (name, status, result.message)
        assert not result.success
        assert str(bag) in result.message, result.message
        for word in words:
            assert word in result.message, (name, result.message)
        assert controller.mode == 'idle' and controller.replay is None
    # nothing moved: no virtual leader was ever published, the follower rested where it was
    count = len(states)
    wait_until(lambda: len(states) > count + 100, 30, what='the loop to keep running')
    assert not virtual_leader
    assert np.abs(np.array(states[-2000:]) - rest).max() < 2e-4

    # and the controller still serves: a plausible stroke replays, pressed on the paper
    bag = write_motion(tmp_path / 'stroke', stroke())
    status, result = send(probe, client, Replay.Goal(trajectory_bag=str(bag), ease_in_duration=0.5), 120)
    assert status == GoalStatus.STATUS_SUCCEEDED and result.success, result.message
    assert virtual_leader
    assert max(result.rms_position_error) < 2e-3, result.rms_position_error


def test_replay_limits_are_parameters_and_impossible_ones_are_refused(ros):
    node = ros.add(BilateralControllerNode, parameter_overrides=[
        Parameter('replay_max_force', value=3.0), Parameter('replay_max_speed', value=0.2)])
    assert (node.replay_limits.max_force, node.replay_limits.max_speed) == (3.0, 0.2)
    np.testing.assert_array_equal(node.replay_limits.workspace_max, node.config.workspace_max)
    with pytest.raises(ValueError, match='force z = -4 N exceeds the replay force limit 3 N'):
        node.validated_replay_plan(stroke(fz=-4.0), HOME, 1.0)
    with pytest.raises(ValueError, match='speed x = 0.5 m/s .* replay speed limit 0.2 m/s'):
        node.validated_replay_plan(stroke(speed=0.5), HOME, 1.0)
    for name in ('replay_max_force', 'replay_max_speed'):
        with pytest.raises(ValueError, match=name):
            BilateralControllerNode(context=ros.context, namespace='refused',
                                    parameter_overrides=[Parameter(name, value=-1.0)])
