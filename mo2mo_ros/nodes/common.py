"""What every mo2mo_ros node shares: message conversions, the control-loop QoS, main()."""
from __future__ import annotations

from builtin_interfaces.msg import Time
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from mo2mo_msgs.msg import RobotCommand, RobotState


# Every period's message matters in lockstep: reliable, and deep enough to never drop one.
CONTROL_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)


def run_node(node_class, args=None, multithreaded: bool = False) -> None:
    """The body of every node's main(): spin until Ctrl-C / SIGTERM, then shut down cleanly."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_class()
        if multithreaded:
            executor = MultiThreadedExecutor()
            executor.add_node(node)
            executor.spin()
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def time_to_ns(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def robot_state(stamp_ns: int, frame_id: str, position, velocity, external_force) -> RobotState:
    msg = RobotState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.position = np.asarray(position, dtype=float)
    msg.velocity = np.asarray(velocity, dtype=float)
    msg.external_force = np.asarray(external_force, dtype=float)
    return msg


def robot_command(stamp_ns: int, force) -> RobotCommand:
    msg = RobotCommand()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.force = np.asarray(force, dtype=float)
    return msg
