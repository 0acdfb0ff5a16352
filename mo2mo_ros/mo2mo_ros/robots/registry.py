"""Robot drivers by name, as translators are by kind (translators/base.py): a registry of kinds.

    from mo2mo_ros.robots import make_robot
    robot = make_robot('mujoco', 'follower', 1e-3, home=HOME, paper=PaperContact())

A kind is one `RobotKind` registered with `register_robot`: its name, what it drives (for the
error that names the kinds known) and how one is made, `make(role, period, **config) -> Robot`
(a `Robot` subclass itself will do: its constructor is the make). A new driver is one module with
its `Robot` subclass and one `register_robot` call at its end; importing the module registers it
(this package's own: robots/__init__.py imports them). test/test_robot_registry.py adds one and
runs it through the control loop.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from mo2mo_ros.core.motion import CONTROL_PERIOD
from mo2mo_ros.robots.robot import MujocoRobot, Robot

#: the simulated brush robot's kind (robot.py MujocoRobot): what sim_robot and headless build
MUJOCO = 'mujoco'


@dataclass(frozen=True)
class RobotKind:
    name: str
    #: what the driver drives, for the error that names the kinds known
    drives: str
    #: (role, period [s], **config) -> Robot; config: the driver's own keyword settings
    make: Callable[..., Robot]


ROBOTS: dict[str, RobotKind] = {}


def register_robot(kind: RobotKind) -> RobotKind:
    """Add a driver kind; a name is registered once (ValueError naming it otherwise)."""
    if not isinstance(kind, RobotKind):
        raise TypeError(f'register_robot takes a RobotKind(name, drives, make), not {type(kind).__name__}')
    if kind.name in ROBOTS:
        raise ValueError(f'robot kind {kind.name!r} is registered already ({ROBOTS[kind.name].drives})')
    ROBOTS[kind.name] = kind
    return kind


def known_robots() -> str:
    return '; '.join(f'{k.name} ({k.drives})' for k in ROBOTS.values())


def make_robot(name: str, role: str, period: float = CONTROL_PERIOD, **config) -> Robot:
    """A robot of kind `name` for `role` ('leader' / 'follower') at `period` [s]: the kind's
    make(role, period, **config). ValueError naming the kinds known for an unknown name; TypeError
    if the make returns no Robot of that role and period."""
    try:
        kind = ROBOTS[name]
    except KeyError:
        raise ValueError(f'unknown robot kind {name!r}; the kinds: {known_robots() or "none"} '
                         '(a new one: its module calls register_robot, then import it)') from None
    robot = kind.make(role, period, **config)
    if not isinstance(robot, Robot):
        raise TypeError(f'robot kind {name!r} made a {type(robot).__name__}, not a robots.Robot: '
                        'subclass Robot (connect / read / write / close)')
    if robot.role != role or abs(robot.period - float(period)) > 1e-12:
        raise TypeError(f'robot kind {name!r} made the {robot.role} at {robot.period!r} s when '
                        f'asked for the {role} at {period!r} s: its make must keep both')
    return robot


register_robot(RobotKind(MUJOCO, 'the MuJoCo brush robot, robots/robot.py MujocoRobot', MujocoRobot))
