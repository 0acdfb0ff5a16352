"""robot_loop: the robot loop with one owner of time, as ros2_control's controller_manager runs it.

    ros2 run mo2mo_ros robot_loop [--config-dir DIR] [--namespace NS] [--no-clock]
                                  [--no-operator] [--ros-args ...]

The same four nodes as motion_copy_system (leader and follower sim_robot, bilateral_controller,
operator, each with its parameters file, services, actions, parameters and diagnostics), composed
in one process, but the control links are not topics: one thread runs, per control period,

    read both robots (robots/robot.py MujocoRobot.read)  ->  the operator's hand force (its
    hand_force(), ROS-free core)  ->  the controller's ControlLoop.receive (control/loop.py:
    the law, lockstep matching, hold, watchdog)  ->  write both robots (MujocoRobot.write)

with one period (control_period, config/control_period.yaml, which every node reads; a node
given another is refused at start) and no DDS inside. Every sample is still published with the
topics and stamps the separate nodes use (/<role>/state, /<role>/command, /motion/*,
/<role>/joint_states, /<role>/external_wrench, /tf, /leader/hand_wrench, /clock) for the recorder and
other observers, as serialized bytes
(nodes/raw_messages.py), after the period's write: in lockstep right away, in real time in the
period's slack (the loop never waits for DDS; a backlog is carried to the next period and counted).

Parameters (node robot_loop, config/robot_loop.yaml): sync_mode lockstep (as fast as the CPU
allows, sim time the clock) or realtime (one period per period of the steady clock: gc kept
out of the loop (frozen at start, a young-generation collection in a period's slack every
gc_periods, the middle one every 100 x gc_periods), overruns and missed periods counted and
reported on /diagnostics, never silent; the loop thread under SCHED_FIFO at thread_priority
where the OS allows it);
publish_divisor (1: every sample; n: every n-th period's samples, a lighter recording).
The services of the nodes are served by the executor's thread meanwhile, under each node's lock.
An e-stop (the controller's ~/estop) is the loop's: served on a thread and executor of its own
(EStopServer: never behind the executor's other callbacks, which trail a loaded loop by seconds),
it only asks; the loop takes it at the start of its next period (before the law), writes zero
force to both robots in that period, publishes those commands at once (ahead of any backlog) and
records when (RobotLoop.estops: the period's stamp, the steady clock); the service answers with
that record (within ESTOP_ANSWER_WAIT).
docs/robot_loop.md ("One loop owner") says more.
"""
from __future__ import annotations

import argparse
from collections import deque
from dataclasses import dataclass
import gc
import math
import os
from pathlib import Path
import sys
import threading
import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_srvs.srv import Trigger

from mo2mo_ros.core import paths
from mo2mo_ros.core.names import ROLES, VIRTUAL_LEADER
from mo2mo_ros.control.loop import SAFETY_TICK
from mo2mo_ros.nodes import raw_messages
from mo2mo_ros.nodes.bilateral_controller import _NodeOutputs
from mo2mo_ros.nodes.common import STEADY_CLOCK, run_node
from mo2mo_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics, Report, pair_hardware_id
from mo2mo_ros.nodes.motion_copy_system import (compose, file_parameters,
                                                pair_namespace, ros_args_namespace)
from mo2mo_ros.nodes.params import Param, ParameterError, declare_parameters

#: [s] of a period kept free in real time: publishing in the slack stops this long before the
#: next deadline, and the wait before it spins instead of sleeping this long
SLACK_MARGIN = 0.0002
#: [s] a paused robot's state is re-read, answered and re-published this often (sim_robot's
#: republish_period): the controller hears it, as over DDS
REPUBLISH_PERIOD = 0.02
#: [s] longest the loop thread waits for the GIL while another thread holds it
SWITCH_INTERVAL = 0.0001
#: [s] longest an e-stop's answer waits for the loop to write zero force (then the controller
#: applies it itself and says so)
ESTOP_ANSWER_WAIT = 0.05


