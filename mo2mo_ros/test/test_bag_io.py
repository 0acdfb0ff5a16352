"""bag_io: rosbag2 MCAP bags checked with independent readers (rosbags, mcap-ros2-support).

ROS-free: messages are serialized with rosbags' typestore, never with our own encoder, and every
read-back compares decoded values and message counts (rosbags yields 0 messages, silently, when
metadata.yaml and the MCAP channels disagree on QoS).
"""
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from mo2mo_ros import bags as bag_io  # the module of the names below
from mo2mo_ros.bags import (BagError, BagWriter, bag_cut_short, bag_is_complete,
                            cut_short_labels, qos_profile, read_labels, read_motion,
                            recover_bag, write_motion)
from mo2mo_ros.bags.recovery import RECOVERED_WHY
from mo2mo_ros.core.motion import Motion

MSG_DEFS = Path(__file__).resolve().parents[2] / 'mo2mo_msgs' / 'msg'   # the sibling package


@pytest.fixture(scope='module')
def typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in ('RobotState', 'RobotCommand'):
        types.update(get_types_from_msg((MSG_DEFS / f'{name}.msg').read_text(),
                                        f'mo2mo_msgs/msg/{name}'))
    store.register(types)
    return store


def make_motion(n=500, rate=1000.0, **labels):
    t = np.arange(n) / rate
    position = np.c_[0.01 * np.sin(2 * t), 0.02 * np.cos(3 * t), 0.001 * t]
    force = np.c_[np.sin(t), -2.0 * t, 0.5 + 0 * t]
    return Motion(t, position, force, labels)


def robot_state(store, stamp_ns, position, velocity, force, frame_id='world'):
    Time = store.types['builtin_interfaces/msg/Time']
    Header = store.types['std_msgs/msg/Header']
    State = store.types['mo2mo_msgs/msg/RobotState']
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return State(Header(Time(sec, nanosec), frame_id), np.asarray(position, float),
                 np.asarray(velocity, float), np.asarray(force, float))


def write_mixed_bag(store, path, n=200, **writer_kwargs):
    """/leader/state (RobotState), /leader/hand_wrench (WrenchStamped), /clock at 1 kHz."""
    Time = store.types['builtin_interfaces/msg/Time']
    Header = store.types['std_msgs/msg/Header']
    Vector3 = store.types['geometry_msgs/msg/Vector3']
    Wrench = store.types['geometry_msgs/msg/Wrench']
    WrenchStamped = store.types['geometry_msgs/msg/WrenchStamped']
    Clock = store.types['rosgraph_msgs/msg/Clock']
    sent = {'/leader/state': [], '/leader/hand_wrench': [], '/clock': []}
    qos = [qos_profile(history='unknown', depth=0, reliability='best_effort')]
    with BagWriter(path, custom_data={'skill': 'non-expert', 'task': 'ei', 'trial': 7},
                   **writer_kwargs) as bag:
        bag.add_topic('/leader/state', 'mo2mo_msgs/msg/RobotState', qos)
        bag.add_topic('/leader/hand_wrench', 'geometry_msgs/msg/WrenchStamped', qos)
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [qos_profile()])
        for i in range(n):
            stamp = 1_700_000_000_000_000_000 + i * 1_000_000
            sec, nanosec = divmod(stamp, 1_000_000_000)
            messages = {
                '/leader/state': (robot_state(store, stamp, [i, 2 * i, 3 * i], [0.1, 0.2, i],
                                              [-i, 0.5, 1e-3 * i]), 'mo2mo_msgs/msg/RobotState'),
                '/leader/hand_wrench': (WrenchStamped(Header(Time(sec, nanosec), 'hand'),
                                                      Wrench(Vector3(i, 1.0, 2.0),
                                                             Vector3(0.0, 0.0, -i))),
                                        'geometry_msgs/msg/WrenchStamped'),
                '/clock': (Clock(Time(sec, nanosec)), 'rosgraph_msgs/msg/Clock'),
            }
            for topic, (msg, msgtype) in messages.items():
                bag.write(topic, bytes(store.serialize_cdr(msg, msgtype)), stamp + 1000, stamp, i)
                sent[topic].append(msg)
    return sent


