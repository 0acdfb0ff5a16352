"""Red team (issue 13): every numbered case, as a hostile or careless user tries it.

Each case asserts the answer, that the node keeps serving (a second, good request succeeds) and
that nothing on disk is lost. Cases already proven elsewhere are not repeated here; this index
names the test of each (file::test):

1. The watchdog never fired with the shipped config (sim time; /clock stops with the follower).
   - here: test_a_stalled_follower_gets_the_leader_zero_force_within_100_ms (lockstep and
     realtime; the follower process SIGSTOPped; then SIGCONT, the loop goes on, e-stop and
     resume work) and test_the_hold_costs_nothing_in_lockstep (no false trip: a busy machine)
   - test_motion_copy_graph.py::test_watchdog_zeroes_the_force_when_the_states_stop (on sim
     time, the long watchdog: zero force and idle)
2. Replay drove the robot anywhere (10 m away, z = -0.5 m, -1e6 N, implausible speed).
   - test_safety.py::test_replay_refuses_what_would_hurt_the_robot_nothing_moves_and_it_keeps_serving
     (and its ROS-free tests: workspace, paper, force, speed, acceleration, ease-in)
   - test_safety.py::test_a_replay_is_held_to_limits_lowered_while_it_runs (the limiter)
   - here: test_hostile_replay_goals_are_refused_and_the_controller_keeps_serving (corrupt,
     truncated, mistyped, one-sample bags, a 1e9 s ease-in, goals during a replay or an e-stop)
3. The translator died on a short CDR payload, wrong-type metadata, a corrupt lz4 chunk, a
   checkpoint asking for ngf = 1e6.
   - test_translator.py::test_bad_requests_are_refused_and_the_node_keeps_serving
4. Long motions blocked the translator for hours.
   - test_translator.py::test_a_ten_minute_recording_answers_in_a_few_times_its_reading_time,
     ::test_motions_longer_than_max_duration_are_refused_before_reading,
     ::test_a_failed_write_leaves_no_output_and_the_name_can_be_retried
5. The recorder died inside ~/stop (a severity change; a full disk).
   - test_recorder.py::test_a_full_disk_is_reported_and_the_next_recording_works
6. Labels corrupted the bag.
   - test_bag_io.py::test_hostile_labels_round_trip_through_every_reader,
     ::test_labels_read_as_yaml_cpp_reads_them, ::test_unwritable_labels_are_refused_before_any_file,
     ::test_recover_with_unreadable_metadata_keeps_the_labels; test_recorder.py (hostile labels
     recorded after a full disk)
7. sim_robot trusted its inputs (NaN / 1e9 N hand wrench, NaN commands, ~/step of 10^7).
   - test_sim_robot.py::test_non_finite_and_huge_inputs_are_made_safe_and_the_lockstep_goes_on,
     ::test_a_state_that_is_not_finite_is_never_published,
     ::test_step_refuses_more_than_max_step_periods_and_keeps_serving
8. Impossible parameters were accepted.
   - test_parameters.py::test_impossible_values_are_refused_at_start_naming_the_parameter_and_what_is_allowed,
     ::test_an_executable_started_with_an_impossible_value_exits_1_with_the_message,
     ::test_a_live_set_out_of_range_or_of_a_read_only_parameter_is_refused_and_the_value_stays
9. Low: bag_name `ok\\n`; a model path that is a folder; a negative e-stop duration; bag_recover
   on a full disk.
   - test_recorder.py::test_refusals_keep_the_node_serving; test_translator.py (model FOLDER);
     test_motion_copy_graph.py::test_an_estop_during_the_ease_in_reports_no_replayed_time;
     test_bag_io.py::test_recover_on_a_full_disk_changes_nothing_and_says_so
What held then and is kept: the translator's path, checkpoint (pickle) and NaN checks
(test_translator.py), recorder name checks and SIGKILL loss (test_recorder.py::test_killed_recorder),
e-stop zero force on both robots (here, in the case 1 test), parameter type errors
(test_parameters.py).

Issue 19 (third pass), each case to its test:
1, 2. A long replay bag froze the executor; a goal sent meanwhile was left unanswered and run
   later: here test_a_long_replay_bag_is_read_off_the_executor_and_goals_stay_atomic (also an
   e-stop and a cancel during the read, and replay_max_duration against a metadata claim).
3. A cancel lifted out of the workspace: here test_a_cancelled_replay_lifts_inside_the_workspace;
   the ease-in and ease-out are envelope-checked (test_safety.py bad_cases).
4. Limits raised without bound live: here
   test_no_safety_limit_can_be_raised_beyond_its_ceiling_while_running (BEYOND_CEILINGS).
5. The translator unbounded on real-size input:
   test_translator.py::test_inputs_beyond_the_bounds_are_refused_from_what_is_read,
   ::test_a_second_request_is_refused_busy_at_once_and_the_node_answers_meanwhile;
   test_bag_io.py::test_max_duration_is_judged_on_the_data_read_not_the_metadata.
6. E-stop under load: the case 1 test asserts the command stream after the answer (nothing
   drives a robot) and zero force within 100 ms in lockstep.
7. test_recorder.py::test_labels_that_are_request_fields_and_a_bag_inside_a_bag_are_refused;
   test_translator.py::test_bad_requests_are_refused_and_the_node_keeps_serving (output names,
   a model that is no regular file); test_gan.py::test_a_zero_span_normaliser_and_files_that_are_not_files_are_refused;
   test_bag_io.py::test_a_write_that_fails_part_way_leaves_nothing_it_made;
   test_sim_robot.py::test_a_hand_force_beyond_the_sensor_range_is_a_fault_and_the_leader_stays;
   the bag a full disk leaves: docs/reference.md (Bags), bag_recover.
"""
import hashlib
import os
from pathlib import Path
import signal
import time

