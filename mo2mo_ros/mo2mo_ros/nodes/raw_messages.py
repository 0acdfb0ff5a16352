"""Per-period messages as serialized bytes, packed with one struct call (Publisher.publish(bytes)).

rclpy's publish() of a Python message converts every field to C first (~20-40 us for a
RobotState here); publishing the CDR bytes skips it. The layout is rclpy's own: each template
serializes one message with sentinel values once, finds where the stamp and the number fields
lie, and packs the constant bytes around them (test_robot_loop checks the bytes deserialize to
the message with the same values).
"""
from __future__ import annotations

import struct

from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from mo2mo_msgs.msg import RobotCommand, RobotState

_SEC, _NANOSEC = 0x2BADF00D, 0x1337C0DE   # sentinels: a stamp no message has


def _sentinels(group: int, count: int) -> list[float]:
    return [float(f'{group + 1}.{k + 1}e-300') for k in range(count)]


class RawTemplate:
    """One message type's bytes: pack(stamp_ns, group, ...) -> bytes, a group per number field
    (a tuple / list / array of `counts[i]` float64), in the order given to the constructor."""

    def __init__(self, msg, assign, counts: tuple[int, ...]):
        """assign(msg, sec, nanosec, groups): set the stamp and each group's values on msg."""
        groups = [_sentinels(i, n) for i, n in enumerate(counts)]
        assign(msg, _SEC, _NANOSEC, groups)
        data = serialize_message(msg)
        spots = [(self._find(data, struct.pack('<iI', _SEC, _NANOSEC)), 8, None)]
        for index, values in enumerate(groups):
            spots.append((self._find(data, struct.pack(f'<{len(values)}d', *values)),
                          8 * len(values), index))
        spots.sort()
        fmt, self._order, at = '<', [], 0
        self._constants = []
        for offset, size, index in spots:
            if offset > at:
                fmt += f'{offset - at}s'
                self._order.append(('const', len(self._constants)))
                self._constants.append(data[at:offset])
            fmt += 'iI' if index is None else f'{size // 8}d'
            self._order.append(('stamp', None) if index is None else ('group', index))
            at = offset + size
        if at < len(data):
            fmt += f'{len(data) - at}s'
            self._order.append(('const', len(self._constants)))
            self._constants.append(data[at:])
        self._struct = struct.Struct(fmt)

    @staticmethod
    def _find(data: bytes, packed: bytes) -> int:
        at = data.find(packed)
        if at < 0 or data.find(packed, at + 1) >= 0:
            raise ValueError('a field of the message template is not found exactly once')
        return at

    def pack(self, stamp_ns: int, *groups) -> bytes:
        args = []
        for kind, index in self._order:
            if kind == 'const':
                args.append(self._constants[index])
            elif kind == 'stamp':
                args.extend(divmod(stamp_ns, 1_000_000_000))
            else:
                args.extend(groups[index])
        return self._struct.pack(*args)


def _stamp(header, sec, nanosec):
    header.stamp.sec, header.stamp.nanosec = sec, nanosec


def robot_state(frame_id: str) -> RawTemplate:
    """pack(stamp_ns, position, velocity, external_force)."""
    def assign(msg, sec, nanosec, groups):
        _stamp(msg.header, sec, nanosec)
        msg.position, msg.velocity, msg.external_force = groups
    msg = RobotState()
    msg.header.frame_id = frame_id
    return RawTemplate(msg, assign, (3, 3, 3))


def robot_command() -> RawTemplate:
    """pack(stamp_ns, force)."""
    def assign(msg, sec, nanosec, groups):
        _stamp(msg.header, sec, nanosec)
        (msg.force,) = groups
    return RawTemplate(RobotCommand(), assign, (3,))


def wrench_stamped(frame_id: str) -> RawTemplate:
    """pack(stamp_ns, force) (torque zero)."""
    def assign(msg, sec, nanosec, groups):
        _stamp(msg.header, sec, nanosec)
        f = msg.wrench.force
        f.x, f.y, f.z = groups[0]
    msg = WrenchStamped()
    msg.header.frame_id = frame_id
    return RawTemplate(msg, assign, (3,))


def joint_state(names: list[str]) -> RawTemplate:
    """pack(stamp_ns, position, velocity, effort), one value per joint each."""
    def assign(msg, sec, nanosec, groups):
        _stamp(msg.header, sec, nanosec)
        msg.position, msg.velocity, msg.effort = groups
    return RawTemplate(JointState(name=list(names)), assign, (len(names),) * 3)


def clock() -> RawTemplate:
    """pack(stamp_ns)."""
    def assign(msg, sec, nanosec, groups):
        msg.clock.sec, msg.clock.nanosec = sec, nanosec
    return RawTemplate(Clock(), assign, ())