def read_with_rosbags(store, path):
    got = {}
    with Reader(path) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for connection, timestamp, raw in reader.messages():
            got.setdefault(connection.topic, []).append(
                (timestamp, store.deserialize_cdr(raw, connection.msgtype)))
    return counts, got


def read_with_mcap_ros2(path):
    got = {}
    for mcap_file in sorted(Path(path).glob('*.mcap')):
        with open(mcap_file, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages():
                got.setdefault(channel.topic, []).append((message, decoded))
    return got


def assert_same_state(a, b):
    assert (a.header.stamp.sec, a.header.stamp.nanosec) == (b.header.stamp.sec,
                                                            b.header.stamp.nanosec)
    assert a.header.frame_id == b.header.frame_id
    for name in ('position', 'velocity', 'external_force'):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)))


def test_motion_round_trip(tmp_path):
    motion = make_motion(skill='expert', task='ei', trial=3)
    bag = write_motion(tmp_path / 'demo', motion)
    back = read_motion(bag)
    np.testing.assert_allclose(back.t, motion.t, atol=1e-9)
    np.testing.assert_array_equal(back.position, motion.position)
    np.testing.assert_array_equal(back.force, motion.force)
    assert back.labels['skill'] == 'expert' and back.labels['task'] == 'ei'
    assert back.labels['trial'] == 3 and back.labels['topic'] == '/motion/leader'
    assert read_labels(bag) == {'skill': 'expert', 'task': 'ei', 'trial': 3}
    resampled = read_motion(bag, rate_hz=100.0)
    assert len(resampled) == 50
    np.testing.assert_allclose(resampled.position, motion.position[::10], atol=1e-12)


def test_write_motion_on_a_real_timeline_in_a_frame(tmp_path, typestore):
    start = 1_797_000_000_123_456_789     # a recording's first log time
    motion = make_motion(n=20, skill='expert')
    bag = write_motion(tmp_path / 'at', motion, start_time_ns=start)
    counts, got = read_with_rosbags(typestore, bag)
    for i, (timestamp, msg) in enumerate(got['/motion/leader']):
        assert timestamp == start + round(motion.t[i] * 1e9)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == timestamp
        assert msg.header.frame_id == 'leader'    # bag_io.robot_frame('/motion/leader')
    info = bag_io.read_metadata(bag)
    assert info['starting_time']['nanoseconds_since_epoch'] == start
    back = read_motion(bag)
    assert (back.labels['start_time_ns'], back.labels['frame_id']) == (start, 'leader')
    np.testing.assert_allclose(back.t, motion.t, atol=1e-9)
    # what read_motion learnt from the bag is not carried into the next bag's custom_data
    again = write_motion(tmp_path / 'again', back, topic='/something', frame_id='tool')
    assert read_labels(again) == {'skill': 'expert'}
    assert read_motion(again, '/something').labels['frame_id'] == 'tool'
    assert bag_io.robot_frame('/follower/state') == 'follower'
    assert bag_io.robot_frame('/something') == ''
    with pytest.raises(ValueError, match='epoch'):
        write_motion(tmp_path / 'before', motion, start_time_ns=-1)


def test_write_motion_readable_by_rosbags_and_mcap_ros2(tmp_path, typestore):
    motion = make_motion(n=300, skill='expert')
    bag = write_motion(tmp_path / 'demo', motion, topic='/motion/follower',
                       custom_data={'task': 'a', 'trial': 1})
    counts, got = read_with_rosbags(typestore, bag)
    assert counts == {'/motion/follower': 300} and len(got['/motion/follower']) == 300
    velocity = np.gradient(motion.position, motion.t, axis=0)
    for i, (timestamp, msg) in enumerate(got['/motion/follower']):
        assert timestamp == round(motion.t[i] * 1e9)
        np.testing.assert_array_equal(msg.position, motion.position[i])
        np.testing.assert_array_equal(msg.external_force, motion.force[i])
        np.testing.assert_allclose(msg.velocity, velocity[i])
    decoded = read_with_mcap_ros2(bag)['/motion/follower']
    assert len(decoded) == 300
    for i, (message, msg) in enumerate(decoded):
        np.testing.assert_array_equal(msg.position, motion.position[i])
        assert message.publish_time == message.log_time == round(motion.t[i] * 1e9)
    with Reader(bag) as reader:
        assert reader.storage.metadata.custom == {'skill': 'expert', 'task': 'a', 'trial': '1'}
        assert reader.ros_distro == 'jazzy' and reader.message_count == 300


