"""Bounded memory of the bounded reads (issue 29, item 8).

read_motion (what the controller reads a replay bag with, and the translator its input) holds a
message as packed numbers, not as Python objects: its traced peak (tracemalloc) grows by about
READ_BYTES_PER_MESSAGE a message beyond one chunk, where the read before issue 29 (the mcap
library's iter_messages queued every chunk's messages before yielding one, the samples kept as
lists) grew by ~0.5 kB. A replay plan stepped to its end keeps its error sums, not a list per
period. And the packed read gives what an independent reader (rosbags) finds, for bags of every
layout: several topics in a chunk, zstd and lz4 chunks, split files, a file without chunks,
big-endian messages, stamps out of order and repeated.
"""
from pathlib import Path
import shutil
import tracemalloc

from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from mo2mo_ros.bags import (ROBOT_STATE_TYPE, BagWriter, decode_robot_state,
                            encode_robot_state, qos_profile, read_motion, write_motion)
from mo2mo_ros.bags.reader import READ_BYTES_PER_MESSAGE
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.replay import build_replay_plan

TOPIC = '/motion/leader'


def long_bag(path: Path, n: int) -> Path:
    t = np.arange(n) / 1000.0
    write_motion(path, Motion(t, np.c_[0.01 * np.sin(t), 0.01 * np.cos(t), 0.002 + 0 * t],
                              np.c_[0 * t, 0 * t, 1.5 + 0 * t]))
    return path