from mcap.reader import make_reader
import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger
import yaml

from mo2mo_msgs.action import Replay
from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_msgs.srv import SetMode
from mo2mo_ros.bags import ROBOT_STATE_TYPE, BagWriter, encode_robot_state, qos_profile, \
    write_motion
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.paths import config_dir
from mo2mo_ros.nodes.common import STEADY_CLOCK
from mo2mo_ros.nodes.motion_copy_system import compose
from mo2mo_ros.testing import GraphWatch, NodeHarness, wait_until
from mo2mo_ros.tools.processes import NodeProcess

from test_safety import CONFIG, HOME, send, shipped, stroke

CONFIG_TOP = CONFIG.workspace_max[2]

#: the issue's bound: zero force to the leader within this of the follower stalling [s]
ZERO_FORCE_WITHIN = {'lockstep': 0.1,
                     # the same plus the controller's own queue: in realtime it takes 2000
                     # states/s in Python, and on a loaded 2-core machine it falls behind (zero
                     # force 48-219 ms after the stop, an e-stop answered after up to 0.56 s;
                     # 1.09 s once beside a full test suite and a training run, load ~10)
                     'realtime': 3.0}
#: an e-stop call to zero force on both robots [s] (held before the red team: 64 ms; measured
#: here 2-85 ms in lockstep: the service round trip under load; issue 19: 187 and 572 ms at load
#: 7-11, then 212 driving commands, which the stream check below now refuses)
ESTOP_WITHIN = {'lockstep': 0.1, 'realtime': 3.0}


# --- 1. a stalled follower ------------------------------------------------------------------
def processes(sync_mode: str, log_dir: Path) -> dict:
    """The shipped robot loop, one process per node as `ros2 run` starts them (realtime: no
    operator, the leader does not wait for a hand)."""
    mode = ['-p', f'sync_mode:={sync_mode}']
    specs = {'leader': ('sim_robot', ['-r', '__ns:=/leader', '--params-file',
                                      str(config_dir() / 'sim_leader.yaml'), *mode]),
             'follower': ('sim_robot', ['-r', '__ns:=/follower', '--params-file',
                                        str(config_dir() / 'sim_follower.yaml'), *mode]),
             # (the 5 s watchdog would end bilateral mode when a loaded machine delays this
             # test's checks of a SIGSTOPped follower by seconds; the hold is what is tested)
             'controller': ('bilateral_controller', ['--params-file',
                                                     str(config_dir() / 'bilateral_controller.yaml'),
                                                     *mode, '-p', 'watchdog_periods:=30000'])}
    if sync_mode == 'lockstep':
        specs['operator'] = ('operator', ['--params-file', str(config_dir() / 'operator.yaml')])
    return {name: NodeProcess(exe, args, log_dir / f'{name}.log')
            for name, (exe, args) in specs.items()}


