"""Lying drivers: the real MuJoCo sim_robot node with one lie injected at its ROS interface.

    with NodeHarness() as ros:
        node = lying_driver(ros, 'force in mN', role='follower')
        ...   # python -m mo2mo_ros.tools.check_driver --role follower must FAIL, naming the lie

Each lie is what a hardware driver gets wrong at the interface the controller reads
(mo2mo_msgs/RobotState on <ns>/state, RobotCommand on <ns>/command, docs/driver_contract.md):
the robot underneath stays the honest simulation, so only the lie differs from the honest
driver (`lying_driver(ros, None)`). LIES maps each name to the function that injects it into a
constructed SimRobotNode; tests parametrize over it (test/red_team/test_lying_drivers.py).
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np
from rclpy.parameter import Parameter

from mo2mo_ros.nodes.sim_robot import SimRobotNode

#: [m] the tests' home (the shipped config's): x, y, z of the brush tip
HOME = (0.145, 0.055, 0.02)
SWAP_XY = [1, 0, 2]


def _state(node: SimRobotNode, lie: Callable) -> None:
    """lie(stamp, p, v, f) -> (stamp, p, v, f) on every RobotState the node publishes."""
    fill = node._state_msg.fill
    node._state_msg.fill = lambda stamp, p, v, f: fill(*lie(stamp, np.asarray(p), np.asarray(v),
                                                            np.asarray(f)))


def _command(node: SimRobotNode, lie: Callable) -> None:
    """lie(msg) changes each RobotCommand in place before the node takes it."""
    on_command = node.on_command

    def take(msg):
        lie(msg)
        on_command(msg)
    node.on_command = take
    # the subscription holds the bound method it was made with: make it call the lie
    node.command_sub.callback = take


def velocity_sign(node):
    _state(node, lambda s, p, v, f: (s, p, -v, f))


def force_sign(node):
    _state(node, lambda s, p, v, f: (s, p, v, -f))


def force_in_mn(node):
    _state(node, lambda s, p, v, f: (s, p, v, f * 1e3))


def force_in_kgf(node):
    _state(node, lambda s, p, v, f: (s, p, v, f / 9.80665))


def xy_swapped(node):
    _state(node, lambda s, p, v, f: (s, p[SWAP_XY], v[SWAP_XY], f[SWAP_XY]))


def xy_swapped_commands_too(node):
    """Swapped consistently both ways: the state's x is the robot's y, and so is the command's."""
    xy_swapped(node)

    def swap(msg):
        force = list(msg.force)
        msg.force = [force[1], force[0], force[2]]
    _command(node, swap)


def z_offset(node, offset: float = 0.04):
    _state(node, lambda s, p, v, f: (s, p + np.array([0.0, 0.0, offset]), v, f))


def every_4th_state_late(node, delay: float = 0.15):
    """Every 4th period's state is published `delay` late (its re-announcements are not)."""
    publish = node.publish_state
    sent = set()

    def late():
        stamp = node.stamp_ns
        if stamp not in sent and (stamp // node.period_ns) % 4 == 0:
            time.sleep(delay)
        sent.add(stamp)
        publish()
    node.publish_state = late


def every_state_late(node, delay: float = 0.08):
    publish = node.publish_state

    def late():
        time.sleep(delay)
        publish()
    node.publish_state = late


def stamps_late(node, late_ns: int = 40_000_000):
    """States stamped 40 ms after the instant they were sampled (its clock, /clock, is right);
    the driver takes a command stamped with the state's stamp as its period's, so it runs on."""
    _state(node, lambda s, p, v, f: (s + late_ns, p, v, f))

    def back(msg):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp:   # stamp 0: zero force now
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp - late_ns,
                                                                    1_000_000_000)
    _command(node, back)


def readings_stale(node, stale_ns: int = 40_000_000):
    """Each state carries the reading of 40 ms before its stamp (a buffered drive bus)."""
    readings = {}

    def stale(s, p, v, f):
        readings.setdefault(s, (p.copy(), v.copy(), f.copy()))
        old = readings.get(s - stale_ns) or readings[min(readings)]
        return (s, *old)
    _state(node, stale)


def millimetres(node):
    _state(node, lambda s, p, v, f: (s, p * 1e3, v * 1e3, f))


def frozen_stamp(node):
    _state(node, lambda s, p, v, f: (0, p, v, f))


def frozen_tf(node):
    tf_message = node.tf_message
    node.tf_message = lambda stamp, position: tf_message(0, position)


def no_tf(node):
    node.publish_tf = lambda position: None


#: the lies the check must catch (issue 29 item 6), each with the words its FAIL line names
LIES: dict[str, Callable] = {
    'velocity sign': velocity_sign,
    'force sign': force_sign,
    'force in mN': force_in_mn,
    'force in kgf': force_in_kgf,
    'x and y swapped': xy_swapped,
    'x and y swapped, commands too': xy_swapped_commands_too,
    'z offset 40 mm': z_offset,
    'every 4th state 150 ms late': every_4th_state_late,
    'stamps 40 ms late': stamps_late,
    'readings 40 ms stale': readings_stale,
    # earlier rounds' (test/test_check_driver.py)
    'late': every_state_late,
    'millimetres': millimetres,
    'frozen stamp': frozen_stamp,
    'frozen tf': frozen_tf,
    'no tf': no_tf,
}


def lying_driver(ros, lie: str | None, role: str = 'follower', home=HOME,
                 parameters: list[Parameter] = ()) -> SimRobotNode:
    """A sim_robot of `role` in /<role> on the harness `ros`, with the lie `lie` (None: honest)."""
    node = ros.add(SimRobotNode, namespace=role, parameter_overrides=[
        Parameter('role', value=role), Parameter('home', value=list(home)), *parameters])
    if lie is not None:
        LIES[lie](node)
    return node
