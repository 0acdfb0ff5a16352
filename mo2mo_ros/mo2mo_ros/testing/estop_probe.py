"""E-stops on a running graph, measured from outside it: the call, the answer, and the commands
the robots receive (issue 29, item 7).

    probe = EStopProbe(node, streams)   # rclpy nodes of the caller's, each spinning on its own
    trial = probe.estop_trial()      # resume, drive a while, e-stop, read the stream back

A trial resumes the controller (~/resume, ~/set_mode bilateral), lets it drive for `drive` s,
then calls ~/estop and times the call on the steady clock (CLOCK_MONOTONIC: the same clock as
the graph's processes on this machine). A composed loop (nodes/robot_loop.py) answers with the
period in which it wrote zero force to both robots and the steady time it did (EStopApplied);
the probe then reads the commands published (/leader/command, /follower/command, by stamp: the
stream may trail the loop) and checks that this period's command is the first zero one of each
robot, the one before it the law's. So the figures are the loop's own measurement, confirmed
on the commands received, never the arrival of a stream that can lag by seconds.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import re
import struct
import subprocess
import sys
import threading
import time

from mo2mo_msgs.msg import RobotCommand
from mo2mo_msgs.srv import SetMode
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

ROLES = ('leader', 'follower')
ZERO = (0.0, 0.0, 0.0)
#: the probe's subscriptions: deep enough that a probe starved by busy neighbours loses nothing
#: of a stream that arrives in bursts (the e-stop's command comes ahead of a backlog)
PROBE_QOS = QoSProfile(depth=100_000, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
#: what the composed loop's e-stop answer says of the period it applied it in (EStopApplied)
APPLIED = re.compile(r'period t = (?P<t>[0-9.]+) s, at steady (?P<steady>[0-9.]+) s')
#: ... and when the controller answered (steady clock)
ANSWERED = re.compile(r'answered at steady (?P<steady>[0-9.]+) s')


def command_force(data: bytes) -> tuple[float, float, float]:
    """The force of a serialized RobotCommand: its last 24 bytes (float64[3], after the header)."""
    return struct.unpack_from('<3d', data, len(data) - 24)


def command_stamp_ns(data: bytes) -> int:
    sec, nanosec = struct.unpack_from('<iI', data, 4)   # after the 4-byte CDR encapsulation
    return sec * 1_000_000_000 + nanosec


@dataclass
class EStopTrial:
    called: float                     # [s] steady, just before the call
    answered: float                   # [s] steady, when the answer was here
    message: str
    sent: float | None = None         # [s] steady: the controller's answer, as it says
    applied: float | None = None      # [s] steady: the loop's record of the zero-force write
    stamp_ns: int | None = None       # the period it wrote zero force in
    published: dict = field(default_factory=dict)   # role -> [s] steady arrival of that command
    problems: list = field(default_factory=list)    # what the commands received contradict

    @property
    def to_answer(self) -> float:
        return self.answered - self.called

    @property
    def to_answer_sent(self) -> float | None:
        """Call -> the controller's answer handed back (the rest is the way back here)."""
        return None if self.sent is None else self.sent - self.called

    @property
    def to_zero_force(self) -> float | None:
        return None if self.applied is None else self.applied - self.called

    def describe(self) -> str:
        zero = 'not reported' if self.applied is None else f'{self.to_zero_force * 1e3:.1f} ms'
        seen = ', '.join(f'{r} {(t - self.called) * 1e3:.1f} ms' for r, t in self.published.items())
        sent = '' if self.sent is None else f' (sent {self.to_answer_sent * 1e3:.1f} ms)'
        return (f'zero force {zero}, answer {self.to_answer * 1e3:.1f} ms{sent}, published seen: '
                f'{seen or "-"}' + (f'; PROBLEMS: {"; ".join(self.problems)}' if self.problems
                                    else ''))


