"""The translator node over ROS: a bag in, a replayable bag out; every bad request refused.

A small model is trained here (seconds) on synthetic demonstrations, as `train` would.
"""
import json
import pickle
import re
import resource
import signal
import subprocess
import sys
import time

from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.parameter import Parameter
from safetensors import safe_open
from safetensors.torch import save_file
import torch
import yaml

from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from mo2mo_msgs.srv import Translate
from mo2mo_ros.bags import (ROBOT_STATE_TYPE, BagWriter, encode_robot_state, qos_profile,
                            read_labels, read_motion, write_motion)
from mo2mo_ros.translators.gan.checkpoint import file_sha256
from mo2mo_ros.translators.gan.config import load_config
from mo2mo_ros.translators.gan.trainer import train
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.nodes.translator import (MAX_DURATION_CEILING, MAX_INPUT_SIZE_CEILING,
                                        MAX_MESSAGES_CEILING, TranslatorNode)
from mo2mo_ros.testing import wait_until
from mo2mo_ros.translators import TRANSLATORS, TranslatorKind, register_translator
from mo2mo_ros.translators.expert_hand import ExpertHand

from synthetic_strokes import demonstrations
from test_bag_io import read_with_rosbags, typestore  # noqa: F401 (fixture)
from test_expert_hand import RATE, trials
from test_translators import MAGIC, load_mirror

