"""Closed-loop lockstep control rate over DDS, beside a bare rclpy ping-pong measured in the same run.

    source scripts/setup.sh && python bench/bench_control_loop.py [--seconds 3] [--with-operator]
        [--rt-seconds 60] [--busy 2] [--skip pingpong processes inprocess robotloop realtime
        compiled]

The loop is the real graph: leader and follower sim_robot, bilateral_controller in bilateral mode,
lockstep (each sim advances one control period when the command stamped with its state arrives;
the leader is run with lockstep_inputs [command] so no operator is needed, --with-operator adds
the operator process and lets the leader wait for its hand wrench too). One control period is
one round trip sim -> controller -> sim, so the bare reference is a ping-pong round trip.

(c) bare ping-pong: RobotState on CONTROL_QOS echoed back, two processes (each spinning as a
    node's main() does) and in one process (Single/MultiThreaded/Events executor).
(a) separate processes (the executables, as `ros2 run` starts them) at 1 ms and 100 us control
    periods: control periods/s, real-time factor (sim time / wall time), state -> command
    latency p50/p99 from a probe process-side subscriber that timestamps /follower/state stamped
    t_k and /follower/command stamped t_k on arrival (raw subscriptions: the probe does not
    deserialize), CPU use of each process.
(b) the same nodes composed in one process on one executor at 100 us (and 1 ms); the nodes
    spin on the EventsExecutor in (a) too (run_node): the rate is
    read off the follower node without any probe; the latency comes from a second run with the
    probe node on the same executor (its callbacks slow the loop it measures: rate shown too).

(d) robot_loop (nodes/robot_loop.py): one thread, read -> update -> write by direct calls, every
    sample published, at 100 us and 1 ms, with an observer process (raw subscriptions to every
    per-period topic, the recorder's depth) whose counts say what reached it, and without; beside
    the loop's own work timed alone (two MujocoRobot + ControlLoop, no ROS) and the bare in-process
    round trip (events executor). Targets: >= 2x the bare round trip, within 2x of the work.
(e) robot_loop in real time at 1 kHz for --rt-seconds (60), alone and beside --busy (2) busy
    processes: missed periods (deadlines skipped / all), jitter p99 (change of the start lateness
    between consecutive periods), start lateness p99 / max, overruns; the load average is printed.
(f) the per-period work compiled (mo2mo_ros/control: _periods.c against the mujoco wheel's
    libmujoco) beside its Python reference (PythonPeriods: core/ in Python), the same periods
    (two MujocoRobot with their sensor model, the bilateral law through ControlLoop, the hand's
    force) at 100 us and 1 ms, in calls of 1,000 periods, each period recorded; the two measured
    in alternating windows of the same run. Target: compiled >= 10x the Python periods/s (at
    100 us: at 1 ms, 10 mj_step substeps a robot are most of a compiled period).

Ratios: loop period / bare round trip (mean, i.e. bare round trips per s / loop periods per s),
and latency / bare one-way (half the round trip). Private DDS domain on localhost; every
subprocess gets SIGINT at the end, then SIGKILL if it lingers. On a shared 2-core machine the
numbers move by 10-20 % from run to run: compare rows of the same run.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'mo2mo_ros' / 'config'   # the mo2mo_ros package folder's
EXECUTABLES = ROOT / '.venv' / 'lib' / 'mo2mo_ros'


# --- helpers --------------------------------------------------------------------------------------
def percentile(values, q):
    if not values:
        return float('nan')
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


def cdr_stamp_ns(data: bytes) -> int:
    """Header stamp of a serialized RobotState / RobotCommand (CDR: 4-byte encapsulation first)."""
    sec, nanosec = struct.unpack_from('<iI', data, 4)
    return sec * 1_000_000_000 + nanosec


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (all threads) [s]."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Spinner:
    """An executor spinning in a thread that can be stopped: spin_once with a timeout in a loop
    (EventsExecutor.spin() alone was seen deaf to SIGINT at 100 % CPU; this never calls it)."""

    def __init__(self, executor):
        self.executor = executor
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        import rclpy
        try:
            while not self.stop.is_set():
                self.executor.spin_once(timeout_sec=0.05)
        except (rclpy.executors.ExternalShutdownException, rclpy.executors.ShutdownException):
            pass

    def start(self):
        self.thread.start()
        return self

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5.0)
        if self.thread.is_alive():
            raise RuntimeError('executor thread did not stop')
        if hasattr(self.executor, 'shutdown'):
            self.executor.shutdown(timeout_sec=1.0)


def make_executor(kind: str, context):
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    if kind == 'multi':
        return MultiThreadedExecutor(context=context)
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    raise ValueError(kind)


class Processes:
    """Subprocesses with logs in files; SIGINT, then SIGKILL, for every one at close()."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.folder / f'{name}.log', 'wb')
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
        log.close()
        self.procs.append((name, p))
        return p

    def log(self, name: str) -> str:
        return (self.folder / f'{name}.log').read_text(errors='replace')

    def check_alive(self):
        for name, p in self.procs:
            if p.poll() is not None:
                raise RuntimeError(f'{name} exited {p.returncode}:\n{self.log(name)[-3000:]}')

    def close(self) -> dict[str, int]:
        codes = {}
        for _, p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for name, p in self.procs:
            try:
                codes[name] = p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
        self.procs.clear()
        return codes