def test_raw_cdr_bag_matches_rosbag2_layout(tmp_path, typestore):
    path = tmp_path / 'mixed'
    sent = write_mixed_bag(typestore, path)
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['mixed_0.mcap'] and info['message_count'] == 600
    assert info['files'][0]['message_count'] == 600
    assert info['duration']['nanoseconds'] == 199 * 1_000_000
    assert info['custom_data'] == {'skill': 'non-expert', 'task': 'ei', 'trial': '7'}
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    state = topics['/leader/state']['topic_metadata']
    assert state['type_description_hash'].startswith('RIHS01_')
    assert state['offered_qos_profiles'][0]['reliability'] == 'best_effort'
    with open(path / 'mixed_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas['mo2mo_msgs/msg/RobotState'].encoding == 'ros2msg'
        assert '=' * 80 + '\nMSG: std_msgs/Header\n' in schemas[
            'mo2mo_msgs/msg/RobotState'].data.decode()
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert (yaml.safe_load(channel.metadata['offered_qos_profiles'])
                    == topics[channel.topic]['topic_metadata']['offered_qos_profiles'])
        assert {m.name for m in reader.iter_metadata()} == {'rosbag2'}

    counts, got = read_with_rosbags(typestore, path)
    assert counts == {topic: 200 for topic in sent}
    for topic, messages in sent.items():
        assert len(got[topic]) == 200
    for (timestamp, msg), expected in zip(got['/leader/state'], sent['/leader/state']):
        assert_same_state(msg, expected)
        assert timestamp == expected.header.stamp.sec * 10**9 + expected.header.stamp.nanosec \
            + 1000
    for (_, msg), expected in zip(got['/leader/hand_wrench'], sent['/leader/hand_wrench']):
        assert msg.header.frame_id == 'hand'
        assert (msg.wrench.force.x, msg.wrench.torque.z) == (expected.wrench.force.x,
                                                             expected.wrench.torque.z)
    assert [m.clock.nanosec for _, m in got['/clock']] == [m.clock.nanosec for m in sent['/clock']]

    decoded = read_with_mcap_ros2(path)
    assert {topic: len(v) for topic, v in decoded.items()} == {topic: 200 for topic in sent}
    for (message, msg), expected in zip(decoded['/leader/state'], sent['/leader/state']):
        assert_same_state(msg, expected)
        assert message.log_time == message.publish_time + 1000
    assert [m.wrench.force.x for _, m in decoded['/leader/hand_wrench']] == list(range(200))


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_chunk_compression(tmp_path, typestore, compression):
    path = tmp_path / compression
    sent = write_mixed_bag(typestore, path, compression=compression, chunk_size=16 * 1024)
    with open(path / f'{compression}_0.mcap', 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) > 1 and {c.compression for c in chunks} == {compression}
    assert all(c.compressed_size < c.uncompressed_size for c in chunks)
    counts, got = read_with_rosbags(typestore, path)
    assert {topic: len(v) for topic, v in got.items()} == {topic: 200 for topic in sent}
    for (_, msg), expected in zip(got['/leader/state'], sent['/leader/state']):
        assert_same_state(msg, expected)
    assert {t: len(v) for t, v in read_with_mcap_ros2(path).items()} == counts


def test_split_by_duration(tmp_path, typestore):
    path = tmp_path / 'split'
    write_mixed_bag(typestore, path, max_bag_duration_s=0.05)  # 200 ms of data: 4 files
    info = bag_io.read_metadata(path)
    assert info['relative_file_paths'] == [f'split_{i}.mcap' for i in range(4)]
    assert [f['message_count'] for f in info['files']] == [150] * 4
    assert sum(f['message_count'] for f in info['files']) == info['message_count'] == 600
    counts, got = read_with_rosbags(typestore, path)
    assert {topic: len(v) for topic, v in got.items()} == {t: 200 for t in counts}
    stamps = [msg.header.stamp.nanosec for _, msg in got['/leader/state']]
    assert stamps == sorted(stamps) and len(set(stamps)) == 200
    assert len(read_motion(path, '/leader/state')) == 200


def test_split_by_size(tmp_path, typestore):
    path = tmp_path / 'bysize'
    write_mixed_bag(typestore, path, max_bag_size_bytes=8 * 1024, chunk_size=2 * 1024)
    info = bag_io.read_metadata(path)
    assert len(info['files']) > 2
    for name in info['relative_file_paths'][:-1]:
        # checked per message against what reached the file: at most a chunk over, plus the
        # summary (schemas repeated) and the rosbag2 metadata record written at the split
        assert (path / name).stat().st_size < 8 * 1024 + 2 * 1024 + 12 * 1024
    counts, got = read_with_rosbags(typestore, path)
    assert {topic: len(v) for topic, v in got.items()} == {t: 200 for t in counts}


def test_recover_truncated_bag(tmp_path, typestore):
    """A writer killed mid-recording: what was flushed comes back, the torn chunk is lost."""
    path = tmp_path / 'killed'
    motion = make_motion(n=1000)
    bag = BagWriter(path, custom_data={'skill': 'expert', 'trial': 2})
    bag.add_topic('/motion/leader', bag_io.ROBOT_STATE_TYPE, [qos_profile()])
    stamps = np.round(motion.t * 1e9).astype(np.int64)
    for i in range(1000):
        bag.write('/motion/leader', bag_io.encode_robot_state(
            stamps[i], motion.position[i], [0, 0, 0], motion.force[i]), int(stamps[i]))
        if i == 599:
            bag.flush()
            flushed_size = bag._stream.tell()
    bag._mcap.flush()  # the last chunk reaches the file: we then tear it
    mcap_file = path / 'killed_0.mcap'
    snapshot = mcap_file.read_bytes()
    bag._stream.close()  # the process dies: no summary, no footer, metadata.yaml from the start
    mcap_file.write_bytes(snapshot[:flushed_size + (len(snapshot) - flushed_size) // 3])

    with pytest.raises(BagError, match='bag_recover'):
        read_motion(path)
    report = recover_bag(path)
    assert report.rebuilt_files == ['killed_0.mcap'] and report.messages == 600
    back = read_motion(path)
    assert len(back) == 600 and back.labels['skill'] == 'expert' and back.labels['trial'] == 2
    assert not bag_is_complete(path) and bag_cut_short(path) == f'cut short ({RECOVERED_WHY})'
    np.testing.assert_array_equal(back.position, motion.position[:600])
    counts, got = read_with_rosbags(typestore, path)
    assert counts == {'/motion/leader': 600} and len(got['/motion/leader']) == 600
    assert len(read_with_mcap_ros2(path)['/motion/leader']) == 600
    assert recover_bag(path).rebuilt_files == []  # idempotent


def test_a_bag_is_complete_when_its_writer_closed_it(tmp_path):
    """bags.bag_is_complete (what transfer and the demo keep instead of recording again)
    reads no message: the metadata's count and the MCAP summary tell a closed bag."""
    from mo2mo_ros.bags import bag_is_complete
    path = tmp_path / 'closed'
    write_motion(path, make_motion(n=200), custom_data={'skill': 'expert'})
    assert bag_is_complete(path)
    assert not bag_is_complete(tmp_path / 'absent')
    mcap_file, = path.glob('*.mcap')
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[:-40])          # its footer torn off: the writer never closed it
    assert not bag_is_complete(path)
    mcap_file.write_bytes(data)
    (path / 'metadata.yaml').write_text((path / 'metadata.yaml').read_text().replace(
        'name: /motion/leader', 'name: /motion/other'))   # no /motion/leader in it
    assert not bag_is_complete(path)


def test_recover_split_bag_keeps_complete_files(tmp_path, typestore):
    path = tmp_path / 'killed_split'
    write_mixed_bag(typestore, path, max_bag_duration_s=0.1)
    last = path / 'killed_split_1.mcap'
    last.write_bytes(last.read_bytes()[:200])  # only the header of the second file survived
    (path / 'metadata.yaml').unlink()
    report = recover_bag(path)
    assert report.rebuilt_files == ['killed_split_1.mcap'] and report.messages == 300
    counts, got = read_with_rosbags(typestore, path)
    assert {topic: len(v) for topic, v in got.items()} == {t: 100 for t in counts}


def test_refuses_existing_bag(tmp_path):
    bag = write_motion(tmp_path / 'demo', make_motion(n=10))
    before = (bag / 'demo_0.mcap').read_bytes()
    with pytest.raises(FileExistsError, match='refusing to overwrite'):
        write_motion(bag, make_motion(n=20))
    with pytest.raises(FileExistsError, match='already exists'):
        BagWriter(bag)
    assert (bag / 'demo_0.mcap').read_bytes() == before


def test_unwritable_directory(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder')
    with pytest.raises(PermissionError, match='cannot create'):
        write_motion(blocker / 'demo', make_motion(n=10))
    if os.geteuid() != 0:  # root writes anywhere; the file-as-parent case covers it
        locked = tmp_path / 'locked'
        locked.mkdir(mode=0o500)
        with pytest.raises(PermissionError):
            BagWriter(locked / 'demo')


def test_missing_and_empty_topics(tmp_path):
    bag = write_motion(tmp_path / 'demo', make_motion(n=10))
    with pytest.raises(BagError, match="no topic '/motion/follower'.*/motion/leader"):
        read_motion(bag, '/motion/follower')
    with BagWriter(tmp_path / 'empty_topic') as writer:
        writer.add_topic('/motion/leader', bag_io.ROBOT_STATE_TYPE, [qos_profile()])
    with pytest.raises(BagError, match='no messages'):
        read_motion(tmp_path / 'empty_topic')
    with BagWriter(tmp_path / 'empty_bag'):
        pass
    with pytest.raises(BagError, match='no topics'):
        read_motion(tmp_path / 'empty_bag')
    with Reader(tmp_path / 'empty_bag') as reader:
        assert list(reader.messages()) == []
    with pytest.raises(ValueError):
        write_motion(tmp_path / 'nothing', Motion([], np.zeros((0, 3)), np.zeros((0, 3))))
    with pytest.raises(BagError, match='not installed|no message definition'):
        BagWriter(tmp_path / 'bad_type').add_topic('/x', 'no_such_pkg/msg/Thing')


def test_missing_and_corrupt_bags(tmp_path):
    with pytest.raises(BagError, match='no bag'):
        read_motion(tmp_path / 'nowhere')
    bag = write_motion(tmp_path / 'demo', make_motion(n=50))
    broken = tmp_path / 'broken'
    shutil.copytree(bag, broken)
    (broken / 'demo_0.mcap').write_bytes(b'this is no mcap file' * 10)
    with pytest.raises(BagError, match='not a readable MCAP'):
        read_motion(broken)
    (broken / 'metadata.yaml').write_text('{{{ not yaml')
    with pytest.raises(BagError, match='not rosbag2 metadata'):
        read_motion(broken)
    (broken / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match='bag_recover'):
        read_labels(broken)
    with pytest.raises(BagError, match='no .mcap'):
        recover_bag(_empty_dir(tmp_path))


def _empty_dir(tmp_path):
    folder = tmp_path / 'empty_folder'
    folder.mkdir()
    return folder


# --------------------------------------------------------------------------------------------
# Hostile labels, damaged files, a full disk
# --------------------------------------------------------------------------------------------

HOSTILE_LABELS = {
    'a: b': 'x: y', 'new\nline': 'two\nlines\n', '- x': '- y', '{x}': '{y: z}', '[x]': '[1, 2]',
    '#k': '#v', 'true': 'true', 'yes': 'no', 'null': '~', '1e3': '0o17', '0x1F': '1_000',
    '*alias': '&anchor', '!tag': '%directive', "'q'": '"dq"', 'back\\slash': '\\n',
    ' lead': 'trail ', '': '', 'tab\tkey': '\x07\x00\x85\u2028', 'emoji 😀': '✍️ 書道 𝄞 é',
    'k' * 300: 'v' * 10_000, 'skill': 'expert', 'trial': '4',
}


def _torn(path: Path, keep: float = 0.5) -> None:
    """A killed writer: no summary, no footer."""
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * keep)])