@pytest.mark.parametrize('sync_mode', ['lockstep', 'realtime'])
def test_a_stalled_follower_gets_the_leader_zero_force_within_100_ms(ros, tmp_path, sync_mode):
    """The shipped graph (sim time, /clock from the follower), each node in its own process:
    SIGSTOP the follower in bilateral mode and the controller sends the leader zero force within
    100 ms of wall time (realtime: ZERO_FORCE_WITHIN, and every leader state is then answered
    with zero force while it is stopped), without leaving bilateral mode. SIGCONT: the law goes
    on. Then an e-stop zeroes both robots (ESTOP_WITHIN of the call), and ~/resume then
    ~/set_mode bilateral resume the loop.

    Times are the commands' DDS source timestamps (when the controller published them, system
    clock), so that this process's own queue does not count."""
    probe = ros.node('stall_probe')
    commands = {role: [] for role in ('leader', 'follower')}   # (published [s], force)

    def listen(role):   # the probe listens to little: its load slows the graph down
        probe.create_subscription(
            RobotCommand, f'/{role}/command',
            lambda m, info: commands[role].append((info['source_timestamp'] * 1e-9,
                                                   tuple(m.force))), 10000)
    listen('leader')
    watch = GraphWatch(probe)
    nodes = processes(sync_mode, tmp_path)
    follower = nodes['follower'].process.pid
    stopped = False

    def alive():
        for name, node in nodes.items():
            if not node.alive():
                raise RuntimeError(f'{name} exited:\n{node.log_tail()}')

    def zero_after(role, since):
        return [t for t, f in commands[role] if t > since and f == (0.0, 0.0, 0.0)]

    def driven_after(since, n=200):
        """n leader commands that are not zero force after `since`: both robots heard (in
        lockstep, n periods)."""
        wait_until(lambda: alive() or len([f for t, f in commands['leader'] if t > since
                                           and f != (0.0, 0.0, 0.0)]) > n, 120,
                   what=f'{n} leader commands driving it')   # a hang guard: in real time at
        # load 15 the hold (a state later than 50 ms) zeroed most periods and 30 s ran out
    try:
        watch.wait_ready(90, alive=alive)
        driven_after(time.time())
        assert watch.status.mode == 'bilateral'
        t_stop = time.time()
        os.killpg(follower, signal.SIGSTOP)
        stopped = True
        wait_until(lambda: zero_after('leader', t_stop), 5, what='zero force to the leader')
        latency = zero_after('leader', t_stop)[0] - t_stop
        print(f'{sync_mode}: leader zero force {latency * 1e3:.0f} ms after SIGSTOP')
        assert latency < ZERO_FORCE_WITHIN[sync_mode], f'{sync_mode}: {latency * 1e3:.0f} ms'
        time.sleep(0.3)   # < stall_timeout (1 s): the sims do not report a stall
        assert watch.status.mode == 'bilateral'
        if sync_mode == 'realtime':   # every leader state is answered with zero force
            bound = t_stop + ZERO_FORCE_WITHIN[sync_mode]
            # (counted, not timed: a loaded machine runs the realtime leader at a few 100 Hz)
            wait_until(lambda: len([t for t, _ in commands['leader'] if t > bound]) > 50, 30,
                       what='50 leader commands held')
            late = [f for t, f in commands['leader'] if t > bound]
            assert all(f == (0.0, 0.0, 0.0) for f in late)

        t_resume = time.time()
        os.killpg(follower, signal.SIGCONT)
        stopped = False
        driven_after(t_resume)
        assert watch.status.mode == 'bilateral'

        # the e-stop, then the good request: resume
        listen('follower')
        wait_until(lambda: commands['follower'], 10, what='the follower commands heard')
        estop = probe.create_client(Trigger, '/bilateral_controller/estop')
        assert estop.wait_for_service(timeout_sec=10)
        t_estop = time.time()
        answer = ros.call(estop, Trigger.Request())
        t_answered = time.time()     # the controller disabled the law before it answered
        assert answer.success and 'zero force' in answer.message
        for role in commands:
            wait_until(lambda role=role: zero_after(role, t_estop), 5, what=f'{role} zero force')
            latency = zero_after(role, t_estop)[0] - t_estop
            print(f'{sync_mode}: {role} zero force {latency * 1e3:.0f} ms after the e-stop call')
            # the controller zeroes both robots before it answers: within ESTOP_WITHIN, or, where
            # the machine is too busy to answer a service that fast (133 ms at load 15), before
            # the answer came back; a bound on the round trip itself is the bench's
            bound = max(ESTOP_WITHIN[sync_mode], t_answered - t_estop)
            assert latency < bound, (f'{role}: {latency * 1e3:.0f} ms, answered after '
                                     f'{(t_answered - t_estop) * 1e3:.0f} ms')
        # the stream, not only the reply: once the e-stop is answered nothing drives the robots
        # until set_mode (a re-announced state got its cached, driving answer again). (The
        # first zero force after the call may be a hold's, sent before the e-stop arrived.)
        time.sleep(0.5)
        t_resume = time.time()
        for role in commands:
            driving = [f for t, f in commands[role] if t_answered <= t < t_resume
                       and f != (0.0, 0.0, 0.0)]
            assert not driving, f'{role}: {len(driving)} driving commands after the e-stop'
        assert ros.call(probe.create_client(Trigger, '/bilateral_controller/resume'),
                        Trigger.Request()).success        # the e-stop latched: resume first
        resume = ros.call(probe.create_client(SetMode, '/bilateral_controller/set_mode'),
                          SetMode.Request(mode='bilateral'))
        assert resume.success and resume.mode == 'bilateral'
        driven_after(time.time())
    finally:
        if stopped:
            os.killpg(follower, signal.SIGCONT)
        codes = {name: node.stop(timeout=20) for name, node in nodes.items()}
    assert set(codes.values()) == {0}, {n: nodes[n].log_tail() for n, c in codes.items() if c}


