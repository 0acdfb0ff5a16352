"""translators/gan/stroke_features: the generator's stroke-aware conditioning channels (config
.stroke_features), from the input motion alone; real torch, small windows, a few epochs."""
import numpy as np
import pytest
import torch

from mo2mo_ros.translators.gan import networks
from mo2mo_ros.translators.gan.config import load_config
from mo2mo_ros.translators.gan.dataset import build_paired_dataset
from mo2mo_ros.translators.gan.stroke_features import (ENDINGS, FEATURE_CHANNELS, feature_count,
                                                intended_ending, stroke_features)
from mo2mo_ros.translators.gan.trainer import train
from mo2mo_ros.translators.gan.translate import Translator
from mo2mo_ros.operator.planner import plan_writing
from mo2mo_ros.evaluation import segment_strokes

from synthetic_strokes import demonstrations

torch.set_num_threads(1)

SMALL = dict(window=64, train_window_step=16, translate_window_step=16, ngf=8, ndf=8,
             unet_levels=4, n_layers_d=2, batch_size=8, lr=1e-3, epochs=3, epochs_decay=1,
             device='cpu')
#: config/evaluation.yaml's training characters
TRAINING = ('ei', '水', '大', '日', '土')


def _path(*legs, step=0.0005):
    """An (N, 2) polyline through the points of legs, a sample every `step` metres."""
    points = [np.asarray(p, float) for p in legs]
    out = [points[0][None]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(2, int(np.linalg.norm(b - a) / step))
        out.append(a + (b - a) * np.linspace(0, 1, n)[1:, None])
    return np.concatenate(out)


def test_the_ending_a_stroke_is_meant_to_have_is_read_from_its_geometry():
    assert intended_ending(_path((0, 0), (0.06, 0.002))) == 'tome'            # a horizontal
    assert intended_ending(_path((0, 0), (0, -0.07))) == 'tome'               # a vertical
    assert intended_ending(_path((0, 0), (0.007, -0.008))) == 'tome'          # a dot
    # a vertical whose end hooks up-left by a 4 mm stub (a non-expert's hane), then dwells
    hook = _path((0, 0), (0, -0.06), (-0.003, -0.0575))
    dwell = hook[-1] + 1e-4 * np.random.default_rng(0).standard_normal((30, 2))
    assert intended_ending(np.concatenate([hook, dwell])) == 'hane'
    assert intended_ending(_path((0, 0), (0, -0.06))) == 'tome'               # without it
    assert intended_ending(_path((0, 0), (-0.035, -0.04))) == 'harai'         # falling left
    assert intended_ending(_path((0, 0), (0.035, -0.03))) == 'harai'          # falling right
    assert intended_ending(_path((0, 0), (0.03, 0.02))) == 'harai'            # rising right
    assert intended_ending(np.zeros((5, 2))) == 'tome'                        # never moved


def test_planned_training_characters_endings_are_recognised_from_the_non_experts_strokes():
    """Validated where the thresholds were chosen: the non-expert's planned strokes (its harai
    cut short and stopped, its hane a stub) of the five training characters, against the
    endings the characters' strokes are meant to have."""
    right = total = 0
    for character in TRAINING:
        for seed in (1, 2):
            plan = plan_writing(character, 'non_expert', seed=seed)
            motion = plan.as_ideal_motion().resampled(100.0)
            strokes = segment_strokes(motion)
            assert len(strokes) == len(plan.strokes), character
            for found, planned in zip(strokes, plan.strokes):
                total += 1
                right += intended_ending(motion.position[found.start:found.end, :2]) \
                    == planned.ending
    assert right / total >= 0.85, (right, total)


def test_features_are_contact_phase_and_ending_of_the_inputs_own_strokes():
    _, non_experts = demonstrations(n_expert=1, n_non_expert=1, expert_s=1.6, seed=0)
    motion = non_experts[0].resampled(100.0)
    channels = motion.channels()
    strokes = segment_strokes(motion)
    assert len(strokes) >= 2
    features = stroke_features(channels, 100.0, 'phase_ending')
    assert features.shape == (len(motion), 5) and 0 <= features.min() and features.max() <= 1
    contact = np.zeros(len(motion), bool)
    for stroke in strokes:
        for a, b in stroke.contacts:
            contact[a:b] = True
        phase = features[stroke.start:stroke.end, 1]
        assert phase[0] == 0 and phase[-1] == 1 and np.all(np.diff(phase) > 0)
        ending = features[stroke.start:stroke.end, 2:]
        assert np.all(ending.sum(axis=1) == 1)      # one ending per stroke, all along it
        assert ENDINGS[int(ending[0].argmax())] == intended_ending(
            channels[stroke.start:stroke.end, :2])
    np.testing.assert_array_equal(features[:, 0] == 1, contact)
    before = slice(0, strokes[0].start)             # in the air before the first stroke
    assert not features[before].any()
    np.testing.assert_array_equal(stroke_features(channels, 100.0, 'phase'), features[:, :2])
    assert stroke_features(channels, 100.0, 'none').shape == (len(motion), 0)
    with pytest.raises(ValueError, match='stroke_features'):
        feature_count('hooks')
    with pytest.raises(ValueError, match='stroke_features'):
        load_config(overrides={**SMALL, 'stroke_features': 'hooks'})


@pytest.mark.parametrize('timeline', ['input', 'expert'])
def test_a_model_conditioned_on_the_stroke_trains_keeps_it_and_translates(tmp_path, timeline):
    experts, non_experts = demonstrations(n_expert=2, n_non_expert=3, expert_s=1.6, seed=0)
    config = load_config(overrides={**SMALL, 'timeline': timeline,
                                    'stroke_features': 'phase_ending'})
    generated = 7 if timeline == 'expert' else 6
    dataset = build_paired_dataset(experts, non_experts, config)
    # the features condition only: the input carries them after the motion, the target not
    assert dataset.inputs.shape[1] == generated + FEATURE_CHANNELS['phase_ending']
    assert dataset.targets.shape[1] == generated
    contact = dataset.inputs[:, generated]
    assert set(torch.unique(contact).tolist()) == {0.0, 1.0}
    dataset.rewarp(np.random.default_rng(1))        # time-warped, they are warped with it
    assert dataset.inputs.shape[1] == generated + 5 and dataset.targets.shape[1] == generated
    netG, netD = networks.define_G(config), networks.define_D(config)
    assert netG(dataset.inputs[:2]).shape == dataset.targets[:2].shape
    assert len(netD(dataset.inputs[:2], dataset.targets[:2])) == 2
    result = train(experts, non_experts, config.replace(epochs=2, epochs_decay=0), tmp_path,
                   progress=False)
    model = Translator.load(result.checkpoint_path)
    assert model.config.stroke_features == 'phase_ending'   # the checkpoint's copy
    out = model.translate(non_experts[0])
    assert out.is_finite() and out.channels().shape[1] == 6
    # the generator reads them: the same input with its features blanked comes out otherwise
    netG.load_state_dict(model.netG.state_dict())
    netG.eval()
    window = dataset.inputs[:4]
    blank = window.clone()
    blank[:, generated:] = 0
    with torch.inference_mode():
        assert (netG(window) - netG(blank)).abs().max() > 1e-4