def test_hostile_labels_round_trip_through_every_reader(tmp_path, typestore):
    bag = write_motion(tmp_path / 'labels', make_motion(n=50), custom_data=HOSTILE_LABELS)
    text = (bag / 'metadata.yaml').read_text(encoding='utf-8')
    assert 'custom_data:\n' in text and '😀' in text  # block mapping, UTF-8 as yaml-cpp writes
    expected = dict(HOSTILE_LABELS, trial=4)
    assert read_labels(bag) == expected
    assert yaml.safe_load(text)['rosbag2_bagfile_information']['custom_data'] == HOSTILE_LABELS
    with Reader(bag) as reader:                                  # ruamel, YAML 1.2
        assert reader.storage.metadata.custom == HOSTILE_LABELS
        assert len(list(reader.messages())) == 50
    assert len(read_motion(bag)) == 50
    with open(bag / 'labels_0.mcap', 'rb') as stream:            # the rosbag2 record agrees
        record = next(m for m in make_reader(stream).iter_metadata() if m.name == 'rosbag2')
    assert yaml.safe_load(record.metadata['serialized_metadata'])[
        'rosbag2_bagfile_information']['custom_data'] == HOSTILE_LABELS

    killed = tmp_path / 'killed'                                 # and through bag_recover
    writer = BagWriter(killed, custom_data=HOSTILE_LABELS)
    writer.add_topic('/motion/leader', bag_io.ROBOT_STATE_TYPE, [qos_profile()])
    for i in range(300):
        writer.write('/motion/leader', bag_io.encode_robot_state(i * 10**6, [i, 0, 0], [0] * 3,
                                                                 [0] * 3), i * 10**6)
    writer.flush()
    writer._stream.close()
    recover_bag(killed)
    cut_short = cut_short_labels(RECOVERED_WHY)    # recovered: readable, never a whole trial
    assert read_labels(killed) == {**expected, **cut_short}
    with Reader(killed) as reader:
        assert reader.storage.metadata.custom == {**HOSTILE_LABELS, **cut_short}
        assert len(list(reader.messages())) == 300