@dataclass(frozen=True)
class EStopApplied:
    """An e-stop as the loop applied it: served [s] (steady clock: when the service took the
    call), the period whose write was the first zero force (its stamp [ns]), applied [s] (steady
    clock, right after both robots were written), the robots written, and published [s] (steady
    clock, once their zero-force commands were handed to DDS, ahead of any backlog)."""
    served: float
    stamp_ns: int
    applied: float
    robots: tuple
    published: float

    @property
    def latency(self) -> float:
        return self.applied - self.served

    def describe(self) -> str:
        return (f'zero force written to {" and ".join(self.robots)} in period t = '
                f'{self.stamp_ns * 1e-9:.6f} s, at steady {self.applied:.6f} s, '
                f'{self.latency * 1e3:.1f} ms after the call was served (published '
                f'{(self.published - self.applied) * 1e3:.1f} ms later)')


def parameters() -> list[Param]:
    return [
        Param('sync_mode', 'lockstep', 'lockstep: periods as fast as the CPU allows, sim time the '
              'clock; realtime: one period per period of the steady clock',
              choices=('lockstep', 'realtime')),
        Param('publish_divisor', 1, 'publish the samples of every n-th period (1: every sample)',
              'periods', low=1, high=1000),
        Param('gc_periods', 100, 'realtime: a young-generation garbage collection in the slack '
              'of every n-th period (automatic collection is off while the loop runs)', 'periods',
              low=1),
        Param('thread_priority', 50, "realtime: the loop thread's SCHED_FIFO priority, as "
              "ros2_control's controller_manager (0: the normal scheduler; refused by the OS "
              'without CAP_SYS_NICE or an rtprio limit: said, and the loop runs unraised)',
              low=0, high=99),
    ]


def raise_thread_priority(priority: int, tid: int = 0) -> str | None:
    """Put thread `tid` (0: the calling one) under SCHED_FIFO at `priority` (1-99), its children
    (threads and processes it starts) back under the normal scheduler (SCHED_RESET_ON_FORK);
    None when done (or 0 asked), else why not."""
    if priority <= 0:
        return None
    if not hasattr(os, 'sched_setscheduler'):
        return 'this OS has no SCHED_FIFO (os.sched_setscheduler)'
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                              os.sched_param(priority))
    except OSError as error:
        return (f'{error.strerror or error}: give the process CAP_SYS_NICE or an rtprio limit '
                f'>= {priority} (/etc/security/limits.conf), or run it under chrt -f {priority}')
    return None


class RealtimeScheduling:
    """While the real-time loop runs: the loop thread under SCHED_FIFO at `priority`, and the
    process's other Python threads at `priority - 1`; restored on exit.

    A FIFO thread runs before every normal one the moment it wakes, so a busy neighbour cannot
    hold the loop off. But the loop needs the GIL, and a normal thread of this process that holds
    it (the executor's, serving a service or a timer) can be pre-empted by that neighbour while
    it does: the loop then waits for a thread that waits for the neighbour (priority inversion).
    One level below, those threads run when the loop sleeps and are not pre-empted by normal
    processes. They sleep when idle, as the loop does for most of its period; the kernel keeps
    5 % of each second for the rest of the machine (sched_rt_runtime_us)."""

    def __init__(self, priority: int):
        self.priority = priority
        self.saved: dict[int, tuple[int, int]] = {}   # native thread id -> (policy, priority)
        self.problem: str | None = None
        self.description = 'normal'

    def __enter__(self) -> 'RealtimeScheduling':
        if self.priority <= 0:
            return self
        me = threading.get_native_id()
        others = [t.native_id for t in threading.enumerate()
                  if t.native_id is not None and t.native_id != me]
        for tid, priority in [(me, self.priority)] + [(t, self.priority - 1) for t in others]:
            try:
                saved = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
            except OSError:
                continue   # the thread ended meanwhile
            if priority > 0 and (problem := raise_thread_priority(priority, tid)) is not None:
                if tid == me:
                    self.problem = problem
                    self.description = f'normal (SCHED_FIFO {self.priority} refused)'
                    return self
                continue
            self.saved[tid] = saved
        self.description = f'SCHED_FIFO {self.priority}'
        return self

    def __exit__(self, *exc) -> None:
        for tid, (policy, priority) in self.saved.items():
            try:
                os.sched_setscheduler(tid, policy, os.sched_param(priority))
            except OSError:
                pass   # ended meanwhile
        self.saved.clear()


