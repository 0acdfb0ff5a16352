"""check-driver (tools/check_driver.py) against real drivers over DDS: the MuJoCo sim_robot passes
every point of docs/driver_contract.md; a driver that answers late, one that publishes millimetres,
one whose stamp is frozen, one whose /tf is frozen and one without /tf each fail, naming the
point."""
import time

import pytest
from rclpy.parameter import Parameter

from mo2mo_ros.nodes.sim_robot import SimRobotNode
from mo2mo_ros.tools.check_driver import main

HOME = [0.145, 0.055, 0.02]


def driver(ros, fault=None):
    node = ros.add(SimRobotNode, namespace='follower', parameter_overrides=[
        Parameter('role', value='follower'), Parameter('home', value=HOME)])
    fill = node._state_msg.fill
    if fault == 'frozen stamp':
        node._state_msg.fill = lambda stamp, p, v, f: fill(0, p, v, f)
    elif fault == 'millimetres':
        node._state_msg.fill = lambda stamp, p, v, f: fill(stamp, p * 1e3, v * 1e3, f)
    elif fault == 'frozen tf':      # the joints' transforms always stamped 0
        tf_message = node.tf_message
        node.tf_message = lambda stamp, position: tf_message(0, position)
    elif fault == 'no tf':
        node.publish_tf = lambda position: None
    elif fault == 'late':
        publish = node.publish_state

        def late():
            time.sleep(0.08)
            publish()
        node.publish_state = late
    return node


def check(capsys, periods):
    code = main(['--role', 'follower', '--periods', str(periods), '--timeout', '20'])
    out = capsys.readouterr().out
    return code, {line.split(':')[0][6:]: line[:4] for line in out.splitlines()
                  if line[:4] in ('PASS', 'FAIL')}, out


def test_the_mujoco_driver_passes_every_point(ros, capsys):
    driver(ros)
    code, points, out = check(capsys, 200)
    assert code == 0, out
    assert len(points) >= 18 and set(points.values()) == {'PASS'}, out
    for point in ('robot_description published (latched URDF)',
                  '/tf_static places follower/base_link under world',
                  '/tf joint frames stamped like the states, advancing',
                  "TF frames are robot_description's links, namespaced"):
        assert points[point] == 'PASS', out


def test_a_driver_with_a_frozen_stamp_fails(ros, capsys):
    driver(ros, 'frozen stamp')
    code, points, out = check(capsys, 50)
    assert code == 1 and points['stamp not frozen'] == 'FAIL', out
    assert points['state advances with the commands'] == 'FAIL', out


def test_a_driver_in_millimetres_fails(ros, capsys):
    driver(ros, 'millimetres')
    code, points, out = check(capsys, 50)
    assert code == 1, out
    assert points['position in metres, within the joint ranges'] == 'FAIL', out
    assert points['stamps advance by the control period'] == 'PASS', out   # only the units


def test_a_late_driver_fails(ros, capsys):
    driver(ros, 'late')
    code, points, out = check(capsys, 30)
    assert code == 1, out
    assert points['next state within max latency of its command'] == 'FAIL', out
    assert points['position in metres, within the joint ranges'] == 'PASS', out


@pytest.mark.parametrize('fault', ['frozen tf', 'no tf'])
def test_a_driver_with_a_frozen_or_missing_tf_fails(ros, capsys, fault):
    driver(ros, fault)
    code, points, out = check(capsys, 50)
    assert code == 1, out
    assert points['/tf joint frames stamped like the states, advancing'] == 'FAIL', out
    assert points['stamp not frozen'] == 'PASS', out                  # only the TF
    assert points['/tf_static places follower/base_link under world'] == 'PASS', out
    # the moving joints' frames are missing from TF without /tf; frozen, they are there
    frames = "TF frames are robot_description's links, namespaced"
    assert points[frames] == ('FAIL' if fault == 'no tf' else 'PASS'), out