class EStopProbe:
    """E-stop trials against the controller in namespace '/' (module docstring)."""

    def __init__(self, node, stream_node=None, prefix: str = ''):
        """node: calls the services; stream_node (default: node): takes the command streams.
        Give it one on another executor (thread): a stream that comes in bursts then never
        delays an answer here."""
        self.node = node
        self.lock = threading.Lock()
        self.commands = {r: {} for r in ROLES}    # role -> stamp -> (force, arrival [s] steady)
        for role in ROLES:
            (stream_node or node).create_subscription(RobotCommand, f'{prefix}/{role}/command',
                                     lambda data, role=role: self._on_command(role, data),
                                     PROBE_QOS, raw=True)
        at = f'{prefix}/bilateral_controller'
        self.estop = node.create_client(Trigger, f'{at}/estop')
        self.resume = node.create_client(Trigger, f'{at}/resume')
        self.set_mode = node.create_client(SetMode, f'{at}/set_mode')

    def _on_command(self, role: str, data: bytes) -> None:
        now = time.monotonic()
        stamp = command_stamp_ns(data)
        if stamp:   # stamp 0: a hold's or an e-stop's outside the periods
            with self.lock:
                self.commands[role].setdefault(stamp, (command_force(data), now))

    def wait_ready(self, timeout: float) -> None:
        """The services matched and both command streams flowing here."""
        deadline = time.monotonic() + timeout
        for client in (self.estop, self.resume, self.set_mode):
            if not client.wait_for_service(timeout_sec=max(deadline - time.monotonic(), 0.1)):
                raise TimeoutError(f'no service {client.srv_name} after {timeout:g} s')
        while not all(self.newest(r) for r in ROLES):
            if time.monotonic() > deadline:
                raise TimeoutError(f'no /leader/command and /follower/command after {timeout:g} s')
            time.sleep(0.01)

    def call(self, client, request, timeout: float):
        """(answer, steady time [s] it arrived: taken in the executor's done callback)."""
        done, arrived = threading.Event(), []
        future = client.call_async(request)
        future.add_done_callback(lambda _: (arrived.append(time.monotonic()), done.set()))
        if not done.wait(timeout):
            raise TimeoutError(f'no answer from {client.srv_name} after {timeout:g} s')
        return future.result(), arrived[0]

    def newest(self, role: str) -> int:
        with self.lock:
            return max(self.commands[role], default=0)

    def drive(self, seconds: float, timeout: float) -> None:
        """Resume, bilateral, and let it drive `seconds` (that it drove right before the e-stop
        is checked on the stream, which may trail: estop_trial)."""
        for client, request in ((self.resume, Trigger.Request()),
                                (self.set_mode, SetMode.Request(mode='bilateral'))):
            answer, _ = self.call(client, request, timeout)
            if not answer.success:
                raise RuntimeError(f'{client.srv_name} refused: {answer.message}')
        time.sleep(seconds)

    def estop_trial(self, drive: float = 0.5, timeout: float = 60.0) -> EStopTrial:
        """One trial (module docstring); its problems list what the stream contradicts."""
        self.drive(drive, timeout)
        called = time.monotonic()
        answer, answered = self.call(self.estop, Trigger.Request(), timeout)
        trial = EStopTrial(called, answered, answer.message)
        if not answer.success:
            trial.problems.append(f'refused: {answer.message}')
            return trial
        found = APPLIED.search(answer.message)
        if found is None:
            trial.problems.append(f'the answer says no period: {answer.message}')
            return trial
        trial.applied = float(found['steady'])
        if (sent := ANSWERED.search(answer.message)) is not None:
            trial.sent = float(sent['steady'])
        trial.stamp_ns = stamp = int(round(float(found['t']) * 1e9))
        # the stream by stamp, until both robots' commands of that period and 100 after are in
        deadline = time.monotonic() + timeout
        while min(self.newest(r) for r in ROLES) < stamp + 100_000_000:
            if time.monotonic() > deadline:
                trial.problems.append(f'no commands 0.1 s after the e-stop period within '
                                      f'{timeout:g} s')
                return trial
            time.sleep(0.01)
        with self.lock:
            for role in ROLES:
                got = self.commands[role]
                at = got.get(stamp)
                if at is None:
                    trial.problems.append(f'{role}: no command stamped {stamp * 1e-9:.6f} s')
                    continue
                trial.published[role] = at[1]
                before = [k for k in got if k < stamp]
                if not before or got[max(before)][0] == ZERO:
                    trial.problems.append(f'{role}: the command before the e-stop period is not '
                                          "the law's (zero already)")
                after = [k for k in got if stamp <= k <= stamp + 100_000_000
                         and got[k][0] != ZERO]
                if after:
                    trial.problems.append(f'{role}: {len(after)} driving commands from the '
                                          f'e-stop period on, first {min(after) * 1e-9:.6f} s')
        return trial


def percentile(values, q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


class BusyProcesses:
    """n processes that each keep a core busy ('while 1: pass'), killed on exit."""

    def __init__(self, n: int):
        self.n = n
        self.processes = []

    def __enter__(self) -> 'BusyProcesses':
        self.processes = [subprocess.Popen([sys.executable, '-c', 'while 1: pass'])
                          for _ in range(self.n)]
        return self

    def __exit__(self, *exc) -> None:
        for process in self.processes:
            process.kill()
            process.wait()
