"""robot_loop: one thread owns the period (read -> update -> write through the robot seam, no DDS
in the loop), and every sample still reaches observers over DDS with the separate nodes' topics
and stamps; the nodes' services and actions keep working (write, e-stop); real time never runs
ahead of the steady clock and reports what it missed. Also: the raw messages it publishes are
the messages rclpy would serialize."""
import os
import shutil
import struct
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.action import ActionClient
from rclpy.serialization import deserialize_message
from std_srvs.srv import SetBool, Trigger

from geometry_msgs.msg import WrenchStamped
from mo2mo_msgs.action import WriteCharacter
from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_ros.nodes import raw_messages
from mo2mo_ros.nodes.robot_loop import compose_loop, raise_thread_priority
from mo2mo_ros.testing import GraphWatch, wait_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

HOME = [0.145, 0.055, 0.02]


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_raw_messages_deserialize_to_the_values_packed():
    t = 12_345_678_901
    p, v, f = (0.1, -0.2, 0.03), (1.5, 0.0, -2.5), (0.25, 9.0, -1e-3)
    state = deserialize_message(raw_messages.robot_state('leader').pack(t, p, v, f), RobotState)
    assert stamp_ns(state) == t and state.header.frame_id == 'leader'
    assert list(state.position) == list(p) and list(state.velocity) == list(v)
    assert list(state.external_force) == list(f)
    command = deserialize_message(raw_messages.robot_command().pack(t, f), RobotCommand)
    assert stamp_ns(command) == t and list(command.force) == list(f)
    wrench = deserialize_message(raw_messages.wrench_stamped('leader/tip').pack(t, f), WrenchStamped)
    assert wrench.header.frame_id == 'leader/tip'
    assert (wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.force.z) == f
    joints = deserialize_message(raw_messages.joint_state(['x', 'y', 'z']).pack(t, p, v, f),
                                 JointState)
    assert list(joints.name) == ['x', 'y', 'z'] and list(joints.effort) == list(f)
    clock = deserialize_message(raw_messages.clock().pack(t), Clock)
    assert clock.clock.sec * 1_000_000_000 + clock.clock.nanosec == t


class Log:
    """Raw messages of one topic by stamp, deserialized when read: this probe shares the loop's
    process (and GIL), so its callbacks must cost little; deep, as the loop waits for nobody."""

    def __init__(self, node, msg_type, topic):
        self.raw = {}
        self.seen = 0
        self.msg_type = msg_type
        self.active = True
        node.create_subscription(msg_type, topic, self.on_msg, 100_000, raw=True)

    def on_msg(self, data):
        self.seen += 1
        if self.active:
            sec, nanosec = struct.unpack_from('<iI', data, 4)   # CDR: the header's stamp first
            self.raw.setdefault(sec * 1_000_000_000 + nanosec, data)

    @property
    def by_stamp(self):
        return self.raw

    def __getitem__(self, stamp):
        return deserialize_message(self.raw[stamp], self.msg_type)


def start(ros, request, **loop_params):
    nodes = ros.add_nodes(compose_loop(ros.context, overrides={
        'leader': {'home': HOME}, 'follower': {'home': HOME}, 'robot_loop': loop_params}))
    probe = ros.node('loop_probe')
    watch = GraphWatch(probe)
    diagnostics = {}
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diagnostics.update(
        {s.name: s for s in m.status}), 100)
    loop = nodes[-1].loop.start()
    request.addfinalizer(loop.stop)   # before the harness destroys the nodes
    return nodes, probe, watch, diagnostics, loop