torch.set_num_threads(1)
SMALL = dict(window=64, train_window_step=16, translate_window_step=16, ngf=8, ndf=8,
             unet_levels=4, n_layers_d=2, batch_size=8, lr=1e-3, epochs=2, epochs_decay=0,
             device='cpu')


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    root = tmp_path_factory.mktemp('translator')
    experts, non_experts = demonstrations(n_expert=2, n_non_expert=3, expert_s=1.6, seed=0)
    result = train(experts, non_experts, load_config(overrides=SMALL), root / 'gan', progress=False)
    non_expert = non_experts[-1]
    bags = root / 'bags'
    write_motion(bags / 'non_expert', non_expert, custom_data={'skill': 'non-expert', 'task': 'synthetic'})
    write_motion(bags / 'other_topic', non_expert, topic='/something/else')
    short = Motion(non_expert.t[:20], non_expert.position[:20], non_expert.force[:20])
    write_motion(bags / 'short', short)
    # a sensor glitch: NaN in one sample (write_motion refuses NaN, so write it raw)
    with BagWriter(bags / 'nan') as bag:
        bag.add_topic('/motion/leader', ROBOT_STATE_TYPE, [qos_profile()])
        for k, stamp in enumerate(np.round(non_expert.t * 1e9).astype(np.int64)):
            position = [np.nan, 0, 0] if k == 10 else non_expert.position[k]
            bag.write('/motion/leader', encode_robot_state(stamp, position, [0, 0, 0],
                                                           non_expert.force[k]), int(stamp), int(stamp))
    corrupt = bags / 'corrupt'
    corrupt.mkdir()
    (corrupt / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed')
    evil = root / 'evil.safetensors'
    evil.write_bytes(pickle.dumps({'__reduce__': 'os.system'}))
    _hostile_bags(bags, non_expert)
    models = {'EVIL': evil, 'FOLDER': root / 'gan',
              'HUGE': _with_config(result.checkpoint_path, root / 'huge.safetensors', ngf=10**6),
              'FAST': _with_config(result.checkpoint_path, root / 'fast.safetensors',
                                   sample_rate_hz=1e7),
              'FLAT': _with_flat_normaliser(result.checkpoint_path, root / 'flat.safetensors'),
              'ZERO': '/dev/zero'}
    write_motion(root / 'out' / 'baseline', non_expert)  # an existing bag in the output folder
    return {'root': root, 'bags': bags, 'model': result.checkpoint_path, 'non_expert': non_expert,
            'models': models, 'out': root / 'out'}


def _hostile_bags(bags, non_expert):
    """Bags a careless user or a broken disk could hand over."""
    stamps = np.round(non_expert.t * 1e9).astype(np.int64)
    with BagWriter(bags / 'short_cdr') as bag:  # a RobotState payload cut short
        bag.add_topic('/motion/leader', ROBOT_STATE_TYPE, [qos_profile()])
        for k, stamp in enumerate(stamps):
            data = encode_robot_state(stamp, non_expert.position[k], [0, 0, 0], non_expert.force[k])
            bag.write('/motion/leader', data[:30] if k == 50 else data, int(stamp))
    wrong = write_motion(bags / 'wrong_types', non_expert)  # metadata.yaml of wrong types
    info = yaml.safe_load((wrong / 'metadata.yaml').read_text())
    info['rosbag2_bagfile_information']['topics_with_message_count'] = ['/motion/leader']
    (wrong / 'metadata.yaml').write_text(yaml.safe_dump(info))
    for name, flip in (('corrupt_lz4', 'data'), ('huge_lz4_chunk', 'length')):
        bag = write_motion(bags / name, non_expert, compression='lz4')
        mcap_file = bag / f'{name}_0.mcap'
        with open(mcap_file, 'rb') as stream:
            chunk = make_reader(stream).get_summary().chunk_indexes[0]
        data = bytearray(mcap_file.read_bytes())
        if flip == 'data':  # bytes of the compressed records
            at = chunk.chunk_start_offset + chunk.chunk_length // 2
            data[at:at + 32] = bytes(b ^ 0xA5 for b in data[at:at + 32])
        else:  # the chunk's records length: exabytes
            at = chunk.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + len('lz4')
            data[at:at + 8] = (2**62).to_bytes(8, 'little')
        mcap_file.write_bytes(bytes(data))


def _with_flat_normaliser(checkpoint, path):
    """A copy of a checkpoint whose normaliser's dataset bounds span nothing on one channel."""
    with safe_open(str(checkpoint), framework='pt') as reader:
        metadata = dict(reader.metadata())
        tensors = {name: reader.get_tensor(name) for name in reader.keys()}
    normaliser = json.loads(metadata['normaliser'])
    channel = normaliser['modes'].index('dataset')
    normaliser['dataset_bounds']['high'][channel] = normaliser['dataset_bounds']['low'][channel]
    metadata['normaliser'] = json.dumps(normaliser)
    save_file(tensors, str(path), metadata=metadata)
    return path


def _with_config(checkpoint, path, **changes):
    """A copy of a checkpoint whose stored config says otherwise than its weights."""
    with safe_open(str(checkpoint), framework='pt') as reader:
        metadata = dict(reader.metadata())
        tensors = {name: reader.get_tensor(name) for name in reader.keys()}
    config = json.loads(metadata['config'])
    config.update(changes)
    metadata['config'] = json.dumps(config)
    save_file(tensors, str(path), metadata=metadata)
    return path


@pytest.fixture
def translator(ros, workspace):
    ros.add(TranslatorNode, parameter_overrides=[
        Parameter('model', value=str(workspace['model'])),
        Parameter('output_dir', value=str(workspace['out']))])
    client = ros.node('translator_client').create_client(Translate, '/translator/translate')
    return lambda timeout=60, **fields: ros.call(client, Translate.Request(**fields),
                                                 timeout=timeout)


def test_translates_a_bag_into_a_replayable_bag(translator, workspace, typestore):  # noqa: F811
    answer = translator(input_bag=str(workspace['bags'] / 'non_expert'), output_bag='generated')
    assert answer.success, answer.message
    out = workspace['out'] / 'generated'
    assert answer.output_bag == str(out)
    non_expert = workspace['non_expert']
    assert answer.num_samples == len(non_expert)
    assert [s.axis for s in answer.summary] == ['x', 'y', 'z', 'fx', 'fy', 'fz']
    assert all(np.isfinite(s.dtw_to_input) for s in answer.summary)

    counts, messages = read_with_rosbags(typestore, out)     # an independent reader
    assert counts == {'/motion/leader': len(non_expert)}
    first = messages['/motion/leader'][0][1]
    assert first.__msgtype__ == 'mo2mo_msgs/msg/RobotState'
    generated = read_motion(out)                            # what the replay action loads
    assert len(generated) == len(non_expert) and generated.is_finite()
    np.testing.assert_allclose(generated.t, non_expert.t - non_expert.t[0], atol=1e-6)
    labels = read_labels(out)
    assert labels['skill'] == 'generated'
    assert labels['model_sha256'] == file_sha256(workspace['model'])
    assert labels['source_bag'].endswith('non_expert')


def test_a_translator_in_a_namespace_translates_its_pairs_topic(ros, workspace, typestore):  # noqa: F811
    """topic is relative (motion/leader): a translator started in /pair2 reads and writes
    /pair2/motion/leader, what /pair2's recorder records and /pair2's controller replays; a bag
    of the root pair's /motion/leader is refused naming the topic it looked for."""
    non_expert = workspace['non_expert']
    pair2_bag = write_motion(workspace['root'] / 'pair2_bags' / 'non_expert', non_expert,
                             topic='/pair2/motion/leader')
    ros.add(TranslatorNode, cli_args=['--ros-args', '-r', '__ns:=/pair2'], parameter_overrides=[
        Parameter('model', value=str(workspace['model'])),
        Parameter('output_dir', value=str(workspace['out']))])
    client = ros.node('pair2_translator_client').create_client(Translate,
                                                               '/pair2/translator/translate')
    answer = ros.call(client, Translate.Request(input_bag=str(pair2_bag), output_bag='pair2'),
                      timeout=60)
    assert answer.success, answer.message
    counts, _ = read_with_rosbags(typestore, workspace['out'] / 'pair2')
    assert counts == {'/pair2/motion/leader': len(non_expert)}
    root_pair = Translate.Request(input_bag=str(workspace['bags'] / 'non_expert'), output_bag='root')
    answer = ros.call(client, root_pair, timeout=60)
    assert not answer.success and "no topic '/pair2/motion/leader'" in answer.message, answer.message



def test_every_kind_of_translator_file_is_served_the_same_way(translator, workspace,
                                                               typestore):  # noqa: F811
    """The node loads a model by what its file is (translators.load_translator): the expert
    hand's JSON and a kind registered in this process are served as the GAN checkpoint is."""
    root = workspace['root']
    hand = ExpertHand.fit(trials('ju', 'expert', (1, 2)), trials('ju', 'non_expert', (21, 22)),
                          RATE).save(root / 'served_expert_hand.json')
    non_expert = trials('ju', 'non_expert', (23,))[0]
    write_motion(workspace['bags'] / 'ju_23', non_expert,
                 custom_data={'skill': 'non-expert', 'task': 'ju'})
    answer = translator(input_bag=str(workspace['bags'] / 'ju_23'), output_bag='by_hand',
                        model=str(hand))
    assert answer.success, answer.message
    counts, _ = read_with_rosbags(typestore, workspace['out'] / 'by_hand')   # independent reader
    assert counts == {'/motion/leader': answer.num_samples}
    out, labels = read_motion(answer.output_bag), read_labels(answer.output_bag)
    assert labels['translator'] == 'expert_hand' and labels['model_sha256'] == file_sha256(hand)
    assert labels['skill'] == 'generated' and labels['task'] == 'ju' and out.is_finite()
    assert all(np.isfinite(s.dtw_to_input) for s in answer.summary)
    # on the expert's timeline: not the input's length (the non-expert is slower)
    assert abs(out.duration - non_expert.duration) > 0.1, (out.duration, non_expert.duration)

    register_translator(TranslatorKind('mirror', 'a test file', lambda head: head.startswith(MAGIC),
                                       load_mirror))
    try:
        mirror = root / 'served.mirror'
        mirror.write_bytes(MAGIC + b'1.0')
        answer = translator(input_bag=str(workspace['bags'] / 'non_expert'), output_bag='mirrored',
                            model=str(mirror))
        assert answer.success, answer.message
        assert read_labels(answer.output_bag)['translator'] == 'mirror'
        moved = read_motion(answer.output_bag).position[:, 0]
        source = workspace['non_expert'].position[:, 0]
        np.testing.assert_allclose(moved - source[0], source[0] - source, atol=1e-9)
    finally:
        TRANSLATORS.pop('mirror', None)
    unknown = root / 'notes.txt'
    unknown.write_text('hello')
    answer = translator(input_bag=str(workspace['bags'] / 'non_expert'), output_bag='unknown',
                        model=str(unknown))
    assert not answer.success and 'no translator file' in answer.message and \
        'expert_hand' in answer.message, answer.message


@pytest.mark.parametrize('fields, complaint', [
    (dict(input_bag='missing', output_bag='a'), 'no bag'),
    (dict(input_bag='corrupt', output_bag='b'), 'corrupt'),
    (dict(input_bag='other_topic', output_bag='c'), 'no topic'),
    (dict(input_bag='short', output_bag='d'), 'shorter than one model window'),
    (dict(input_bag='nan', output_bag='e'), 'nan'),
    (dict(input_bag='non_expert', output_bag='../escaped'), 'outside the allowed directory'),
    (dict(input_bag='non_expert', output_bag='/tmp/anywhere'), 'outside the allowed directory'),
    (dict(input_bag='non_expert', output_bag=''), 'output_bag is empty'),
    (dict(input_bag='non_expert', output_bag='f', model='/no/such/model.safetensors'), 'does not exist'),
    (dict(input_bag='non_expert', output_bag='g', model='EVIL'), 'not usable'),
    (dict(input_bag='short_cdr', output_bag='h'), 'too short'),
    (dict(input_bag='wrong_types', output_bag='i'), 'not rosbag2 metadata'),
    (dict(input_bag='corrupt_lz4', output_bag='j'), 'not a readable mcap'),
    (dict(input_bag='huge_lz4_chunk', output_bag='k'), 'not a readable mcap'),
    (dict(input_bag='non_expert', output_bag='l', model='FOLDER'), 'is a folder'),
    (dict(input_bag='non_expert', output_bag='m', model='HUGE'), 'before allocating'),
    (dict(input_bag='non_expert', output_bag='n', model='FAST'), 'samples'),
    # issue 19 item 7
    (dict(input_bag='non_expert', output_bag='baseline/sub'), 'inside the bag'),
    (dict(input_bag='non_expert', output_bag='line\nbreak'), 'control character'),
    (dict(input_bag='non_expert', output_bag='o', model='ZERO'), 'is a character device'),
    (dict(input_bag='non_expert', output_bag='p', model='FLAT'), 'span nothing'),
])
def test_bad_requests_are_refused_and_the_node_keeps_serving(translator, workspace, fields,
                                                              complaint):
    fields = dict(fields)
    fields['input_bag'] = str(workspace['bags'] / fields['input_bag'])
    if fields.get('model') in workspace['models']:
        fields['model'] = str(workspace['models'][fields['model']])
    answer = translator(**fields)
    assert not answer.success
    assert complaint in answer.message.lower(), answer.message
    assert not (workspace['out'] / fields['output_bag'].lstrip('/')).exists() or \
        fields['output_bag'] == ''
    # still serving, and refuses to overwrite what a good request wrote
    name = f'ok_{re.sub(r"[^A-Za-z0-9]", "_", fields["output_bag"].strip("./")) or "empty"}'
    good = translator(input_bag=str(workspace['bags'] / 'non_expert'), output_bag=name)
    assert good.success, good.message
    again = translator(input_bag=str(workspace['bags'] / 'non_expert'), output_bag=name)
    assert not again.success and 'refusing to overwrite' in again.message


@pytest.fixture(scope='module')
def ten_minutes(workspace):
    """A 10-minute recording at 1 kHz (600 000 samples): a long lesson."""
    t = np.arange(600_000) / 1000.0
    motion = Motion(t, np.c_[0.05 * np.sin(t), 0.05 * np.cos(1.3 * t), 0.01 * np.sin(5 * t)],
                    np.c_[np.sin(t), np.cos(t), 1.0 + np.sin(3 * t)])
    return write_motion(workspace['bags'] / 'ten_minutes', motion)


def test_a_ten_minute_recording_answers_in_a_few_times_its_reading_time(translator, workspace,
                                                               ten_minutes):
    """Linear in the recording: a few times what reading the bag takes on this machine now
    (~10 s idle, 30 s at load 7-13), where the full-rate O(N^2) DTW summary took hours."""
    started = time.monotonic()
    read_motion(ten_minutes)
    reading = time.monotonic() - started
    started = time.monotonic()
    answer = translator(input_bag=str(ten_minutes), output_bag='ten_minutes',
                        timeout=max(60.0, 20 * reading))
    elapsed = time.monotonic() - started
    assert answer.success, answer.message
    print(f'read in {reading:.1f} s, translated in {elapsed:.1f} s')
    assert elapsed < 10 * reading + 20, f'{elapsed:.0f} s, reading {reading:.0f} s'
    assert answer.num_samples == 600_000
    assert all(np.isfinite(s.dtw_to_input) and s.dtw_to_input >= 0 for s in answer.summary)
    assert len(read_motion(workspace['out'] / 'ten_minutes')) == 600_000
    again = translator(input_bag=str(workspace['bags'] / 'non_expert'), output_bag='after_long')
    assert again.success, again.message  # still serving


def test_motions_longer_than_max_duration_are_refused_before_reading(ros, workspace,
                                                                      ten_minutes):
    ros.add(TranslatorNode, parameter_overrides=[
        Parameter('model', value=str(workspace['model'])),
        Parameter('output_dir', value=str(workspace['out'])),
        Parameter('max_duration', value=300.0)])
    client = ros.node('translator_client').create_client(Translate, '/translator/translate')
    started = time.monotonic()
    answer = ros.call(client, Translate.Request(input_bag=str(ten_minutes), output_bag='capped'),
                      timeout=60)
    assert not answer.success and 'longer than max_duration (300 s)' in answer.message
    assert time.monotonic() - started < 5  # from metadata.yaml, not by reading 600 000 samples
    assert not (workspace['out'] / 'capped').exists()
    good = ros.call(client, Translate.Request(input_bag=str(workspace['bags'] / 'non_expert'),
                                              output_bag='capped_ok'), timeout=60)
    assert good.success, good.message


def _translator(ros, workspace, **params):
    values = dict(model=str(workspace['model']), output_dir=str(workspace['out']), **params)
    node = ros.add(TranslatorNode, parameter_overrides=[Parameter(k, value=v)
                                                         for k, v in values.items()])
    client = ros.node('translator_client').create_client(Translate, '/translator/translate')
    return node, client


def _motion(seconds, rate):
    t = np.arange(int(round(seconds * rate))) / rate
    return Motion(t, np.c_[0.05 * np.sin(t), 0.05 * np.cos(1.3 * t), 0.01 * np.sin(5 * t)],
                  np.c_[np.sin(t), np.cos(t), 1.0 + np.sin(3 * t)])


def test_inputs_beyond_the_bounds_are_refused_from_what_is_read(ros, workspace):
    """Issue 19 item 5: a metadata.yaml claiming 1 s got a bag past the duration check and the
    whole bag was read. The translator now refuses while reading, at the first message beyond
    max_duration (stamps) or max_messages (count), and a bag larger on disk than max_input_size
    before reading it; each bound has a ceiling a live set cannot exceed. The bounds are lowered
    here through their parameters, so a few-second bag stands for an hour."""
    node, client = _translator(ros, workspace, max_duration=2.0)
    liar = write_motion(workspace['bags'] / 'liar', _motion(5.0, 1000.0))
    metadata = liar / 'metadata.yaml'
    info = yaml.safe_load(metadata.read_text())
    info['rosbag2_bagfile_information']['duration']['nanoseconds'] = 1_000_000_000
    metadata.write_text(yaml.safe_dump(info))
    answer = ros.call(client, Translate.Request(input_bag=str(liar), output_bag='liar'), 60)
    assert not answer.success
    # stopped at the message 2 s in, not after reading all 5000
    assert re.search(r'more than max_duration \(2 s .*refused after reading 200\d messages',
                     answer.message), answer.message
    assert not (workspace['out'] / 'liar').exists()

    dense = write_motion(workspace['bags'] / 'dense', _motion(1.0, 10_000.0))  # 10 000 messages
    assert node.set_parameters([Parameter('max_messages', value=4000)])[0].successful
    answer = ros.call(client, Translate.Request(input_bag=str(dense), output_bag='dense'), 60)
    assert not answer.success
    assert 'more than max_messages (4,000; refused after reading 4,001' in answer.message, \
        answer.message

    assert node.set_parameters([Parameter('max_input_size', value=0.01)])[0].successful  # 10 kB
    answer = ros.call(client, Translate.Request(input_bag=str(dense), output_bag='big'), 60)
    assert not answer.success and 'more than max_input_size (0.01 MB)' in answer.message, \
        answer.message
    assert 'refused before reading' in answer.message

    for name, value in (('max_duration', MAX_DURATION_CEILING * 1.001),
                        ('max_messages', MAX_MESSAGES_CEILING + 1),
                        ('max_input_size', MAX_INPUT_SIZE_CEILING * 1.001)):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, name
        assert 'hard ceiling' in node.describe_parameter(name).description, name
    assert node.max_duration == 2.0 and node.max_messages == 4000

    for name, value in (('max_messages', 1_200_000), ('max_input_size', 1000.0),
                        ('max_duration', 600.0)):
        assert node.set_parameters([Parameter(name, value=value)])[0].successful
    answer = ros.call(client, Translate.Request(input_bag=str(dense), output_bag='dense_ok'), 60)
    assert answer.success, answer.message  # within the bounds as before


@pytest.fixture(scope='module')
def one_minute(workspace):
    """A 1-minute recording at 1 kHz: a request that takes seconds."""
    return write_motion(workspace['bags'] / 'one_minute', _motion(60.0, 1000.0))


def test_a_second_request_is_refused_busy_at_once_and_the_node_answers_meanwhile(ros, workspace,
                                                                                 one_minute):
    """Issue 19 item 5: a long translation held the node's only thread, every other request
    waiting for minutes. It now runs in a worker thread: a second ~/translate meanwhile is
    refused at once with 'busy', a parameter service is answered, and the first then answers."""
    node, client = _translator(ros, workspace)
    probe = ros.node('busy_probe')
    set_parameters = probe.create_client(SetParameters, '/translator/set_parameters')
    assert client.wait_for_service(timeout_sec=30) and set_parameters.wait_for_service(timeout_sec=30)
    started = time.monotonic()
    # one client: the two requests arrive in order, the first is taken first
    first = client.call_async(Translate.Request(input_bag=str(one_minute), output_bag='busy_1'))
    second = ros.call(client, Translate.Request(input_bag=str(workspace['bags'] / 'non_expert'),
                                                output_bag='busy_2'), 60)
    answered_second = time.monotonic()
    assert not first.done(), 'the second request was answered only after the first finished'
    assert not second.success and second.message.startswith('busy: translating'), second.message
    assert str(one_minute) in second.message
    assert not (workspace['out'] / 'busy_2').exists()
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=300.0)
    result = ros.call(set_parameters, SetParameters.Request(
        parameters=[ParameterMsg(name='max_duration', value=value)]), 60)
    assert result.results[0].successful
    assert not first.done(), 'the first finished before the parameter answer: not a test'
    wait_until(first.done, 120, what='the first translation')
    finished = time.monotonic()
    assert first.result().success, first.result().message
    assert first.result().num_samples == 60_000
    # the refusal took a small part of what the translation took (it used to wait for all of it)
    assert answered_second - started < 0.5 * (finished - started)
    assert node.max_duration == 300.0  # applied, from the next request
    again = ros.call(client, Translate.Request(input_bag=str(workspace['bags'] / 'non_expert'),
                                               output_bag='busy_2'), 60)
    assert again.success, again.message


