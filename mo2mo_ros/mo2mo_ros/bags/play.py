"""Playing a bag back on its stamps (`mo2mo bag play`), ROS-free: which message is due when, and
the bag's clock between them. The verb hands in what publishes (a message's bytes, a clock
time); here only time and order.

A message recorded at log time t is due (t - t0) / rate seconds of the wall clock after the
play began (t0: the first message's log time); the clock, when asked for, says the bag's time
t0 + elapsed * rate at least clock_hz times a second and at each message, never going back.
Messages are taken in the bag's file order (rosbag2 writes them in log-time order): one that
is due already is published at once."""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable, Iterable

from mo2mo_ros.bags.reader import iter_bag_messages


@dataclass
class PlayReport:
    messages: int = 0        # published, all loops
    loops: int = 0           # whole passes through the bag
    first_ns: int = 0        # the bag's first log time
    last_ns: int = 0         # the last one published


def due_s(log_time_ns: int, first_ns: int, rate: float) -> float:
    """[s of the wall clock after the play began] when a message logged at log_time_ns is due."""
    return max(log_time_ns - first_ns, 0) * 1e-9 / rate


def play(messages: Callable[[], Iterable[tuple[str, bytes, int]]], publish, rate: float = 1.0,
         loop: bool = False, clock=None, clock_hz: float = 40.0,
         now=time.monotonic, sleep=time.sleep) -> PlayReport:
    """Publish (topic, data, log_time_ns) of messages() on their stamps: publish(topic, data) when
    each is due; clock(time_ns), if given, the bag's time. loop: again from the start, on the
    same clock shifted by each pass's length (as ros2 bag play --loop). Returns what it did;
    KeyboardInterrupt (Ctrl-C) passes through between two messages."""
    if not rate > 0:
        raise ValueError(f'rate {rate}: give a rate > 0')
    report = PlayReport()
    tick = 1.0 / clock_hz if clock is not None and clock_hz > 0 else None
    start = now()
    offset_ns = 0          # added to each pass's log times: the passes before it
    shown = -1             # the last clock time published

    def show(time_ns: int) -> None:
        nonlocal shown
        if clock is not None and time_ns > shown:
            clock(time_ns)
            shown = time_ns
    while True:
        first = last = None
        for topic, data, log_ns in messages():
            if first is None:
                first = log_ns
                if report.loops == 0:
                    report.first_ns = log_ns
            at = log_ns - first + offset_ns + report.first_ns   # on the first pass's timeline
            due = start + due_s(at, report.first_ns, rate)
            while (left := due - now()) > 0:
                if tick is not None:
                    sleep(min(left, tick))   # the clock between messages: never past the next
                    show(min(report.first_ns + int((now() - start) * rate * 1e9), at))
                else:
                    sleep(left)
            show(at)
            publish(topic, data)
            report.messages += 1
            report.last_ns = last = at
        if first is None:
            return report        # an empty bag: nothing to play, nothing to loop
        report.loops += 1
        if not loop:
            return report
        offset_ns = last - report.first_ns + 1


def bag_messages(bag, topics: Iterable[str] | None = None):
    """messages() for play: (topic, CDR bytes, log time [ns]) of the bag's messages in file
    order (bags.reader: one chunk in memory at a time)."""
    wanted = None if topics is None else list(topics)

    def messages():
        for _schema, channel, message in iter_bag_messages(bag, wanted):
            yield channel.topic, message.data, message.log_time
    return messages
