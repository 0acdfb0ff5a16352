"""Real time at 1 kHz in the composed process: missed periods, period jitter, state->command latency.

    source scripts/setup.sh && python bench/bench_realtime.py [--seconds 60] [--period 0.001]
                                                              [--executor events]

Runs motion_copy_system (leader and follower sim_robot, bilateral_controller, operator in one
process) with sync_mode realtime in sims and controller (a copy of config/ with that one change),
bilateral mode, the operator holding the leader. A probe in this process (raw subscriptions,
nothing deserialized but the stamp) timestamps each /follower/state and /follower/command on
arrival:
- missed periods: wall-clock periods in the window minus periods simulated (a sim's timer that
  fires late skips the periods it missed, so sim time falls behind);
- period jitter: |interval between consecutive states - period|, p50 / p99 / max;
- latency: command arrival - state arrival of the same stamp, p50 / p99 / max (both cross DDS to
  this process, so the transport's own delay mostly cancels).

    python bench/bench_realtime.py --estops 10 [--busy 2]

instead runs the composed real-time loop (robot_loop, sync_mode realtime: `mo2mo up --composed`
with that setting) beside `--busy` processes that each keep a core busy, and calls ~/estop
--estops times (resumed and driven 0.5 s before each): call -> zero force written to both robots
(the loop's own record, its period confirmed on the /leader/command and /follower/command
received: testing/estop_probe.py), call -> answer, and call -> that command seen here;
p50 / max each, and whether every one is within --bound (100 ms). The loop publishes every
--publish-divisor-th period's samples (10: a probe starved by the busy processes cannot take
every one, and falls seconds behind), the e-stop's zero-force commands whatever it is.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))
from bench_control_loop import cdr_stamp_ns, percentile  # noqa: E402


def realtime_config(folder: Path, period: float) -> Path:
    config = folder / 'config'
    shutil.copytree(ROOT / 'mo2mo_ros' / 'config', config)
    for name in ('sim_leader.yaml', 'sim_follower.yaml', 'bilateral_controller.yaml'):
        values = yaml.safe_load((config / name).read_text())
        (section,) = values.values()      # one node per shipped file
        section['ros__parameters']['sync_mode'] = 'realtime'
        (config / name).write_text(yaml.safe_dump(values))
    values = yaml.safe_load((config / 'control_period.yaml').read_text())
    values['/**']['ros__parameters']['control_period'] = period   # the loop's one period
    (config / 'control_period.yaml').write_text(yaml.safe_dump(values))
    return config


def composed_realtime_config(folder: Path, publish_divisor: int = 1,
                             thread_priority: int | None = None) -> Path:
    """A copy of config/ with robot_loop's sync_mode realtime (the composed real-time loop),
    every publish_divisor-th period's samples published (and thread_priority, if given)."""
    config = folder / 'config'
    shutil.copytree(ROOT / 'mo2mo_ros' / 'config', config)
    values = yaml.safe_load((config / 'robot_loop.yaml').read_text())
    (section,) = values.values()
    section['ros__parameters']['sync_mode'] = 'realtime'
    section['ros__parameters']['publish_divisor'] = publish_divisor
    if thread_priority is not None:
        section['ros__parameters']['thread_priority'] = thread_priority
    (config / 'robot_loop.yaml').write_text(yaml.safe_dump(values))
    return config