def wait_for_progress(count, total: int, what: str, stall: float = 60.0) -> None:
    """Wait until count() reaches total; TimeoutError only when it stops growing for `stall` s."""
    last, since = count(), time.monotonic()
    while last < total:
        time.sleep(0.05)
        now = count()
        if now > last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since > stall:
            raise TimeoutError(f'{what}: stuck at {last} of {total} for {stall:g} s')


def pull_together(hold_timeout: float, periods: int = 800):
    """Both robots from stamp 0 (started paused, 2 cm apart, pulled together in bilateral mode):
    their states by stamp for `periods` periods, and the zero-force commands of holds heard."""
    with NodeHarness() as ros:
        overrides = {'leader': {'home': [0.1, 0.1, 0.03]}, 'follower': {'home': [0.12, 0.09, 0.02]},
                     'controller': {'hold_timeout': hold_timeout}}
        for name in ('leader', 'follower'):
            overrides[name].update(start_paused=True, republish_period=0.005)
        nodes = dict(zip(('leader', 'follower', 'controller', 'operator'),
                         compose(ros.context, overrides=overrides)))
        ros.add_nodes(list(nodes.values()))
        probe = ros.node('hold_probe')
        states = {role: {} for role in ('leader', 'follower')}
        for role, log in states.items():
            probe.create_subscription(RobotState, f'/{role}/state', lambda m, log=log: log.setdefault(
                m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                tuple(m.position) + tuple(m.external_force)), 10000)
            ros.wait_for_publishers(probe, f'/{role}/state')
        held = []
        probe.create_subscription(RobotCommand, '/leader/command', lambda m: held.append(m)
                                  if m.header.stamp.sec == m.header.stamp.nanosec == 0
                                  and not any(m.force) else None, 10000)
        wait_until(lambda: nodes['operator'].answered_stamp == 0, 30, what='stamp 0 answered')
        time.sleep(0.1)     # paused at stamp 0: re-announced every 5 ms, answered alike
        for role in states:
            pause = probe.create_client(SetBool, f'/{role}/sim_robot/pause')
            assert ros.call(pause, SetBool.Request(data=False)).success
        # as long as the loop gets on (a loaded machine runs it at a few periods per second)
        wait_for_progress(lambda: min((max(log, default=0) for log in states.values())) // 1_000_000,
                          periods, f'{periods} periods')
        return ({role: [log[k * 1_000_000] for k in range(1, periods + 1)]
                 for role, log in states.items()}, len(held))