def test_labels_read_as_yaml_cpp_reads_them(tmp_path):
    """A bag written by rosbag2 itself may hold plain `true` or `1e3`: they stay strings."""
    bag = write_motion(tmp_path / 'plain', make_motion(n=5))
    meta = bag / 'metadata.yaml'
    text = meta.read_text().replace(
        'custom_data: ~', 'custom_data:\n    flag: true\n    rate: 1e3\n    none: ~\n'
        '    octal: 0o17\n    trial: 2')
    meta.write_text(text)
    assert read_labels(bag) == {'flag': 'true', 'rate': '1e3', 'none': '', 'octal': '0o17',
                                'trial': 2}


def test_unwritable_labels_are_refused_before_any_file(tmp_path):
    with pytest.raises(BagError, match='cannot write bag metadata'):
        BagWriter(tmp_path / 'surrogate', custom_data={'k': 'lone \ud83d surrogate'})
    assert not (tmp_path / 'surrogate').exists()


def test_metadata_of_wrong_types_is_a_bag_error(tmp_path):
    bag = write_motion(tmp_path / 'demo', make_motion(n=20))
    good = (bag / 'metadata.yaml').read_text()
    variants = {
        'relative_file_paths': 5,
        'topics_with_message_count': [1, 2],
        'custom_data': ['a', 'b'],
        'files': None,  # not read: still fine
    }
    for key, value in variants.items():
        broken = yaml.safe_load(good)
        broken['rosbag2_bagfile_information'][key] = value
        (bag / 'metadata.yaml').write_text(yaml.safe_dump(broken))
        if key == 'files':
            assert len(read_motion(bag)) == 20
            continue
        with pytest.raises(BagError, match='not rosbag2 metadata'):
            read_motion(bag)
    for text in ('rosbag2_bagfile_information: 7', '[1, 2]', 'just text',
                 'rosbag2_bagfile_information:\n  relative_file_paths: [a]\n  custom_data:\n'
                 '    nested: {a: b}\n', '\xff\xfe'):
        (bag / 'metadata.yaml').write_text(text, encoding='latin-1')
        with pytest.raises(BagError, match='not rosbag2 metadata'):
            read_motion(bag)


