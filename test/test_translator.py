"""The translator node over ROS: a bag in, a replayable bag out; every bad request refused.

A small model is trained here (seconds) on synthetic demonstrations, as `train` would.
"""
import pickle

import numpy as np
import pytest
from rclpy.parameter import Parameter
import torch

from mo2mo_msgs.srv import Translate
from mo2mo_ros.core.bag_io import (ROBOT_STATE_TYPE, BagWriter, encode_robot_state, qos_profile,
                                   read_labels, read_motion, write_motion)
from mo2mo_ros.core.gan.checkpoint import file_sha256
from mo2mo_ros.core.gan.config import load_config
from mo2mo_ros.core.gan.trainer import train
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.nodes.translator import TranslatorNode

from synthetic_strokes import demonstrations
from test_bag_io import read_with_rosbags, typestore  # noqa: F401 (fixture)

torch.set_num_threads(1)
SMALL = dict(window=64, train_window_step=16, translate_window_step=16, ngf=8, ndf=8,
             unet_levels=4, n_layers_d=2, batch_size=8, lr=1e-3, epochs=2, epochs_decay=0,
             device='cpu')


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    root = tmp_path_factory.mktemp('translator')
    experts, novices = demonstrations(n_expert=2, n_non_expert=3, expert_s=1.6, seed=0)
    result = train(experts, novices, load_config(overrides=SMALL), root / 'gan', progress=False)
    novice = novices[-1]
    bags = root / 'bags'
    write_motion(bags / 'novice', novice, custom_data={'skill': 'non-expert', 'task': 'synthetic'})
    write_motion(bags / 'other_topic', novice, topic='/something/else')
    short = Motion(novice.t[:20], novice.position[:20], novice.force[:20])
    write_motion(bags / 'short', short)
    # a sensor glitch: NaN in one sample (write_motion refuses NaN, so write it raw)
    with BagWriter(bags / 'nan') as bag:
        bag.add_topic('/motion/leader', ROBOT_STATE_TYPE, [qos_profile()])
        for k, stamp in enumerate(np.round(novice.t * 1e9).astype(np.int64)):
            position = [np.nan, 0, 0] if k == 10 else novice.position[k]
            bag.write('/motion/leader', encode_robot_state(stamp, position, [0, 0, 0],
                                                           novice.force[k]), int(stamp), int(stamp))
    corrupt = bags / 'corrupt'
    corrupt.mkdir()
    (corrupt / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed')
    evil = root / 'evil.safetensors'
    evil.write_bytes(pickle.dumps({'__reduce__': 'os.system'}))
    return {'root': root, 'bags': bags, 'model': result.checkpoint_path, 'novice': novice,
            'evil': evil, 'out': root / 'out'}


@pytest.fixture
def translator(ros, workspace):
    ros.add(TranslatorNode, parameter_overrides=[
        Parameter('model', value=str(workspace['model'])),
        Parameter('output_dir', value=str(workspace['out']))])
    client = ros.node('translator_client').create_client(Translate, '/translator/translate')
    return lambda **fields: ros.call(client, Translate.Request(**fields), timeout=60)


def test_translates_a_bag_into_a_replayable_bag(translator, workspace, typestore):  # noqa: F811
    answer = translator(input_bag=str(workspace['bags'] / 'novice'), output_bag='generated')
    assert answer.success, answer.message
    out = workspace['out'] / 'generated'
    assert answer.output_bag == str(out)
    novice = workspace['novice']
    assert answer.num_samples == len(novice)
    assert [s.axis for s in answer.summary] == ['x', 'y', 'z', 'fx', 'fy', 'fz']
    assert all(np.isfinite(s.dtw_to_input) for s in answer.summary)

    counts, messages = read_with_rosbags(typestore, out)     # an independent reader
    assert counts == {'/motion/leader': len(novice)}
    first = messages['/motion/leader'][0][1]
    assert first.__msgtype__ == 'mo2mo_msgs/msg/RobotState'
    generated = read_motion(out)                            # what the replay action loads
    assert len(generated) == len(novice) and generated.is_finite()
    np.testing.assert_allclose(generated.t, novice.t - novice.t[0], atol=1e-6)
    labels = read_labels(out)
    assert labels['skill'] == 'generated'
    assert labels['model_sha256'] == file_sha256(workspace['model'])
    assert labels['source_bag'].endswith('novice')


@pytest.mark.parametrize('fields, complaint', [
    (dict(input_bag='missing', output_bag='a'), 'no bag'),
    (dict(input_bag='corrupt', output_bag='b'), 'corrupt'),
    (dict(input_bag='other_topic', output_bag='c'), 'no topic'),
    (dict(input_bag='short', output_bag='d'), 'shorter than one model window'),
    (dict(input_bag='nan', output_bag='e'), 'nan'),
    (dict(input_bag='novice', output_bag='../escaped'), 'outside the allowed directory'),
    (dict(input_bag='novice', output_bag='/tmp/anywhere'), 'outside the allowed directory'),
    (dict(input_bag='novice', output_bag=''), 'output_bag is empty'),
    (dict(input_bag='novice', output_bag='f', model='/no/such/model.safetensors'), 'does not exist'),
    (dict(input_bag='novice', output_bag='g', model='EVIL'), 'not usable'),
])
def test_bad_requests_are_refused_and_the_node_keeps_serving(translator, workspace, fields,
                                                              complaint):
    fields = dict(fields)
    fields['input_bag'] = str(workspace['bags'] / fields['input_bag'])
    if fields.get('model') == 'EVIL':
        fields['model'] = str(workspace['evil'])
    answer = translator(**fields)
    assert not answer.success
    assert complaint in answer.message.lower(), answer.message
    assert not (workspace['out'] / fields['output_bag'].lstrip('/')).exists() or \
        fields['output_bag'] == ''
    # still serving, and refuses to overwrite what a good request wrote
    name = f'ok_{fields["output_bag"].strip("./").replace("/", "_") or "empty"}'
    good = translator(input_bag=str(workspace['bags'] / 'novice'), output_bag=name)
    assert good.success, good.message
    again = translator(input_bag=str(workspace['bags'] / 'novice'), output_bag=name)
    assert not again.success and 'refusing to overwrite' in again.message