def test_the_hold_costs_nothing_in_lockstep():
    """A busy machine looks like a stalled follower in lockstep; a hold then changes nothing: a
    hold_timeout of 0.5 ms (holding from the pause at stamp 0 on, zero force sent once period 0
    is answered) records exactly what the shipped 50 ms does: the lockstep sims ignore the
    zero-force command (stamped 0), an answer for the period they wait for would move them."""
    shipped, _ = pull_together(0.05)
    holding, zero_commands = pull_together(0.0005)
    assert zero_commands >= 1, zero_commands
    for role in shipped:
        assert np.abs(np.diff(np.array(shipped[role])[:, :3], axis=0)).max() > 1e-6   # they move
        assert shipped[role] == holding[role], role


# --- 2. hostile replay goals ----------------------------------------------------------------
def hostile_bags(root: Path) -> dict:
    """{name: (bag path, goal topic, ease-in, words the refusal must contain)}."""
    motion = stroke()
    stamps = np.round(motion.t * 1e9).astype(np.int64)
    cases = {}
    not_a_bag = root / 'not_a_bag'
    not_a_bag.mkdir()
    (not_a_bag / 'notes.txt').write_text('hello')
    cases['a folder that is not a bag'] = (not_a_bag, '', 0.0, ['has no metadata.yaml'])
    cases['a file'] = (not_a_bag / 'notes.txt', '', 0.0, ['not a folder'])
    with BagWriter(root / 'short_cdr') as bag:     # one RobotState payload cut short
        bag.add_topic('/motion/leader', ROBOT_STATE_TYPE, [qos_profile()])
        for k, stamp in enumerate(stamps):
            data = encode_robot_state(stamp, motion.position[k], [0, 0, 0], motion.force[k])
            bag.write('/motion/leader', data[:30] if k == 50 else data, int(stamp))
    cases['a truncated message'] = (root / 'short_cdr', '', 0.0, ['too short'])
    wrong = write_motion(root / 'wrong_types', motion)
    info = yaml.safe_load((wrong / 'metadata.yaml').read_text())
    info['rosbag2_bagfile_information']['topics_with_message_count'] = ['/motion/leader']
    (wrong / 'metadata.yaml').write_text(yaml.safe_dump(info))
    cases['metadata of wrong types'] = (wrong, '', 0.0, ['not rosbag2 metadata'])
    lz4 = write_motion(root / 'corrupt_lz4', motion, compression='lz4')
    mcap_file = lz4 / 'corrupt_lz4_0.mcap'
    with open(mcap_file, 'rb') as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[0]
    data = bytearray(mcap_file.read_bytes())
    at = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[at:at + 32] = bytes(b ^ 0xA5 for b in data[at:at + 32])
    mcap_file.write_bytes(bytes(data))
    cases['a corrupt lz4 chunk'] = (lz4, '', 0.0, ['is not a readable MCAP file'])
    good = write_motion(root / 'good', motion)
    cases['a missing topic'] = (good, '/rosout', 0.0, ["has no topic '/rosout'"])
    # relative: the controller's namespace's (the root here), as a live topic would be
    cases['a relative topic'] = (good, 'motion/follower', 0.0, ["has no topic '/motion/follower'"])
    cases['not a topic name'] = (good, 'motion//leader', 0.0, ["'motion//leader' is not a topic name"])
    with BagWriter(root / 'clock') as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [qos_profile()])
        bag.write('/clock', b'\x00\x01\x00\x00' + bytes(8), 1)
    cases['a topic of another type'] = (root / 'clock', '/clock', 0.0,
                                        ['is rosgraph_msgs/msg/Clock, not mo2mo_msgs/msg/RobotState'])
    one = write_motion(root / 'one_sample', Motion(motion.t[:1], motion.position[:1],
                                                   motion.force[:1]))
    cases['one sample'] = (one, '', 0.0, ['at least 2 samples'])
    cases['an ease-in of 1e9 s'] = (good, '', 1e9, ['ease_in_duration 1e+09 s is longer'])
    return cases