class EStopServer:
    """The controller's ~/estop in the composed loop, on a node, executor and thread of its own
    (node `<controller>_estop`, the service under the controller's name): its answer never
    queues behind the main executor's callbacks. Spins from start() to close()."""

    def __init__(self, controller):
        self.node = Node(f'{controller.get_name()}_estop', namespace=controller.get_namespace(),
                         context=controller.context, use_global_arguments=False,
                         start_parameter_services=False)
        self.node.create_service(Trigger, f'{controller.get_fully_qualified_name()}/estop',
                                 controller.on_estop)
        self.executor = SingleThreadedExecutor(context=controller.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, name='estop', daemon=True)
        self.closed = False

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def start(self) -> None:
        self.thread.start()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


class Outbox:
    """(publisher, bytes) waiting to be published by the loop thread, in order."""

    def __init__(self):
        self.items = deque()
        self.carried = 0      # periods that ended with something still unpublished (real time)

    def put(self, publisher, data: bytes) -> None:
        self.items.append((publisher, data))

    def flush(self, until: float = math.inf) -> bool:
        """Publish until empty or perf_counter() reaches until; True when empty."""
        items, clock = self.items, time.perf_counter
        while items:
            if clock() >= until:
                return False
            publisher, data = items.popleft()
            publisher.publish(data)
        return True


class _DirectOutputs(_NodeOutputs):
    """The controller's outputs in the composed loop: answers go to the robots directly; the
    command and motion samples to the outbox; the rest (zero force, status, log) as the node's."""

    def __init__(self, node, loop: 'RobotLoop'):
        super().__init__(node)
        self.loop = loop

    def command(self, role, stamp_ns, force, observer) -> None:
        loop = self.loop
        loop.answers[role] = force
        node = self.node()
        node._command_msgs[role].fill(stamp_ns, force)   # the cached answer, as over DDS
        if loop.estop_pending is not None:    # the e-stop's first zero force: published at once
            loop.estop_commands[role] = (node.command_pubs[role],
                                         loop.raw_command.pack(stamp_ns, force))
        elif loop.publishing:
            loop.outbox.put(node.command_pubs[role], loop.raw_command.pack(stamp_ns, force))
            if observer is not None:
                loop.outbox.put(node.motion_pubs[role], loop.raw_motion[role].pack(
                    stamp_ns, observer.position, observer.velocity, observer.external_force))

    def virtual_leader(self, stamp_ns, position, velocity, force) -> None:
        loop = self.loop
        if loop.publishing:
            loop.outbox.put(self.node().virtual_leader_pub,
                            loop.raw_virtual.pack(stamp_ns, position, velocity, force))