def test_a_failed_write_leaves_no_output_and_the_name_can_be_retried(ros, workspace):
    """The translator in its own process, its files capped at 256 kB by the kernel (as a full
    disk would): the write fails, the half-written bag is removed, the same name then works."""
    t = np.arange(30_000) / 1000.0
    big = write_motion(workspace['bags'] / 'half_minute', Motion(
        t, np.c_[0.05 * np.sin(t), 0.05 * np.cos(t), 0 * t], np.c_[np.sin(t), 0 * t, 1 + 0 * t]))
    limit = 256 * 1024

    def capped():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the cap fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    out = workspace['root'] / 'capped_out'
    process = subprocess.Popen(
        [sys.executable, '-m', 'mo2mo_ros.nodes.translator', '--ros-args',
         '-p', f'model:={workspace["model"]}', '-p', f'output_dir:={out}'],
        preexec_fn=capped, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        client = ros.node('probe').create_client(Translate, '/translator/translate')
        answer = ros.call(client, Translate.Request(input_bag=str(big), output_bag='retry'),
                          timeout=60)
        assert not answer.success and 'File too large' in answer.message, answer.message
        assert not (out / 'retry').exists()
        again = ros.call(client, Translate.Request(input_bag=str(workspace['bags'] / 'non_expert'),
                                                   output_bag='retry'), timeout=60)
        assert again.success, again.message
        assert len(read_motion(out / 'retry')) == len(workspace['non_expert'])
    finally:
        process.send_signal(signal.SIGINT)
        try:
            output, _ = process.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            output, _ = process.communicate()
    assert process.returncode == 0, output
