"""What the graph-reading verbs (topics, node, echo, hz) compute, without ROS: which names are
hidden, a message's field by its dotted path, a stamp from a message's CDR bytes, and the rate
of a window of times. ros2cli's conventions: a topic, service or node is hidden when a token of
its name starts with '_' (an action's /<name>/_action/... topics and services, a node such as
live_view's _live_view_taps)."""
from __future__ import annotations

from dataclasses import dataclass
import math
import struct

HIDDEN_PREFIX = '_'


def is_hidden(name: str) -> bool:
    """ros2cli's topic_or_service_is_hidden / a hidden node: a token of the name starts with _."""
    return any(token.startswith(HIDDEN_PREFIX) for token in name.split('/') if token)


def full_name(namespace: str, name: str) -> str:
    """'/', 'talker' -> '/talker'; '/pair', 'x' -> '/pair/x'."""
    return namespace.rstrip('/') + '/' + name


def split_name(name: str) -> tuple[str, str]:
    """'/pair/x' -> ('/pair', 'x'); '/x' -> ('/', 'x')."""
    namespace, _, base = name.rpartition('/')
    return namespace or '/', base


def field_path(text: str) -> list[str]:
    """'pose.position.x' -> its tokens; ValueError for an empty token ('a..b', '.a')."""
    tokens = text.split('.')
    if not text or any(not t for t in tokens):
        raise ValueError(f'--field {text!r}: give field names joined by dots, e.g. header.stamp')
    return tokens


def select_field(message, tokens: list[str], type_name: str = 'the message', until_sequence=False):
    """The value at tokens in message (attributes; an integer token indexes a sequence).
    ValueError naming the fields there when a token names none. until_sequence: stop (None) at
    a sequence's index, whose elements a default message does not hold."""
    value, where, path = message, [], '.'.join(tokens)
    for token in tokens:
        at = '.'.join(where) or type_name
        fields = getattr(value, 'get_fields_and_field_types', None)
        if fields is not None:
            if token not in fields():
                raise ValueError(f'--field {path}: {at} has no field {token!r} '
                                 f'(has: {", ".join(fields())})')
            value = getattr(value, token)
        elif hasattr(value, '__len__') and not isinstance(value, (str, bytes)):
            if not token.lstrip('-').isdigit():
                raise ValueError(f'--field {path}: {at} is a sequence: index it with a number '
                                 f'({at}.0), not {token!r}')
            if until_sequence:
                return None
            index = int(token)
            if not -len(value) <= index < len(value):
                raise ValueError(f'--field {path}: {at} has {len(value)} elements, no [{index}]')
            value = value[index]
        else:
            raise ValueError(f'--field {path}: {at} is a value, not a message (it has no field '
                             f'{token!r})')
        where.append(token)
    return value


def check_field(message_class, tokens: list[str], type_name: str) -> None:
    """select_field on a default message, up to the first index of a sequence (whose elements
    are not known before a message): the path's names checked before any message arrives."""
    select_field(message_class(), tokens, type_name, until_sequence=True)


#: A message whose first field is a std_msgs/Header or a builtin_interfaces/Time (rosgraph_msgs
#: Clock) starts, after the CDR encapsulation's 4 bytes, with that time: int32 sec, uint32 nanosec
STAMPED_FIRST_FIELDS = ('std_msgs/Header', 'builtin_interfaces/Time')


def stamp_field(fields_and_types: dict) -> bool:
    """Whether a message class's first field (get_fields_and_field_types()) is its stamp."""
    first = next(iter(fields_and_types.values()), '')
    return first in STAMPED_FIRST_FIELDS


def cdr_stamp_ns(data: bytes) -> int:
    """The first field's time (Header.stamp or a Time) of a serialized message, in ns."""
    if len(data) < 12:
        raise ValueError(f'a {len(data)}-byte message holds no stamp')
    little = data[1] & 1                      # encapsulation kind: CDR_LE (1) or CDR_BE (0)
    sec, nanosec = struct.unpack('<iI' if little else '>iI', data[4:12])
    return sec * 1_000_000_000 + nanosec


@dataclass(frozen=True)
class Rate:
    hz: float          # messages per second of the clock (n - 1 over first to last)
    min_s: float       # the shortest gap
    max_s: float
    std_s: float
    window: int        # messages in the window

    def line(self, topic: str, clock: str) -> str:
        return (f'{topic}: {self.hz:.1f} Hz  min {self.min_s * 1e3:.2f} ms  '
                f'max {self.max_s * 1e3:.2f} ms  std {self.std_s * 1e3:.2f} ms  '
                f'window {self.window}  ({clock})')


def rate(times: list[float]) -> Rate | None:
    """The rate of message times [s] (in arrival order; on one clock); None below two, or when
    no time passed between the first and the last (one tick of a stopped clock)."""
    if len(times) < 2:
        return None
    gaps = [b - a for a, b in zip(times, times[1:])]
    span = times[-1] - times[0]
    if span <= 0:
        return None
    mean = span / len(gaps)
    std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
    return Rate(len(gaps) / span, min(gaps), max(gaps), std, len(times))


class Window:
    """The last `size` times of one clock; a time before the last one (a clock that jumped back:
    a sim restarted, a bag looped) starts the window again, as ros2 topic hz does. With
    skip_repeats (message stamps) a time equal to the last is a message sent again (a lockstep
    sim's re-announced state), counted in `repeats`, not in the rate."""

    def __init__(self, size: int, skip_repeats: bool = False):
        self.size, self.skip_repeats = size, skip_repeats
        self.times, self.resets, self.repeats = [], 0, 0

    def add(self, t: float) -> None:
        if self.times and t < self.times[-1]:
            self.times, self.resets = [], self.resets + 1
        elif self.skip_repeats and self.times and t == self.times[-1]:
            self.repeats += 1
            return
        self.times.append(t)
        if len(self.times) > 2 * self.size:
            del self.times[:-self.size]

    def rate(self) -> Rate | None:
        return rate(self.times[-self.size:])
