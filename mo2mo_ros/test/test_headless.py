"""Headless trial recording (control/headless.py, issue 31's "one physics"): the composed loop's
compiled periods without a graph, each trial planned as the operator node plans it, written as
the recorder writes it.

Real parts only: MujocoRobots built from the graph's parameters files, the real ControlLoop and
CompiledPeriods (PythonPeriods as the reference), real MCAP bags read back by an independent
reader (rosbags) and by the package's own readers (bags.read_motion, bag_is_complete). The graph
comparison records one trial through the node graph (processes, DDS) and the same trial
headless, and holds them together on the written span.
"""
from __future__ import annotations

from pathlib import Path
import shutil
import signal
import subprocess
import sys
import textwrap
import time

from mcap.reader import make_reader
import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from mo2mo_ros.bags import (BagWriter, bag_is_complete, qos_profile, read_labels, read_metadata,
                            read_motion)
from mo2mo_ros.client.console import Trial, counterparts
from mo2mo_ros.control import headless
from mo2mo_ros.control.compiled import COLUMN
from mo2mo_ros.control.headless import (TOPICS, LoopSetup, TrialSpec, record_trial,
                                        record_trials, run_trial, staging_dir)
from mo2mo_ros.core import paths
from mo2mo_ros.core.names import LEADER_MOTION

from test_bag_io import typestore  # noqa: F401 (fixture)

#: the smallest character of the library: 一, one stroke (about 3 s a trial)
CHARACTER = 'u4e00'
TRIAL = Trial('expert', 1, CHARACTER)
#: the compiled loop against its Python reference (test_compiled_loop's bound)
TOLERANCE = 1e-9


@pytest.fixture(scope='module')
def setup():
    return LoopSetup.from_config_dir()


@pytest.fixture(scope='module')
def recorded(tmp_path_factory, setup):
    """TRIAL recorded headless twice (two folders), and its TrialRecord."""
    root = tmp_path_factory.mktemp('headless')
    spec = TrialSpec.of(TRIAL)
    for name in ('a', 'b'):
        record_trial(spec, root / name, setup)
    return root, spec, run_trial(spec, setup)


def rosbags_messages(store, path):
    """{topic: [(log time, decoded message)]}, {topic: (type, count)} by rosbags' own reader."""
    got, topics = {}, {}
    with Reader(path) as reader:
        for c in reader.connections:
            topics[c.topic] = (c.msgtype, c.msgcount)
        for connection, timestamp, raw in reader.messages():
            got.setdefault(connection.topic, []).append(
                (timestamp, store.deserialize_cdr(raw, connection.msgtype)))
    return got, topics


def mcap_messages(path):
    """Every message of a bag's MCAP files in file order: (topic, log time, publish time, data)."""
    out = []
    for name in read_metadata(path)['relative_file_paths']:
        with open(Path(path) / name, 'rb') as stream:
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
                out.append((channel.topic, message.log_time, message.publish_time, message.data))
    return out


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


