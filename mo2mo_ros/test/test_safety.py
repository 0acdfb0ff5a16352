"""Safety: the controller's ~/replay refuses a trajectory that would hurt the robot (issue 13, item 2).

A trajectory that leaves the workspace, presses deeper into the paper than a brush compresses,
carries an implausible writing force, or moves or accelerates implausibly fast (itself or in its
ease-in) is aborted before it starts, with a message naming the first offending sample, the axis
and the limit; nothing moves, and the controller keeps serving: a plausible stroke replays
afterwards. While a replay runs it is held to the same envelope (limits lowered mid-replay
bind at once: the reference slows, the force beyond gravity is clamped). The graph is the
shipped one (config/ parameter files): follower sim_robot and controller.
"""
from dataclasses import replace

from action_msgs.msg import GoalStatus
import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.parameter import Parameter

from mo2mo_msgs.action import Replay
from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_ros.bags import write_motion
from mo2mo_ros.control.law import GRAVITY, BilateralController, ControllerConfig
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.replay import (TrajectoryLimits, acceleration, build_replay_plan,
                                   check_trajectory)
from mo2mo_ros.robots.robot_model import BrushRobot, PaperContact
from mo2mo_ros.core.paths import config_dir
from mo2mo_ros.nodes.bilateral_controller import MIN_EASE_IN, BilateralControllerNode
from mo2mo_ros.nodes.motion_copy_system import COMPONENTS
from mo2mo_ros.testing import wait_until

HOME = [0.1, 0.1, 0.02]
PERIOD = 1e-3
CONFIG = ControllerConfig()
LIMITS = TrajectoryLimits(CONFIG.workspace_min, CONFIG.workspace_max, max_force=10.0, max_speed=1.0,
                          max_acceleration=30.0)
GRAVITY_Z = CONFIG.gravity_axis_mass * GRAVITY


def stroke(n=400, speed=0.05, z=-0.001, fz=-1.5, ramp=0.0):
    """A plausible stroke: pressed 1 mm into the paper with 1.5 N, along x at 5 cm/s (reached
    over `ramp` s from rest)."""
    t = np.arange(n) * PERIOD
    position = np.tile([HOME[0], HOME[1], z], (n, 1))
    position[:, 0] += speed * np.where(t < ramp, t**2 / (2 * max(ramp, PERIOD)), t - ramp / 2)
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
    """Slides out of the workspace at 0.5 m/s (from rest over 50 ms: 10 m/s^2), slow enough for
    the speed and acceleration limits."""
    motion = stroke(speed=0.5, ramp=0.05)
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
        # from the ease-in's rest to 0.7 m/s at once: 70 m/s^2 over the first 10 ms
        ('a flying start', stroke(speed=0.7), 0.0,
         ['sample 5 ', 'acceleration x = 35 m/s^2', 'starting from rest',
          'replay acceleration limit 30 m/s^2']),
        ('a shake', shaken(), 0.0,
         ['sample 1', 'acceleration y = ', 'over the 20 ms up to it)',
          'replay acceleration limit 30 m/s^2']),
    ]


def shaken():
    """stroke() with y shaking 1 mm at 50 Hz from sample 100 on: 0.31 m/s, under the speed
    limit, but ~40 m/s^2."""
    motion = stroke()
    position = motion.position.copy()
    t = motion.t[100:] - motion.t[100]
    position[100:, 1] += 1e-3 * np.sin(2 * np.pi * 50 * t)
    return Motion(motion.t, position, motion.force)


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


def test_acceleration_is_over_10_ms_windows_from_and_to_rest():
    # a steady stroke accelerates only where it leaves and comes back to rest: 5 cm/s in 10 ms
    a = acceleration(stroke())
    assert np.abs(a[25:-1]).max() < 1e-9
    assert a[:25, 0].max() == pytest.approx(5.0) and a[-1, 0] == pytest.approx(-5.0)
    # 1 um encoder counts are not acceleration: +-1 count of jitter is 0.02 m/s^2, not 2
    jitter = stroke(speed=0.0)
    jitter.position[::2, 0] += 1e-6
    assert np.abs(acceleration(jitter)[20:-1]).max() <= 0.02 + 1e-9
    # a parabola at 3 m/s^2, sampled unevenly, reads 3 m/s^2 inside (linear interpolation
    # between samples <= 2 ms apart: within 1.5 um, 0.06 m/s^2)
    t = np.cumsum(np.r_[0.0, np.random.default_rng(0).uniform(2e-4, 2e-3, 999)])
    p = np.c_[1.5 * t**2, 0 * t, 0 * t]
    inside = (t > 0.03) & (t < t[-1] - 0.03)
    np.testing.assert_allclose(acceleration(Motion(t, p, 0 * p))[inside, 0], 3.0, atol=0.06)


