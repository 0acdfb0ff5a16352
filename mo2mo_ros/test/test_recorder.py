"""recorder node: a live graph recorded over real DDS, read back with independent readers.

Every published message is compared, decoded, with what rosbags and mcap-ros2-support read from
the bag (never bytes: rclpy leaves CDR padding uninitialised), counts included.
"""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, KeyValue
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock

from mo2mo_msgs.msg import RobotState
from mo2mo_msgs.srv import StartRecording, StopRecording
from mo2mo_ros.bags import read_labels, read_metadata, read_motion
from mo2mo_ros.nodes.recorder import RecorderNode
from mo2mo_ros.testing import wait_until
from mo2mo_ros.tools import bag_recover

REPO = Path(__file__).resolve().parents[2]   # the repository: mo2mo_ros/test/ -> ..
N = 200


@pytest.fixture(scope='module')
def typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg((REPO / 'mo2mo_msgs/msg/RobotState.msg').read_text(),
                                      'mo2mo_msgs/msg/RobotState'))
    return store


def recorder(ros, tmp_path, **params):
    values = {'output_dir': str(tmp_path), 'graph_scan_period': 0.1, 'flush_period': 0.2,
              'topics': ['/leader/state', '/leader/hand_wrench', '/clock', '/no/such/topic']}
    values.update(params)
    return ros.add(RecorderNode, parameter_overrides=[Parameter(k, value=v)
                                                      for k, v in values.items()])


def state(i):
    msg = RobotState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 100 + i // 1000, (i % 1000) * 1_000_000
    msg.header.frame_id = 'leader'
    msg.position = [0.001 * i, -0.002 * i, 0.5]
    msg.velocity = [1.0, 2.0, float(i)]
    msg.external_force = [np.sin(i), np.cos(i), -1.0 * i]
    return msg


def wrench(i):
    msg = WrenchStamped()
    msg.header.stamp.sec = i
    msg.header.frame_id = 'hand'
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.torque.z = 0.1 * i, -3.0, 1e-3 * i
    return msg


def clock(i):
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = i // 1000, (i % 1000) * 1_000_000
    return msg


def start(ros, probe, bag_name, **fields):
    request = StartRecording.Request(bag_name=bag_name, trial=fields.pop('trial', -1), **fields)
    return ros.call(probe.create_client(StartRecording, '/recorder/start'), request)


def stop(ros, probe):
    return ros.call(probe.create_client(StopRecording, '/recorder/stop'), StopRecording.Request())


