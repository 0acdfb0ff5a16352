"""/diagnostics of a node (diagnostic_msgs/DiagnosticArray), as diagnostic_updater publishes it.

    self.diagnostics = Diagnostics(self, 'lockstep loop', self.diagnose, hardware_id='leader')

    def diagnose(self, report: Report) -> None:
        report.rate('periods/s', self.periods)           # a counter: its rate since the last report
        if report.new('clamped inputs', self.clamped) > 0:   # a counter: how many since the last
            report.flag(WARN, 'inputs clamped')

Once per period (1 s, steady clock: sim time stops when the loop does) the check fills a Report:
key/values and flags; the status's level is the highest flag's, its message the messages of that
level ('OK' when none). A counter's 'new' is what it grew since the previous report, so one
incident shows for one report while its total stays in the values. The status is named
'<node's fully qualified name, without the leading slash>: <task>' (diagnostic_aggregator paths).
Nothing here runs per control period.
"""
from __future__ import annotations

import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from mo2mo_ros.nodes.common import STEADY_CLOCK

OK, WARN, ERROR = (int.from_bytes(level, 'little') for level in
                   (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR))
TOPIC = '/diagnostics'
PERIOD_S = 1.0


class Report:
    """One status being filled: values, counters, flags."""

    def __init__(self, interval: float, previous: dict[str, float]):
        self.interval = interval          # [s] since the previous report (0: the first)
        self.level = OK
        self.messages: list[str] = []
        self.values: list[KeyValue] = []
        self._previous = previous          # counter -> its value at the previous report
        self.counters: dict[str, float] = {}

    def add(self, key: str, value) -> None:
        if isinstance(value, float):
            value = f'{value:.6g}'
        self.values.append(KeyValue(key=key, value=str(value)))

    def new(self, key: str, total: int, show: bool = True) -> int:
        """A counter's total (shown under key unless not show): how much it grew since the
        previous report."""
        self.counters[key] = total
        if show:
            self.add(key, total)
        return total - self._previous.get(key, 0)

    def rate(self, key: str, total: float) -> float:
        """A counter's growth per second since the previous report (shown under key; 0 first)."""
        grown = total - self._previous.get(key, total)
        self.counters[key] = total
        per_s = grown / self.interval if self.interval > 0 else 0.0
        self.add(key, per_s)
        return per_s

    def flag(self, level: int, message: str) -> None:
        if level > self.level:
            self.level, self.messages = level, []
        if level == self.level:
            self.messages.append(message)

    @property
    def message(self) -> str:
        return '; '.join(self.messages) or 'OK'


class Diagnostics:
    """A node's /diagnostics: check(report) once per period, published as one status."""

    def __init__(self, node: Node, task: str, check: Callable[[Report], None], *,
                 hardware_id: str, period: float = PERIOD_S):
        if not hardware_id:   # rqt_runtime_monitor and the aggregator group by it
            raise ValueError(f'{node.get_fully_qualified_name()}: {task}: a status needs the '
                             'hardware it is about (hardware_id)')
        self.name = f'{node.get_fully_qualified_name().lstrip("/")}: {task}'
        self.hardware_id = hardware_id
        self.check = check
        self.node = node
        self.last: DiagnosticStatus | None = None    # the status published last
        self._previous: dict[str, float] = {}
        self._last_time: float | None = None
        self.publisher = node.create_publisher(DiagnosticArray, TOPIC, 10)
        self.timer = node.create_timer(period, self.publish, clock=STEADY_CLOCK)

    def publish(self) -> None:
        now = time.monotonic()
        report = Report(0.0 if self._last_time is None else now - self._last_time, self._previous)
        self.check(report)
        self._previous, self._last_time = report.counters, now
        status = DiagnosticStatus(level=report.level.to_bytes(1, 'little'), name=self.name,
                                  message=report.message, hardware_id=self.hardware_id,
                                  values=report.values)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.publisher.publish(msg)
        self.last = status


#: the stamp of the last period the controller answered [s]: how far the loop has run (sim time
#: in lockstep), which is what a wait on the loop's work scales with (client.watch.GraphWatch)
LOOP_TIME_KEY = 'loop time [s]'


def watch_controller(node) -> Diagnostics:
    """bilateral_controller's diagnostics, from the status it keeps (its hook: one line)."""

    def check(report: Report) -> None:
        with node.lock:
            check_locked(report)

    def check_locked(report: Report) -> None:
        report.add('mode', node.mode)
        report.add('ready', node.ready)
        report.rate('periods/s', node.periods_answered)
        report.new('periods answered', node.periods_answered)
        report.add(LOOP_TIME_KEY, max(node.last_stamp['follower'], 0) * 1e-9)
        if node.period_mismatch_logged:
            report.flag(ERROR, "period mismatch: the robots' control_period is not the controller's")
        if node.estopped:
            report.flag(WARN, 'e-stop engaged: zero force until ~/resume, then ~/set_mode '
                        '(`mo2mo mode bilateral`)')
        if node.stalled:
            report.flag(WARN, f'lockstep stalled: waiting for {node.stalled}')
        elif not node.ready:
            report.flag(OK, f'starting: waiting for {node.waiting_for() or "the first periods"}')
        if report.new('saturation hits', node.limit_hits) > 0:
            report.flag(WARN, 'command saturated (force or workspace limit)')
    return Diagnostics(node, 'control loop', check, hardware_id=pair_hardware_id(node, node.robots))


def pair_hardware_id(node: Node, robots) -> str:
    """The hardware of a node that drives robots: the robot pair, in the node's namespace
    ('leader, follower'; '/pair2: leader, follower')."""
    namespace = node.get_namespace().rstrip('/')
    return (f'{namespace}: ' if namespace else '') + ', '.join(robots)