# --- (a) an independent reader finds every topic, type and period ----------------------------
def test_a_headless_bag_reads_back_with_every_topic_type_and_period(recorded, typestore):  # noqa: F811
    root, spec, trial = recorded
    bag = root / 'a' / spec.bag_name
    got, topics = rosbags_messages(typestore, bag)
    periods = len(trial.stamps)
    assert periods == trial.plan_end + 1 + round(headless.TAIL_S / 1e-3)
    expected_types = {topic: type_name for topic, type_name, _, _ in TOPICS}
    assert {t: ty for t, (ty, _) in topics.items()} == expected_types
    for topic, (_, count) in topics.items():
        # no virtual leader in bilateral mode (the graph's bags hold none either)
        assert count == (0 if topic == '/motion/virtual_leader' else periods), topic
    # the values are the loop's, every period: states, motions, commands, the hand, the clock
    columns = {'/leader/state': 'leader', '/follower/state': 'follower',
               '/motion/leader': 'leader_motion', '/motion/follower': 'follower_motion'}
    for topic, prefix in columns.items():
        messages = [m for _, m in got[topic]]
        assert [stamp_ns(m.header) for m in messages] == trial.stamps.tolist()
        assert {m.header.frame_id for m in messages} == {prefix.split('_')[0]}
        for field, column in (('position', 'position'), ('velocity', 'velocity'),
                              ('external_force', 'external_force')):
            np.testing.assert_array_equal(np.array([getattr(m, field) for m in messages]),
                                          trial.column(f'{prefix}_{column}'), err_msg=topic)
    for role in ('leader', 'follower'):
        np.testing.assert_array_equal(
            np.array([m.force for _, m in got[f'/{role}/command']]),
            trial.column(f'{role}_command'))
    wrench = [m for _, m in got['/leader/hand_wrench']]
    np.testing.assert_array_equal(np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                                            for m in wrench]), trial.column('hand_force'))
    assert not any(m.wrench.torque.x or m.wrench.torque.y or m.wrench.torque.z for m in wrench)
    assert [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in got['/clock']] == \
        trial.stamps.tolist()
    assert [t for t, _ in got['/leader/state']] == trial.stamps.tolist()   # log time: the stamp
    # a real trial: the hand wrote, the follower pressed the paper
    assert trial.column('follower_external_force')[:, 2].max() > 0.5
    assert np.abs(trial.column('hand_force')).max() > 1.0
    # the package's readers take it as a graph bag: complete, labelled, the leader's motion
    assert bag_is_complete(bag)
    assert read_labels(bag) == {'skill': 'expert', 'task': CHARACTER, 'trial': 1}
    motion = read_motion(bag, LEADER_MOTION)
    assert len(motion) == periods and motion.labels['frame_id'] == 'leader'
    np.testing.assert_array_equal(motion.position, trial.column('leader_motion_position'))
    # nothing left beside the bags
    assert not staging_dir(root / 'a').exists()


def test_a_counterpart_is_labelled_and_planned_as_the_operator_plans_it(setup):
    trial = Trial('non-expert', 1001, CHARACTER, seed=9101)
    counterpart = counterparts(trial, [1])[0]
    spec = TrialSpec.of(counterpart)
    assert dict(spec.labels) == {
        'skill': 'counterpart', 'task': CHARACTER, 'trial': '1', 'profile': 'expert',
        'counterpart_of': 'non-expert_u4e00_1001', 'task_skill': 'non-expert',
        'task_seed': '9101', 'seed': '1'}
    from mo2mo_ros.operator.planner import plan_counterpart
    plan, _ = headless.plan_trial(spec, setup, setup.operator['rest'])
    op = setup.operator
    expected = plan_counterpart(CHARACTER, 'non_expert', 9101, 1, origin=op['origin'],
                                size=op['size'], rest=op['rest'], start=op['rest'])
    np.testing.assert_allclose(plan.position, expected.position, rtol=0, atol=1e-12)


# --- (b) the same trial twice: the same bag, message by message ------------------------------
def test_the_same_trial_twice_gives_the_same_bag_message_by_message(recorded):
    root, spec, trial = recorded
    a, b = (mcap_messages(root / name / spec.bag_name) for name in ('a', 'b'))
    assert len(a) == len(b) > 10_000
    for k, (x, y) in enumerate(zip(a, b)):
        assert x == y, f'message {k} differs: {x[:3]} != {y[:3]}'
    assert read_metadata(root / 'a' / spec.bag_name) == read_metadata(root / 'b' / spec.bag_name)
    # and the comparison can fail: another trial (another seed) differs
    other = run_trial(TrialSpec.of(Trial('expert', 2, CHARACTER)), LoopSetup.from_config_dir())
    assert len(other.stamps) != len(trial.stamps) or not np.array_equal(other.record,
                                                                        trial.record)


# --- (c) compiled and Python headless: the same samples ----------------------------------------
def test_compiled_and_python_headless_give_equal_samples(recorded, setup):
    _, spec, fast = recorded
    python = run_trial(spec, setup, runner='python')
    np.testing.assert_array_equal(python.stamps, fast.stamps)
    assert (python.plan_start, python.plan_end) == (fast.plan_start, fast.plan_end)
    for name, columns in COLUMN.items():
        np.testing.assert_allclose(fast.record[:, columns], python.record[:, columns], rtol=0,
                                   atol=TOLERANCE, equal_nan=True, err_msg=name)


