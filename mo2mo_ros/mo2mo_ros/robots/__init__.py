"""The robots room: the robot seam and the brush robot behind it. ROS-free.

- robot: the seam `Robot` (connect / read() -> RobotReading / write(command) / close, the way
  ros2_control's hardware interface and LeRobot's Robot have it), `MujocoRobot` (the simulated
  one) and `HardwareRobotTemplate` (what a real driver fills in: docs/driver_contract.md);
- robot_model: the MuJoCo brush robot (BrushRobot), its paper contact and sensor models, HOME;
- urdf: the URDF made from the MJCF (its command line: tools/generate_urdf.py);
- frames: the TF frames of the compiled model, named as the URDF's links.

The seam: `from mo2mo_ros.robots import Robot, MujocoRobot`. A new robot driver is one module
here implementing Robot (docs/driver_contract.md; the rooms: README.md, Layout).
"""
from mo2mo_ros.robots.frames import Frame, robot_frames
from mo2mo_ros.robots.robot import (CLAMPED, NOT_FINITE, HardwareRobotTemplate, MujocoRobot, Robot,
                                    RobotReading)
from mo2mo_ros.robots.robot_model import (HOME, BrushRobot, PaperContact, SensorConfig,
                                          default_model_path, joint_ranges)
from mo2mo_ros.robots.urdf import BASE_LINK, TOOL_FRAME, generate_urdf, prefixed

__all__ = ['BASE_LINK', 'CLAMPED', 'HOME', 'NOT_FINITE', 'TOOL_FRAME', 'BrushRobot', 'Frame',
           'HardwareRobotTemplate', 'MujocoRobot', 'PaperContact', 'Robot', 'RobotReading',
           'SensorConfig', 'default_model_path', 'generate_urdf', 'joint_ranges', 'prefixed',
           'robot_frames']
