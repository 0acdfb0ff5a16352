"""What every mo2mo_ros node shares: message conversions, the control-loop QoS, main()."""
from __future__ import annotations

import gc
import math
import os
import signal
import sys
import threading
import time
import traceback
from typing import Any, Callable

from builtin_interfaces.msg import Time
import numpy as np
import rclpy
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_ros.tools import claims
from mo2mo_ros.tools.processes import watch_parent

# A node process started by NodeProcess (`mo2mo up`, the demo, tests) stops when its parent is
# gone, however the parent ended: here, at import, so that every node executable does (the
# recorder's main() as run_node()'s), from its first moment
watch_parent()


# Every period's message matters in lockstep: reliable, and deep enough to never drop one.
CONTROL_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
# Publishers of the per-period samples (state, command, motion, hand wrench, /clock): a writer 2 s
# deep at 1 kHz, so a reader that falls behind (the recorder) loses nothing; docs/driver_contract.md
SAMPLE_QOS = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
# Status topics: the last message reaches late subscribers (subscribe with the same profile).
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# tf2's: /tf as tf2_ros.TransformBroadcaster (reliable, volatile, depth 100), /tf_static as its
# StaticTransformBroadcaster (reliable, transient_local, depth 1: late listeners get it)
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
TF_STATIC_QOS = LATCHED_QOS
# Timers of watchdogs, stall checks and bounded waits: the wall clock, never sim time.
STEADY_CLOCK = RosClock(clock_type=ClockType.STEADY_TIME)


#: The loop's one period (parameter control_period) lives in this file of config/, read by every
#: node of the loop before its own file (motion_copy_system, robot_loop, the demo's processes)
PERIOD_FILE = 'control_period.yaml'

#: Longest a node takes to notice Ctrl-C / SIGTERM while it has nothing else to do.
STOP_POLL_S = 0.1


class GraphTaken(ValueError):
    """A node of this one's name (or /clock's publisher) already runs on the domain."""


def check_graph_free(nodes, started_at: float, process_claims: 'claims.Claims') -> None:
    """Refuse (GraphTaken) a start where another process runs a node of one of these names in
    the domain (or publishes /clock, where one of them does): at once where it is of this host
    (its claim), else as the graph shows it within claims.graph_look_s() of started_at
    (monotonic; `mo2mo up` looked already and sets it 0 for its nodes)."""
    if not nodes or not claims.claims_apply():
        return
    domain = claims.domain_id()
    names = [node.get_fully_qualified_name() for node in nodes]
    clocks = sum(1 for node in nodes for pub in node.publishers if pub.topic_name == claims.CLOCK)
    taken = process_claims.take(domain, names + ([claims.CLOCK] if clocks else []))
    if taken:
        name, pid = next(iter(taken.items()))
        raise GraphTaken(claims.refusal(name, domain, claims.describe_pid(pid)))
    look = claims.graph_look_s()
    if look == 0:
        return
    probe = nodes[0]

    def seen():
        counts = {}
        for name, namespace in probe.get_node_names_and_namespaces():
            full = namespace.rstrip('/') + '/' + name
            counts[full] = counts.get(full, 0) + 1
        found = {name for name in names if counts.get(name, 0) > 1}
        if clocks and probe.count_publishers(claims.CLOCK) > clocks:
            found.add(claims.CLOCK)
        return found
    found = claims.confirmed(seen, started_at + look, claims.GRAPH_CONFIRM_S)
    if found:
        process_claims.release()
        name = sorted(found)[0]
        raise GraphTaken(claims.refusal(name, domain, 'seen on the graph, another host or '
                                        'a process that claims nothing'))