# --- a batch: resumable, nothing half-written left in the bags --------------------------------
def test_a_batch_keeps_finished_bags_and_records_an_unclosed_one_again(tmp_path, setup):
    bags = tmp_path / 'bags'
    done, unclosed = TrialSpec.of(TRIAL), TrialSpec.of(Trial('non-expert', 1, CHARACTER))
    record_trial(done, bags, setup)
    before = mcap_messages(bags / done.bag_name)
    # a bag whose writer died (never closed: no MCAP summary), as a killed recorder leaves one
    writer = BagWriter(bags / unclosed.bag_name, custom_data=dict(unclosed.labels))
    writer.add_topic(LEADER_MOTION, 'mo2mo_msgs/msg/RobotState', [qos_profile()])
    writer.flush()
    assert not bag_is_complete(bags / unclosed.bag_name)
    said = []
    results = record_trials([done, unclosed], bags, setup, jobs=1, say=said.append)
    assert [r['bag'] for r in results] == [unclosed.bag_name]
    assert any('not closed by its writer: recording it again' in s for s in said), said
    assert bag_is_complete(bags / unclosed.bag_name)
    assert mcap_messages(bags / done.bag_name) == before        # kept, not rewritten
    assert record_trials([done, unclosed], bags, setup, jobs=1, say=said.append) == []


def test_transfer_records_its_missing_bags_headless_by_default(tmp_path):
    from mo2mo_ros.tools.transfer import HEADLESS, build_parser, record_missing
    assert build_parser().parse_args([]).record_with == HEADLESS
    bags, said = tmp_path / 'bags', []
    trials = [TRIAL]
    assert record_missing(trials, bags, HEADLESS, 1, None, said.append) == \
        'headless (1 trials, control/headless.py)'
    assert bag_is_complete(bags / TRIAL.bag_name)
    assert record_missing(trials, bags, HEADLESS, 1, None, said.append) == \
        'none (all 1 bags recorded already)'
    assert 'all 1 bags recorded already: the graph is not started' in said


def test_a_write_that_fails_leaves_no_bag_and_no_partial_folder(tmp_path, setup, monkeypatch):
    bags = tmp_path / 'bags'
    spec = TrialSpec.of(TRIAL)
    real = headless.period_messages

    def failing(stamps, record):
        for k, message in enumerate(real(stamps, record)):
            if k == 5000:
                raise KeyboardInterrupt('Ctrl-C in the middle of the bag')
            yield message
    monkeypatch.setattr(headless, 'period_messages', failing)
    with pytest.raises(KeyboardInterrupt):
        record_trials([spec], bags, setup, jobs=1, say=lambda _: None)
    assert not (bags / spec.bag_name).exists()
    assert not staging_dir(bags).exists()


def test_bad_requests_are_refused(tmp_path, setup):
    spec = TrialSpec.of(TRIAL)
    with pytest.raises(ValueError, match='runner must be one of'):
        run_trial(spec, setup, runner='numba')
    with pytest.raises(ValueError, match='jobs must be >= 1'):
        record_trials([spec], tmp_path, setup, jobs=0)
    with pytest.raises(FileNotFoundError, match='not found in'):
        LoopSetup.from_config_dir(tmp_path)
    (tmp_path / spec.bag_name).mkdir()
    with pytest.raises(FileExistsError, match='exists already'):
        record_trial(spec, tmp_path, setup)


# --- a batch on two processes: Ctrl-C keeps what finished, a rerun records the rest ----------
BATCH = textwrap.dedent('''
    import sys
    from pathlib import Path
    from mo2mo_ros.client.console import Trial
    from mo2mo_ros.control.headless import TrialSpec, record_trials
    specs = [TrialSpec.of(Trial('expert', k, sys.argv[2])) for k in range(1, 7)]
    try:
        record_trials(specs, Path(sys.argv[1]), jobs=2)
    except KeyboardInterrupt:
        sys.exit(130)
''')