def test_short_and_malformed_payloads_are_bag_errors(tmp_path):
    path = tmp_path / 'short'
    good = bag_io.encode_robot_state(0, [1, 2, 3], [0] * 3, [0] * 3, frame_id='world')
    with BagWriter(path) as bag:
        bag.add_topic('/motion/leader', bag_io.ROBOT_STATE_TYPE, [qos_profile()])
        bag.write('/motion/leader', good, 0)
        bag.write('/motion/leader', good[:40], 1000)  # truncated doubles
    with pytest.raises(BagError, match='too short'):
        read_motion(path)
    long_name = bytearray(good)
    long_name[12:16] = (10**6).to_bytes(4, 'little')  # a frame_id length past the end
    for data in (good[:10], b'\x01\x00' + good[2:], bytes(long_name)):
        with pytest.raises(BagError):
            bag_io.decode_robot_state(data)


@pytest.mark.parametrize('compression', ['lz4', 'zstd', 'none'])
def test_corrupt_chunks_are_bag_errors(tmp_path, compression):
    bag = write_motion(tmp_path / 'c', make_motion(n=3000), compression=compression)
    mcap_file = bag / 'c_0.mcap'
    with open(mcap_file, 'rb') as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[0]
    original = mcap_file.read_bytes()
    data = bytearray(original)
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + 64] = bytes(b ^ 0x5A for b in data[middle:middle + 64])
    mcap_file.write_bytes(bytes(data))
    with pytest.raises(BagError, match='not a readable MCAP'):
        read_motion(bag)
    # a chunk whose data length asks for exabytes: opcode, record length, start, end, size,
    # crc, compression string, then the records' length
    data = bytearray(original)
    at = chunk.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(chunk.compression)
    data[at:at + 8] = (2**62).to_bytes(8, 'little')
    mcap_file.write_bytes(bytes(data))
    with pytest.raises(BagError, match='not a readable MCAP'):
        read_motion(bag)