def test_the_composed_loop_writes_transparently_and_publishes_every_sample(ros, request):
    nodes, probe, watch, diagnostics, loop = start(ros, request)
    controller = nodes[2]
    logs = {topic: Log(probe, msg_type, topic) for topic, msg_type in (
        ('/leader/state', RobotState), ('/follower/state', RobotState),
        ('/motion/leader', RobotState), ('/motion/follower', RobotState),
        ('/follower/command', RobotCommand), ('/leader/hand_wrench', WrenchStamped))}
    watch.wait_ready(60)
    client = ActionClient(probe, WriteCharacter, '/operator/write')
    assert client.wait_for_server(timeout_sec=10)
    handle = watch.send_goal(client, WriteCharacter.Goal(character='ju', skill='expert', seed=3),
                             10)
    assert handle.accepted
    result = watch.wait(handle.get_result_async(), 120, 'the writing').result
    assert result.success, result.message
    # pause the robots (the loop stops with them), then let this probe catch up: the loop
    # outruns it (the probe shares its process), and drops nothing meanwhile
    for role in ('leader', 'follower'):
        pause = probe.create_client(SetBool, f'/{role}/sim_robot/pause')
        assert ros.call(pause, SetBool.Request(data=True)).success
    time.sleep(0.05)
    last_published = nodes[1].robot.stamp_ns - loop.period_ns
    wait_until(lambda: all(max(log.raw) >= last_published for log in logs.values()), 120,
               what='the probe to take every sample published')
    for log in logs.values():
        log.active = False
    assert loop.error is None
    # every period of the writing, on every topic: no sample left out (the first states may
    # predate the probe's subscriptions: compare from the first stamp all topics have)
    first = max(min(log.by_stamp) for log in logs.values())
    last = min(max(log.by_stamp) for log in logs.values())
    period_ns = loop.period_ns
    expected = set(range(first, last + 1, period_ns))
    assert len(expected) > 4000
    for topic, log in logs.items():
        missing = expected - set(log.by_stamp)
        assert not missing, f'{topic}: {len(missing)} of {len(expected)} periods not published'
    leader = np.array([logs['/leader/state'][k].position for k in sorted(expected)])
    follower = np.array([logs['/follower/state'][k].position for k in sorted(expected)])
    forces = np.array([logs['/follower/state'][k].external_force for k in sorted(expected)])
    position_rms = np.sqrt(np.mean((leader - follower) ** 2, axis=0))
    assert forces[:, 2].max() > 1.0, 'the follower never pressed on the paper'
    assert position_rms.max() < 1e-3, position_rms      # the bound of test_motion_copy_graph

    # the controller's services are served beside the loop: an e-stop zeroes both robots
    commands = Log(probe, RobotCommand, '/follower/command')
    assert controller.mode == 'bilateral'   # paused robots were still heard: no watchdog
    for role in ('leader', 'follower'):
        pause = probe.create_client(SetBool, f'/{role}/sim_robot/pause')
        assert ros.call(pause, SetBool.Request(data=False)).success
    # the loop goes on from where it paused, and says so on /diagnostics
    running = nodes[1].robot.stamp_ns
    wait_until(lambda: nodes[1].robot.stamp_ns > running + 100 * loop.period_ns, 60,
               what='the loop to go on after the pause')
    diagnostics.clear()
    wait_until(lambda: 'robot_loop: composed loop' in diagnostics, 10, what='loop diagnostics')
    values = {v.key: v.value for v in diagnostics['robot_loop: composed loop'].values}
    assert float(values['periods/s']) > 0 and values['sync mode'] == 'lockstep'
    assert diagnostics['robot_loop: composed loop'].hardware_id == 'leader, follower'
    estop = probe.create_client(Trigger, '/bilateral_controller/estop')
    assert ros.call(estop, Trigger.Request()).success
    assert controller.mode == 'idle' and controller.estopped
    boundary = nodes[1].robot.stamp_ns          # every later period was answered after it
    wait_until(lambda: commands.raw and max(commands.raw) > boundary + 20 * loop.period_ns, 30,
               what='commands after the e-stop')
    after = [k for k in commands.raw if k > boundary]
    assert after and all(not any(commands[k].force) for k in after), 'a force after the e-stop'
    quiesce(loop, [*logs.values(), commands])


def quiesce(loop, logs):
    """Stop the loop and let this probe take what is still on its way: the harness's executor
    is then idle when it shuts down (rclpy's executor can trip over its own shutdown while busy)."""
    loop.stop()
    counts, deadline = None, time.monotonic() + 60.0
    while counts != [log.seen for log in logs] and time.monotonic() < deadline:
        counts = [log.seen for log in logs]
        time.sleep(0.5)