def children(pid: int) -> set[int]:
    out = set()
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            if int(stat.read_text().rsplit(')', 1)[1].split()[1]) == pid:
                out.add(int(stat.parent.name))
        except (OSError, IndexError, ValueError):
            continue
    return out


def alive(pid: int) -> bool:
    try:
        return 'Z' not in Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1][:3]
    except OSError:
        return False


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_batch_on_two_processes_stops_on_ctrl_c_and_resumes(tmp_path, signum):
    bags = tmp_path / 'bags'
    command = [sys.executable, '-c', BATCH, str(bags), CHARACTER]
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen, workers = [], set()
    try:
        for line in run.stdout:
            seen.append(line)
            workers |= children(run.pid)
            if line.startswith('[1/6]'):
                break
        assert seen and seen[-1].startswith('[1/6]'), ''.join(seen)
        assert len(workers) >= 2, (workers, ''.join(seen))   # the pool's two workers
        run.send_signal(signum)
        seen += run.stdout.readlines()
        code = run.wait(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
    text = ''.join(seen)
    assert code == 130 and 'stopped:' in text and 'their bags kept' in text, text
    deadline = time.monotonic() + 10
    while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in workers if alive(pid)], text
    kept = sorted(p.name for p in bags.iterdir())
    assert 1 <= len(kept) < 6 and all(bag_is_complete(bags / name) for name in kept), kept
    assert not staging_dir(bags).exists()
    before = {name: mcap_messages(bags / name) for name in kept}
    rerun = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stdout[-3000:] + rerun.stderr[-3000:]
    assert f'{len(kept)} of 6 bags recorded already, kept' in rerun.stdout, rerun.stdout
    assert sorted(p.name for p in bags.iterdir()) == [f'expert_{CHARACTER}_{k}'
                                                      for k in range(1, 7)]
    assert all(mcap_messages(bags / name) == messages for name, messages in before.items())
    print(rerun.stdout.strip().splitlines()[-1])


FAILING = textwrap.dedent('''
    import sys
    from pathlib import Path
    from mo2mo_ros.client.console import Trial
    from mo2mo_ros.control.headless import TrialSpec, record_trials
    specs = [TrialSpec.of(Trial('expert', k, sys.argv[2])) for k in range(1, 4)]
    try:
        record_trials(specs, Path(sys.argv[1]), jobs=2)
    except RuntimeError as error:
        print(f'refused: {error}')
        sys.exit(1)
''')