def test_limits_must_be_possible():
    for values in (dict(max_force=0.0), dict(max_speed=-1.0), dict(max_force=np.inf),
                   dict(max_acceleration=0.0), dict(max_acceleration=np.nan)):
        with pytest.raises(ValueError):
            TrajectoryLimits(CONFIG.workspace_min, CONFIG.workspace_max, **values)
    with pytest.raises(ValueError, match='workspace_min'):
        TrajectoryLimits(CONFIG.workspace_max, CONFIG.workspace_min)


# --- the envelope while a replay runs (ROS-free) ----------------------------------------------
def test_a_validated_plan_passes_the_reference_limiter_unchanged():
    for motion in (stroke(), stroke(speed=0.5, ramp=0.05, n=150), shaken()):
        plan = build_replay_plan(motion, [HOME[0] - 0.02, HOME[1], 0.03], PERIOD, ease_in=0.5,
                                 limits=replace(LIMITS, max_acceleration=1e3))
        while not plan.done:
            expected = plan.sample()
            given = plan.limited_sample(LIMITS.max_speed, PERIOD)
            assert all(np.array_equal(a, b) for a, b in zip(given, expected))
            plan.advance()
        assert plan.limited_periods == 0


def test_the_reference_never_moves_faster_than_the_speed_limit_and_catches_up():
    still = Motion(np.arange(300) * PERIOD, np.tile(HOME, (300, 1)), np.zeros((300, 3)))
    plan = build_replay_plan(still, [HOME[0] - 0.03, HOME[1], HOME[2]], PERIOD, ease_in=0.1,
                             limits=LIMITS)   # 3 cm in 0.1 s: 0.56 m/s at its peak
    given = []
    while not plan.done:
        given.append(plan.limited_sample(0.1, PERIOD))
        plan.advance()
    position = np.array([g[0] for g in given])
    velocity = np.array([g[1] for g in given])
    assert np.abs(np.diff(position, axis=0)).max() <= 0.1 * PERIOD * (1 + 1e-9)
    assert np.abs(velocity).max() <= 0.1
    assert plan.limited_periods > 200                    # 3 cm at 0.1 m/s: 0.3 s
    np.testing.assert_array_equal(position[-1], plan.position[-1])   # caught up, then exact


def replay_offline(motion, lower_at, lowered, ease_in=0.5):
    """A replay as the controller steps it (limited_sample, envelope) on a MuJoCo follower, the
    limits replaced by `lowered` from trajectory sample `lower_at` on: per period (trajectory
    index, force beyond gravity compensation, true velocity, enveloped)."""
    robot = BrushRobot(True, PaperContact(stiffness=1000.0, damping=10.0, friction=0.3), home=HOME)
    law = BilateralController(CONFIG)
    plan = build_replay_plan(motion, robot.position, PERIOD, ease_in=ease_in, limits=LIMITS)
    limits, log = LIMITS, []
    while not plan.done:
        if plan.index == plan.trajectory_start + lower_at:
            limits = lowered
        p, v, f = plan.limited_sample(limits.max_speed, PERIOD)
        tau = law.step_motion_copy(robot.position, p, v, f, envelope=limits)
        log.append(np.concatenate([[plan.index - plan.trajectory_start], tau - law.gravity,
                                   robot.velocity, [law.last_saturation.envelope]]))
        plan.advance()
        robot.step(tau, None, int(round(PERIOD / robot.timestep)))
    return np.array(log), plan


def test_limits_lowered_while_a_replay_runs_bind_at_once():
    """A stroke at 15 cm/s, validated; 0.2 s into it the envelope drops to 5 cm/s and 2 N: from
    the next period no force beyond gravity exceeds 2 N, and the follower is down to 5 cm/s
    within 0.1 s (braking at 2 N on 1.2 kg), however far the plan runs ahead."""
    lowered = replace(LIMITS, max_speed=0.05, max_force=2.0)
    log, plan = replay_offline(stroke(n=600, speed=0.15, ramp=0.05), 200, lowered)
    before, after = log[log[:, 0] < 200], log[log[:, 0] >= 200]
    assert not before[:, 7].any()                           # the limiter waited
    assert np.abs(before[:, 1]).max() > 4.0                 # the stroke needed more than 2 N
    assert np.abs(after[:, 1:4]).max() <= 2.0 + 1e-12
    assert after[:, 7].any() and plan.limited_periods > 0
    assert np.abs(after[after[:, 0] >= 300, 4:7]).max() < 0.05 * 1.05