def test_records_live_graph_and_readers_agree(ros, tmp_path, typestore):
    node = recorder(ros, tmp_path)
    probe = ros.node('probe')
    publishers = {
        '/leader/state': probe.create_publisher(RobotState, '/leader/state', 1000),
        '/leader/hand_wrench': probe.create_publisher(
            WrenchStamped, '/leader/hand_wrench',
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)),
        '/clock': probe.create_publisher(Clock, '/clock', 1000),
        '/not/selected': probe.create_publisher(Clock, '/not/selected', 10),
    }
    wait_until(lambda: all(t in dict(node.get_topic_names_and_types()) for t in publishers),
               what='publishers in the recorder graph')
    response = start(ros, probe, 'demo', skill='expert', task='ei', trial=2,
                     labels=[KeyValue(key='operator', value='A')])
    assert response.success, response.message
    assert response.bag_path == str(tmp_path / 'demo')
    for topic in ('/leader/state', '/leader/hand_wrench', '/clock'):
        ros.wait_for_subscribers(probe, topic)
    for i in range(N):
        publishers['/leader/state'].publish(state(i))
        publishers['/leader/hand_wrench'].publish(wrench(i))
        publishers['/clock'].publish(clock(i))
        publishers['/not/selected'].publish(clock(i))
        if i % 50 == 49:
            time.sleep(0.01)  # best effort has no flow control: leave the reader time to take
    wait_until(lambda: sum(node._recording.received.values()) >= 3 * N, timeout=10.0,
               what='the recorder to receive every message')
    response = stop(ros, probe)
    assert response.success, response.message
    assert response.messages_received == response.messages_written == 3 * N, response.message
    assert '/no/such/topic' in response.message  # named as never published

    bag = tmp_path / 'demo'
    assert read_labels(bag) == {'skill': 'expert', 'task': 'ei', 'trial': 2, 'operator': 'A'}
    info = read_metadata(bag)
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == {'/leader/state', '/leader/hand_wrench', '/clock'}
    assert all(t['message_count'] == N for t in topics.values())
    wrench_qos = topics['/leader/hand_wrench']['topic_metadata']['offered_qos_profiles']
    assert [q['reliability'] for q in wrench_qos] == ['best_effort']

    with Reader(bag) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {t: N for t in topics}
        got = {}
        for connection, timestamp, raw in reader.messages():
            got.setdefault(connection.topic, []).append(
                typestore.deserialize_cdr(raw, connection.msgtype))
    assert {t: len(v) for t, v in got.items()} == {t: N for t in topics}
    for i, msg in enumerate(got['/leader/state']):
        expected = state(i)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (
            expected.header.stamp.sec, expected.header.stamp.nanosec, 'leader')
        np.testing.assert_array_equal(msg.position, expected.position)
        np.testing.assert_array_equal(msg.velocity, expected.velocity)
        np.testing.assert_array_equal(msg.external_force, expected.external_force)
    for i, msg in enumerate(got['/leader/hand_wrench']):
        assert (msg.header.stamp.sec, msg.wrench.force.x, msg.wrench.torque.z) == (
            i, 0.1 * i, 1e-3 * i)
    assert [(m.clock.sec, m.clock.nanosec) for m in got['/clock']] == [
        (clock(i).clock.sec, clock(i).clock.nanosec) for i in range(N)]

    decoded = {}
    with open(bag / 'demo_0.mcap', 'rb') as stream:
        for _, channel, message, msg in make_reader(
                stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append((message, msg))
    assert {t: len(v) for t, v in decoded.items()} == {t: N for t in topics}
    for i, (message, msg) in enumerate(decoded['/leader/state']):
        assert list(msg.external_force) == list(state(i).external_force)
        assert 0 < message.publish_time <= message.log_time  # source stamp, then reception
    assert [m.wrench.force.y for _, m in decoded['/leader/hand_wrench']] == [-3.0] * N

    motion = read_motion(bag, '/leader/state')
    assert len(motion) == N and motion.labels['skill'] == 'expert'
    np.testing.assert_allclose(motion.t, np.arange(N) * 1e-3, atol=1e-9)


def test_refusals_keep_the_node_serving(ros, tmp_path):
    recorder(ros, tmp_path, topics=['/leader/state'])
    probe = ros.node('probe')
    (tmp_path / 'taken').mkdir()
    response = start(ros, probe, 'taken')
    assert not response.success and 'already exists' in response.message
    assert not any((tmp_path / 'taken').iterdir())  # untouched
    assert not start(ros, probe, '../escape').success
    response = start(ros, probe, 'ok\n')  # `$` matches before a final newline: fullmatch
    assert not response.success and 'invalid bag_name' in response.message
    assert sorted(p.name for p in tmp_path.iterdir()) == ['taken']
    assert not stop(ros, probe).success  # not recording
    assert start(ros, probe, 'fresh', skill='non-expert').success
    second = start(ros, probe, 'another')
    assert not second.success and 'already recording' in second.message
    response = stop(ros, probe)
    assert response.success and response.messages_written == 0
    assert read_labels(tmp_path / 'fresh') == {'skill': 'non-expert'}
    with Reader(tmp_path / 'fresh') as reader:
        assert list(reader.messages()) == []


def test_labels_that_are_request_fields_and_a_bag_inside_a_bag_are_refused(ros, tmp_path):
    """Issue 19 item 7: a custom label `skill` silently replaced the request's skill, and an
    output_dir inside an existing bag wrote the new bag into that bag's folder. Both are refused,
    as are repeated label keys, 'baseline/sub' and a newline as bag names; the node keeps
    serving."""
    node = recorder(ros, tmp_path, topics=['/leader/state'])
    probe = ros.node('probe')
    for labels, complaint in (([KeyValue(key='skill', value='expert')], "['skill'] are fields"),
                              ([KeyValue(key='trial', value='3'), KeyValue(key='task', value='x')],
                               "['task', 'trial'] are fields"),
                              ([KeyValue(key='operator', value='A'),
                                KeyValue(key='operator', value='B')], 'more than once')):
        response = start(ros, probe, 'labelled', skill='non-expert', labels=labels)
        assert not response.success and complaint in response.message, response.message
    assert not (tmp_path / 'labelled').exists()

    assert start(ros, probe, 'baseline', skill='expert').success
    assert stop(ros, probe).success
    for name in ('baseline/sub', 'sub\n', 'sub\nname'):
        response = start(ros, probe, name)
        assert not response.success and 'invalid bag_name' in response.message, name
    assert node.set_parameters([Parameter('output_dir', value=str(tmp_path / 'baseline'))])[
        0].successful
    response = start(ros, probe, 'sub')
    assert not response.success and 'inside the bag' in response.message, response.message
    assert str(tmp_path / 'baseline') in response.message
    assert sorted(p.name for p in (tmp_path / 'baseline').iterdir()) == [
        'baseline_0.mcap', 'metadata.yaml']           # the baseline bag untouched
    assert node.set_parameters([Parameter('output_dir', value=str(tmp_path / 'next'))])[
        0].successful
    response = start(ros, probe, 'labelled', skill='non-expert',
                     labels=[KeyValue(key='operator', value='A')])
    assert response.success, response.message
    assert stop(ros, probe).success
    assert read_labels(tmp_path / 'next' / 'labelled') == {'skill': 'non-expert', 'operator': 'A'}


def _recorder_process(tmp_path, bag_name, *extra):
    env = dict(os.environ)
    return subprocess.Popen(
        [sys.executable, '-m', 'mo2mo_ros.nodes.recorder', '--ros-args',
         '-p', f'output_dir:={tmp_path}', '-p', 'start_on_launch:=true',
         '-p', f'bag_name:={bag_name}', '-p', 'topics:=[/leader/state]',
         '-p', 'flush_period:=0.2', '-p', 'graph_scan_period:=0.1',
         '-p', 'custom_data:=[skill=expert, trial=5]', *extra],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _kill_if_running(process) -> None:
    """A recorder process a failed test left behind, stopped (SIGSTOP) or not."""
    if process.poll() is None:
        process.send_signal(signal.SIGCONT)
        process.kill()


def _publish_until_recorded(ros, bag_folder: Path, seconds: float):
    probe = ros.node('probe')
    publisher = probe.create_publisher(RobotState, '/leader/state', 1000)
    ros.wait_for_subscribers(probe, '/leader/state', timeout=20.0)
    wait_until(lambda: (bag_folder / 'metadata.yaml').exists(), what='the bag to be created')
    i, t0 = 0, time.monotonic()
    while time.monotonic() - t0 < seconds:
        publisher.publish(state(i))
        i += 1
        time.sleep(0.001)
    return i


@pytest.mark.parametrize('how', ['SIGKILL', 'SIGINT'])
def test_killed_recorder(ros, tmp_path, how):
    """SIGKILL: the bag is recovered, missing at most the last ~1 s; SIGINT: closed cleanly."""
    process = _recorder_process(tmp_path, 'killed')
    try:
        published = _publish_until_recorded(ros, tmp_path / 'killed', 1.5)
        time.sleep(0.3)  # what was published reaches the recorder's queue and its last flush
        process.send_signal(signal.SIGKILL if how == 'SIGKILL' else signal.SIGINT)
        output, _ = process.communicate(timeout=10)
    finally:
        _kill_if_running(process)
    bag = tmp_path / 'killed'
    if how == 'SIGINT':
        assert process.returncode == 0, output
        motion = read_motion(bag, '/leader/state')  # complete: no recovery needed
        assert len(motion) == published
    else:
        with pytest.raises(ValueError, match='bag_recover'):
            read_motion(bag, '/leader/state')
        assert bag_recover.main([str(bag), '--ros-args', '-r', '__node:=x']) == 0
        motion = read_motion(bag, '/leader/state')
        assert published - 1000 <= len(motion) <= published  # at most ~1 s at 1 kHz lost
    assert motion.labels['skill'] == 'expert' and motion.labels['trial'] == 5
    np.testing.assert_array_equal(motion.position,
                                  [state(i).position for i in range(len(motion))])


def test_a_recorder_the_scheduler_stops_for_half_a_second_loses_nothing(ros, tmp_path):
    """The samples' writers (nodes/common.SAMPLE_QOS, as the sims and the controller publish)
    keep 2 s for a reader that falls behind: the recorder process stopped (SIGSTOP) for 0.5 s
    mid-recording, as a busy machine's scheduler once left it for 100-160 ms (a bag lost 276
    samples with the loop's depth of 100), gets every sample once it runs again."""
    from mo2mo_ros.nodes.common import CONTROL_QOS, SAMPLE_QOS
    process = _recorder_process(tmp_path, 'stopped')
    try:
        probe = ros.node('probe')
        publisher = probe.create_publisher(RobotState, '/leader/state', SAMPLE_QOS)
        received = {}

        def on_diagnostics(msg):
            for status in msg.status:
                values = {v.key: v.value for v in status.values}
                if status.name.startswith('recorder') and 'messages received' in values:
                    received['count'] = int(values['messages received'])
        probe.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
        ros.wait_for_subscribers(probe, '/leader/state', timeout=20.0)
        wait_until(lambda: (tmp_path / 'stopped' / 'metadata.yaml').exists(),
                   what='the bag to be created')
        i, stops = 0, []

        def publish_for(seconds, until=None):
            nonlocal i
            i0, t0 = i, time.monotonic()
            while not (until.is_set() if until else time.monotonic() - t0 >= seconds):
                publisher.publish(state(i))
                i += 1
                time.sleep(0.0005)
            return i - i0

        publish_for(0.5)
        # While it is stopped the publisher must send more than the loop's subscription depth
        # and less than the writer's. In CI once only 2 were sent in a 0.5 s stop: publish waited
        # for the stopped reader (likely frozen holding Fast DDS's shared-memory port lock). A
        # timer resumes the recorder whatever publish does, and such a stop is tried again.
        for _ in range(3):
            wait_until(lambda: received.get('count') == i, 120, what=f'the recorder to have {i}')
            resumed = threading.Event()
            process.send_signal(signal.SIGSTOP)
            timer = threading.Timer(0.5, lambda: (process.send_signal(signal.SIGCONT),
                                                  resumed.set()))
            timer.start()
            stops.append(publish_for(None, until=resumed))
            timer.join()
            if stops[-1] > CONTROL_QOS.depth:
                break
        publish_for(0.5)
        assert CONTROL_QOS.depth < stops[-1] < SAMPLE_QOS.depth, stops
        # the writer resends what the stopped reader missed when its heartbeat says what it
        # holds (Fast DDS: every 3 s; 1 s after SIGCONT 871 of 2,083 were still missing): until
        # the recorder's /diagnostics count them all (120 s: a hang guard on a busy machine)
        wait_until(lambda: received.get('count') == i, 120, what=f'the recorder to receive {i}')
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=60)
    finally:
        _kill_if_running(process)
    assert process.returncode == 0, output
    motion = read_motion(tmp_path / 'stopped', '/leader/state')
    assert len(motion) == i, (len(motion), i, output[-2000:])
    np.testing.assert_array_equal(motion.position, [state(k).position for k in range(i)])


def test_a_stop_with_until_keeps_the_tail_a_stalled_recorder_had_not_received(ros, tmp_path):
    """~/stop with `until` (as every client sends it: console.stop_request) stops only once what
    was published before the request has arrived. The recorder process is stopped (SIGSTOP) for
    the last 0.4 s of a trial, as a busy machine's scheduler may leave it just as the trial ends;
    the publisher goes on after it (as the loop holds the robots between trials), and the stop is
    sent the moment the recorder runs again. A stop at once cut such a tail (a counterpart bag of
    the transfer test ended 0.7 s early, mid-stroke)."""
    from mo2mo_ros.client.console import stop_request
    from mo2mo_ros.nodes.common import SAMPLE_QOS
    process = _recorder_process(tmp_path, 'tail')
    try:
        probe = ros.node('probe')
        publisher = probe.create_publisher(RobotState, '/leader/state', SAMPLE_QOS)
        ros.wait_for_subscribers(probe, '/leader/state', timeout=20.0)
        wait_until(lambda: (tmp_path / 'tail' / 'metadata.yaml').exists(),
                   what='the bag to be created')
        count, stop_holding = [0], threading.Event()

        def publish_for(seconds):
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds and not stop_holding.is_set():
                publisher.publish(state(count[0]))
                count[0] += 1
                time.sleep(0.0005)
        publish_for(0.3)
        process.send_signal(signal.SIGSTOP)
        publish_for(0.4)
        request = stop_request()       # the trial ends: everything before this must be kept
        trial = count[0]
        holding = threading.Thread(target=publish_for, args=(120.0,), daemon=True)
        holding.start()
        process.send_signal(signal.SIGCONT)
        answer = ros.call(probe.create_client(StopRecording, '/recorder/stop'), request, 120.0)
        stop_holding.set()
        holding.join()
        assert answer.success, answer.message
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=60)
    finally:
        _kill_if_running(process)
    motion = read_motion(tmp_path / 'tail', '/leader/state')
    assert len(motion) >= trial, (len(motion), trial, answer.message, output[-2000:])
    np.testing.assert_array_equal(motion.position[:trial],
                                  [state(k).position for k in range(trial)])