def traced_peak(call) -> int:
    """Peak bytes traced while `call` runs, its result kept (what the read leaves counts)."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        kept = call()
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    del kept
    return peak


def test_the_reads_peak_grows_as_packed_arrays_not_as_objects(tmp_path):
    short, long = 10_000, 40_000
    bags = {n: long_bag(tmp_path / f'b{n}', n) for n in (short, long)}
    peaks = {n: traced_peak(lambda: read_motion(bags[n], TOPIC, max_duration=60.0))
             for n in (short, long)}
    per_message = (peaks[long] - peaks[short]) / (long - short)
    # 56 bytes a message packed, 8 more for t, bytearray's over-allocation; the old read: ~480
    assert per_message < 1.5 * READ_BYTES_PER_MESSAGE, (per_message, peaks)
    assert peaks[short] < 4 * 2**20 + short * 1.5 * READ_BYTES_PER_MESSAGE, peaks  # + a chunk


def test_a_replay_plan_stepped_to_its_end_keeps_sums_not_a_list_per_period():
    n = 20_000
    t = np.arange(n) * 1e-3
    motion = Motion(t, np.c_[0.01 * np.sin(t), 0 * t, 0.002 + 0 * t], np.c_[0 * t, 0 * t, 1 + 0 * t])

    def play():
        plan = build_replay_plan(motion, motion.position[0], 1e-3)
        tracemalloc.reset_peak()
        before = tracemalloc.get_traced_memory()[0]
        while not plan.done:
            p, _v, f = plan.sample()
            plan.record_error(p + 1e-4, -f + 0.1)
            plan.advance()
        return plan, tracemalloc.get_traced_memory()[0] - before
    tracemalloc.start()
    try:
        plan, grown = play()
    finally:
        tracemalloc.stop()
    assert grown < 100_000, grown       # a list of two arrays per period: ~5 MB
    rms_position, rms_force = plan.rms_errors()
    np.testing.assert_allclose(rms_position, 1e-4, rtol=1e-9)
    np.testing.assert_allclose(rms_force, 0.1, rtol=1e-9)


# --- the packed read reads what an independent reader reads ----------------------------------

def with_rosbags(path: Path, topic: str = TOPIC):
    """(stamps, position, force) in file order, the stamps' first sample kept, sorted: what
    read_motion must give (rosbags reads the messages, the bags room's codec decodes them)."""
    rows = {}
    with Reader(path) as reader:
        for connection, _t, raw in reader.messages():
            if connection.topic == topic:
                stamp, values = decode_robot_state(bytes(raw))
                rows.setdefault(stamp, values)
    stamps = np.array(sorted(rows))
    values = np.array([rows[s] for s in stamps])
    return stamps, values[:, 0:3], values[:, 6:9]


def big_endian_state(stamp_ns: int, position, force, frame_id='leader') -> bytes:
    import struct
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    frame = frame_id.encode() + b'\0'
    head = b'\x00\x00\x00\x00' + struct.pack('>iII', sec, nanosec, len(frame)) + frame
    head += b'\0' * ((-(len(head) - 4)) % 8)
    return head + struct.pack('>9d', *position, 0.0, 0.0, 0.0, *force)


def hostile_layout_bag(path: Path, **writer_kwargs) -> Path:
    """Two RobotState topics in one chunk, stamps out of order and repeated, big-endian
    messages among little-endian ones, several chunks."""
    rng = np.random.default_rng(8)
    with BagWriter(path, custom_data={'skill': 'expert'}, **writer_kwargs) as bag:
        for topic in (TOPIC, '/motion/follower'):
            bag.add_topic(topic, ROBOT_STATE_TYPE, [qos_profile()])
        stamps = 1_700_000_000_000_000_000 + np.arange(6000) * 1_000_000
        stamps[100:110] = stamps[100:110][::-1]      # out of order
        stamps[200] = stamps[199]                     # repeated
        for i, stamp in enumerate(stamps.tolist()):
            p, f = rng.normal(size=3) * 0.01, rng.normal(size=3)
            data = (big_endian_state(stamp, p, f) if i % 7 == 3
                    else encode_robot_state(stamp, p, [0, 0, 0], f, 'leader'))
            bag.write(TOPIC, data, stamp)
            bag.write('/motion/follower', encode_robot_state(stamp, -p, [0, 0, 0], -f), stamp)
    return path


@pytest.mark.parametrize('layout', [{}, {'compression': 'zstd'}, {'compression': 'lz4'},
                                    {'max_bag_duration_s': 1.5}])
def test_the_packed_read_gives_what_rosbags_reads(tmp_path, layout):
    bag = hostile_layout_bag(tmp_path / 'bag', **layout)
    stamps, position, force = with_rosbags(bag)
    motion = read_motion(bag, TOPIC)
    assert len(motion) == len(stamps) == 5999            # the repeated stamp once
    np.testing.assert_array_equal(motion.t, (stamps - stamps[0]) * 1e-9)
    np.testing.assert_array_equal(motion.position, position)
    np.testing.assert_array_equal(motion.force, force)
    assert motion.labels['start_stamp_ns'] == stamps[0] and motion.labels['frame_id'] == 'leader'
    follower = read_motion(bag, '/motion/follower')
    np.testing.assert_array_equal(follower.position, -position)


def test_a_file_without_chunks_is_read_too(tmp_path):
    """rosbags refuses an unchunked file whose stamps are out of order: the same bag chunked
    (read as rosbags reads it, above) is the reference."""
    bag = hostile_layout_bag(tmp_path / 'bag')
    chunked = tmp_path / 'chunked'
    shutil.copytree(bag, chunked)
    mcap_file, = bag.glob('*.mcap')
    with open(next(chunked.glob('*.mcap')), 'rb') as source, open(mcap_file, 'wb') as stream:
        reader = make_reader(source)
        summary = reader.get_summary()
        writer = McapWriter(stream, use_chunking=False)
        writer.start(profile='ros2', library='test')
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data)
                   for sid, s in summary.schemas.items()}
        channels = {cid: writer.register_channel(c.topic, c.message_encoding,
                                                 schemas[c.schema_id], dict(c.metadata))
                    for cid, c in summary.channels.items()}
        for _s, channel, m in reader.iter_messages(log_time_order=False):
            writer.add_message(channels[channel.id], m.log_time, m.data, m.publish_time,
                               m.sequence)
        writer.finish()
    with open(mcap_file, 'rb') as stream:
        assert not make_reader(stream).get_summary().chunk_indexes
    motion, reference = read_motion(bag, TOPIC), read_motion(chunked, TOPIC)
    assert len(motion) == len(reference) == 5999
    for name in ('t', 'position', 'force'):
        np.testing.assert_array_equal(getattr(motion, name), getattr(reference, name))