def test_a_failing_trial_or_a_dead_worker_stops_the_batch_saying_why(tmp_path):
    bags = tmp_path / 'bags'
    # a trial the workers cannot plan (no such character): named, the batch stopped
    run = subprocess.run([sys.executable, '-c', FAILING, str(bags), 'no-such-character'],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 1, run.stdout[-2000:] + run.stderr[-2000:]
    assert 'refused: headless recording failed: expert_no-such-character_' in run.stdout, \
        run.stdout[-2000:]
    assert not staging_dir(bags).exists() and not list(bags.glob('*'))
    # workers that cannot start (spawned from a script read on stdin, which they cannot run
    # again): said within seconds, not waited for forever
    run = subprocess.run([sys.executable, '-', str(bags), CHARACTER], input=FAILING,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 1, run.stdout[-2000:] + run.stderr[-2000:]
    assert 'refused: a headless recording worker ended (exit code 1)' in run.stdout, \
        run.stdout[-2000:]
    # a script file without `if __name__ == '__main__':` (each spawned worker runs it again,
    # and multiprocessing refuses their own workers): said, not hung on the tasks queued
    script = tmp_path / 'unguarded.py'
    script.write_text(FAILING)
    run = subprocess.run([sys.executable, str(script), str(bags), CHARACTER],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 1, run.stdout[-2000:] + run.stderr[-2000:]
    assert 'refused: a headless recording worker ended (exit code 1)' in run.stdout, \
        run.stdout[-2000:]
    assert not list(bags.glob('*'))


# --- (d) against the graph: one short trial both ways ------------------------------------------
GRAPH_RECORDING = textwrap.dedent('''
    import sys
    from pathlib import Path
    from mo2mo_ros.client.console import Trial, console, record_trials
    from mo2mo_ros.client.graph import Graph
    out = Path(sys.argv[1])
    config, separate = Path(sys.argv[3]), sys.argv[4] == 'separate'
    with console(None, 'test_headless', ros_signal_handlers=False) as client:
        with Graph(out, config_dir=config, separate=separate) as graph:
            client.wait_ready(graph)
            record_trials(client, [Trial('expert', 1, sys.argv[2])], out / 'bags', redo=False)
''')

#: measured against the graph with the shipped sensor noise (docs/robot_loop.md, "Headless
#: recording"): the written span's length within 5 ms, positions within 20 um and forces within
#: 0.5 N after aligning at the first touchdown (measured on an idle host: 0 ms; 4-7 um; 0.16-0.18
#: N at the touchdown's impact). Not equal, and it cannot be by seeding alone: the graph's noise
#: is one stream per sim (sensor_seed 1, 2) drawn every period since the graph started, a
#: wall-time-dependent count (5.6-6.5 s before this trial's plan), and the robots' state at the
#: plan's start carries that noise's history (the law answers it): two headless runs with the
#: same noise from the plan's first period on and 0.5 s / 5 s of noisy rest before it differ by
#: 5 um and 0.09 N. Without the noise the bags are equal message by message
#: (test_a_trial_headless_equals_the_graph_message_by_message_without_sensor_noise).
SPAN_TOLERANCE_S = 0.005
POSITION_TOLERANCE_M = 20e-6
FORCE_TOLERANCE_N = 0.5


def record_through_the_graph(out: Path, config_dir: Path, graph: str) -> Path:
    """TRIAL recorded through a fresh node graph (`graph`: composed or separate) built from
    config_dir's parameters files; its bag."""
    run = subprocess.run([sys.executable, '-c', GRAPH_RECORDING, str(out), CHARACTER,
                          str(config_dir), graph], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    return out / 'bags' / TRIAL.bag_name


def written_span(bag):
    """The written span of a bag, from the first touchdown to the last lift (the follower's z
    below the paper): its length [s], the follower's positions and forces over it, and the
    leader's motion positions over the same stamps (each topic's own t starts at its own first
    message: the graph's recorder matches its subscriptions at different times)."""
    follower = read_motion(bag, '/follower/state')
    leader = read_motion(bag, LEADER_MOTION)
    on = np.nonzero(follower.position[:, 2] < 0.0)[0]
    first, last = on[0], on[-1]
    stamps = follower.labels['start_stamp_ns'] + np.round(follower.t * 1e9).astype(np.int64)
    at = leader.labels['start_stamp_ns'] + np.round(leader.t * 1e9).astype(np.int64)
    within = (at >= stamps[first]) & (at <= stamps[last])
    return (follower.t[last] - follower.t[first], follower.position[first:last + 1],
            follower.force[first:last + 1], leader.position[within])


def test_a_trial_headless_matches_the_graph_on_the_written_span(tmp_path, setup):
    out = tmp_path / 'graph'
    graph_bag = record_through_the_graph(out, Path(setup.config_dir), 'composed')
    record_trial(TrialSpec.of(TRIAL), tmp_path / 'headless', setup)
    headless_bag = tmp_path / 'headless' / TRIAL.bag_name
    # the same topics and types, the same labels
    assert read_labels(graph_bag) == read_labels(headless_bag)
    graph_topics = {t['topic_metadata']['name']: t['topic_metadata']['type']
                    for t in read_metadata(graph_bag)['topics_with_message_count']}
    for topic, type_name, _, _ in TOPICS:
        assert graph_topics[topic] == type_name, topic
    # the same bytes for the same values: each topic's first graph message, decoded and
    # encoded again here, is the graph's byte for byte
    firsts = {}
    for topic, _, _, data in mcap_messages(graph_bag):
        firsts.setdefault(topic, data)
    import struct
    for topic, type_name, frame, columns in TOPICS:
        if topic not in firsts:
            continue
        data = firsts[topic]
        if type_name == headless.CLOCK_TYPE:
            sec, nsec = struct.unpack_from('<iI', data, 4)
            assert headless.encode_clock(sec * 10**9 + nsec) == data
            continue
        empty = headless.StampedDoubles(frame, 0)
        count = (len(data) - len(empty.pack(0, ()))) // 8
        sec, nsec = struct.unpack_from('<iI', data, 4)
        values = struct.unpack_from(f'<{count}d', data, len(data) - 8 * count)
        ours = headless.StampedDoubles(frame, count).pack(sec * 10**9 + nsec, values)
        # CDR's alignment padding holds whatever rclpy's buffer held: every other byte equal
        head, pad = len(empty.pack(0, ())) - len(empty.pad), len(empty.pad)
        assert len(ours) == len(data) and ours[:head] == data[:head] and \
            ours[head + pad:] == data[head + pad:], topic
    graph_span, graph_follower, graph_force, graph_leader = written_span(graph_bag)
    span, follower, force, leader = written_span(headless_bag)
    n = min(len(follower), len(graph_follower))
    follower_apart = np.abs(follower[:n] - graph_follower[:n]).max(axis=0)
    force_apart = np.abs(force[:n] - graph_force[:n]).max(axis=0)
    m = min(len(leader), len(graph_leader))
    leader_apart = np.abs(leader[:m] - graph_leader[:m]).max(axis=0)
    print(f'written span: graph {graph_span:.4f} s, headless {span:.4f} s; after aligning at the '
          f'first touchdown: follower positions apart {follower_apart * 1e6} um, leader motion '
          f'{leader_apart * 1e6} um, follower forces {force_apart} N')
    assert abs(span - graph_span) <= SPAN_TOLERANCE_S
    assert follower_apart.max() <= POSITION_TOLERANCE_M
    assert leader_apart.max() <= POSITION_TOLERANCE_M
    assert force_apart.max() <= FORCE_TOLERANCE_N


# --- (e) without sensor noise: the graph's bag and the headless one, message by message -------
def ideal_sensors_config(folder: Path) -> Path:
    """The package's parameters files with both sims' ideal_sensors true (ground truth, no
    noise), in `folder`."""
    shutil.copytree(paths.config_dir(), folder)
    for name in ('sim_leader.yaml', 'sim_follower.yaml'):
        path = folder / name
        text = path.read_text()
        assert 'ideal_sensors: false' in text, f'{path}: no ideal_sensors: false to turn on'
        path.write_text(text.replace('ideal_sensors: false', 'ideal_sensors: true'))
    return folder


def message_values(message) -> tuple:
    """A recorded message's payload: its frame_id and every float field, flattened."""
    if hasattr(message, 'clock'):          # rosgraph_msgs/Clock: its stamp only
        return '', np.zeros(0)
    if hasattr(message, 'wrench'):
        w = message.wrench
        values = [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
    elif hasattr(message, 'position'):
        values = np.r_[message.position, message.velocity, message.external_force]
    else:
        values = message.force
    return message.header.frame_id, np.asarray(values, float)


def message_stamp(message) -> int:
    return stamp_ns(message.header) if hasattr(message, 'header') else \
        message.clock.sec * 1_000_000_000 + message.clock.nanosec


def periods_by_stamp(store, bag) -> tuple[dict, int]:
    """{topic: {header stamp [ns]: (frame_id, values)}} of the headless layout's topics (rosbags'
    reader), and how many messages repeated a stamp of their topic with the same payload (the
    separate graph's lockstep re-announces a state unanswered for republish_period, and its
    answer comes again: wall-time events); a repeated stamp with another payload is refused."""
    got, _ = rosbags_messages(store, bag)
    out, repeated = {}, 0
    for topic, _, _, _ in TOPICS:
        by_stamp = {}
        for _, message in got.get(topic, []):
            stamp, (frame, values) = message_stamp(message), message_values(message)
            if stamp in by_stamp:
                assert by_stamp[stamp][0] == frame and np.array_equal(by_stamp[stamp][1], values), (
                    f'{bag}: {topic} has stamp {stamp} twice, with other values')
                repeated += 1
            by_stamp[stamp] = frame, values
        out[topic] = by_stamp
    return out, repeated


def plan_start_stamp(periods: dict) -> int:
    """The first period whose hand force is not zero: where the plan's force begins."""
    hand = periods['/leader/hand_wrench']
    return min(s for s, (_, values) in hand.items() if np.any(values != 0.0))


@pytest.mark.parametrize('graph', ['composed', pytest.param('separate', marks=pytest.mark.xfail(
    strict=False, reason='a defect, open in issue 31: under load the separate graph\'s recording '
    'of a trial stops before the plan ends (CI on a clean clone, 2026-12-22: the last 11 periods '
    'of /leader/state missing; beside two busy processes 436, 0.44 s); idle it passes'))])
def test_a_trial_headless_equals_the_graph_message_by_message_without_sensor_noise(
        tmp_path, typestore, graph):  # noqa: F811
    """The same trial, both sims' sensors ideal: every message the graph recorded in the
    headless bag's span has its headless counterpart with the same stamp (after one shift: the
    graph's trial starts after its loop ran for a wall-time-dependent while) and the same
    payload to 1e-9 (measured: 0.0), every period of the plan in both. What may differ is only
    what the graph leaves to wall time: how long it ran before, when each topic's recording
    begins and how long the tail lasts (message counts; see SPAN_TOLERANCE_S's comment for the
    noise, the one difference in payload)."""
    config = ideal_sensors_config(tmp_path / 'config')
    setup = LoopSetup.from_config_dir(config)
    assert all(setup.sims[role].get('ideal_sensors') for role in setup.sims)
    graph_bag = record_through_the_graph(tmp_path / 'graph', config, graph)
    trial = run_trial(TrialSpec.of(TRIAL), setup)
    record_trial(TrialSpec.of(TRIAL), tmp_path / 'headless', setup)
    ours, none = periods_by_stamp(typestore, tmp_path / 'headless' / TRIAL.bag_name)
    theirs, repeated = periods_by_stamp(typestore, graph_bag)
    assert none == 0
    period_ns = round(setup.period * 1e9)
    shift = plan_start_stamp(theirs) - plan_start_stamp(ours)
    assert shift % period_ns == 0, f'the graph\'s plan starts {shift} ns off the period grid'
    plan = set(trial.stamps[trial.plan_start:trial.plan_end + 1].tolist())
    compared = 0
    for topic, _, _, _ in TOPICS:
        graph_messages = {stamp - shift: value for stamp, value in theirs[topic].items()}
        if topic.endswith('virtual_leader'):       # bilateral: none either way
            assert not graph_messages and not ours[topic], topic
            continue
        common = sorted(set(graph_messages) & set(ours[topic]))
        assert plan <= set(common), (
            f'{topic}: {len(plan - set(common))} periods of the plan missing from the graph\'s '
            'bag or the headless one')
        stamps = np.array([s for s in sorted(graph_messages) if common[0] <= s <= common[-1]])
        assert np.all(np.diff(stamps) == period_ns), f'{topic}: the graph skipped a period'
        for stamp in common:
            (frame, value), (their_frame, their_value) = ours[topic][stamp], \
                graph_messages[stamp]
            assert frame == their_frame, (topic, stamp)
            assert value.shape == their_value.shape and \
                np.all(np.abs(value - their_value) <= TOLERANCE), (
                    f'{topic} at {stamp * 1e-9:.3f} s (headless clock): headless {value}, '
                    f'graph {their_value}')
        compared += len(common)
    assert compared >= 8 * len(plan), compared   # 8 topics, each over the whole plan at least
    print(f'{graph} graph against headless without sensor noise: {compared} messages equal to '
          f'{TOLERANCE:g} (the graph\'s stamps {shift * 1e-9:.3f} s later; {repeated} of its '
          'messages a re-announcement, the same again)')
    # and the comparison can fail: the shipped noise, on the same span, is beyond it
    noisy = run_trial(TrialSpec.of(TRIAL))
    apart = np.abs(noisy.column('follower_external_force')[trial.plan_start:trial.plan_end]
                   - trial.column('follower_external_force')[trial.plan_start:trial.plan_end])
    assert apart.max() > 100 * TOLERANCE
