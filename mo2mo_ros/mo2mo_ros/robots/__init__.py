"""The robots room: the robot seam and the brush robot behind it. ROS-free.

- robot: the seam `Robot` (connect / read() -> RobotReading / write(command) / close, the way
  ros2_control's hardware interface and LeRobot's Robot have it), `MujocoRobot` (the simulated
  one) and `HardwareRobotTemplate` (what a real driver fills in: docs/driver_contract.md);
- robot_model: the MuJoCo brush robot (BrushRobot), its paper contact and sensor models, HOME;
- urdf: the URDF made from the MJCF (its command line: tools/generate_urdf.py);
- frames: the TF frames of the compiled model, named as the URDF's links;
- registry: the drivers by name (`RobotKind`, `ROBOTS`, `register_robot`, `make_robot`), 'mujoco'
  for MujocoRobot, as translators/ has its kinds.

The seam: `from mo2mo_ros.robots import Robot, make_robot`. A new driver is one file plus
register_robot: a module with its `Robot` subclass (docs/driver_contract.md: units, signs, hold
and watchdog) ending in `register_robot(RobotKind('name', 'what it drives', TheRobot))`; once
imported, `make_robot('name', role, period, **config)` builds it (test/test_robot_registry.py adds
one and closes the bilateral loop with it; the rooms: README.md, Layout).
"""
from mo2mo_ros.robots.frames import Frame, robot_frames
from mo2mo_ros.robots.robot import (CLAMPED, NOT_FINITE, HardwareRobotTemplate, MujocoRobot, Robot,
                                    RobotReading)
from mo2mo_ros.robots.robot_model import (HOME, BrushRobot, PaperContact, SensorConfig,
                                          default_model_path, joint_ranges)
from mo2mo_ros.robots.registry import MUJOCO, ROBOTS, RobotKind, make_robot, register_robot
from mo2mo_ros.robots.urdf import BASE_LINK, TOOL_FRAME, generate_urdf, prefixed

__all__ = ['BASE_LINK', 'CLAMPED', 'HOME', 'MUJOCO', 'NOT_FINITE', 'ROBOTS', 'TOOL_FRAME', 'BrushRobot',
           'Frame', 'HardwareRobotTemplate', 'MujocoRobot', 'PaperContact', 'Robot', 'RobotKind',
           'RobotReading', 'SensorConfig', 'default_model_path', 'generate_urdf', 'joint_ranges',
           'make_robot', 'prefixed', 'register_robot', 'robot_frames']