# --- over ROS: the shipped controller and follower -------------------------------------------
def shipped(ros, component, **overrides):
    """One node of the robot loop from its parameters file in config/, as motion_copy_system
    builds it, spinning on the harness."""
    name, node_class, params_file, namespace = next(c for c in COMPONENTS if c[0] == component)
    node = node_class(context=ros.context,
                      cli_args=['--ros-args', '--params-file', str(config_dir() / params_file),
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
        if 0 < ease_in < MIN_EASE_IN:   # the node refuses it before any plan (issue 19)
            words = [f'ease_in_duration {ease_in:g} s is shorter than the {MIN_EASE_IN:g} s']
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
    assert node.replay_limits.max_acceleration == 30.0
    assert node.set_parameters([Parameter('replay_max_acceleration', value=4.0)])[0].successful
    with pytest.raises(ValueError, match=r'acceleration x = .* starting from rest.* limit 4 m/s\^2'):
        node.validated_replay_plan(stroke(), HOME, 1.0)
    with pytest.raises(ValueError, match='ease_in_duration 3600 s is longer than the 60 s'):
        node.validated_replay_plan(stroke(), HOME, 3600.0)
    for name in ('replay_max_force', 'replay_max_speed', 'replay_max_acceleration'):
        with pytest.raises(ValueError, match=name):
            BilateralControllerNode(context=ros.context, namespace='refused',
                                    parameter_overrides=[Parameter(name, value=-1.0)])


def test_a_replay_is_held_to_limits_lowered_while_it_runs(ros, tmp_path):
    """Over DDS, as shipped: a 15 cm/s stroke passes validation and starts; 0.2 s into it the
    envelope is set to 5 cm/s and 2 N (live parameters). Every command answering a later period
    stays within gravity +- 2 N, the follower is down to 5 cm/s within 0.1 s, the result says it
    was held; with the limits back, the next replay needs no holding."""
    shipped(ros, 'follower', home=HOME)
    controller = shipped(ros, 'controller', robots=['follower'], mode='idle')
    probe = ros.node('envelope_probe')
    commands, states, virtual_leader = [], [], []

    def stamp(msg):
        return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    probe.create_subscription(RobotCommand, '/follower/command',
                              lambda m: commands.append((stamp(m), np.array(m.force))), 10000)
    probe.create_subscription(RobotState, '/follower/state',
                              lambda m: states.append((stamp(m), np.array(m.velocity))), 10000)
    probe.create_subscription(RobotState, '/motion/virtual_leader', virtual_leader.append, 10000)
    client = ActionClient(probe, Replay, '/bilateral_controller/replay')
    assert client.wait_for_server(timeout_sec=10)
    wait_until(lambda: len(states) > 100, 30, what='the follower loop to run')

    fast = write_motion(tmp_path / 'fast', stroke(n=600, speed=0.15, ramp=0.05))
    future = client.send_goal_async(Replay.Goal(trajectory_bag=str(fast), ease_in_duration=0.5))
    wait_until(future.done, 10, what='goal response')
    result = future.result().get_result_async()
    wait_until(lambda: len(virtual_leader) >= 200, 30, what='0.2 s of the trajectory')
    lowered = [Parameter('replay_max_speed', value=0.05), Parameter('replay_max_force', value=2.0)]
    assert all(r.successful for r in controller.set_parameters(lowered))
    with controller.lock:
        boundary = controller.last_stamp['follower']     # answered with the old limits
    wait_until(result.done, 60, what='replay result')
    answer = result.result().result
    assert answer.success, answer.message
    assert 'held to the replay envelope' in answer.message, answer.message

    gravity = np.array([0.0, 0.0, GRAVITY_Z])
    before = np.array([f for s, f in commands if 0 < s <= boundary]) - gravity
    after = np.array([f for s, f in commands if s > boundary]) - gravity
    assert np.abs(before[:, 0]).max() > 3.0           # the stroke did need more than 2 N
    assert len(after) > 500 and np.abs(after).max() <= 2.0 + 1e-9
    settled = np.array([v for s, v in states if s > boundary + 100_000_000])
    assert len(settled) > 400
    assert np.abs(settled).max() < 0.05 * 1.05 + 2e-3, np.abs(settled).max(axis=0)  # + encoder noise

    restored = [Parameter('replay_max_speed', value=1.0), Parameter('replay_max_force', value=10.0)]
    assert all(r.successful for r in controller.set_parameters(restored))
    status, answer = send(probe, client, Replay.Goal(trajectory_bag=str(write_motion(
        tmp_path / 'plain', stroke())), ease_in_duration=0.5), 60)
    assert status == GoalStatus.STATUS_SUCCEEDED and answer.success, answer.message
    assert 'held' not in answer.message, answer.message