def _full_disk_at(path: Path) -> None:
    """Writes to `path` fail with ENOSPC, from the kernel: it is made a link to /dev/full."""
    path.symlink_to('/dev/full')


@pytest.mark.skipif(not os.path.exists('/dev/full'), reason='needs /dev/full')
def test_recover_on_a_full_disk_changes_nothing_and_says_so(tmp_path, typestore, capsys):
    from mo2mo_ros.tools import bag_recover
    path = tmp_path / 'killed'
    write_mixed_bag(typestore, path, max_bag_duration_s=0.1)
    torn = path / 'killed_1.mcap'
    _torn(torn)
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    _full_disk_at(path / 'killed_1.mcap.recovering')
    assert bag_recover.main([str(path)]) == 1
    assert 'No space left on device' in capsys.readouterr().err
    assert not (path / 'killed_1.mcap.recovering').exists()  # no 0-byte leftover
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before

    _full_disk_at(path / 'metadata.yaml.tmp')  # the files fit, metadata.yaml does not
    with pytest.raises(BagError, match=r'No space left on device.*\(killed_1.mcap; '
                       r'originals kept as killed_1.mcap.orig\).*rerun'):
        recover_bag(path)
    assert not (path / 'metadata.yaml.tmp').exists()
    assert (path / 'metadata.yaml').read_bytes() == before['metadata.yaml']

    report = recover_bag(path)  # room again: the rebuilt file is kept, metadata.yaml follows
    assert report.rebuilt_files == [] and 300 <= report.messages < 600
    assert read_labels(path) == {'skill': 'non-expert', 'task': 'ei', 'trial': 7}
    assert sorted(p.name for p in path.iterdir()) == [   # the originals kept, byte for byte
        'killed_0.mcap', 'killed_1.mcap', 'killed_1.mcap.orig', 'metadata.yaml',
        'metadata.yaml.orig']
    assert (path / 'killed_1.mcap.orig').read_bytes() == before['killed_1.mcap']
    assert (path / 'metadata.yaml.orig').read_bytes() == before['metadata.yaml']