def run_node(node_class, args=None, executor_class=None, started=None, stopping=None) -> None:
    """The body of every node's main(): spin until Ctrl-C / SIGTERM, then shut down cleanly.

    node_class: a Node class, or a callable returning a list of nodes (a composed process).
    One thread: no node callback blocks (a long action's goal is answered when the control
    loop ends it: GoalAnswers), and rclpy's MultiThreadedExecutor costs ~2 ms per control
    period here. The default executor is rclpy's EventsExecutor: no wait set rebuilt per
    callback, 1.7x the lockstep periods/s of the SingleThreadedExecutor across processes and
    2.4x composed (nodes are added before it spins: adding one from another thread while it
    spins deadlocks).

    Before they spin, the nodes claim their names on the domain (check_graph_free): a second
    graph's node, or a second controller / robot loop / operator started with `ros2 run` on a
    domain and namespace that already have one, is refused, naming the one there.

    Ctrl-C, SIGTERM and SIGHUP only raise a flag, seen within STOP_POLL_S (the wait is bounded so that
    Python gets to run its handler at all). rclpy's own handler ends in a KeyboardInterrupt
    wherever Python happens to be; inside rclpy's C++ message take that surfaced as
    "RuntimeError: Unable to convert call argument" and an exit status of 1.

    started(nodes) / stopping(nodes), if given, run once the nodes are on the executor (a
    loop owner's thread starts: nodes/robot_loop.py) and before they are destroyed.

    A node that refuses to start (a parameter out of range, a missing file: an exception from
    its constructor) is said as "[FATAL] [<program>]: cannot start: <why>" on stderr and the
    process exits 1 (SystemExit); an unexpected exception also prints its traceback.
    """
    started_at = time.monotonic()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop_requested = []
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, lambda number, frame: stop_requested.append(number))
    nodes, made_nodes = [], []
    if executor_class is None:
        from rclpy.experimental import EventsExecutor as executor_class
    executor = executor_class()
    refused = None
    process_claims = claims.Claims()
    try:
        try:
            made = node_class()
            made_nodes = list(made) if isinstance(made, (list, tuple)) else [made]
            # one graph per domain and namespace: before the nodes spin (serve, publish)
            check_graph_free(made_nodes, started_at, process_claims)
            nodes = made_nodes
        except ExternalShutdownException:
            raise
        except Exception as error:  # noqa: BLE001 - said below, then exit 1
            refused = error
        else:
            for node in nodes:
                executor.add_node(node)
            # what start-up made (modules, nodes, the simulator) lives as long as the process: out
            # of the collector's sight, a full collection (which stops every thread, the
            # executor's too) only scans what came after: tens of ms instead of hundreds
            gc.freeze()
            if started is not None:
                started(nodes)
            while not stop_requested and rclpy.ok():
                executor.spin_once(timeout_sec=STOP_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if stopping is not None and nodes:
            stopping(nodes)
        executor.shutdown(timeout_sec=1.0)
        for node in reversed(nodes or made_nodes):
            node.destroy_node()
        if refused is not None:
            report_start_failure(refused)
        rclpy.try_shutdown()
        process_claims.release()
    if refused is not None:
        raise SystemExit(1)


#: Errors a node raises for what it was started with (parameters, files): their message says it
#: all. Anything else is a bug: its traceback is printed too.
START_REFUSALS = (ValueError, OSError, ParameterException)


def report_start_failure(error: BaseException) -> None:
    """Say why the node(s) did not start: its message, on stderr (whatever the log settings,
    --disable-stdout-logs or a log level: it is the process's last word)."""
    program = os.path.basename(sys.argv[0]) or 'node'
    if not isinstance(error, START_REFUSALS):
        traceback.print_exception(error)
    print(f'[FATAL] [{program}]: cannot start: {error}', file=sys.stderr, flush=True)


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


# Per-period messages of the control loop, built once per publisher and refilled in place:
# rclpy's publish() serializes the message before it returns, so the next fill cannot change
# what was sent. Constructing a RobotState costs ~10x more than refilling one (the generated
# constructor and setters build and check every field), and the loop publishes several per period.
class ReusedRobotState:
    """One publisher's RobotState, refilled every period (what robot_state() builds, in place)."""

    def __init__(self, frame_id: str):
        self.msg = RobotState()
        self.msg.header.frame_id = frame_id
        self._stamp = self.msg.header.stamp
        self._position, self._velocity = self.msg.position, self.msg.velocity
        self._external_force = self.msg.external_force

    def fill(self, stamp_ns: int, position, velocity, external_force) -> RobotState:
        self._stamp.sec, self._stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        self._position[:] = position
        self._velocity[:] = velocity
        self._external_force[:] = external_force
        return self.msg


class ReusedRobotCommand:
    """One publisher's RobotCommand, refilled every period (what robot_command() builds, in place)."""

    def __init__(self):
        self.msg = RobotCommand()
        self._stamp = self.msg.header.stamp
        self._force = self.msg.force

    def fill(self, stamp_ns: int, force) -> RobotCommand:
        self._stamp.sec, self._stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        self._force[:] = force
        return self.msg


class ReusedClock:
    """The /clock message, refilled every period."""

    def __init__(self):
        self.msg = Clock()
        self._stamp = self.msg.clock

    def fill(self, stamp_ns: int) -> Clock:
        self._stamp.sec, self._stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        return self.msg


def in_thread(node, work: Callable[[], Any], then: Callable[[bool, Any], None],
              period: float = 0.01) -> None:
    """Run work() in a worker thread without blocking the executor, whose timers and services
    go on meanwhile; then(True, result) or then(False, exception) follows on the executor's
    thread (polled every period s, as when() does)."""
    outcome = []

    def run():
        try:
            outcome.append((True, work()))
        except BaseException as error:  # noqa: BLE001 - handed to then()
            outcome.append((False, error))
    threading.Thread(target=run, name=f'{node.get_name()}-worker', daemon=True).start()
    when(node, lambda: bool(outcome), math.inf, lambda _: then(*outcome[0]), period)


def when(node, condition: Callable[[], bool], timeout: float, then: Callable[[bool], None],
         period: float = 0.01) -> None:
    """Call then(condition()) on the executor's thread once condition() holds, or after timeout
    s: a timer, not a coroutine. rclpy Jazzy's EventsExecutor busy-waits while a coroutine
    awaits (ros2/rclpy#1405), which took a core for the whole of each writing (docs/robot_loop.md).

    Polls on the wall clock (sim time stands still while peers are missing)."""
    if condition():
        then(True)
        return
    deadline = time.monotonic() + timeout
    timer = None

    def poll():
        held = condition()
        if held or time.monotonic() > deadline:
            node.destroy_timer(timer)
            then(held)
    timer = node.create_timer(period, poll, clock=STEADY_CLOCK)


class GoalAnswers:
    """Action goals answered from a callback, without a coroutine that awaits the work.

    The server's handle_accepted_callback starts the work and keeps the goal handle; whoever
    ends the work calls answer() on the executor's thread, and the server's execute_callback
    (this object's execute) sets the goal's final state and returns its result at once. So the
    goal is ACCEPTED (not EXECUTING) while the work runs: an awaiting execute coroutine would
    keep rclpy Jazzy's EventsExecutor busy for as long (when())."""

    def __init__(self):
        self._answers = {}

    def answer(self, goal_handle, state: str, result) -> None:
        """End goal_handle: state 'succeed', 'abort' or 'canceled', with result."""
        self._answers[bytes(goal_handle.goal_id.uuid)] = (state, result)
        goal_handle.execute()

    def execute(self, goal_handle):
        state, result = self._answers.pop(bytes(goal_handle.goal_id.uuid))
        getattr(goal_handle, state)()
        return result


async def wait_for_condition(node, condition: Callable[[], bool], timeout: float,
                             period: float = 0.01) -> bool:
    """In a coroutine callback: wait, without blocking the executor, until condition() holds
    (polled by when()); False after timeout s. For an executor that sleeps while a coroutine
    awaits (the translator's SingleThreadedExecutor), not the EventsExecutor."""
    done = Future()
    when(node, condition, timeout, done.set_result, period)
    return await done