def test_real_time_never_runs_ahead_of_the_steady_clock_and_reports_what_it_missed(ros, request):
    nodes, probe, watch, diagnostics, loop = start(ros, request, sync_mode='realtime')
    follower = nodes[1]
    watch.wait_ready(60)
    t0, s0 = time.monotonic(), follower.robot.stamp_ns
    time.sleep(1.5)
    t1, s1 = time.monotonic(), follower.robot.stamp_ns
    simulated = (s1 - s0) * 1e-9
    assert 0 < simulated <= (t1 - t0) + 2 * loop.period      # paced: never faster than real time
    # what real time could not keep is counted, never silent: every period of the steady clock
    # since the loop began was run or counted missed
    wait_until(lambda: 'robot_loop: composed loop' in diagnostics and 'missed periods' in {
        v.key for v in diagnostics['robot_loop: composed loop'].values}, 10,
        what='real-time diagnostics')
    # the loop thread runs under SCHED_FIFO at thread_priority (config: 50) where the OS allows
    # it, and says which on /diagnostics either way
    values = {v.key: v.value for v in diagnostics['robot_loop: composed loop'].values}
    assert values['scheduling'] == loop.scheduling
    # (the process's other Python threads one level below, so that none holds the GIL the loop
    # waits for while pre-empted by a busy neighbour; restored when the loop stops)
    if loop.scheduling == 'SCHED_FIFO 50':
        assert policy(loop.thread.native_id) == (os.SCHED_FIFO, 50)
        assert policy(threading.get_native_id()) == (os.SCHED_FIFO, 49)
    else:
        assert loop.scheduling == 'normal (SCHED_FIFO 50 refused)'
        assert policy(loop.thread.native_id) == (os.SCHED_OTHER, 0)
    loop.stop()
    assert policy(threading.get_native_id()) == (os.SCHED_OTHER, 0)
    assert loop.error is None and not loop.thread.is_alive()
    wall_periods = (loop.stopped_at - loop.started_at) / loop.period
    assert abs(loop.periods + loop.missed - wall_periods) <= 2 + 1e-3 * wall_periods, (
        loop.periods, loop.missed, wall_periods)


def test_robot_loop_yaml_equals_the_code_defaults():
    from pathlib import Path
    import yaml
    from mo2mo_ros.nodes.robot_loop import parameters
    path = Path(__file__).resolve().parents[1] / 'config' / 'robot_loop.yaml'
    (section,) = yaml.safe_load(path.read_text()).values()
    assert section['ros__parameters'] == {p.name: p.default for p in parameters()}


def policy(tid: int) -> tuple[int, int]:
    """A thread's scheduling policy (without the reset-on-fork flag) and priority."""
    return (os.sched_getscheduler(tid) & ~os.SCHED_RESET_ON_FORK,
            os.sched_getparam(tid).sched_priority)


def test_thread_priority_is_the_calling_threads_and_a_refusal_is_said():
    got = {}

    def raise_it():
        got['problem'] = raise_thread_priority(30)
        got['policy'] = policy(0)
        got['process'] = subprocess.run(   # what it starts runs under the normal scheduler
            [sys.executable, '-c', 'import os; print(os.sched_getscheduler(0))'],
            capture_output=True, text=True, timeout=120, check=True).stdout.strip()
        child = threading.Thread(target=lambda: got.update(thread=policy(0)))
        child.start()
        child.join()
    thread = threading.Thread(target=raise_it)
    thread.start()
    thread.join()
    if got['problem'] is None:
        assert got['policy'] == (os.SCHED_FIFO, 30)
        assert got['thread'] == (os.SCHED_OTHER, 0) and got['process'] == str(os.SCHED_OTHER)
    else:
        assert 'CAP_SYS_NICE' in got['problem'] and got['policy'] == (os.SCHED_OTHER, 0)
    assert policy(0) == (os.SCHED_OTHER, 0)    # this thread's left as it was
    assert raise_thread_priority(0) is None
    if got['problem'] is None and shutil.which('setpriv'):
        # refused without CAP_SYS_NICE (a process started without it): said, nothing raised
        out = subprocess.run(
            ['setpriv', '--bounding-set', '-sys_nice', '--inh-caps', '-sys_nice',
             sys.executable, '-c', 'from mo2mo_ros.nodes.robot_loop import raise_thread_priority;'
             ' print(raise_thread_priority(50))'],
            capture_output=True, text=True, timeout=120, check=True)
        assert 'CAP_SYS_NICE' in out.stdout and 'chrt -f 50' in out.stdout, out
