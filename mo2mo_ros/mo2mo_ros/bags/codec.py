"""CDR of mo2mo_msgs/RobotState: a fixed layout after the frame_id string, packed and unpacked
with struct instead of a generic (de)serializer."""
from __future__ import annotations

import struct

import numpy as np

from mo2mo_ros.bags.errors import BagError
from mo2mo_ros.core.names import ROBOT_FRAMES

ROBOT_STATE_TYPE = 'mo2mo_msgs/msg/RobotState'
_HEADER = struct.Struct('<iII')  # after the 4-byte encapsulation header: sec, nanosec, strlen
_NINE_DOUBLES = struct.Struct('<9d')


def encode_robot_state(stamp_ns: int, position, velocity, external_force,
                       frame_id: str = '') -> bytes:
    """CDR (little endian) of a mo2mo_msgs/RobotState, zero padding."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    frame = frame_id.encode() + b'\0'
    head = b'\x00\x01\x00\x00' + _HEADER.pack(sec, nanosec, len(frame)) + frame
    head += b'\0' * ((-(len(head) - 4)) % 8)
    return head + _NINE_DOUBLES.pack(*position, *velocity, *external_force)


def decode_robot_state(data: bytes) -> tuple[int, np.ndarray]:
    """(stamp_ns, [position, velocity, external_force] as (9,)) of a RobotState CDR message.

    A fixed layout after the frame_id string, so a struct unpack instead of a generic decoder.
    """
    if len(data) < 16 or data[0] != 0 or data[1] not in (0, 1):
        raise BagError('not a little- or big-endian CDR RobotState message')
    endian = '<' if data[1] == 1 else '>'
    sec, nanosec, strlen = struct.unpack_from(endian + 'iII', data, 4)
    offset = 16 + strlen  # CDR alignment is relative to the end of the 4-byte header
    offset = 4 + ((offset - 4 + 7) & ~7)
    if offset + _NINE_DOUBLES.size > len(data):
        raise BagError(f'RobotState message of {len(data)} bytes is too short for its frame_id '
                       f'of {strlen} bytes and 9 doubles (truncated or not a RobotState)')
    values = struct.unpack_from(endian + '9d', data, offset)
    return sec * 1_000_000_000 + nanosec, np.asarray(values)


def decode_frame_id(data: bytes) -> str:
    """header.frame_id of a CDR RobotState message (of any message starting with a Header)."""
    endian = '<' if len(data) > 1 and data[1] == 1 else '>'
    if len(data) < 16:
        raise BagError('message too short for a std_msgs/Header')
    strlen = struct.unpack_from(endian + 'I', data, 12)[0]   # with its NUL
    if 16 + strlen > len(data):
        raise BagError(f'frame_id length {strlen} does not fit a message of {len(data)} bytes')
    return data[16:16 + max(strlen - 1, 0)].decode(errors='replace')


def robot_frame(topic: str) -> str:
    """The frame the robot loop stamps on a RobotState topic ('leader' for /motion/leader and
    /leader/state), '' where no robot of ROBOT_FRAMES is named in it."""
    return next((part for part in topic.strip('/').split('/') if part in ROBOT_FRAMES), '')
