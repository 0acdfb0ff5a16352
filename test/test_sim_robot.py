"""sim_robot over ROS: lockstep waits for its command, pause / step / reset, real-time pacing
with the command timeout, the published state as its sensors read it."""
import numpy as np
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger

from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_msgs.srv import StepSimulation
from mo2mo_ros.core.robot_model import BrushRobot, SensorConfig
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
        commands[ns] = probe.create_publisher(RobotCommand, f'/{ns}/command', 100)
        ros.wait_for_subscribers(probe, f'/{ns}/command')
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