def files_on_disk(root: Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob('*')) if p.is_file()}


def test_hostile_replay_goals_are_refused_and_the_controller_keeps_serving(ros, tmp_path):
    """Bags the translator is hardened against, a topic of another type, one sample, an ease-in
    of 1e9 s (a plan of 10^12 periods): each goal is aborted naming the bag and why, nothing
    moves and no file changes. A goal during a replay is rejected, one during an e-stop aborted
    with the latch's reason; the replay itself succeeds, and after ~/resume and set_mode the
    next one does too."""
    bags = tmp_path / 'bags'
    bags.mkdir()
    cases = hostile_bags(bags)
    before = files_on_disk(tmp_path)
    shipped(ros, 'follower', home=HOME)
    controller = shipped(ros, 'controller', robots=['follower'], mode='idle')
    probe = ros.node('red_team_probe')
    client = ActionClient(probe, Replay, '/bilateral_controller/replay')
    wait_until(lambda: controller.law.follower.position is not None, 30, what='a follower state')

    for name, (bag, topic, ease_in, words) in cases.items():
        status, result = send(probe, client, Replay.Goal(trajectory_bag=str(bag), topic=topic,
                                                         ease_in_duration=ease_in), 30)
        assert not result.success, name
        assert str(bag) in result.message, (name, result.message)
        for word in words:
            assert word in result.message, (name, result.message)
        assert controller.replay is None and controller.mode == 'idle', name
    assert files_on_disk(tmp_path) == before            # nothing written, nothing changed

    # a goal while a replay runs is rejected; the running one finishes
    good = str(cases['a missing topic'][0])
    future = client.send_goal_async(Replay.Goal(trajectory_bag=good, ease_in_duration=0.5))
    wait_until(future.done, 10, what='goal response')
    assert future.result().accepted
    result = future.result().get_result_async()
    wait_until(lambda: controller.replay is not None, 30, what='the replay to start')
    second = client.send_goal_async(Replay.Goal(trajectory_bag=good))
    wait_until(second.done, 10, what='goal response')
    assert not second.result().accepted
    wait_until(result.done, 60, what='replay result')
    assert result.result().result.success, result.result().result.message

    # during an e-stop: aborted with the latch's reason (test/red_team/test_estop.py); ~/resume
    # and ~/set_mode end it and the next replay succeeds
    assert ros.call(probe.create_client(Trigger, '/bilateral_controller/estop'),
                    Trigger.Request()).success
    status, refused = send(probe, client, Replay.Goal(trajectory_bag=good), 30)
    assert not refused.success and 'e-stop latched' in refused.message, refused.message
    assert ros.call(probe.create_client(Trigger, '/bilateral_controller/resume'),
                    Trigger.Request()).success
    assert ros.call(probe.create_client(SetMode, '/bilateral_controller/set_mode'),
                    SetMode.Request(mode='idle')).success
    status, result = send(probe, client, Replay.Goal(trajectory_bag=good, ease_in_duration=0.5), 60)
    assert result.success, result.message
    assert files_on_disk(tmp_path) == before


# --- issue 19: no request freezes the safety timers; every limit has a ceiling ----------------
def long_bag(root: Path, seconds: float, claimed: float | None = None) -> Path:
    """A slow circle at HOME's height, 1 kHz, `seconds` long; metadata.yaml claims `claimed` s."""
    t = np.arange(int(seconds * 1000)) * 1e-3
    position = np.c_[HOME[0] + 0.005 * np.sin(0.5 * t), HOME[1] + 0.005 * (np.cos(0.5 * t) - 1),
                     HOME[2] + 0 * t]
    bag = write_motion(root / f'long_{seconds:g}s', Motion(t, position, 0 * position))
    if claimed is not None:
        metadata = bag / 'metadata.yaml'
        info = yaml.safe_load(metadata.read_text())
        info['rosbag2_bagfile_information']['duration']['nanoseconds'] = int(claimed * 1e9)
        metadata.write_text(yaml.safe_dump(info))
    return bag