# --- bare ping-pong -------------------------------------------------------------------------------
def pong_main() -> None:
    """Child process: echo /bench/ping back on /bench/pong, spinning as run_node does."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from mo2mo_msgs.msg import RobotState
    from mo2mo_ros.nodes.common import CONTROL_QOS
    rclpy.init()
    node = Node('bench_pong')
    pub = node.create_publisher(RobotState, '/bench/pong', CONTROL_QOS)
    node.create_subscription(RobotState, '/bench/ping', pub.publish, CONTROL_QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


class Pinger:
    """Sends RobotState on /bench/ping, the next one as soon as the echo is back; round trips."""

    def __init__(self, node):
        from mo2mo_msgs.msg import RobotState
        from mo2mo_ros.nodes.common import CONTROL_QOS
        self.msg = RobotState()
        self.msg.position = [0.1, 0.2, 0.3]
        self.pub = node.create_publisher(RobotState, '/bench/ping', CONTROL_QOS)
        node.create_subscription(RobotState, '/bench/pong', self.on_pong, CONTROL_QOS)
        node.create_timer(0.2, self.kick)
        self.seq = 0
        self.sent_at = 0
        self.rtts: list[int] = []
        self.recording = False
        self.last_pong = 0.0

    def send(self):
        self.seq += 1
        self.msg.header.stamp.nanosec = self.seq % 1_000_000_000
        self.sent_at = time.perf_counter_ns()
        self.pub.publish(self.msg)

    def kick(self):  # (re)start: before discovery, the first pings go nowhere
        if time.monotonic() - self.last_pong > 0.2:
            self.send()

    def on_pong(self, msg):
        now = time.perf_counter_ns()
        if msg.header.stamp.nanosec != self.seq % 1_000_000_000:
            return  # an echo of a kick that crossed a pong
        if self.recording:
            self.rtts.append(now - self.sent_at)
        self.last_pong = time.monotonic()
        self.send()


def pingpong_summary(name, rtts_ns, window_s, cpu=None):
    rtts = [x * 1e-3 for x in rtts_ns]
    return {'name': name, 'n': len(rtts), 'per_s': len(rtts) / window_s,
            'mean_us': statistics.fmean(rtts) if rtts else float('nan'),
            'p50_us': percentile(rtts, 50), 'p99_us': percentile(rtts, 99), 'cpu': cpu}


def bench_pingpong_two_process(seconds: float, procs: Processes):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    ctx = Context()
    rclpy.init(context=ctx)
    pong = procs.start('pong', [sys.executable, __file__, '--pong'])
    node = Node('bench_ping', context=ctx)
    pinger = Pinger(node)
    ex = make_executor('single', ctx)
    ex.add_node(node)
    spinner = Spinner(ex).start()
    try:
        wait_for(lambda: time.monotonic() - pinger.last_pong < 0.1,
                 30, 'ping-pong to start', procs)
        time.sleep(0.5)
        cpu0, self0 = cpu_seconds(pong.pid), cpu_seconds(os.getpid())
        pinger.recording = True
        t0 = time.perf_counter()
        time.sleep(seconds)
        pinger.recording = False
        window = time.perf_counter() - t0
        cpu = {'pong': (cpu_seconds(pong.pid) - cpu0) / window,
               'ping (bench)': (cpu_seconds(os.getpid()) - self0) / window}
    finally:
        spinner.close()
        node.destroy_node()
        ctx.try_shutdown()
        procs.close()
    return pingpong_summary('two processes (spin: SingleThreaded)', pinger.rtts, window, cpu)


def bench_pingpong_in_process(kind: str, seconds: float):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from mo2mo_msgs.msg import RobotState
    from mo2mo_ros.nodes.common import CONTROL_QOS
    ctx = Context()
    rclpy.init(context=ctx)
    pong = Node('bench_pong', context=ctx)
    pub = pong.create_publisher(RobotState, '/bench/pong', CONTROL_QOS)
    pong.create_subscription(RobotState, '/bench/ping', pub.publish, CONTROL_QOS)
    ping = Node('bench_ping', context=ctx)
    pinger = Pinger(ping)
    ex = make_executor(kind, ctx)
    ex.add_node(pong)
    ex.add_node(ping)
    spinner = Spinner(ex).start()
    try:
        wait_for(lambda: time.monotonic() - pinger.last_pong < 0.1, 30, 'in-process ping-pong')
        time.sleep(0.3)
        self0 = cpu_seconds(os.getpid())
        pinger.recording = True
        t0 = time.perf_counter()
        time.sleep(seconds)
        pinger.recording = False
        window = time.perf_counter() - t0
        cpu = {'process': (cpu_seconds(os.getpid()) - self0) / window}
    finally:
        spinner.close()
        for n in (ping, pong):
            n.destroy_node()
        ctx.try_shutdown()
    return pingpong_summary(f'one process, {kind}', pinger.rtts, window, cpu)


def wait_for(predicate, timeout, what, procs: Processes | None = None):
    deadline = time.monotonic() + timeout
    while not predicate():
        if procs is not None:
            procs.check_alive()
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout:.0f} s waiting for {what}')
        time.sleep(0.02)


# --- the control loop -----------------------------------------------------------------------------
class LoopProbe:
    """Raw subscriptions to /follower/state and /follower/command: arrival time per stamp."""

    def __init__(self, node):
        from mo2mo_msgs.msg import RobotCommand, RobotState
        from mo2mo_ros.nodes.common import CONTROL_QOS
        self.state_at: dict[int, int] = {}
        self.command_at: dict[int, int] = {}
        self.last = (0, 0)   # (perf_counter_ns, stamp_ns) of the newest state
        self.recording = False
        node.create_subscription(RobotState, '/follower/state', self.on_state, CONTROL_QOS, raw=True)
        node.create_subscription(RobotCommand, '/follower/command', self.on_command, CONTROL_QOS,
                                 raw=True)

    def on_state(self, data):
        now = time.perf_counter_ns()
        stamp = cdr_stamp_ns(data)
        self.last = (now, stamp)
        if self.recording:
            self.state_at[stamp] = now

    def on_command(self, data):
        now = time.perf_counter_ns()
        if self.recording:
            self.command_at[cdr_stamp_ns(data)] = now

    def latencies_us(self):
        return [(self.command_at[k] - t) * 1e-3 for k, t in self.state_at.items()
                if k in self.command_at and self.command_at[k] >= t]


def node_command(executable: str) -> list[str]:
    """How a node process is started: the installed executable, as `ros2 run` finds it."""
    return [str(EXECUTABLES / executable), '--ros-args']


def sim_args(role: str, period: float, with_operator: bool) -> list[str]:
    from mo2mo_ros.robots.robot_model import HOME
    args = ['-r', f'__ns:=/{role}', '--params-file', str(CONFIG / f'sim_{role}.yaml'),
            '-p', f'control_period:={period!r}', '-p', f'home:={list(HOME)}']
    if role == 'leader' and not with_operator:
        args += ['-p', 'lockstep_inputs:=[command]']
    return args


def controller_args(period: float) -> list[str]:
    return ['--params-file', str(CONFIG / 'bilateral_controller.yaml'), '-p',
            f'control_period:={period!r}']


def loop_summary(name, period, rate, latencies, cpu=None, note=''):
    return {'name': name, 'period': period, 'rate': rate, 'rtf': rate * period,
            'p50_us': percentile(latencies, 50), 'p99_us': percentile(latencies, 99),
            'n_lat': len(latencies), 'cpu': cpu, 'note': note}


def bench_loop_processes(period: float, seconds: float, with_operator: bool, procs: Processes):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    period_ns = int(round(period * 1e9))
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node('bench_loop_probe', context=ctx)
    probe = LoopProbe(node)
    ex = make_executor('single', ctx)
    ex.add_node(node)
    spinner = Spinner(ex).start()
    exe = node_command
    pids = {}
    try:
        pids['leader'] = procs.start('leader', exe('sim_robot') + sim_args('leader', period, with_operator)).pid
        pids['follower'] = procs.start('follower', exe('sim_robot') + sim_args('follower', period, with_operator)).pid
        pids['controller'] = procs.start('controller', exe('bilateral_controller') + controller_args(period)).pid
        if with_operator:
            pids['operator'] = procs.start('operator', exe('operator') + [
                '--params-file', str(CONFIG / 'operator.yaml')]).pid
        # running: the follower's stamp moves (0.2 s re-announcements do not advance it)
        wait_for(lambda: probe.last[1] > 200 * period_ns, 60, 'the lockstep loop to run', procs)
        time.sleep(0.5)
        cpu0 = {k: cpu_seconds(p) for k, p in pids.items()}
        cpu0['probe (bench)'] = cpu_seconds(os.getpid())
        probe.recording = True
        t0, s0 = probe.last
        time.sleep(seconds)
        t1, s1 = probe.last
        probe.recording = False
        procs.check_alive()
        window = (t1 - t0) * 1e-9
        cpu = {k: (cpu_seconds(pids[k]) if k in pids else cpu_seconds(os.getpid())) - v
               for k, v in cpu0.items()}
        cpu = {k: v / window for k, v in cpu.items()}
    finally:
        spinner.close()
        node.destroy_node()
        ctx.try_shutdown()
        codes = procs.close()
    note = ''
    if 'zero force, idle' in (procs.folder / 'controller.log').read_text(errors='replace'):
        note = 'controller watchdog tripped (idle mode during the run)'
    bad = {k: c for k, c in codes.items() if c != 0}
    if bad:
        note += f' exit codes {bad}'
    rate = (s1 - s0) / period_ns / window
    if cpu.get('controller', 0) > 0.9 and rate < 100:
        # seen before and after the speed work: the controller's MultiThreadedExecutor loop
        # holds a core (and the GIL) while its callbacks barely run
        note += ' controller at 100 % CPU with the loop nearly stalled (executor live-lock)'
    name = 'processes' + (' + operator' if with_operator else '')
    return loop_summary(name, period, rate, probe.latencies_us(), cpu, note.strip())


def bench_loop_in_process(kind: str, period: float, seconds: float, with_probe: bool):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from mo2mo_ros.nodes.bilateral_controller import BilateralControllerNode, BILATERAL
    from mo2mo_ros.nodes.sim_robot import SimRobotNode
    period_ns = int(round(period * 1e9))
    ctx = Context()
    rclpy.init(context=ctx)
    ros = lambda args: ['--ros-args', *args]  # noqa: E731
    nodes = [
        SimRobotNode(context=ctx, cli_args=ros(sim_args('leader', period, False))),
        SimRobotNode(context=ctx, cli_args=ros(sim_args('follower', period, False))),
        BilateralControllerNode(context=ctx, cli_args=ros(controller_args(period))),
    ]
    follower, controller = nodes[1], nodes[2]
    probe = None
    if with_probe:
        nodes.append(Node('bench_loop_probe', context=ctx))
        probe = LoopProbe(nodes[-1])
    ex = make_executor(kind, ctx)
    for n in nodes:
        ex.add_node(n)
    spinner = Spinner(ex).start()
    try:
        wait_for(lambda: follower.stamp_ns > 200 * period_ns, 60, f'in-process loop ({kind})')
        time.sleep(0.5)
        cpu0 = cpu_seconds(os.getpid())
        if probe:
            probe.recording = True
        t0, s0 = time.perf_counter(), follower.stamp_ns
        time.sleep(seconds)
        t1, s1 = time.perf_counter(), follower.stamp_ns
        if probe:
            probe.recording = False
        cpu = {'process': (cpu_seconds(os.getpid()) - cpu0) / (t1 - t0)}
        idle = controller.mode != BILATERAL
    finally:
        spinner.close()
        for n in reversed(nodes):
            ex.remove_node(n)
            n.destroy_node()
        ctx.try_shutdown()
    rate = (s1 - s0) / period_ns / (t1 - t0)
    name = f'one process, {kind}' + (' + probe' if probe else '')
    return loop_summary(name, period, rate, probe.latencies_us() if probe else [], cpu,
                        'controller left bilateral mode' if idle else '')


# --- the composed loop with one owner of time (nodes/robot_loop.py) -------------------------------
#: what an observer (a recorder) subscribes to in the robot_loop rows: every per-period topic
OBSERVED = ('/leader/state', '/follower/state', '/leader/command', '/follower/command',
            '/motion/leader', '/motion/follower', '/clock')


def observer_main() -> None:
    """Child process: raw subscriptions to OBSERVED (reliable, the recorder's depth 10,000),
    counting what arrives; prints the counts (one line of JSON) at SIGINT. A recorder's cost
    without its disk."""
    import json
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock
    from mo2mo_msgs.msg import RobotCommand, RobotState
    from mo2mo_ros.nodes.common import CONTROL_QOS
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    node = Node('bench_observer')
    counts = {t: 0 for t in OBSERVED}
    for topic in OBSERVED:
        kind = Clock if topic == '/clock' else RobotCommand if 'command' in topic else RobotState
        # the recorder's depth (queue_depth 10,000): the loop waits for no observer
        qos = QoSProfile(depth=10_000, reliability=CONTROL_QOS.reliability,
                         history=CONTROL_QOS.history) if topic != '/clock' else 10_000

        def count(data, topic=topic):
            counts[topic] += 1
        node.create_subscription(kind, topic, count, qos, raw=True)
    from rclpy.experimental import EventsExecutor
    ex = EventsExecutor()
    ex.add_node(node)
    try:
        while not stop:
            ex.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    print(json.dumps(counts), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def bench_work_alone(period: float, seconds: float):
    """The loop's own work without ROS: two MujocoRobot and the ControlLoop, read -> update ->
    write, as robot_loop runs it (bilateral, no hand)."""
    from mo2mo_ros.control.law import BilateralController, ControllerConfig
    from mo2mo_ros.control.loop import BILATERAL, ControlLoop, Outputs
    from mo2mo_ros.robots.robot import MujocoRobot
    from mo2mo_ros.robots.robot_model import HOME
    robots = {r: MujocoRobot(r, period, home=HOME) for r in ('leader', 'follower')}
    answers = {}

    class Direct(Outputs):
        def command(self, role, stamp_ns, force, observer):
            answers[role] = force
    loop = ControlLoop(BilateralController(ControllerConfig(period=period)), outputs=Direct())
    loop.set_mode(BILATERAL)
    cpu0, t0, n = time.process_time(), time.perf_counter(), 0
    deadline = t0 + seconds
    while True:
        for _ in range(100):
            readings = {r: robot.read() for r, robot in robots.items()}
            loop.update(readings['leader'].stamp_ns, {r: x.position for r, x in readings.items()},
                        time.monotonic())
            for role, robot in robots.items():
                robot.write(answers[role])
        n += 100
        if time.perf_counter() >= deadline:
            break
    window = time.perf_counter() - t0
    return {'name': 'work alone (no ROS)', 'period': period, 'rate': n / window,
            'cpu': {'process': (time.process_time() - cpu0) / window}, 'note': ''}


def bench_periods(period: float, seconds: float, rounds: int = 3):
    """(f): periods/s and CPU per period of PythonPeriods and CompiledPeriods (control/compiled.py)
    on twin robots and loops, bilateral, the operator's hand a constant push (HandInput), calls of
    1,000 periods; `rounds` alternating windows of seconds / rounds each, so that a load change
    during the run reaches both."""
    import numpy as np
    from mo2mo_ros.control.compiled import CompiledPeriods, HandInput, PythonPeriods
    from mo2mo_ros.control.law import BilateralController, ControllerConfig
    from mo2mo_ros.control.loop import BILATERAL, ControlLoop
    from mo2mo_ros.operator.hand import HandImpedance
    from mo2mo_ros.robots import HOME, MujocoRobot
    batch = 1000
    plan = np.tile([*HOME[:2], 0.0, 0.0, 0.0, 0.0, 1.5], (batch, 1))  # down onto the paper
    hand = HandInput(HandImpedance(), plan)
    runners = {}
    for kind in (PythonPeriods, CompiledPeriods):
        robots = {r: MujocoRobot(r, period, home=HOME) for r in ('leader', 'follower')}
        loop = ControlLoop(BilateralController(ControllerConfig(period=period)))
        loop.set_mode(BILATERAL)
        runners[kind.__name__] = kind(loop, robots)
    totals = {name: [0, 0.0, 0.0] for name in runners}   # periods, wall, CPU
    for _ in range(rounds):
        for name, runner in runners.items():
            cpu0, t0 = time.process_time(), time.perf_counter()
            deadline = t0 + seconds / rounds
            while True:
                runner.run(batch, hand=hand)
                totals[name][0] += batch
                if time.perf_counter() >= deadline:
                    break
            totals[name][1] += time.perf_counter() - t0
            totals[name][2] += time.process_time() - cpu0
    return [{'name': name, 'period': period, 'rate': n / wall, 'cpu_us': cpu / n * 1e6}
            for name, (n, wall, cpu) in totals.items()]


def bench_robot_loop(period: float, seconds: float, procs: Processes, sync_mode='lockstep',
                     observer=True, divisor=1, priority=0):
    """robot_loop in this process (no operator: as (b)), every sample published; with a
    separate observer process subscribed to OBSERVED, whose counts say what reached it."""
    import json
    import gc
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from mo2mo_ros.robots.robot_model import HOME
    from mo2mo_ros.nodes.robot_loop import compose_loop
    ctx = Context()
    rclpy.init(context=ctx)
    sim = {'control_period': period, 'home': list(HOME)}
    nodes = compose_loop(ctx, operator=False, overrides={
        'leader': sim, 'follower': sim, 'controller': {'control_period': period},
        'robot_loop': {'sync_mode': sync_mode, 'publish_divisor': divisor,
                       'thread_priority': priority}})
    loop = nodes[-1].loop
    ex = EventsExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    spinner = Spinner(ex).start()
    watcher = None
    try:
        if observer:
            watcher = procs.start('observer', [sys.executable, __file__, '--observer'])
            publishers = [nodes[0].state_pub, nodes[1].state_pub, nodes[2].command_pubs['leader'],
                          nodes[2].command_pubs['follower'], nodes[2].motion_pubs['leader'],
                          nodes[2].motion_pubs['follower'], nodes[1].clock_pub]
            wait_for(lambda: all(p.get_subscription_count() > 0 for p in publishers), 60,
                     'the observer to subscribe', procs)
            time.sleep(0.5)   # matched both ways
        gc.collect()
        gc.freeze()
        loop.start()
        wait_for(lambda: loop.periods > 200, 60, f'robot_loop at {period * 1e6:g} us')
        time.sleep(0.5)
        cpu0, p0, m0, t0 = cpu_seconds(os.getpid()), loop.periods, loop.missed, time.perf_counter()
        starts0 = len(loop.lateness)
        time.sleep(seconds)
        cpu1, p1, m1, t1 = cpu_seconds(os.getpid()), loop.periods, loop.missed, time.perf_counter()
        lateness = list(loop.lateness)[-(len(loop.lateness) - starts0):] if sync_mode == 'realtime' else []
        loop.stop()
        published = loop.periods // divisor + (loop.periods % divisor > 0)
        overruns = loop.overruns
        received = None
        if watcher is not None:
            time.sleep(2.0)    # let the observer drain
            watcher.send_signal(signal.SIGINT)
            watcher.wait(timeout=20)
            lines = procs.log('observer').strip().splitlines()
            received = json.loads(lines[-1]) if lines and lines[-1].startswith('{') else None
        error = loop.error
    finally:
        spinner.close()
        for n in reversed(nodes):
            ex.remove_node(n)
            n.destroy_node()
        ctx.try_shutdown()
        procs.close()
    window = t1 - t0
    rate = (p1 - p0) / window
    row = {'name': f'robot_loop ({sync_mode}' + (', observer)' if observer else ')'),
           'period': period, 'rate': rate, 'cpu': {'process': (cpu1 - cpu0) / window},
           'note': f'loop error {error!r}' if error else ''}
    if received is not None:
        # the observer subscribed before the loop began: it should hold every published sample
        worst = min(received.values())
        row['observed'] = worst / published if published else float('nan')
        row['note'] += (f' observer got {worst} of {published} samples on its worst topic'
                        if worst < published else '')
    if sync_mode == 'realtime':
        intervals = [b - a for a, b in zip(lateness, lateness[1:])]   # lateness differences
        row['missed'] = (m1 - m0) / ((p1 - p0) + (m1 - m0)) if p1 > p0 else float('nan')
        row['jitter_p99_us'] = percentile([abs(x) * 1e6 for x in intervals], 99)
        row['late_p99_us'] = percentile([x * 1e6 for x in lateness], 99)
        row['late_max_us'] = max(lateness) * 1e6 if lateness else float('nan')
        row['overruns'] = overruns
        row['name'] += f', {loop.scheduling}'
    return row


class Busy:
    """n CPU-bound processes (two busy neighbours), stopped at close()."""

    def __init__(self, n: int):
        self.procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                      for _ in range(n)]

    def close(self):
        for p in self.procs:
            p.kill()
            p.wait()


# --- report ---------------------------------------------------------------------------------------
def fmt_cpu(cpu):
    return ', '.join(f'{k} {v * 100:.0f}%' for k, v in cpu.items()) if cpu else ''


def cpu_per_period(row):
    """CPU time of the loop's own processes per control period [us] (probe excluded)."""
    own = sum(v for k, v in (row['cpu'] or {}).items() if 'probe' not in k)
    return own / row['rate'] * 1e6 if row['rate'] > 0 else float('nan')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=3.0, help='measurement window per row')
    parser.add_argument('--with-operator', action='store_true',
                        help='also run the separate-process loop with the operator process')
    # 'multi' (MultiThreadedExecutor) is left out by default: composed at 100 us it live-locks at
    # ~1 period/s (the lockstep loop reports itself stalled), which says nothing about the loop
    parser.add_argument('--executors', nargs='+', default=['single', 'events'],
                        choices=['single', 'multi', 'events'])
    parser.add_argument('--skip', nargs='*', default=[],
                        choices=['pingpong', 'processes', 'inprocess', 'robotloop', 'realtime',
                                 'compiled'])
    parser.add_argument('--rt-seconds', type=float, default=60.0,
                        help='window of the real-time rows (robot_loop at 1 kHz)')
    parser.add_argument('--busy', type=int, default=2,
                        help='busy processes beside the second real-time row (0: no such row)')
    parser.add_argument('--priorities', type=int, nargs='+', default=[0, 50],
                        help="robot_loop thread_priority of the real-time rows, each run alone and "
                        'beside the busy processes (0: the normal scheduler)')
    options = parser.parse_args()

    from mo2mo_ros.testing import isolated_ros_environment
    domain = isolated_ros_environment()
    os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='bench_loop_roslog_'))
    folder = Path(tempfile.mkdtemp(prefix='bench_control_loop_'))
    load = os.getloadavg()[0]
    print(f'ROS_DOMAIN_ID {domain} (localhost); {os.cpu_count()} CPUs, load {load:.1f}; '
          f'{options.seconds:g} s per row; logs in {folder}', flush=True)
    procs = Processes(folder)
    bare, loops = [], []
    t_start = time.monotonic()
    try:
        if 'pingpong' not in options.skip:
            print('(c) bare rclpy ping-pong ...', flush=True)
            bare.append(bench_pingpong_two_process(options.seconds, procs))
            for kind in options.executors:
                bare.append(bench_pingpong_in_process(kind, options.seconds))
        if 'processes' not in options.skip:
            for period in (1e-3, 1e-4):
                print(f'(a) separate processes, {period * 1e6:g} us ...', flush=True)
                loops.append(bench_loop_processes(period, options.seconds, False, procs))
            if options.with_operator:
                loops.append(bench_loop_processes(1e-3, options.seconds, True, procs))
        if 'inprocess' not in options.skip:
            for kind in options.executors:
                print(f'(b) one process, {kind} ...', flush=True)
                loops.append(bench_loop_in_process(kind, 1e-4, options.seconds, with_probe=False))
                loops.append(bench_loop_in_process(kind, 1e-4, options.seconds, with_probe=True))
            best = max((r for r in loops if r['name'].startswith('one process') and
                        'probe' not in r['name']), key=lambda r: r['rate'], default=None)
            if best:
                kind = best['name'].split(', ')[1]
                loops.append(bench_loop_in_process(kind, 1e-3, options.seconds, with_probe=False))
        composed = []
        if 'robotloop' not in options.skip:
            for period in (1e-4, 1e-3):
                print(f'(d) robot_loop, {period * 1e6:g} us ...', flush=True)
                composed.append(bench_work_alone(period, options.seconds))
                composed.append(bench_robot_loop(period, options.seconds, procs))
            composed.append(bench_robot_loop(1e-4, options.seconds, procs, observer=False))
        periods = []
        if 'compiled' not in options.skip:
            for period in (1e-4, 1e-3):
                print(f'(f) the per-period work, compiled and Python, {period * 1e6:g} us ...',
                      flush=True)
                load_f = os.getloadavg()[0]
                rows = bench_periods(period, options.seconds * 2)
                for row in rows:
                    row['load'] = load_f
                periods += rows
        realtime = []
        if 'realtime' not in options.skip:
            for priority in options.priorities:
                print(f'(e) robot_loop real time, 1 ms, {options.rt_seconds:g} s, thread_priority '
                      f'{priority} ...', flush=True)
                load_rt = os.getloadavg()[0]
                row = bench_robot_loop(1e-3, options.rt_seconds, procs, sync_mode='realtime',
                                       priority=priority)
                row['load'] = load_rt
                realtime.append(row)
                if options.busy:
                    busy = Busy(options.busy)
                    try:
                        time.sleep(2.0)
                        row = bench_robot_loop(1e-3, options.rt_seconds, procs,
                                               sync_mode='realtime', priority=priority)
                        row['name'] += f' + {options.busy} busy processes'
                        row['load'] = os.getloadavg()[0]
                        realtime.append(row)
                    finally:
                        busy.close()
    finally:
        procs.close()

    print('\n(c) bare rclpy ping-pong, RobotState on CONTROL_QOS (round trip)')
    print(f'   {"":40s} {"trips/s":>8s} {"mean us":>8s} {"p50 us":>8s} {"p99 us":>8s}   CPU')
    for r in bare:
        print(f'   {r["name"]:40s} {r["per_s"]:8.0f} {r["mean_us"]:8.0f} {r["p50_us"]:8.0f} '
              f'{r["p99_us"]:8.0f}   {fmt_cpu(r["cpu"])}')

    def reference(row):
        if row['name'].startswith('processes'):
            return next((b for b in bare if b['name'].startswith('two processes')), None)
        kind = row['name'].split(', ')[1].split(' ')[0]
        return next((b for b in bare if b['name'] == f'one process, {kind}'), None)

    print('\n(a)/(b) closed-loop lockstep control, bilateral mode '
          '(one period = one round trip sim -> controller -> sim)')
    print(f'   {"":34s} {"period":>7s} {"periods/s":>9s} {"RTF":>6s} {"loop/bare":>9s} '
          f'{"lat p50":>8s} {"lat p99":>8s} {"p50/half-trip":>13s} {"CPU/period":>10s}   CPU')
    for r in loops:
        ref = reference(r)
        ratio = (ref['per_s'] / r['rate']) if ref and r['rate'] > 0 else float('nan')
        lat_ratio = (r['p50_us'] / (ref['p50_us'] / 2)) if ref else float('nan')
        print(f'   {r["name"]:34s} {r["period"] * 1e6:5.0f}us {r["rate"]:9.0f} {r["rtf"]:6.2f} '
              f'{ratio:9.2f} {r["p50_us"]:6.0f}us {r["p99_us"]:6.0f}us {lat_ratio:13.2f} '
              f'{cpu_per_period(r):8.0f}us   '
              f'{fmt_cpu(r["cpu"])}{"  !! " + r["note"] if r["note"] else ""}')
    print('\n   loop/bare: bare round trips per s / loop periods per s, bare of the same kind '
          '(processes: the two-process ping-pong; one process: the same executor).')
    print('   CPU/period: CPU seconds of the loop processes (probe excluded) per period; the '
          'steadiest number on a shared machine.')
    print('   lat: /follower/state stamped t_k -> /follower/command stamped t_k at a probe '
          '(rows without a probe measure no latency).')
    targets = [r for r in loops if r['name'] == 'processes' and r['period'] == 1e-3]
    if targets and reference(targets[0]):
        r = targets[0]
        ref = reference(r)
        print(f'\n   target, processes at 1 ms in real time (>= 1 kHz): {r["rate"]:.0f} periods/s, '
              f'RTF {r["rtf"]:.2f} -> {"met" if r["rtf"] >= 1 else "NOT met"}; within 1.5x of the bare '
              f'round trip: {ref["per_s"] / r["rate"]:.2f}x -> '
              f'{"met" if ref["per_s"] / r["rate"] <= 1.5 else "NOT met"}')
    inproc = [r for r in loops if r['name'].startswith('one process') and 'probe' not in r['name']
              and r['period'] == 1e-4]
    if inproc:
        r = max(inproc, key=lambda r: r['rate'])
        print(f'   target, one process at 100 us in real time (10 kHz): best {r["name"]} '
              f'{r["rate"]:.0f} periods/s, RTF {r["rtf"]:.2f} -> {"met" if r["rtf"] >= 1 else "NOT met"}')
    if composed:
        in_process = {b['name'].split(', ')[1]: b for b in bare if b['name'].startswith('one process')}
        bare_ref = in_process.get('events') or (max(in_process.values(), key=lambda b: b['per_s'])
                                                if in_process else None)
        print('\n(d) one owner of time: robot_loop, read -> update -> write in one thread, every '
              'sample published (raw CDR); beside the loop\'s own work timed alone (no ROS) and the '
              'previous composed loop (b) of this run')
        print(f'   {"":40s} {"period":>7s} {"periods/s":>9s} {"RTF":>6s} {"/bare":>6s} '
              f'{"/work":>6s} {"CPU/period":>10s}   observed')
        for r in composed:
            work = next((w for w in composed if w['name'].startswith('work')
                         and w['period'] == r['period']), None)
            ratio_bare = r['rate'] / bare_ref['per_s'] if bare_ref else float('nan')
            ratio_work = work['rate'] / r['rate'] if work else float('nan')
            cpu = sum(r['cpu'].values()) / r['rate'] * 1e6 if r['rate'] else float('nan')
            observed = f'{r["observed"] * 100:.1f} %' if 'observed' in r else ''
            print(f'   {r["name"]:40s} {r["period"] * 1e6:5.0f}us {r["rate"]:9.0f} '
                  f'{r["rate"] * r["period"]:6.2f} {ratio_bare:6.2f} {ratio_work:6.2f} '
                  f'{cpu:8.0f}us   {observed}{"  !! " + r["note"] if r["note"] else ""}')
        previous = [r for r in loops if r['name'].startswith('one process') and 'probe' not in r['name']
                    and r['period'] == 1e-4]
        for r in previous:
            ratio_bare = r['rate'] / bare_ref['per_s'] if bare_ref else float('nan')
            print(f'   {"previous: " + r["name"]:40s} {r["period"] * 1e6:5.0f}us {r["rate"]:9.0f} '
                  f'{r["rtf"]:6.2f} {ratio_bare:6.2f} {"":>6s} {cpu_per_period(r):8.0f}us')
        print('   /bare: loop periods per s / bare in-process round trips per s (events executor); '
              '/work: the work alone per s / the loop per s (1 = no overhead)')
        target = next((r for r in composed if r['name'] == 'robot_loop (lockstep, observer)'
                       and r['period'] == 1e-4), None)
        work = next((w for w in composed if w['name'].startswith('work') and w['period'] == 1e-4), None)
        if target and bare_ref and work:
            a, b = target['rate'] / bare_ref['per_s'], work['rate'] / target['rate']
            print(f'   target, composed at 100 us, every sample published: >= 2x the bare round '
                  f'trip: {a:.2f}x -> {"met" if a >= 2 else "NOT met"}; within 2x of the work '
                  f'alone: {b:.2f}x -> {"met" if b <= 2 else "NOT met"}; RTF '
                  f'{target["rate"] * 1e-4:.2f}')
    if periods:
        print('\n(f) the per-period work (no ROS): control/compiled.py, compiled (_periods.c) beside '
              'its Python reference, the same periods, alternating windows of this run')
        print(f'   {"":40s} {"period":>7s} {"load":>5s} {"periods/s":>9s} {"RTF":>6s} '
              f'{"CPU/period":>10s} {"/Python":>8s}')
        for r in periods:
            python = next(p for p in periods if p['name'] == 'PythonPeriods'
                          and p['period'] == r['period'])
            print(f'   {r["name"]:40s} {r["period"] * 1e6:5.0f}us {r["load"]:5.1f} {r["rate"]:9.0f} '
                  f'{r["rate"] * r["period"]:6.2f} {r["cpu_us"]:8.1f}us '
                  f'{r["rate"] / python["rate"]:7.1f}x')
        for period in sorted({r['period'] for r in periods}):
            python, fast = (next(p for p in periods if p['name'] == name and p['period'] == period)
                            for name in ('PythonPeriods', 'CompiledPeriods'))
            ratio = fast['rate'] / python['rate']
            print(f'   target, compiled >= 10x the Python work at {period * 1e6:g} us: {ratio:.1f}x -> '
                  f'{"met" if ratio >= 10 else "NOT met"}')
        print('   at 1 ms a period is 10 MuJoCo substeps a robot (0.1 ms timestep): mj_step is most '
              'of a compiled period there, the law and the sensors most of a Python one')
    if realtime:
        print('\n(e) real time, robot_loop at 1 kHz (steady clock, own thread, gc out of the loop)')
        print(f'   {"":72s} {"load":>5s} {"periods/s":>9s} {"missed":>8s} {"jitter p99":>10s} '
              f'{"late p99":>9s} {"late max":>9s} {"overruns":>8s}')
        for r in realtime:
            print(f'   {r["name"]:72s} {r["load"]:5.1f} {r["rate"]:9.0f} {r["missed"] * 100:7.2f}% '
                  f'{r["jitter_p99_us"]:8.0f}us {r["late_p99_us"]:7.0f}us {r["late_max_us"]:7.0f}us '
                  f'{r["overruns"]:8d}{"  !! " + r["note"] if r["note"] else ""}')
        print('   missed: deadlines skipped / (periods run + skipped); jitter: |change of the start '
              'lateness between consecutive periods|; late: period start - its deadline')
        for r in realtime:
            busy = 'busy' in r['name']
            bound = 1.0 if busy else 0.1
            verdict = 'met' if r['missed'] * 100 <= bound else 'NOT met'
            if not busy:
                verdict += (', jitter p99 <= 200 us: ' +
                            ('met' if r['jitter_p99_us'] <= 200 else 'NOT met'))
            print(f'   target, {r["name"]}: missed <= {bound:g} %: {verdict}')
    print(f'\n   total {time.monotonic() - t_start:.0f} s')


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == '--pong':
        pong_main()
    elif len(sys.argv) > 1 and sys.argv[1] == '--observer':
        observer_main()
    else:
        main()
