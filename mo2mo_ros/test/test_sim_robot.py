"""sim_robot over ROS: lockstep waits for its command, pause / step / reset, real-time pacing
with the command timeout, the published state as its sensors read it; untrusted inputs (NaN,
infinite, huge) made safe, no non-finite state published, a bounded ~/step."""
import time

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger

from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_msgs.srv import StepSimulation
from mo2mo_ros.robots.robot_model import BrushRobot, SensorConfig
from mo2mo_ros.nodes.sim_robot import SimRobotNode
from mo2mo_ros.testing import wait_until

HOME = [0.1, 0.1, 0.02]


def start_follower(ros, **params):
    values = dict(role='follower', home=HOME, **params)
    ros.add(SimRobotNode, namespace='follower',
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
    probe = ros.node('sim_probe')
    states = []
    probe.create_subscription(RobotState, '/follower/state', states.append, 1000)
    command = probe.create_publisher(RobotCommand, '/follower/command', 100)
    ros.wait_for_publishers(probe, '/follower/state')
    wait_until(lambda: states, 10, what='the first state')
    return probe, states, command


def stamp_ns(state):
    return state.header.stamp.sec * 1_000_000_000 + state.header.stamp.nanosec


def test_lockstep_advances_only_on_the_matching_command(ros):
    probe, states, command = start_follower(ros, republish_period=0.05)
    wait_until(lambda: len(states) >= 3, 10, what='re-announced states')
    assert {stamp_ns(s) for s in states} == {0}           # no command: time stands still
    ros.wait_for_subscribers(probe, '/follower/command')
    for k in range(5):
        msg = RobotCommand()
        msg.header.stamp.nanosec = k * 1_000_000
        msg.force = [0.0, 0.0, 0.3 * 9.81]
        command.publish(msg)
        wait_until(lambda: stamp_ns(states[-1]) == (k + 1) * 1_000_000, 10,
                   what=f'period {k + 1}')
    stale = RobotCommand()                               # a command for a past period is ignored
    command.publish(stale)
    count = len(states)
    wait_until(lambda: len(states) > count, 10, what='a re-announced state')
    assert stamp_ns(states[-1]) == 5_000_000


def test_pause_step_and_reset_services(ros):
    probe, states, command = start_follower(ros)
    pause = probe.create_client(SetBool, '/follower/sim_robot/pause')
    step = probe.create_client(StepSimulation, '/follower/sim_robot/step')
    reset = probe.create_client(Trigger, '/follower/sim_robot/reset')
    refused = ros.call(step, StepSimulation.Request(periods=10))
    assert not refused.success and 'pause' in refused.message
    assert ros.call(pause, SetBool.Request(data=True)).success
    answer = ros.call(step, StepSimulation.Request(periods=250))
    assert answer.success
    wait_until(lambda: stamp_ns(states[-1]) == 250_000_000, 10, what='250 stepped periods')
    # no command: the brush fell 0.25 s under gravity
    assert states[-1].position[2] < HOME[2] - 0.005
    assert ros.call(reset, Trigger.Request()).success
    wait_until(lambda: np.allclose(states[-1].position, HOME), 10, what='the home pose')
    assert stamp_ns(states[-1]) == 250_000_000              # reset keeps time monotonic


def test_realtime_mode_paces_itself_and_times_out_commands(ros):
    probe, states, command = start_follower(ros, sync_mode='realtime', command_timeout=0.02)
    wait_until(lambda: len(states) > 300, 20, what='real-time states')
    stamps = np.array([stamp_ns(s) for s in states])
    assert np.all(np.diff(stamps) == 1_000_000)              # one period per state, no command
    # with no command for longer than the timeout the actuators give zero force: it falls
    # onto the paper and rests there on its contact force (about m g)
    wait_until(lambda: states[-1].position[2] < 0.0, 30, what='the brush to reach the paper')
    wait_until(lambda: abs(states[-1].external_force[2] - 0.3 * 9.81) < 0.3, 30,
               what='the brush to rest on the paper')


def test_published_state_is_the_sensors_reading_and_ideal_sensors_the_ground_truth(ros):
    # the same commands to a robot with the default sensors and to one with ideal sensors
    states = {'follower': {}, 'ideal': {}}
    for ns, ideal in (('follower', False), ('ideal', True)):
        ros.add(SimRobotNode, namespace=ns, parameter_overrides=[
            Parameter(k, value=v) for k, v in dict(role='follower', home=HOME, publish_clock=False,
                                                   ideal_sensors=ideal).items()])
    probe = ros.node('sensor_probe')
    commands = {}
    for ns, by_stamp in states.items():
        probe.create_subscription(RobotState, f'/{ns}/state',
                                  lambda m, s=by_stamp: s.setdefault(stamp_ns(m), m), 1000)
        commands[ns] = ros.publisher(probe, RobotCommand, f'/{ns}/command')
    wait_until(lambda: all(0 in s for s in states.values()), 10, what='the first states')
    truth = BrushRobot(with_paper=True, home=HOME)
    substeps = int(round(1e-3 / truth.timestep))
    n, true_states = 200, [np.concatenate([truth.position, truth.velocity, truth.external_force])]
    for k in range(n):
        msg = RobotCommand()
        msg.header.stamp.nanosec = k * 1_000_000
        msg.force = [3.0 * np.sin(0.05 * k), -2.0, 0.3 * 9.81 + 1.0]   # moves x, y and z
        for publisher in commands.values():
            publisher.publish(msg)
        wait_until(lambda: all((k + 1) * 1_000_000 in s for s in states.values()), 10,
                   what=f'period {k + 1}')
        truth.step(np.array(msg.force), None, substeps)
        true_states.append(np.concatenate([truth.position, truth.velocity, truth.external_force]))

    def rows(ns):
        by_stamp = states[ns]
        return np.array([np.concatenate([by_stamp[j * 1_000_000].position,
                                         by_stamp[j * 1_000_000].velocity,
                                         by_stamp[j * 1_000_000].external_force])
                         for j in range(n + 1)])
    measured, ideal = rows('follower'), rows('ideal')
    assert np.array_equal(ideal, np.array(true_states))      # ideal sensors: the ground truth
    assert np.ptp(ideal[:, :3], axis=0).min() > 1e-4         # it moved on every axis
    counts = measured[:, :3] / 1e-6                          # encoder: whole 1 um counts
    assert np.abs(counts - np.round(counts)).max() < 1e-6
    noise = SensorConfig()
    error = np.abs(measured[:, :3] - ideal[:, :3])
    assert error.max() < 0.5e-6 + 5 * noise.encoder_noise
    assert error.max() > 0                                   # and not the ground truth
    np.testing.assert_allclose(measured[1:, 3:6], np.diff(measured[:, :3], axis=0) / 1e-3,
                               rtol=1e-9, atol=1e-12)       # velocity: the counts' difference
    force_error = measured[:, 6:] - ideal[:, 6:]
    assert np.abs(force_error).max() < 5 * noise.force_noise
    assert 0.5 * noise.force_noise < force_error.std() < 1.5 * noise.force_noise


# --- untrusted inputs (issue 13, item 7) ----------------------------------------------------
GRAVITY_Z = 0.3 * 9.81
ACTUATOR_LIMIT = 60.0      # the model's ctrlrange
MAX_HAND_FORCE = 50.0      # sim_robot's default max_hand_force


def rosout_log(probe):
    logs = []
    probe.create_subscription(Log, '/rosout', logs.append, 1000)
    return logs


def safe(values, limit):
    """What the sim must apply for a command: zero force if any part is not finite, else clamped."""
    values = np.asarray(values, dtype=float)
    return np.zeros(3) if not np.isfinite(values).all() else np.clip(values, -limit, limit)


def sensed(values, sensor_range):
    """What the sim must apply for a hand force reading: zero force if any part is not finite or
    beyond the sensor's range (a fault), else the reading."""
    values = np.asarray(values, dtype=float)
    faulty = not np.isfinite(values).all() or np.abs(values).max() > sensor_range
    return np.zeros(3) if faulty else values


def test_non_finite_and_huge_inputs_are_made_safe_and_the_lockstep_goes_on(ros):
    """A NaN or infinite command or hand wrench stamped for the period is that period's input
    replaced by zero force (the loop advances, no stall), a huge command is clamped to the actuator
    limit and a hand force beyond the sensor's range (max_hand_force) is a fault, zero force as a
    NaN is: the leader moves exactly as a MuJoCo model given the safe inputs, every published
    state is finite, and each kind of bad input is logged."""
    ros.add(SimRobotNode, namespace='leader', parameter_overrides=[
        Parameter(k, value=v) for k, v in dict(role='leader', home=HOME, ideal_sensors=True,
                                               lockstep_inputs=['command', 'hand']).items()])
    probe = ros.node('input_probe')
    logs = rosout_log(probe)
    received, by_stamp = [], {}

    def on_state(msg):
        received.append(msg)
        by_stamp.setdefault(stamp_ns(msg), msg)
    probe.create_subscription(RobotState, '/leader/state', on_state, 1000)
    command = ros.publisher(probe, RobotCommand, '/leader/command')
    hand = ros.publisher(probe, WrenchStamped, '/leader/hand_wrench')
    wait_until(lambda: 0 in by_stamp, 10, what='the first state')

    nan, inf = float('nan'), float('inf')
    bad = {   # period: (command, hand force); the other periods get a small plausible input
        5: (None, [nan, 0.0, 0.0]),
        8: ([inf, 0.0, GRAVITY_Z], None),
        11: (None, [1e9, -1e9, 0.0]),
        14: ([0.0, -1e9, GRAVITY_Z], None),
        17: ([nan, nan, nan], [-inf, 0.0, 0.0]),
        20: ([1e300, -inf, 0.0], [0.0, 0.0, 1e308]),
    }
    truth = BrushRobot(with_paper=False, home=HOME)
    substeps = int(round(1e-3 / truth.timestep))
    expected = [np.concatenate([truth.position, truth.velocity, truth.external_force])]
    n = 30
    for k in range(n):
        force = [0.5 * np.sin(0.3 * k), 0.2, GRAVITY_Z]
        hand_force = [0.3, -0.2 * np.cos(0.2 * k), 0.1]
        force, hand_force = (b if b is not None else d for b, d in zip(bad.get(k, (None, None)),
                                                                        (force, hand_force)))
        c = RobotCommand()
        c.header.stamp.nanosec = k * 1_000_000
        c.force = [float(v) for v in force]
        w = WrenchStamped()
        w.header.stamp.nanosec = k * 1_000_000
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = (float(v) for v in hand_force)
        command.publish(c)
        hand.publish(w)
        # the loop never stalls on a bad input: the next period comes at once
        wait_until(lambda: (k + 1) * 1_000_000 in by_stamp, 5, what=f'period {k + 1}')
        truth.step(safe(force, ACTUATOR_LIMIT), sensed(hand_force, MAX_HAND_FORCE), substeps)
        expected.append(np.concatenate([truth.position, truth.velocity, truth.external_force]))

    rows = np.array([np.concatenate([by_stamp[j * 1_000_000].position, by_stamp[j * 1_000_000].velocity,
                                     by_stamp[j * 1_000_000].external_force]) for j in range(n + 1)])
    assert np.array_equal(rows, np.array(expected))
    assert all(np.isfinite(np.concatenate([m.position, m.velocity, m.external_force])).all()
               for m in received)
    # no jump (a NaN hand wrench used to reset MuJoCo to (0, 0, 0), 15 cm away)
    assert np.abs(np.diff(rows[:, :3], axis=0)).max() < 1e-3
    assert np.abs(rows[:, :3] - HOME).max() < 5e-3
    # the 1e9 N reading was a fault: no hand force acted at period 11 (was clamped to 50 N)
    np.testing.assert_allclose(rows[12, 6:8], [0.0, 0.0], atol=1e-9)
    wanted = ('non-finite command', 'non-finite hand force', 'beyond the actuator limit',
              'beyond the sensor range max_hand_force')
    wait_until(lambda: all(any(w in m.msg and m.level == Log.WARN for m in logs) for w in wanted), 10,
               what=f'a warning for each of {wanted}')


def test_a_hand_force_beyond_the_sensor_range_is_a_fault_and_the_leader_stays(ros):
    """Issue 19 item 7: a 1e9 N hand wrench held for 300 periods was clamped to max_hand_force
    (50 N) and applied, and the leader ran into its end stop at ~2 m/s. A reading beyond the
    sensor's range is a fault: zero hand force, as for a NaN; the leader stays where gravity
    compensation holds it, and the fault is logged and counted."""
    node = ros.add(SimRobotNode, namespace='leader', parameter_overrides=[
        Parameter(k, value=v) for k, v in dict(role='leader', home=HOME, ideal_sensors=True,
                                               lockstep_inputs=['command', 'hand']).items()])
    probe = ros.node('range_probe')
    logs = rosout_log(probe)
    by_stamp = {}
    probe.create_subscription(RobotState, '/leader/state',
                              lambda m: by_stamp.setdefault(stamp_ns(m), m), 1000)
    command = ros.publisher(probe, RobotCommand, '/leader/command')
    hand = ros.publisher(probe, WrenchStamped, '/leader/hand_wrench')
    wait_until(lambda: 0 in by_stamp, 10, what='the first state')
    n = 300
    for k in range(n):
        c = RobotCommand()
        c.header.stamp.sec, c.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        c.force = [0.0, 0.0, GRAVITY_Z]
        w = WrenchStamped()
        w.header.stamp = c.header.stamp
        w.wrench.force.x, w.wrench.force.z = 1e9, -1e9 if k % 2 else 51.0
        command.publish(c)
        hand.publish(w)
        wait_until(lambda: (k + 1) * 1_000_000 in by_stamp, 5, what=f'period {k + 1}')
    last = by_stamp[n * 1_000_000]
    assert np.abs(np.asarray(last.position) - HOME).max() < 1e-3, list(last.position)
    assert np.abs(np.asarray(last.velocity)).max() < 1e-2, list(last.velocity)
    assert node.out_of_range_inputs == n and node.clamped_inputs == 0
    wait_until(lambda: any('beyond the sensor range' in m.msg and 'a fault' in m.msg
                           and m.level == Log.WARN for m in logs), 10, what='the fault warning')
    # and no live set makes such a reading a force to act on again: the range has a ceiling
    result = node.set_parameters([Parameter('max_hand_force', value=1e9)])[0]
    assert not result.successful and 'max_hand_force' in result.reason
    assert node.max_hand_force == MAX_HAND_FORCE


def test_a_state_that_is_not_finite_is_never_published(ros):
    """Whatever breaks the physics (poked here: a NaN velocity in MuJoCo's state), no NaN state
    reaches the controller; an error says why, and publishing resumes once the state is finite."""
    node = ros.add(SimRobotNode, namespace='follower', parameter_overrides=[
        Parameter(k, value=v) for k, v in dict(role='follower', home=HOME, ideal_sensors=True,
                                               republish_period=0.01).items()])
    probe = ros.node('nan_probe')
    logs = rosout_log(probe)
    states = []
    probe.create_subscription(RobotState, '/follower/state', states.append, 1000)
    wait_until(lambda: len(states) >= 3, 10, what='re-announced states')
    node.robot.data.qvel[0] = np.nan
    wait_until(lambda: any('is not finite' in m.msg and m.level == Log.ERROR for m in logs), 10,
               what='the non-finite state error')
    count = len(states)
    time.sleep(0.2)                       # 20 re-announcement periods
    assert len(states) <= count + 1       # at most one in flight when the state broke
    node.robot.data.qvel[0] = 0.0
    wait_until(lambda: len(states) > count + 5, 10, what='publishing to resume')
    assert all(np.isfinite(np.concatenate([m.position, m.velocity, m.external_force])).all()
               for m in states)


def test_step_refuses_more_than_max_step_periods_and_keeps_serving(ros):
    probe, states, command = start_follower(ros)
    pause = probe.create_client(SetBool, '/follower/sim_robot/pause')
    step = probe.create_client(StepSimulation, '/follower/sim_robot/step')
    assert ros.call(pause, SetBool.Request(data=True)).success
    for periods in (10**7, 2**32 - 1, 100001):
        started = time.monotonic()
        answer = ros.call(step, StepSimulation.Request(periods=periods))
        assert time.monotonic() - started < 5.0
        assert not answer.success
        assert str(periods) in answer.message and 'max_step_periods' in answer.message
        assert '100000' in answer.message
    assert stamp_ns(states[-1]) == 0                       # nothing stepped
    answer = ros.call(step, StepSimulation.Request(periods=20))
    assert answer.success, answer.message
    wait_until(lambda: stamp_ns(states[-1]) == 20_000_000, 10, what='20 stepped periods')


def test_step_and_hand_limits_are_parameters_and_impossible_values_are_refused(ros):
    probe, states, command = start_follower(ros, max_step_periods=50)
    pause = probe.create_client(SetBool, '/follower/sim_robot/pause')
    step = probe.create_client(StepSimulation, '/follower/sim_robot/step')
    assert ros.call(pause, SetBool.Request(data=True)).success
    assert not ros.call(step, StepSimulation.Request(periods=51)).success
    assert ros.call(step, StepSimulation.Request(periods=50)).success
    for name, value in (('max_step_periods', 0), ('max_hand_force', -1.0), ('max_hand_force', 0.0),
                        ('max_hand_force', 1e9)):
        with pytest.raises(ValueError, match=name):
            SimRobotNode(context=ros.context, namespace='refused',
                         parameter_overrides=[Parameter('role', value='leader'),
                                              Parameter(name, value=value)])