HOSTILE_LABELS = {'a: b': 'x', 'new\nline': 'v', '- x': '{x}', '{x}': '[y]', '#k': '#v',
                  'true': 'true', 'emoji': '😀 ✍️ 𝄞', 'null': '~', '': ''}


@pytest.mark.skipif(not os.path.exists('/dev/full'), reason='needs /dev/full')
def test_a_full_disk_is_reported_and_the_next_recording_works(ros, tmp_path, typestore):
    """The disk fills mid-recording (metadata.yaml cannot be written when a topic appears): the
    status log and ~/stop turn to warnings and report it; the next, clean recording logs at info
    from the same places (rclpy refuses one call site at two severities), and what reached the
    full bag is kept."""
    node = recorder(ros, tmp_path, topics=['/leader/state', '/leader/hand_wrench'],
                    status_period=0.05)
    probe = ros.node('probe')
    states = probe.create_publisher(RobotState, '/leader/state', 1000)
    wait_until(lambda: '/leader/state' in dict(node.get_topic_names_and_types()),
               what='the publisher in the recorder graph')
    assert start(ros, probe, 'full').success
    ros.wait_for_subscribers(probe, '/leader/state')
    for i in range(N):
        states.publish(state(i))
    wait_until(lambda: sum(node._recording.written.values()) >= N, what='N messages written')
    (tmp_path / 'full' / 'metadata.yaml.tmp').symlink_to('/dev/full')  # ENOSPC from the kernel
    probe.create_publisher(WrenchStamped, '/leader/hand_wrench', 10)  # a topic: metadata.yaml
    wait_until(lambda: node._recording.error, what='the writer to fail')
    for i in range(N, N + 10):
        states.publish(state(i))  # dropped, and counted
    wait_until(lambda: node._recording.dropped.get('/leader/state', 0) >= 10,
               what='the drops to be counted')
    time.sleep(0.2)  # the status log warns
    response = stop(ros, probe)
    assert not response.success
    assert 'No space left on device' in response.message and 'bag_recover' in response.message
    assert response.messages_written == N
    assert not (tmp_path / 'full' / 'metadata.yaml.tmp').exists()  # no temporary file left

    labels = [KeyValue(key=k, value=v) for k, v in HOSTILE_LABELS.items()]
    response = start(ros, probe, 'next', skill='expert', labels=labels)
    assert response.success, response.message
    ros.wait_for_subscribers(probe, '/leader/state')
    for i in range(N):
        states.publish(state(i))
    wait_until(lambda: sum(node._recording.written.values()) >= N, what='N messages written')
    time.sleep(0.2)  # the status log informs, where it warned
    response = stop(ros, probe)
    assert response.success, response.message
    assert response.messages_received == response.messages_written == N
    assert not stop(ros, probe).success  # still serving: not recording

    expected = dict(HOSTILE_LABELS, skill='expert')
    assert read_labels(tmp_path / 'next') == expected
    with Reader(tmp_path / 'next') as reader:
        assert reader.storage.metadata.custom == expected
        assert len(list(reader.messages())) == N
    assert bag_recover.main([str(tmp_path / 'full')]) == 0  # nothing lost
    motion = read_motion(tmp_path / 'full', '/leader/state')
    np.testing.assert_array_equal(motion.position, [state(i).position for i in range(N)])
