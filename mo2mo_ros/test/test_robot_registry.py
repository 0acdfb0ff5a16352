"""Robot drivers by name (robots/registry.py): a new driver is one class plus register_robot.

The driver added here is a pure-Python point mass per axis (the law's nominal mass and friction,
gravity on z), registered as 'point_mass' and built with make_robot; two of them close the
bilateral loop through the project's loop owner (control/loop.py ControlLoop around the law),
read -> update -> write each period, as the composed loop runs its MujocoRobots.
"""
from __future__ import annotations

import numpy as np
import pytest

from mo2mo_ros.control import BILATERAL, IDLE, BilateralController, ControlLoop, ControllerConfig, Outputs
from mo2mo_ros.control.law import GRAVITY
from mo2mo_ros.robots import (MUJOCO, ROBOTS, MujocoRobot, Robot, RobotKind, RobotReading, make_robot,
                              register_robot)
from mo2mo_ros.robots.robot import finite_clamped

PERIOD = 1e-3
START = (0.10, 0.10, 0.03)     # [m] in the controller's workspace, in free air


class PointMass(Robot):
    """A driver a user adds: m xdd = command + hand - m_g g e_z - B v per axis (semi-implicit
    Euler, one step a period). The hand [N] pushes the leader; write() checks and clamps."""

    def __init__(self, role: str, period: float, start=START, max_force: float = 40.0):
        config = ControllerConfig()
        self.role, self.period = role, float(period)
        self.mass, self.friction = config.nominal_mass.copy(), config.viscous_friction.copy()
        self.weight = np.array([0.0, 0.0, config.gravity_axis_mass * GRAVITY])
        self.limits = ((-max_force,) * 3, (max_force,) * 3)
        self.position, self.velocity = np.array(start, dtype=float), np.zeros(3)
        self.hand = np.zeros(3)
        self.stamp_ns, self.period_ns = 0, int(round(self.period * 1e9))

    def read(self) -> RobotReading:
        return RobotReading(self.stamp_ns, self.position.copy(), self.velocity.copy(), self.hand.copy())

    def write(self, command) -> str:
        force, problem = finite_clamped(command, *self.limits)
        acceleration = (force + self.hand - self.weight - self.friction * self.velocity) / self.mass
        self.velocity = self.velocity + acceleration * self.period
        self.position = self.position + self.velocity * self.period
        self.stamp_ns += self.period_ns
        return problem


@pytest.fixture
def point_mass():
    kind = register_robot(RobotKind('point_mass', 'a test: a pure-Python point mass', PointMass))
    try:
        yield kind
    finally:
        ROBOTS.pop('point_mass', None)


def run_loop(robots: dict, mode: str, periods: int, hand) -> tuple[ControlLoop, list]:
    """`periods` periods of read -> ControlLoop.update -> write, the hand on the leader."""
    answers = {}

    class Direct(Outputs):
        def command(self, role, stamp_ns, force, observer):
            answers[role] = force

    loop = ControlLoop(BilateralController(ControllerConfig(period=PERIOD)), outputs=Direct(),
                       sync_duration=0.0)
    loop.set_mode(mode)
    robots['leader'].hand = np.asarray(hand, dtype=float)
    stamps = []
    for robot in robots.values():
        robot.connect()
    for k in range(periods):
        readings = {role: robot.read() for role, robot in robots.items()}
        stamps.append(readings['leader'].stamp_ns)
        loop.update(readings['leader'].stamp_ns, {r: s.position for r, s in readings.items()},
                    now=k * PERIOD)
        for role, robot in robots.items():
            assert robot.write(answers[role]) == '', f'the law asked the {role} beyond its limit'
    for robot in robots.values():
        robot.close()
    return loop, stamps


def test_a_registered_driver_closes_the_bilateral_loop(point_mass):
    """The hand pushes the point-mass leader 1 N along x for 0.5 s: it moves centimetres, and the
    point-mass follower, made by name as well, follows within a millimetre."""
    robots = {role: make_robot('point_mass', role, PERIOD) for role in ('leader', 'follower')}
    assert all(type(r) is PointMass and r.role == role for role, r in robots.items())
    loop, stamps = run_loop(robots, BILATERAL, 500, [1.0, 0.0, 0.0])
    leader, follower = robots['leader'].position, robots['follower'].position
    assert leader[0] - START[0] > 0.01                            # the hand moved the leader
    assert np.abs(leader - follower).max() < 1e-3                 # the follower copied it
    assert abs(leader[2] - START[2]) < 1e-3                       # gravity held (the DOB)
    assert np.all(np.diff(stamps) == robots['leader'].period_ns)  # a reading each period
    assert loop.periods_answered == 500 and not loop.estopped


def test_without_the_law_the_follower_stays(point_mass):
    """The same run idle (gravity compensation only): the leader moves, the follower does not,
    so the tracking above is the loop's, not the driver's."""
    robots = {role: make_robot('point_mass', role, PERIOD) for role in ('leader', 'follower')}
    run_loop(robots, IDLE, 500, [1.0, 0.0, 0.0])
    assert robots['leader'].position[0] - START[0] > 0.01
    assert np.abs(robots['follower'].position - START).max() < 1e-4


def test_make_robot_builds_the_mujoco_kind_and_names_the_kinds_it_knows(point_mass):
    robot = make_robot(MUJOCO, 'follower', PERIOD)
    assert type(robot) is MujocoRobot and robot.role == 'follower' and robot.period == PERIOD
    with pytest.raises(ValueError, match=r"unknown robot kind 'pointmass'; the kinds: mujoco \(the MuJoCo "
                                         r".*point_mass \(a test: a pure-Python point mass\)"):
        make_robot('pointmass', 'leader', PERIOD)
    with pytest.raises(ValueError, match=r'control_period = 0\.00015 s is refused'):   # the driver's own
        make_robot(MUJOCO, 'follower', 1.5e-4)


def test_a_name_registers_once_and_a_make_must_give_a_robot_of_that_role(point_mass):
    with pytest.raises(ValueError, match=r"robot kind 'point_mass' is registered already"):
        register_robot(RobotKind('point_mass', 'again', PointMass))
    register_robot(RobotKind('not_a_robot', 'a test: no Robot', lambda role, period: object()))
    register_robot(RobotKind('wrong_role', 'a test: always the leader',
                             lambda role, period: PointMass('leader', period)))
    try:
        with pytest.raises(TypeError, match=r"made a object, not a robots\.Robot"):
            make_robot('not_a_robot', 'leader', PERIOD)
        with pytest.raises(TypeError, match=r"made the leader at 0\.001 s when asked for the follower"):
            make_robot('wrong_role', 'follower', PERIOD)
    finally:
        ROBOTS.pop('not_a_robot', None)
        ROBOTS.pop('wrong_role', None)