def test_a_long_replay_bag_is_read_off_the_executor_and_goals_stay_atomic(ros, tmp_path):
    """Issue 19, 1 and 2. While a long bag is read for a replay goal the executor keeps running
    (a 10 ms steady timer of a node on the same executor never waits as long as the read takes),
    a second goal is rejected at once instead of left unanswered and run later (the ghost), an
    e-stop is answered at once and the prepared replay never starts; a cancel before the start
    moves nothing either. Then replay_max_duration, judged on the messages read, refuses a bag
    whose metadata.yaml claims 1 s."""
    shipped(ros, 'follower', home=HOME)
    controller = shipped(ros, 'controller', robots=['follower'], mode='idle')
    probe = ros.node('red_team_long_probe')
    ticks, virtual_leader = [], []
    probe.create_timer(0.01, lambda: ticks.append(time.monotonic()), clock=STEADY_CLOCK)
    probe.create_subscription(RobotState, '/motion/virtual_leader', virtual_leader.append, 100)
    client = ActionClient(probe, Replay, '/bilateral_controller/replay')
    other = ActionClient(probe, Replay, '/bilateral_controller/replay')
    estop = probe.create_client(Trigger, '/bilateral_controller/estop')
    set_mode = probe.create_client(SetMode, '/bilateral_controller/set_mode')
    wait_until(lambda: controller.law.follower.position is not None, 30, what='a follower state')
    assert client.wait_for_server(timeout_sec=10) and other.wait_for_server(timeout_sec=10)
    # long enough that the read outlasts the bounded stalls it may cause (the reader's chunks,
    # a collection, a busy machine's slice: ~0.1-0.25 s seen), which do not grow with the bag
    bag = long_bag(tmp_path, 120.0, claimed=1.0)

    def accepted(action_client, goal, timeout=10):
        future = action_client.send_goal_async(goal)
        wait_until(future.done, timeout, what='goal response')
        return future.result()

    # -- e-stop during the read: answered at once, and the replay never starts
    start = time.monotonic()
    first = accepted(client, Replay.Goal(trajectory_bag=str(bag)))
    assert first.accepted
    result = first.get_result_async()
    ghost_sent = time.monotonic()
    ghost = accepted(other, Replay.Goal(trajectory_bag=str(bag)))
    ghost_answer = time.monotonic() - ghost_sent
    assert not ghost.accepted, 'a second goal while the first one is prepared'
    estop_sent = time.monotonic()
    assert ros.call(estop, Trigger.Request()).success
    estop_answer = time.monotonic() - estop_sent
    reading = controller.replay is None and not result.done()   # still reading the bag
    wait_until(result.done, 300, what='the first goal to end')
    prepared = time.monotonic() - start
    outcome = result.result()
    assert outcome.status == GoalStatus.STATUS_ABORTED, outcome.result.message
    assert 'e-stop engaged while the trajectory was read' in outcome.result.message
    assert reading, 'the read ended before the ghost and the e-stop: make the bag longer'
    during = np.array([t for t in ticks if start <= t <= start + prepared])
    gaps = np.diff(during)
    gap = gaps.max()
    print('gaps > 50 ms at', [(round(during[i] - start, 2), round(g, 3))
                              for i, g in enumerate(gaps) if g > 0.05])
    print(f'read and prepared in {prepared:.2f} s; longest timer gap {gap * 1e3:.0f} ms; ghost '
          f'rejected in {ghost_answer * 1e3:.0f} ms, e-stop answered in {estop_answer * 1e3:.0f} ms')
    # blocked, the timer would wait the whole read; a busy machine may delay it by a slice
    assert gap < prepared / 3, (gap, prepared)
    assert ghost_answer < prepared / 3 and estop_answer < prepared / 3
    assert not virtual_leader and controller.replay is None and controller.mode == 'idle'

    # -- a cancel during the read: cancelled, nothing moved; the ghost never ran
    assert ros.call(probe.create_client(Trigger, '/bilateral_controller/resume'),
                    Trigger.Request()).success            # the e-stop latched: resume first
    assert ros.call(set_mode, SetMode.Request(mode='idle')).success
    handle = accepted(client, Replay.Goal(trajectory_bag=str(bag)))
    assert handle.accepted
    result = handle.get_result_async()
    cancel = handle.cancel_goal_async()
    wait_until(cancel.done, 10, what='cancel response')
    wait_until(result.done, 300, what='the cancelled goal to end')
    assert result.result().status == GoalStatus.STATUS_CANCELED, result.result().result.message
    assert not virtual_leader and controller.replay is None

    # -- replay_max_duration on the data read: the metadata's 1 s claim does not get it through
    assert controller.set_parameters([Parameter('replay_max_duration', value=5.0)])[0].successful
    status, answer = send(probe, client, Replay.Goal(trajectory_bag=str(bag)), 60)
    assert status == GoalStatus.STATUS_ABORTED and 'more than max_duration (5 s' in answer.message
    assert not virtual_leader
    good = write_motion(tmp_path / 'good', stroke())
    status, answer = send(probe, client, Replay.Goal(trajectory_bag=str(good),
                                                     ease_in_duration=0.5), 60)
    assert status == GoalStatus.STATUS_SUCCEEDED, answer.message