class RobotLoop:
    """The loop owner: one thread, one period, read -> update -> write (module docstring)."""

    def __init__(self, owner: Node, sims: dict, controller, operator=None,
                 sync_mode: str = 'lockstep', publish_divisor: int = 1, gc_periods: int = 100,
                 thread_priority: int = 0):
        self.owner, self.sims, self.controller, self.operator = owner, sims, controller, operator
        self.period = controller.config.period
        for role, sim in sims.items():
            if abs(sim.control_period - self.period) > 1e-12:
                raise ParameterError(
                    f'{sim.get_fully_qualified_name()}: control_period {sim.control_period:g} s '
                    f"is not the controller's period {self.period:g} s: one loop has one period")
        self.period_ns = int(round(self.period * 1e9))
        self.realtime = sync_mode == 'realtime'
        self.publish_divisor = publish_divisor
        self.gc_periods = gc_periods
        self.thread_priority = thread_priority
        self.scheduling = 'normal'   # realtime: what the loop thread got ('SCHED_FIFO 50', ...)
        self.answers: dict = {}
        self.publishing = True
        self.outbox = Outbox()
        self.raw_state = {r: raw_messages.robot_state(r) for r in sims}
        self.raw_command = raw_messages.robot_command()
        self.raw_motion = {r: raw_messages.robot_state(r) for r in ROLES}
        self.raw_virtual = raw_messages.robot_state(VIRTUAL_LEADER)
        self.raw_clock = raw_messages.clock()
        self.raw_joints = {r: raw_messages.joint_state(list(s._joint_state.name))
                           for r, s in sims.items()}
        self.raw_wrench = {r: raw_messages.wrench_stamped(s._wrench.header.frame_id)
                           for r, s in sims.items()}
        self.raw_hand = raw_messages.wrench_stamped('leader')
        controller.loop.out = _DirectOutputs(controller, self)
        # the end of a replay or a writing is answered on the executor's thread, polled every
        # 10 ms (rclpy's EventsExecutor has no guard conditions)
        self._deferred = deque()
        owner.create_timer(0.01, self._run_deferred, clock=STEADY_CLOCK)
        controller.resolve = self.defer
        if operator is not None:
            operator.resolve = self.defer
        # the e-stop, applied by the loop (request_estop)
        self._estop_requested = threading.Event()
        self._estop_applied = threading.Event()
        self._estop_call = None          # (served, wall) of the e-stop asked for
        self.estop_pending = None        # served [s]: taken, zero force not yet written
        self.estop_commands = {}         # role -> (publisher, bytes): its zero force, at once
        self.estops = deque(maxlen=1000)  # EStopApplied, oldest first
        controller.estop_in_loop = self.request_estop
        self.estop_server = EStopServer(controller)
        # what the loop measured (read by /diagnostics and the bench)
        self.periods = 0              # periods run (both robots read; some may have waited)
        self.overruns = 0             # realtime: periods whose work ended after their deadline
        self.missed = 0               # realtime: deadlines skipped (sim time fell behind)
        self.lateness = deque(maxlen=100_000)   # realtime: [s] start - deadline per period
        self.work = deque(maxlen=100_000)       # [s] read -> write of each period
        self._subscribed_check = 0
        self._republished = -math.inf
        self._standard = {r: (False, False, False) for r in sims}
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name='robot_loop', daemon=True)
        self.error: BaseException | None = None
        self.started_at = self.stopped_at = None   # [s] monotonic: the real-time loop's span

    # --- executor side -----------------------------------------------------------------------
    def defer(self, call, *args) -> None:
        """From the loop's thread: call(*args) on the executor's thread."""
        self._deferred.append((call, args))

    def _run_deferred(self) -> None:
        while self._deferred:
            call, args = self._deferred.popleft()
            call(*args)

    def request_estop(self, served: float, wall: float) -> str | None:
        """From the controller's ~/estop: the loop applies it at the start of its next period;
        what it applied (EStopApplied.describe()), or None when it did not within
        ESTOP_ANSWER_WAIT (not running, paused, or behind: then the caller applies it)."""
        if not self.thread.is_alive():
            return None
        self._estop_applied.clear()
        self._estop_call = (served, wall)
        self._estop_requested.set()
        if self._estop_applied.wait(ESTOP_ANSWER_WAIT):
            return self.estops[-1].describe()
        self._estop_requested.clear()
        return None

    def take_estop(self) -> None:
        """On the loop's thread, before the period's law: latch the e-stop asked for."""
        self._estop_requested.clear()
        served, wall = self._estop_call
        with self.controller.lock:
            self.controller.loop.estop(served, wall)
        if self.estop_pending is None:
            self.estop_pending = served

    def estop_written(self, stamp_ns: int) -> None:
        """On the loop's thread: the e-stop's zero force is written to the robots."""
        applied = time.monotonic()
        for publisher, data in self.estop_commands.values():
            publisher.publish(data)
        record = EStopApplied(self.estop_pending, stamp_ns, applied, tuple(self.answers),
                              time.monotonic())
        self.estop_commands = {}
        self.estop_pending = None
        self.estops.append(record)
        latch = self.controller.loop.latch
        if self.operator is not None and latch is not None:
            # the hand stops writing from the next period, not when ~/status arrives
            self.operator.set_estop_latched(latch.reason())
        self._estop_applied.set()

    def start(self) -> 'RobotLoop':
        # Python hands the GIL to a waiting thread every switch interval (5 ms by default): with
        # the executor's thread busy (a service, an in-process observer) the loop would wait up
        # to that long each time it lets the GIL go (a MuJoCo step, a publish). Process-wide.
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL))
        self.estop_server.start()   # before the loop: its thread is raised with the others
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self.thread.is_alive() and threading.current_thread() is not self.thread:
            self.thread.join(timeout=5.0)
        self.estop_server.close()

    # --- the loop ----------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            if self.realtime:
                self._run_realtime()
            else:
                self._run_lockstep()
        except BaseException as error:  # noqa: BLE001 - said, and the loop stops: never silent
            self.error = error
            self.owner.get_logger().fatal(f'robot loop stopped: {type(error).__name__}: {error}')
            raise

    def _run_lockstep(self) -> None:
        next_tick = time.monotonic()
        stop = self._stop
        while not stop.is_set():
            now = time.monotonic()
            ran = self.step(now)
            # after the period, at its time: the loop's own gaps (a descheduled thread) are not
            # a robot's silence; a robot not read (paused, not finite) is
            if now >= next_tick:
                next_tick = now + SAFETY_TICK
                self.tick(now)
            if not ran:
                time.sleep(0.001)
            self.outbox.flush()

    def _run_realtime(self) -> None:
        with RealtimeScheduling(self.thread_priority) as scheduling:
            self.scheduling = scheduling.description
            if scheduling.problem:
                self.owner.get_logger().warning(
                    f'robot loop: thread_priority {self.thread_priority} not set, the loop runs '
                    f'at normal priority: {scheduling.problem}')
            self._realtime_periods()

    def _realtime_periods(self) -> None:
        period, clock, stop = self.period, time.perf_counter, self._stop
        gc_was_enabled = gc.isenabled()
        gc.disable()   # a full collection stops every thread: only young ones, in the slack
        try:
            self.started_at = time.monotonic()
            deadline = clock() + period
            next_tick = time.monotonic()
            while not stop.is_set():
                wait = deadline - clock()
                if wait > SLACK_MARGIN:
                    time.sleep(wait - SLACK_MARGIN)
                while clock() < deadline:
                    pass
                start = clock()
                self.lateness.append(start - deadline)
                now = time.monotonic()
                self.step(now)
                if now >= next_tick:
                    next_tick = now + SAFETY_TICK
                    self.tick(now)
                end = clock()
                deadline += period
                if end > deadline:
                    self.overruns += 1
                    skipped = int((end - deadline) // period) + 1
                    self.missed += skipped
                    deadline += skipped * period
                    if not self.outbox.flush(end):   # nothing: the next period is due
                        self.outbox.carried += 1
                    continue
                if not self.outbox.flush(deadline - SLACK_MARGIN):
                    self.outbox.carried += 1
                if self.periods % self.gc_periods == 0 and clock() < deadline - 2 * SLACK_MARGIN:
                    # young objects each time, the middle generation every 100th (what survives
                    # a young collection: cycles there would otherwise accumulate); the oldest,
                    # frozen at start, is left to the end
                    gc.collect(1 if self.periods % (100 * self.gc_periods) == 0 else 0)
        finally:
            self.stopped_at = time.monotonic()
            if gc_was_enabled:
                gc.enable()

    def tick(self, now: float) -> None:
        with self.controller.lock:
            self.controller.loop.tick(now)

    def step(self, now: float) -> bool:
        """One period: read both robots, the hand, the law, write; False when it could not run
        (a robot paused, or its state not finite).

        As over DDS, a state answered already gets its cached answer again ('repeat'), and a
        paused robot's state is still read, answered and re-published every REPUBLISH_PERIOD
        (the sims' republish_period), so that the controller hears it (no hold, no watchdog)
        and the robots go on from where they were when the pause ends."""
        t0 = time.perf_counter()
        if self._estop_requested.is_set():
            self.take_estop()
        sims, outbox = self.sims, self.outbox
        paused = any(sim.paused for sim in sims.values())
        if paused and now - self._republished < REPUBLISH_PERIOD:
            return False
        self.publishing = publishing = paused or self.periods % self.publish_divisor == 0
        readings = {}
        for role, sim in sims.items():
            with sim.lock:
                reading = sim.robot.read()
                effort = sim.robot.applied_effort() if publishing else None
            if not reading.finite:
                sim.publish_state()   # says why (an error, throttled) and counts it
                return False
            readings[role] = reading
            if publishing:
                self.publish_reading(role, sim, reading, effort)
        leader = readings.get('leader')
        if self.operator is not None and leader is not None:
            with self.operator.lock:
                force = self.operator.hand_force(leader.stamp_ns, leader.position,
                                                 leader.velocity)
            if force is not None:
                problem = sims['leader'].robot.set_hand(force)
                if problem:
                    sims['leader'].warn_input(problem, 'hand force', 'leader/hand_wrench',
                                              force, leader.stamp_ns)
                if publishing:
                    outbox.put(self.operator.wrench_pub, self.raw_hand.pack(leader.stamp_ns, force))
        answers = self.answers
        answers.clear()
        controller = self.controller
        with controller.lock:
            for role, reading in readings.items():
                if controller.loop.receive(role, reading.stamp_ns, reading.position,
                                           now) == 'repeat':
                    answers[role] = controller._command_msgs[role].msg.force.copy()
        if paused:
            self._republished = now
            return False
        for role, force in answers.items():
            sim = sims[role]
            with sim.lock:
                if sim.robot.stamp_ns != readings[role].stamp_ns:
                    continue   # stepped meanwhile (~/step): this answer is for a past period
                problem = sim.robot.write(force)
            if problem:
                sim.warn_input(problem, 'command', f'{role}/command', force,
                               readings[role].stamp_ns)
        if self.estop_pending is not None and answers:
            self.estop_written(max(r.stamp_ns for r in readings.values()))
        self.periods += 1
        self.work.append(time.perf_counter() - t0)
        return True

    def publish_reading(self, role: str, sim, reading, effort) -> None:
        outbox, stamp = self.outbox, reading.stamp_ns
        outbox.put(sim.state_pub, self.raw_state[role].pack(
            stamp, reading.position, reading.velocity, reading.external_force))
        if sim.clock_pub is not None:
            outbox.put(sim.clock_pub, self.raw_clock.pack(stamp))
        # the standard interfaces only while they have a subscriber (checked every 100 periods)
        if self._subscribed_check <= 0:
            self._subscribed_check = 100
            self._standard = {r: (s.joint_state_pub.get_subscription_count() > 0,
                                  s.wrench_pub.get_subscription_count() > 0,
                                  s.tf_pub.get_subscription_count() > 0)
                              for r, s in self.sims.items()}
        self._subscribed_check -= role == 'follower'
        joints, wrench, tf = self._standard[role]
        if tf and (msg := sim.tf_message(stamp, reading.position)) is not None:
            outbox.put(sim.tf_pub, serialize_message(msg))
        if joints:
            outbox.put(sim.joint_state_pub, self.raw_joints[role].pack(
                stamp, reading.position, reading.velocity, effort))
        if wrench:
            outbox.put(sim.wrench_pub, self.raw_wrench[role].pack(stamp, reading.external_force))

    # --- diagnostics -------------------------------------------------------------------------
    def diagnose(self, report: Report) -> None:
        report.add('sync mode', 'realtime' if self.realtime else 'lockstep')
        report.add('period [s]', self.period)
        rate = report.rate('periods/s', self.periods)
        report.add('real-time factor', rate * self.period)
        work = list(self.work)[-1000:]
        if work:
            report.add('work p99 [us]', _percentile(work, 99) * 1e6)
        if self.error is not None:
            report.flag(ERROR, f'loop stopped: {self.error}')
        if self.estops:
            report.add('last e-stop: zero force written after [ms]', self.estops[-1].latency * 1e3)
        if self.realtime:
            report.add('scheduling', self.scheduling)
            late = list(self.lateness)[-1000:]
            if late:
                report.add('start lateness p99 [us]', _percentile(late, 99) * 1e6)
            if n := report.new('overruns', self.overruns):
                report.flag(WARN, f'{n} periods overran their deadline')
            if n := report.new('missed periods', self.missed):
                report.flag(WARN, f'{n} periods missed (sim time behind real time)')
            if n := report.new('publish backlog periods', self.outbox.carried):
                report.flag(OK, f'{n} periods left samples to publish in the next one')
        else:
            report.new('publish backlog periods', self.outbox.carried)


def _percentile(values, q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


class RobotLoopNode(Node):
    """The loop owner's node: its parameters and /diagnostics ('robot_loop: composed loop')."""

    def __init__(self, nodes: list, **kwargs):
        super().__init__('robot_loop', **kwargs)
        values = declare_parameters(self, parameters())
        sims = {n.role: n for n in nodes if n.get_name() == 'sim_robot'}
        (controller,) = [n for n in nodes if n.get_name() == 'bilateral_controller']
        operators = [n for n in nodes if n.get_name() == 'operator']
        self.loop = RobotLoop(self, sims, controller, operators[0] if operators else None,
                              sync_mode=values['sync_mode'],
                              publish_divisor=values['publish_divisor'],
                              gc_periods=values['gc_periods'],
                              thread_priority=values['thread_priority'])
        self.diagnostics = Diagnostics(self, 'composed loop', self.loop.diagnose,
                                       hardware_id=pair_hardware_id(self, sims))
        self.get_logger().info(
            f'robot loop: {values["sync_mode"]}, one period of {self.loop.period * 1e6:g} us for '
            f'{", ".join(sims)}{" and the operator" if operators else ""}, in one thread; every '
            f'{values["publish_divisor"]} period(s) published')

    def destroy_node(self) -> None:
        self.loop.estop_server.close()   # (stop() closes it too; a loop never started has it)
        super().destroy_node()


def compose_loop(context=None, config_dir=None, overrides: dict | None = None,
                 namespace: str = '/', operator: bool = True) -> list:
    """The nodes of the composed loop (robot_loop last), its thread not yet started:
    `nodes[-1].loop.start()` once the nodes are on an executor."""
    overrides = dict(overrides or {})
    own = overrides.pop('robot_loop', {})
    nodes = compose(context, config_dir, overrides=overrides, namespace=namespace, driven=True,
                    operator=operator)
    try:
        kwargs = {} if context is None else {'context': context}
        params = (paths.config_dir() if config_dir is None else Path(config_dir)) / 'robot_loop.yaml'
        from_file = file_parameters(params, '/') if params.is_file() else []
        nodes.append(RobotLoopNode(
            nodes, cli_args=['--ros-args', '-r', f'__ns:={pair_namespace(namespace, "/")}'],
            parameter_overrides=from_file + [Parameter(k, value=v) for k, v in own.items()],
            **kwargs))
    except BaseException:
        for node in reversed(nodes):
            node.destroy_node()
        raise
    return nodes


def main(args=None):
    argv = list(sys.argv if args is None else args)
    own = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    parser = argparse.ArgumentParser(prog='robot_loop', description=__doc__.split('\n\n')[0])
    parser.add_argument('--config-dir', default=str(paths.config_dir()), help='default: %(default)s')
    parser.add_argument('--namespace', default=None, help="the pair's namespace (as "
                        'motion_copy_system --namespace)')
    parser.add_argument('--no-clock', action='store_true',
                        help='the follower does not publish /clock (a second pair in the graph)')
    parser.add_argument('--no-operator', action='store_true',
                        help='no synthetic hand: the leader gets no hand force')
    options = parser.parse_args(own)
    namespace = options.namespace or ros_args_namespace(argv) or '/'
    overrides = {'follower': {'publish_clock': False}} if options.no_clock else {}

    def make():
        nodes = compose_loop(config_dir=options.config_dir, overrides=overrides,
                             namespace=namespace, operator=not options.no_operator)
        return nodes
    run_node(make, argv, started=lambda nodes: nodes[-1].loop.start(),
             stopping=lambda nodes: nodes[-1].loop.stop())


if __name__ == '__main__':
    main()