def bench_estops(options) -> int:
    """The composed real-time loop's e-stops beside busy processes (module docstring)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from mo2mo_ros.testing import GraphWatch, isolated_ros_environment
    from mo2mo_ros.testing.estop_probe import BusyProcesses, EStopProbe
    from mo2mo_ros.tools.processes import ros2_run_path

    domain = isolated_ros_environment()
    folder = Path(tempfile.mkdtemp(prefix='bench_estop_'))
    os.environ.setdefault('ROS_LOG_DIR', str(folder / 'ros'))
    config = composed_realtime_config(folder, options.publish_divisor, options.thread_priority)
    log = open(folder / 'robot_loop.log', 'wb')
    process = subprocess.Popen([str(ros2_run_path('mo2mo_ros', 'robot_loop')), '--config-dir',
                                str(config)], stdout=log, stderr=subprocess.STDOUT,
                               start_new_session=True)
    # the streams on their own context (DDS participant) and executor: a stream that comes in
    # bursts never delays an answer
    contexts = [Context(), Context()]
    for context in contexts:
        rclpy.init(context=context)
    node = Node('bench_estop_probe', context=contexts[0])
    streams = Node('bench_estop_streams', context=contexts[1])
    probe = EStopProbe(node, streams)
    watch = GraphWatch(node)
    executors = [SingleThreadedExecutor(context=c) for c in contexts]
    stop = threading.Event()
    spinners = []
    for executor, spun in zip(executors, (node, streams)):   # the streams never delay an answer
        executor.add_node(spun)
        spinners.append(threading.Thread(target=lambda e=executor: [
            e.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)]))
        spinners[-1].start()
    trials = []
    try:
        watch.wait_ready(120, alive=lambda: process.poll() is None or sys.exit(
            f'robot_loop exited {process.returncode}: {folder / "robot_loop.log"}'))
        probe.wait_ready(30)
        with BusyProcesses(options.busy):
            print(f'ROS_DOMAIN_ID {domain}; {os.cpu_count()} CPUs, {options.busy} busy processes, '
                  f'load {os.getloadavg()[0]:.1f}; log {folder}', flush=True)
            for k in range(options.estops):
                trial = probe.estop_trial()
                trials.append(trial)
                print(f'e-stop {k + 1}: {trial.describe()}', flush=True)
    finally:
        process.send_signal(signal.SIGINT)
        code = process.wait(30)
        stop.set()
        for spinner, executor in zip(spinners, executors):
            spinner.join(timeout=10)
            executor.shutdown(timeout_sec=2)
        node.destroy_node()
        streams.destroy_node()
        for context in contexts:
            rclpy.try_shutdown(context=context)
    zero = [t.to_zero_force * 1e3 for t in trials if t.to_zero_force is not None]
    answer = [t.to_answer * 1e3 for t in trials]
    sent = [t.to_answer_sent * 1e3 for t in trials if t.to_answer_sent is not None]
    seen = [(max(t.published.values()) - t.called) * 1e3 for t in trials if len(t.published) == 2]
    print(f'\n{len(trials)} e-stops, composed real-time loop beside {options.busy} busy processes '
          f'(load {os.getloadavg()[0]:.1f}); robot_loop exit code {code}')
    print('| call -> | p50 [ms] | max [ms] | within bound |')
    print('|---|---|---|---|')
    for name, values in (('zero force written to both robots (the loop\'s record)', zero),
                         ('answer handed back by the controller (its own clock)', sent),
                         ('answer', answer), ('zero-force command seen by the probe', seen)):
        if values:
            print(f'| {name} | {percentile(values, 50):.1f} | {max(values):.1f} | '
                  f'{sum(v <= options.bound * 1e3 for v in values)} of {len(trials)} |')
    problems = [p for t in trials for p in t.problems]
    for problem in problems:
        print(f'problem: {problem}')
    ok = (not problems and len(zero) == len(trials)
          and max(zero + answer) <= options.bound * 1e3)
    return 0 if ok else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--period', type=float, default=1e-3)
    parser.add_argument('--executor', default='events', choices=['events', 'single'])
    parser.add_argument('--estops', type=int, default=0,
                        help='instead: this many e-stops on the composed real-time loop')
    parser.add_argument('--busy', type=int, default=2,
                        help='with --estops: processes that each keep a core busy meanwhile')
    parser.add_argument('--bound', type=float, default=0.1,
                        help='with --estops: [s] each e-stop within this (zero force, answer)')
    parser.add_argument('--publish-divisor', type=int, default=10,
                        help="with --estops: the loop's publish_divisor (a probe starved by the "
                             'busy processes cannot take 2,000 commands/s; the e-stop\'s own '
                             'zero-force commands are published whatever it is)')
    parser.add_argument('--thread-priority', type=int, default=None,
                        help="with --estops: robot_loop's thread_priority (0: no SCHED_FIFO, as "
                             'where the OS refuses it; default: config/robot_loop.yaml)')
    options = parser.parse_args()
    if options.estops > 0:
        return bench_estops(options)

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from mo2mo_msgs.msg import RobotCommand, RobotState
    from mo2mo_ros.nodes.common import CONTROL_QOS
    from mo2mo_ros.testing import GraphWatch, isolated_ros_environment
    from mo2mo_ros.tools.processes import ros2_run_path

    domain = isolated_ros_environment()
    folder = Path(tempfile.mkdtemp(prefix='bench_realtime_'))
    os.environ.setdefault('ROS_LOG_DIR', str(folder / 'ros'))
    config = realtime_config(folder, options.period)
    log = open(folder / 'motion_copy_system.log', 'wb')
    process = subprocess.Popen([str(ros2_run_path('mo2mo_ros', 'motion_copy_system')), '--config-dir',
                                str(config), '--executor', options.executor, '--ros-args'],
                               stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    rclpy.init()
    node = Node('bench_realtime_probe')
    state_at, command_at, recording = {}, {}, [False]

    def on_state(data):
        if recording[0]:
            state_at[cdr_stamp_ns(data)] = time.perf_counter_ns()

    def on_command(data):
        if recording[0]:
            command_at[cdr_stamp_ns(data)] = time.perf_counter_ns()
    node.create_subscription(RobotState, '/follower/state', on_state, CONTROL_QOS, raw=True)
    node.create_subscription(RobotCommand, '/follower/command', on_command, CONTROL_QOS, raw=True)
    watch = GraphWatch(node)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    print(f'ROS_DOMAIN_ID {domain}; {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}; '
          f'{options.seconds:g} s at {options.period * 1e3:g} ms, {options.executor} executor; '
          f'log {folder}', flush=True)
    try:
        watch.wait_ready(60, alive=lambda: process.poll() is None or sys.exit(
            f'motion_copy_system exited {process.returncode}'))
        time.sleep(1.0)
        recording[0] = True
        t0 = time.perf_counter_ns()
        time.sleep(options.seconds)
        recording[0] = False
        wall = (time.perf_counter_ns() - t0) * 1e-9
    finally:
        process.send_signal(signal.SIGINT)
        code = process.wait(20)
        executor.shutdown(timeout_sec=2)
        rclpy.try_shutdown()
    stamps = sorted(state_at)
    period_ns = int(round(options.period * 1e9))
    simulated = (stamps[-1] - stamps[0]) // period_ns + 1
    expected = int(wall / options.period)
    lost_to_probe = simulated - len(stamps)
    arrivals = [state_at[k] for k in stamps]
    jitter = [abs((b - a) * 1e-3 - options.period * 1e6) for a, b in zip(arrivals, arrivals[1:])]
    latency = [(command_at[k] - state_at[k]) * 1e-3 for k in stamps
               if k in command_at and command_at[k] >= state_at[k]]
    print(f'\nwindow {wall:.1f} s: {expected} periods of wall clock, {simulated} simulated '
          f'(real-time factor {simulated / expected:.3f}); missed periods {max(expected - simulated, 0)} '
          f'({max(expected - simulated, 0) / expected * 100:.2f} %); states not seen by the probe '
          f'{lost_to_probe}; exit code {code}')
    print('| measure | p50 | p99 | max |')
    print('|---|---|---|---|')
    for name, values in (('period jitter [us]', jitter), ('state -> command latency [us]', latency)):
        print(f'| {name} | {percentile(values, 50):.0f} | {percentile(values, 99):.0f} | '
              f'{max(values):.0f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