def test_a_cancelled_replay_lifts_inside_the_workspace(ros, tmp_path):
    """Issue 19, 3: the cancel's ease-out is clipped at the workspace top as the normal end is.
    A stroke 4 cm up, ease_out_lift at its 5 cm ceiling: cancelled, the follower rises to the
    0.07 m top, not to 0.09 m."""
    top = float(CONFIG_TOP)
    shipped(ros, 'follower', home=HOME)
    controller = shipped(ros, 'controller', robots=['follower'], mode='idle')
    probe = ros.node('red_team_cancel_probe')
    heights = []
    probe.create_subscription(RobotState, '/follower/state',
                              lambda m: heights.append(m.position[2]), 100000)
    client = ActionClient(probe, Replay, '/bilateral_controller/replay')
    assert controller.set_parameters([Parameter('ease_out_lift', value=0.05)])[0].successful
    high = stroke(z=0.04, fz=0.0, n=3000, speed=0.01)
    bag = write_motion(tmp_path / 'high', high)
    assert client.wait_for_server(timeout_sec=10)
    future = client.send_goal_async(Replay.Goal(trajectory_bag=str(bag), ease_in_duration=0.5))
    wait_until(future.done, 10, what='goal response')
    handle = future.result()
    assert handle.accepted
    result = handle.get_result_async()
    wait_until(lambda: (controller.replay is not None and controller.replay.in_trajectory)
               or result.done(), 60, what='the trajectory to start')
    handle.cancel_goal_async()
    wait_until(result.done, 60, what='the cancelled replay to end')
    assert result.result().status == GoalStatus.STATUS_CANCELED, result.result().result.message
    count = len(heights)
    wait_until(lambda: len(heights) > count + 300, 30, what='the follower to settle')
    assert max(heights) <= top + 1e-3, max(heights)
    assert max(heights) > top - 2e-3       # it did lift, up to the top


#: Issue 19, 4: the live sets the red team made, each beyond its ceiling or under its floor.
BEYOND_CEILINGS = {'replay_max_force': 1e9, 'replay_max_speed': 1e9,
                   'replay_max_acceleration': 1e12, 'replay_max_duration': 1e9,
                   'ease_out_lift': 100.0, 'ease_in_duration': 1e-9, 'watchdog_periods': 1,
                   'stall_timeout': 1e-9, 'hold_timeout': 1e-9, 'peer_timeout': 1e9,
                   'sync_duration': 1e9}


def test_no_safety_limit_can_be_raised_beyond_its_ceiling_while_running(ros):
    """Issue 19, 4: each refused with the allowed range named, the value unchanged; a replay
    goal asking for an ease-in under the floor is refused too (test_safety)."""
    controller = shipped(ros, 'controller', robots=['follower'], mode='idle')
    for name, value in BEYOND_CEILINGS.items():
        before = controller.get_parameter(name).value
        result = controller.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, name
        # (rclpy's own range check words it 'out of range Min: .., Max: ..')
        assert name in result.reason and ('allowed' in result.reason
                                          or 'out of range' in result.reason), result.reason
        assert controller.get_parameter(name).value == before, name
        descriptor = controller.describe_parameter(name)
        assert 'allowed: ' in descriptor.additional_constraints, name
    assert controller.replay_limits.max_force == 10.0 and controller.ease_out_lift == 0.01
    assert controller.watchdog_periods == 5000
