"""Every kind of bag the project writes, opened by rosbags and by mcap-ros2-support: a recording
of the recorder node (plain, split, zstd-compressed), a translation of the translator node and a
recording recovered by bag_recover after its writer died. Each one's summary must agree with its
metadata.yaml and its messages: counts per topic and file, chunk indexes, and start and end times
of when it was recorded (never 1970), and every message has a frame id."""
import shutil
import time
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.parameter import Parameter
import pytest
from rosbags.rosbag2 import Reader
import torch
import yaml

from mo2mo_msgs.msg import RobotState
from mo2mo_msgs.srv import Translate
from mo2mo_ros.translators.gan.config import load_config
from mo2mo_ros.translators.gan.trainer import train
from mo2mo_ros.nodes.translator import TranslatorNode
from mo2mo_ros.testing import NodeHarness, wait_until
from mo2mo_ros.tools import bag_recover

from synthetic_strokes import demonstrations
from test_bag_io import typestore  # noqa: F401 (fixture)
from test_recorder import recorder, start, state, stop

torch.set_num_threads(1)
N = 1000                      # 1 s of /motion/leader at 1 kHz: more than one model window
TOPIC = '/motion/leader'
TINY_GAN = dict(window=64, train_window_step=32, translate_window_step=32, ngf=4, ndf=4,
                unet_levels=3, n_layers_d=1, batch_size=8, epochs=1, epochs_decay=0,
                device='cpu')


def record(ros, probe, publisher, node, name, **params):
    """A recording of N states published over ~1 s (several 0.2 s flushes: several chunks)."""
    node.set_parameters([Parameter(k, value=v) for k, v in params.items()])
    started = start(ros, probe, name, skill='non-expert', task='kinds', trial=1)
    assert started.success, started.message
    ros.wait_for_subscribers(probe, TOPIC)
    before = node._recording.received.get(TOPIC, 0) if node._recording else 0
    for i in range(N):
        publisher.publish(state(i))
        time.sleep(0.001)
    wait_until(lambda: node._recording.received.get(TOPIC, 0) - before >= N, 10,
               what=f'{name}: the recorder to receive every message')
    response = stop(ros, probe)
    assert response.success and response.messages_written == N, response.message
    return Path(started.bag_path)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """{kind: (bag, expected messages per topic, (earliest, latest) plausible time [ns])}."""
    root = tmp_path_factory.mktemp('kinds')
    experts, non_experts = demonstrations(n_expert=1, n_non_expert=1, expert_s=1.6, seed=0)
    model = train(experts, non_experts, load_config(overrides=TINY_GAN), root / 'gan',
                  progress=False).checkpoint_path
    kinds = {}
    with NodeHarness() as ros:
        node = recorder(ros, root, topics=[TOPIC], flush_period=0.2)
        probe = ros.node('kinds_probe')
        publisher = probe.create_publisher(RobotState, TOPIC, 1000)
        for kind, params in (('recorded', {}), ('split', {'max_bag_duration': 0.25}),
                             ('compressed', {'compression': 'zstd', 'max_bag_duration': 0.0})):
            began = time.time_ns()
            bag = record(ros, probe, publisher, node, kind, **params)
            kinds[kind] = (bag, {TOPIC: N}, (began, time.time_ns()))
        node.set_parameters([Parameter('compression', value='none')])

        ros.add(TranslatorNode, parameter_overrides=[
            Parameter('model', value=str(model)), Parameter('output_dir', value=str(root / 'out'))])
        client = probe.create_client(Translate, '/translator/translate')
        answer = ros.call(client, Translate.Request(input_bag=str(kinds['recorded'][0]),
                                                    output_bag='translation'), timeout=60)
        assert answer.success, answer.message
        # the translation sits on its source's timeline: from when the source was recorded
        kinds['translation'] = (Path(answer.output_bag), {TOPIC: answer.num_samples},
                                kinds['recorded'][2])

    # a recorder killed while writing its last chunk: no summary, no footer; then bag_recover
    recovered = root / 'recovered'
    shutil.copytree(kinds['recorded'][0], recovered)
    mcap_file = recovered / 'recorded_0.mcap'
    with open(mcap_file, 'rb') as stream:
        last_chunk = make_reader(stream).get_summary().chunk_indexes[-1]
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[:last_chunk.chunk_start_offset + last_chunk.chunk_length // 2])
    assert bag_recover.main([str(recovered)]) == 0
    kinds['recovered'] = (recovered, None, kinds['recorded'][2])
    return kinds


KINDS = ('recorded', 'split', 'compressed', 'translation', 'recovered')


@pytest.mark.parametrize('kind', KINDS)
def test_every_kind_of_bag_has_a_consistent_summary(bags, kind, typestore):  # noqa: F811
    bag, expected, (earliest, latest) = bags[kind]
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    if expected is None:          # recovered: what was flushed before the tear
        assert 0 < counts[TOPIC] < N, counts
    else:
        assert counts == expected
    assert info['message_count'] == sum(counts.values()) == sum(f['message_count']
                                                                 for f in info['files'])
    assert info['relative_file_paths'] == [f['path'] for f in info['files']]
    assert sorted(p.name for p in bag.glob('*.mcap')) == sorted(info['relative_file_paths'])
    if kind == 'split':
        assert len(info['files']) >= 3
    start = info['starting_time']['nanoseconds_since_epoch']
    end = start + info['duration']['nanoseconds']
    assert earliest <= start < end <= latest, (kind, start, end, earliest, latest)

    # mcap-ros2-support: each file's summary (statistics, chunk indexes) against metadata.yaml
    per_topic, frames = {}, set()
    for entry in info['files']:
        with open(bag / entry['path'], 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            assert summary is not None, entry['path']
            stats = summary.statistics
            assert stats.message_count == entry['message_count']
            assert stats.chunk_count == len(summary.chunk_indexes) > 0
            compressions = {c.compression for c in summary.chunk_indexes}
            assert compressions == ({'zstd'} if kind == 'compressed' else {''})
            assert stats.message_start_time == entry['starting_time']['nanoseconds_since_epoch']
            assert stats.message_end_time - stats.message_start_time == \
                entry['duration']['nanoseconds']
            for channel_id, count in stats.channel_message_counts.items():
                topic = summary.channels[channel_id].topic
                per_topic[topic] = per_topic.get(topic, 0) + count
            decoded_count = 0
            for _schema, channel, message, msg in reader.iter_decoded_messages():
                assert stats.message_start_time <= message.log_time <= stats.message_end_time
                frames.add(msg.header.frame_id)
                decoded_count += 1
            assert decoded_count == stats.message_count
    assert per_topic == counts
    assert frames == {'leader'}   # the frame the robot loop stamps on /motion/leader

    # rosbags: the same counts and times, every message deserialized
    with Reader(bag) as reader:
        assert reader.message_count == info['message_count']
        assert {c.topic: c.msgcount for c in reader.connections} == counts
        assert reader.start_time == start and reader.end_time in (end, end + 1)
        read = 0
        for connection, timestamp, raw in reader.messages():
            msg = typestore.deserialize_cdr(raw, connection.msgtype)
            assert start <= timestamp <= end and msg.header.frame_id == 'leader'
            if kind == 'translation':   # header stamps on the same real timeline
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == timestamp
            read += 1
        assert read == info['message_count']


def test_a_translation_starts_when_its_source_was_recorded(bags):
    def first_log_time(bag):
        with Reader(bag) as reader:
            return next(reader.messages())[1]
    assert first_log_time(bags['translation'][0]) == first_log_time(bags['recorded'][0])