def test_recover_with_unreadable_metadata_keeps_the_labels(tmp_path, typestore):
    """metadata.yaml damaged: the labels come from the rosbag2 record of a completed split."""
    path = tmp_path / 'split'
    write_mixed_bag(typestore, path, max_bag_duration_s=0.1)
    _torn(path / 'split_1.mcap', keep=0.3)
    (path / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed')
    recover_bag(path)
    assert read_labels(path) == {'skill': 'non-expert', 'task': 'ei', 'trial': 7,
                                 **cut_short_labels(RECOVERED_WHY)}
    assert (path / 'metadata.yaml.orig').read_text().endswith('[unclosed')  # kept
    counts, got = read_with_rosbags(typestore, path)
    assert counts['/leader/state'] >= 100 and len(got['/leader/state']) == counts['/leader/state']



def test_max_duration_is_judged_on_the_data_read_not_the_metadata(tmp_path):
    """A bag whose metadata.yaml claims 1 s but holds 5 s is refused by read_motion(max_duration=2)
    from its stamps; so is a flood of messages whose stamps never advance; within the bound it
    reads as before."""
    bag = write_motion(tmp_path / 'long', make_motion(n=5000))
    metadata = bag / 'metadata.yaml'
    info = yaml.safe_load(metadata.read_text())
    info['rosbag2_bagfile_information']['duration']['nanoseconds'] = 1_000_000_000
    metadata.write_text(yaml.safe_dump(info))
    with pytest.raises(BagError, match='max_duration'):
        read_motion(bag, max_duration=2.0)
    assert read_motion(bag, max_duration=6.0).duration == pytest.approx(4.999)
    frozen = make_motion(n=2000)
    frozen.t[:] = 0.0
    flood = write_motion(tmp_path / 'flood', frozen)
    with pytest.raises(BagError, match='more than max_duration'):
        read_motion(flood, max_duration=1e-3)    # 21 messages at most


def _write_motion_in_a_process(path: Path, n: int, env: dict, file_size_limit: int | None = None):
    """write_motion(path, a motion of n samples) in a fresh Python, with env and optionally
    RLIMIT_FSIZE (a full disk, as the kernel caps a file); returns the CompletedProcess."""
    import resource
    import signal
    import subprocess
    import sys

    def limited():
        if file_size_limit is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the cap fails: EFBIG
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_limit, file_size_limit))
    code = ('import sys, numpy as np\n'
            'from mo2mo_ros.bags import write_motion\n'
            'from mo2mo_ros.core.motion import Motion\n'
            f't = np.arange({n}) / 1000.0\n'
            'write_motion(sys.argv[1], Motion(t, np.c_[t, t, t], np.c_[t, t, t]))\n')
    return subprocess.run([sys.executable, '-c', code, str(path)], env=env, preexec_fn=limited,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize('failure', ['no ROS environment', 'full disk'])
def test_a_write_that_fails_part_way_leaves_nothing_it_made(tmp_path, failure):
    """Issue 19 item 7: write_motion failing part-way (without the ROS environment its message
    definitions are not found; a full disk) left an empty or partial bag folder, which a later
    "skip if it exists" (the demo's resumable steps) took as done. It removes the bag folder and
    the parent folders it created, and never what was there before."""
    existing = tmp_path / 'existing'
    existing.mkdir()
    (existing / 'keep.txt').write_text('mine')
    target = existing / 'new' / 'deeper' / 'bag'
    env = dict(os.environ)
    if failure == 'no ROS environment':
        env.pop('AMENT_PREFIX_PATH', None)
        result = _write_motion_in_a_process(target, 100, env)
        assert 'AMENT_PREFIX_PATH' in result.stderr, result.stderr
    else:
        result = _write_motion_in_a_process(target, 20_000, env, file_size_limit=256 * 1024)
        assert 'File too large' in result.stderr, result.stderr
    assert result.returncode != 0
    assert not (existing / 'new').exists()                  # nothing of what it made
    assert sorted(p.name for p in existing.iterdir()) == ['keep.txt']
    assert (existing / 'keep.txt').read_text() == 'mine'    # what was there stays
    # the name is free again, and a bag written there now is whole
    bag = write_motion(target, make_motion(n=100))
    assert len(read_motion(bag)) == 100


def test_max_messages_refuses_while_reading(tmp_path):
    """read_motion(max_messages=) stops reading at the bound (the translator's memory bound)."""
    bag = write_motion(tmp_path / 'many', make_motion(n=3000))
    with pytest.raises(BagError, match=r'more than max_messages \(1,000; refused after reading '
                                       r'1,001 messages\)'):
        read_motion(bag, max_messages=1000)
    assert len(read_motion(bag, max_messages=3000)) == 3000
