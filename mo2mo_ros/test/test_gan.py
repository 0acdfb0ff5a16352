"""The translation GAN, ROS-free: networks, dataset, training, checkpoints, translation.

Small windows (64 samples), thin networks and a few epochs keep the file at seconds on one core.
"""
import json
import os
import pickle
import struct
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from mo2mo_ros.translators.gan import networks
from mo2mo_ros.translators.gan.checkpoint import load_checkpoint, load_generator, save_checkpoint
from mo2mo_ros.translators.gan.config import load_config
from mo2mo_ros.translators.gan.dataset import (PACE_SCALE, ShapeMap, align_onto, alignment_map,
                                        build_paired_dataset, pace_of, pair_with_experts,
                                        random_time_warp, stroke_heading, turn_lateral_force)
from mo2mo_ros.translators.gan.model import Pix2Pix1d
from mo2mo_ros.translators.gan.trainer import LAST_CHECKPOINT, train
from mo2mo_ros.translators.gan.translate import Translator, retime
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.tools.scoring import GENERATED

from synthetic_strokes import demonstrations

torch.set_num_threads(1)

SMALL = dict(window=64, train_window_step=16, translate_window_step=16, ngf=8, ndf=8,
             unet_levels=4, n_layers_d=2, batch_size=8, lr=1e-3, epochs=3, epochs_decay=1,
             device='cpu')


@pytest.fixture(scope='module')
def config():
    return load_config(overrides=SMALL)


@pytest.fixture(scope='module')
def demos():
    return demonstrations(n_expert=2, n_non_expert=3, expert_s=1.6, seed=0)


@pytest.fixture(scope='module')
def trained(tmp_path_factory, config, demos):
    experts, non_experts = demos
    return train(experts, non_experts, config.replace(epochs=12, epochs_decay=2),
                 tmp_path_factory.mktemp('run'), progress=False)


# --- networks -------------------------------------------------------------------------------

def test_generator_and_discriminator_shapes(config):
    netG = networks.define_G(config)
    x = torch.rand(2, 6, 64)
    y = netG(x)
    assert y.shape == (2, 6, 64) and 0 <= y.min() and y.max() <= 1  # sigmoid output
    assert netG(torch.rand(2, 6, 70)).shape == (2, 6, 70)  # padded to 2^levels and cropped

    joint = networks.define_D(config.replace(force_aware=False))
    split = networks.define_D(config.replace(force_aware=True, split_discriminator=True))
    assert [h for h in joint.heads] == [(0, 1, 2, 3, 4, 5)]
    assert split.heads == ((0, 1, 2), (3, 4, 5))
    for net in (joint, split):
        outputs = net(x, y)
        assert len(outputs) == len(net.heads)
        assert all(o.shape[:2] == (2, 1) and o.shape[2] > 1 for o in outputs)  # patch logits


def test_residual_generator_starts_as_the_identity(config):
    x = 0.1 + 0.8 * torch.rand(2, 6, 64)
    residual = networks.define_G(config.replace(residual_generator=True)).eval()
    plain = networks.define_G(config.replace(residual_generator=False,
                                              correction_smoothing_s=0.0)).eval()
    assert (residual(x) - x).abs().max() < 0.05          # learns a correction of the input
    assert (plain(x) - 0.5).abs().max() < 0.05           # paper: rebuilds from sigmoid(~0)
    assert (plain(x) - x).abs().max() > 0.3
    assert 0 <= residual(x * 3 - 1).min() and residual(x * 3 - 1).max() <= 1  # out of range in


def test_generators_by_name_behind_one_translator_interface(tmp_path, config, demos):
    from mo2mo_ros.translators.gan.config import GENERATOR_NAMES
    from mo2mo_ros.translators import MotionTranslator
    from mo2mo_ros.tools.transfer import NearestExpertCopy
    assert set(networks.GENERATORS) == set(GENERATOR_NAMES)
    x = 0.1 + 0.8 * torch.rand(2, 6, 70)
    resnet = networks.define_G(config.replace(generator='resnet', residual_generator=True)).eval()
    assert isinstance(resnet, networks.ResnetGenerator1d)
    assert resnet(x).shape == x.shape and (resnet(x) - x).abs().max() < 0.05   # identity start
    plain = networks.define_G(config.replace(generator='resnet', residual_generator=False,
                                              correction_smoothing_s=0.0))
    assert 0 <= plain(x).min() and plain(x).max() <= 1
    with pytest.raises(ValueError, match='generator must be one of'):
        config.replace(generator='transformer')
    experts, non_experts = demos
    result = train(experts, non_experts, config.replace(generator='resnet', epochs=1, epochs_decay=0),
                   tmp_path, progress=False)
    for translator in (Translator.load(result.checkpoint_path), NearestExpertCopy(experts, config)):
        assert isinstance(translator, MotionTranslator)
        out = translator.translate(non_experts[0])
        assert len(out) == len(non_experts[0]) and np.isfinite(out.channels()).all()


def test_resize_convolution_generator(config):
    linear = networks.define_G(config.replace(upsampling='linear'))
    assert not any(isinstance(m, torch.nn.ConvTranspose1d) for m in linear.modules())
    x = torch.rand(2, 6, 70)
    assert linear(x).shape == (2, 6, 70)
    with pytest.raises(ValueError, match='upsampling'):
        config.replace(upsampling='cubic')


def test_weights_start_normal_002(config):
    netG = networks.define_G(config.replace(ngf=32))
    weights = torch.cat([m.weight.flatten() for m in netG.modules()
                         if isinstance(m, (torch.nn.Conv1d, torch.nn.ConvTranspose1d))])
    assert abs(weights.std().item() - 0.02) < 0.002 and abs(weights.mean().item()) < 0.002


def test_generator_uses_dropout_as_noise(config):
    netG = networks.define_G(config.replace(dropout_levels=3)).train()
    x = torch.rand(1, 6, 64)
    assert not torch.equal(netG(x), netG(x))
    netG.eval()
    assert torch.equal(netG(x), netG(x))


def test_ablation_switch_resolves_to_the_paper_setup(config):
    paper = config.replace(force_aware=False)
    assert paper.effective_force_scaling == 'input'
    assert paper.effective_lambda_l1_force == paper.lambda_l1
    assert paper.effective_split_discriminator is False
    improved = config.replace(force_aware=True)
    assert improved.effective_force_scaling == improved.force_scaling
    assert improved.effective_lambda_l1_force == improved.lambda_l1_force


def test_config_rejects_unknown_and_bad_values(tmp_path):
    with pytest.raises(ValueError, match='unknown'):
        load_config(overrides={'lamda_l1': 10})
    with pytest.raises(ValueError, match='norm'):
        load_config(overrides={'norm': 'group'})
    bad = tmp_path / 'gan.yaml'
    bad.write_text('window: 800\n')
    with pytest.raises(ValueError, match='missing'):
        load_config(bad)
    # a command line's --set: values read as YAML, and checked as the file's are
    from mo2mo_ros.translators.gan.config import parse_overrides
    overrides = parse_overrides(['timeline=expert', 'pace_smoothing_s=0.2', 'lambda_jerk=0'])
    assert overrides == {'timeline': 'expert', 'pace_smoothing_s': 0.2, 'lambda_jerk': 0}
    config = load_config(overrides=overrides)
    assert config.timeline == 'expert' and config.pace_smoothing_s == 0.2
    with pytest.raises(ValueError, match="KEY=VALUE, not 'timeline'"):
        parse_overrides(['timeline'])
    with pytest.raises(ValueError, match='xy_source'):
        load_config(overrides=parse_overrides(['xy_source=generator']))
    with pytest.raises(ValueError, match='path_speed_smoothing_s'):
        load_config(overrides={'path_speed_smoothing_s': -1})


def test_discriminator_is_frozen_during_the_generator_step(config, demos):
    dataset = build_paired_dataset(*demos, config)
    model = Pix2Pix1d(config)
    model.set_input({'A': dataset.inputs[:4], 'B': dataset.targets[:4]})
    d_before = [p.detach().clone() for p in model.netD.parameters()]
    model.optimize_parameters()
    d_after_step = [p.detach().clone() for p in model.netD.parameters()]
    assert any(not torch.equal(a, b) for a, b in zip(d_before, d_after_step))  # D did learn
    # A further G update must leave D exactly as it is.
    model.forward()
    model.set_requires_grad(model.netD, False)
    model.optimizer_G.zero_grad()
    model.backward_G()
    model.optimizer_G.step()
    assert all(torch.equal(a, p) for a, p in zip(d_after_step, model.netD.parameters()))


# --- dataset --------------------------------------------------------------------------------

def test_pairing_picks_the_matching_expert_and_aligns_onto_the_non_expert(config, demos):
    experts, non_experts = demos
    far = Motion(experts[0].t, experts[0].position + [0.05, 0.05, 0], experts[0].force)
    pairs = pair_with_experts(non_experts, [far, experts[0]])
    assert [p.expert_index for p in pairs] == [1, 1, 1]
    aligned = align_onto(non_experts[0], experts[0])
    assert len(aligned) == len(non_experts[0]) and np.array_equal(aligned.t, non_experts[0].t)
    # Aligned onto the non-expert's pace, the expert's xy follows the non-expert's closely.
    misfit_aligned = np.abs(aligned.position[:, :2] - non_experts[0].position[:, :2]).mean()
    n = len(experts[0])
    misfit_clock = np.abs(experts[0].position[:, :2] - non_experts[0].position[:n, :2]).mean()
    assert misfit_aligned < 0.2 * misfit_clock


def test_pairing_with_every_expert(config, demos):
    experts, non_experts = demos
    far = Motion(experts[0].t, experts[0].position + [0.05, 0.05, 0], experts[0].force,
                 dict(experts[0].labels))   # same task
    pairs = pair_with_experts(non_experts, [far, experts[0]], pairing='all')
    assert [(p.non_expert_index, p.expert_index) for p in pairs] == [
        (0, 1), (0, 0), (1, 1), (1, 0), (2, 1), (2, 0)]    # nearest first
    assert len(build_paired_dataset(experts, non_experts, config.replace(pairing='all'))) \
        == len(experts) * len(build_paired_dataset(experts, non_experts,
                                                   config.replace(pairing='nearest')))


def test_pairing_stays_within_a_task(demos):
    experts, non_experts = demos
    def labelled(motion, task):
        return Motion(motion.t, motion.position, motion.force, {**motion.labels, 'task': task})
    # the other character's expert is the nearer one, yet each non-expert keeps to its own task
    mine, other = labelled(experts[1], 'ju'), labelled(experts[0], 'ei')
    tasks = ['ju', 'ju', 'ei']
    pairs = pair_with_experts([labelled(m, t) for m, t in zip(non_experts, tasks)], [mine, other],
                              pairing='all')
    assert [(p.non_expert_index, p.expert_index) for p in pairs] == [(0, 0), (1, 0), (2, 1)]
    # unlabelled (or no expert of its task): every expert, as before
    assert len(pair_with_experts(non_experts[:1], [mine, other], pairing='all')) == 2


def test_smoothed_alignment_recovers_a_time_warp_without_steps():
    # `fast` is `slow` played 1.7x faster: aligned back onto slow, it should be slow again.
    t_slow = np.arange(0, 6, 0.01)
    shape = lambda t: np.stack([np.sin(t), np.cos(0.7 * t), 0.01 * np.sin(2 * t)], 1) * 0.05
    slow = Motion(t_slow, shape(t_slow), shape(t_slow) * 40)
    t_fast = np.arange(0, 6 / 1.7, 0.01)
    fast = Motion(t_fast, shape(1.7 * t_fast), shape(1.7 * t_fast) * 40)
    steps = align_onto(slow, fast)
    smooth = align_onto(slow, fast, smoothing=9)
    error = lambda m: np.sqrt(np.mean((m.position - slow.position) ** 2))
    roughness = lambda m: np.abs(np.diff(m.force, 2, axis=0)).max()
    assert error(smooth) < 0.5 * error(steps) and error(smooth) < 5e-5   # 0.05 mm rms
    assert roughness(smooth) < 0.2 * roughness(steps)   # the staircase is gone
    assert np.array_equal(smooth.t, slow.t)


def test_time_warp_keeps_pairs_aligned_and_is_reproducible(config, demos):
    positions = random_time_warp(500, 0.2, 100.0, np.random.default_rng(1))
    assert positions[0] == 0 and positions[-1] == 499 and np.all(np.diff(positions) > 0)
    experts, non_experts = demos
    warped = config.replace(time_warp=0.2)
    dataset = build_paired_dataset(experts, non_experts, warped)
    # a pair whose target is its input must stay so: one warp for both sides
    dataset.sequences = [(a, a.copy()) for a, _ in dataset.sequences]
    dataset.rewarp(np.random.default_rng(7))
    assert torch.equal(dataset.inputs, dataset.targets)
    first = dataset.inputs.clone()
    dataset.rewarp(np.random.default_rng(7))
    assert torch.equal(first, dataset.inputs)
    dataset.rewarp(np.random.default_rng(8))
    assert first.shape != dataset.inputs.shape or not torch.equal(first, dataset.inputs)


def test_pace_is_the_experts_clock_along_the_input_and_retime_replays_it():
    # `slow` is `fast` played at 1/1.7 of its speed, with a 1 s stop in the middle: along slow,
    # the expert (fast) advances 1/1.7 samples per sample, and none while slow stops
    rate = 100.0
    t_fast = np.arange(0, 4, 0.01)
    shape = lambda t: np.stack([np.sin(t), np.cos(0.7 * t), 0.01 * np.sin(2 * t)], 1) * 0.05
    fast = Motion(t_fast, shape(t_fast), shape(t_fast) * 40)
    clock = np.concatenate([np.linspace(0, 2, int(1.7 * 200), endpoint=False),
                            np.full(100, 2.0), np.linspace(2, 4, int(1.7 * 200))])
    slow = Motion(np.arange(len(clock)) / rate, shape(clock), shape(clock) * 40)
    *_, index = alignment_map(slow, fast, smoothing=9)
    pace = pace_of(index, rate)
    moving = np.r_[50:290, 490:730]
    assert abs(np.median(pace[moving]) - 1 / 1.7) < 0.05
    assert np.median(pace[350:430]) < 0.05                      # the stop: the expert went on
    assert 0 <= pace.min() and pace.max() <= PACE_SCALE
    # replayed on the expert's clock, the slow motion is the fast one again, stop dropped
    retimed = retime(slow.channels(), pace, rate)
    assert abs(len(retimed) - len(fast)) < 0.03 * len(fast)
    fast_again = Motion.from_channels(np.arange(len(retimed)) / rate, retimed)
    error = np.sqrt(np.mean((fast_again.at_times(t_fast).position - fast.position) ** 2))
    assert error < 0.002                                           # 2 mm rms on a 5 cm path
    # pace 0.5 everywhere: half as long; pace 0 is still a clock that runs forward
    assert abs(len(retime(slow.channels(), np.full(len(slow), 0.5), rate)) - len(slow) / 2) <= 1
    assert len(retime(slow.channels(), np.zeros(len(slow)), rate)) >= 2


def test_along_path_keeps_the_path_and_smooths_the_speed_along_it():
    """A square corner walked at a flickering speed: along_path's points lie on the path (the
    corner is not cut) and their speed flickers far less; smoothing 0 is the arc length as
    reached."""
    from mo2mo_ros.translators.gan.translate import along_path, arc_length
    side = np.linspace(0.0, 0.02, 201)
    path = np.vstack([np.c_[side, 0 * side], np.c_[0 * side[1:] + 0.02, side[1:]]])
    rng = np.random.default_rng(0)
    speed = 1e-4 * (1 + 0.8 * np.sign(rng.standard_normal(300)))       # m per sample, flickering
    reached = np.minimum(np.cumsum(speed), arc_length(path)[-1])
    plain, smooth = along_path(path, reached, 0.0), along_path(path, reached, 10.0)
    corner = np.array([0.02, 0.0])
    for points in (plain, smooth):       # every point on one of the two sides
        on_side = np.minimum(np.abs(points[:, 1]), np.abs(points[:, 0] - 0.02))
        assert on_side.max() < 1e-9
    # (the chord between the two points either side of the corner is shorter than the walk)
    np.testing.assert_allclose(arc_length(plain)[-1], reached[-1] - reached[0], rtol=5e-3)
    assert np.linalg.norm(smooth - corner, axis=1).min() < 2e-4        # passes the corner
    flicker = lambda p: np.std(np.diff(np.linalg.norm(np.diff(p, axis=0), axis=1)))  # noqa: E731
    assert flicker(smooth[20:-20]) < 0.2 * flicker(plain[20:-20])
    # with breaks (the brush lifts there), the smoothed arc is exact at each: a stop stays put
    breaks = [100, 180]
    reached[100:180] = reached[100]                                    # still from 100 to 179
    pinned = along_path(path, reached, 10.0, breaks)
    for k in (0, 99, 100, 179, 180, 299):
        np.testing.assert_allclose(pinned[k], plain_at(path, reached[k]), atol=1e-12)
    np.testing.assert_allclose(pinned[100:180], pinned[[100]].repeat(80, 0), atol=1e-12)


def plain_at(path, arc):
    from mo2mo_ros.translators.gan.translate import along_path
    return along_path(path, np.array([arc]), 0.0)[0]


def test_expert_timeline_trains_the_pace_and_translates_onto_the_experts_clock(tmp_path, config,
                                                                               demos):
    experts, non_experts = demos   # non-experts 1.3x slower
    timed = config.replace(timeline='expert')
    dataset = build_paired_dataset(experts, non_experts, timed)
    assert dataset.inputs.shape[1] == dataset.targets.shape[1] == 7
    assert torch.allclose(dataset.inputs[:, 6], torch.tensor(1 / PACE_SCALE))   # identity pace
    assert 0.6 < float(dataset.targets[:, 6].mean()) * PACE_SCALE < 0.95  # expert 1.3x faster
    dataset.rewarp(np.random.default_rng(3))                                      # warped too
    assert dataset.inputs.shape[1] == 7
    result = train(experts, non_experts, timed.replace(epochs=12, epochs_decay=2), tmp_path,
                   progress=False)
    model = Translator.load(result.checkpoint_path)
    assert model.config.timeline == 'expert'
    non_expert = non_experts[-1]
    out = model.translate(non_expert)
    assert out.labels['timeline'] == 'expert' and out.t[0] == non_expert.t[0]
    assert np.allclose(np.diff(out.t), np.diff(non_expert.t).mean())   # the input's sample rate
    expert_s = np.mean([m.duration for m in experts])
    # an expert's duration, not the input's
    assert abs(out.duration - expert_s) < 0.5 * abs(non_expert.duration - expert_s)
    assert np.isfinite(out.channels()).all()
    # xy_source 'input': the path is the input's, replayed on the expert's clock (every sample
    # on the input's 100 Hz polyline); a smoothed pace replays it as long as the pace says
    own = Translator(model.netG, model.config.replace(xy_source='input', pace_smoothing_s=0.2,
                                                      path_speed_smoothing_s=0.1, xy_smoothing_s=0.0),
                     model.normaliser).translate(non_expert)
    path = non_expert.resampled(timed.sample_rate_hz).position[:, :2]
    step = np.linalg.norm(np.diff(path, axis=0), axis=1).max()
    nearest = np.linalg.norm(own.position[:, None, :2] - path[None], axis=2).min(axis=1)
    n = min(len(own), len(out))
    assert nearest.max() <= step and np.abs(own.position[:n, :2] - out.position[:n, :2]).max() > 1e-4
    assert abs(own.duration - out.duration) < 0.1 * out.duration
    # xy_smoothing_s low-passes the x-y on the output's clock, last: less jerk, the rest as it was,
    # and no point farther from where it was than the speed times the Gaussian's mean |offset|
    rounded = Translator(model.netG, model.config.replace(
        xy_source='input', pace_smoothing_s=0.2, path_speed_smoothing_s=0.1, xy_smoothing_s=0.03),
        model.normaliser).translate(non_expert)
    np.testing.assert_allclose(rounded.channels()[:, 2:], own.channels()[:, 2:], atol=1e-12)
    at_rate = [m.resampled(timed.sample_rate_hz).position[:, :2] for m in (own, rounded)]
    jerk = [np.linalg.norm(np.diff(xy, 3, axis=0), axis=1).mean() for xy in at_rate]
    assert jerk[1] < 0.7 * jerk[0], jerk
    speed = np.linalg.norm(np.diff(at_rate[0], axis=0), axis=1).max() * timed.sample_rate_hz
    moved = np.linalg.norm(rounded.position[:, :2] - own.position[:, :2], axis=1).max()
    assert 0 < moved <= speed * 0.03 * np.sqrt(2 / np.pi) + step
    # the paper's setup stays: timeline input keeps the input's stamps
    plain = Translator.load(train(experts, non_experts, config.replace(epochs=1, epochs_decay=0),
                                  tmp_path / 'input', progress=False).checkpoint_path)
    generated = plain.translate(non_expert)
    assert generated.t.tolist() == non_expert.t.tolist()
    kept = Translator(plain.netG, plain.config.replace(xy_source='input', xy_smoothing_s=0.0),
                      plain.normaliser).translate(non_expert)   # the input's x-y, G's z and force
    np.testing.assert_allclose(kept.position[:, :2], non_expert.resampled(timed.sample_rate_hz)
                               .at_times(non_expert.t).position[:, :2], atol=1e-12)
    np.testing.assert_allclose(kept.channels()[:, 2:], generated.channels()[:, 2:], atol=1e-12)
    assert np.abs(kept.position[:, :2] - generated.position[:, :2]).max() > 1e-5


def test_lateral_force_from_dynamics_recovers_mass_damping_and_friction(tmp_path, config, demos):
    from mo2mo_ros.translators.gan.dynamics import LateralForce, features
    rate = 100.0
    t = np.arange(0, 6, 1 / rate)
    xy = 0.04 * np.stack([np.sin(1.3 * t), np.sin(0.9 * t + 1)], 1)
    fz = -2.0 - np.sin(t)
    channels = np.column_stack([xy, np.zeros(len(t)), np.zeros((len(t), 2)), fz])
    channels[:, 3:5] = features(channels, rate) @ np.array([1.9, 0.4, 0.2])
    fitted = LateralForce.fit([channels], rate)
    assert np.allclose(fitted.coefficients, [1.9, 0.4, 0.2], rtol=1e-6) and fitted.r2 > 0.999
    assert np.allclose(fitted.apply(channels * [1, 1, 1, 0, 0, 1], rate), channels)
    with pytest.raises(ValueError, match='3 finite'):
        LateralForce.from_dict({'coefficients': [1.0, float('nan'), 0.0]})
    # fitted on the training experts, kept in the checkpoint, applied to what is generated
    experts, non_experts = demos
    result = train(experts, non_experts, config.replace(epochs=1, epochs_decay=0,
                                                    lateral_force='dynamics'), tmp_path,
                   progress=False)
    model = Translator.load(result.checkpoint_path)
    assert model.normaliser.lateral_force is not None
    out = model.translate(non_experts[0]).resampled(rate)
    assert np.allclose(out.force[5:-5, :2], model.normaliser.lateral_force.predict(
        out.channels(), rate)[5:-5], atol=0.2)


def test_dataset_windows(config, demos):
    experts, non_experts = demos
    dataset = build_paired_dataset(experts, non_experts, config.replace(pairing='nearest'))
    per_motion = [len(range(0, len(m) - 64 + 1, 16)) + ((len(m) - 64) % 16 != 0)
                  for m in non_experts]
    assert len(dataset) == sum(per_motion)
    item = dataset[0]
    assert item['A'].shape == item['B'].shape == (6, 64) and item['A'].dtype == torch.float32
    assert 0 <= dataset.inputs.min() and dataset.inputs.max() <= 1
    with pytest.raises(ValueError, match='shorter than one window'):
        build_paired_dataset(experts, [non_experts[0].resampled(100.0)], config.replace(window=512,
                             train_window_step=16, translate_window_step=16))


def test_shape_map_recovers_a_writers_proportions_about_any_centre():
    rng = np.random.default_rng(3)
    matrix, offset = np.array([[0.93, -0.05], [0.0, 1.08]]), np.array([0.001, -0.002])
    pairs = []
    for centre in ((0.10, 0.10), (0.03, -0.04)):    # the same writer, two places on the paper
        non_expert = np.zeros((400, 6))
        non_expert[:, :2] = centre + rng.uniform(-0.04, 0.04, (400, 2))
        non_expert[1:-1:4, 2] = 0.01                     # pen-up samples: not fitted, still mapped
        expert = non_expert.copy()
        c = ShapeMap.centre(non_expert)
        expert[:, :2] = c + (non_expert[:, :2] - c) @ matrix.T + offset
        pairs.append((non_expert, expert))
    fitted = ShapeMap.fit(pairs)
    np.testing.assert_allclose(fitted.matrix, matrix, atol=1e-9)
    np.testing.assert_allclose(fitted.offset, offset, atol=1e-9)
    for non_expert, expert in pairs:
        np.testing.assert_allclose(fitted.apply(non_expert)[:, :2], expert[:, :2], atol=1e-9)
        np.testing.assert_array_equal(fitted.apply(non_expert)[:, 2:], non_expert[:, 2:])
    again = ShapeMap.from_dict(json.loads(json.dumps(fitted.to_dict())))
    np.testing.assert_array_equal(again.matrix, fitted.matrix)


def test_window_frame_and_shape_correction_train_and_translate(tmp_path, config, demos):
    experts, non_experts = demos
    variant = config.replace(position_frame='window', shape_correction='affine', epochs=1,
                             epochs_decay=0)
    dataset = build_paired_dataset(experts, non_experts, variant)
    # every input window's mean x, y sits at the middle of the unit range
    np.testing.assert_allclose(dataset.inputs[:, :2].mean(dim=2).numpy(), 0.5, atol=1e-5)
    result = train(experts, non_experts, variant, tmp_path, progress=False)
    translator = Translator.load(result.checkpoint_path)
    assert translator.normaliser.shape_map is not None
    assert translator.config.position_frame == 'window'
    out = translator.translate(non_experts[0])
    assert len(out) == len(non_experts[0]) and out.is_finite()


def test_stroke_heading_follows_the_path_and_holds_where_the_tip_stops():
    t = np.arange(400) / 100.0
    channels = np.zeros((400, 6))
    # 1 s east at 50 mm/s, 1 s still, 2 s north
    channels[:100, 0] = 0.05 * t[:100]
    channels[100:, 0] = 0.05
    channels[200:, 1] = 0.05 * (t[200:] - 2.0)
    heading = stroke_heading(channels, 100.0)
    np.testing.assert_allclose(heading[10:90], 0.0, atol=1e-9)
    np.testing.assert_allclose(heading[110:190], 0.0, atol=1e-9)   # held while still
    np.testing.assert_allclose(heading[215:390], np.pi / 2, atol=1e-9)
    assert not stroke_heading(np.zeros((50, 6)), 100.0).any()
    # a force pushing along the path and one to its left read (|F|, 0) and (0, |F|)
    channels[:, 3:5] = np.where(t[:, None] < 2.0, [2.0, 0.0], [0.0, 2.0])
    channels[300:, 3:5] = [-1.5, 0.0]          # to the left of a path going north
    along = turn_lateral_force(channels, heading, -1.0)
    np.testing.assert_allclose(along[20:80, 3:5], [[2.0, 0.0]] * 60, atol=1e-9)
    np.testing.assert_allclose(along[220:290, 3:5], [[2.0, 0.0]] * 70, atol=1e-9)
    np.testing.assert_allclose(along[310:390, 3:5], [[0.0, 1.5]] * 80, atol=1e-9)
    back = turn_lateral_force(along, heading, 1.0)
    np.testing.assert_allclose(back, channels, atol=1e-12)


def test_stroke_force_frame_trains_translates_and_is_kept_in_the_checkpoint(tmp_path, config,
                                                                            demos):
    experts, non_experts = demos
    variant = config.replace(force_frame='stroke', epochs=1, epochs_decay=0)
    dataset = build_paired_dataset(experts, non_experts, variant)
    # the model's pairs: input and target turned by the input's heading, back to the recording
    pair = dataset.pairs[0]
    non_expert = non_experts[pair.non_expert_index].resampled(variant.sample_rate_hz)
    seen_non_expert, seen_expert = dataset.physical[0]
    assert len(seen_non_expert) == len(non_expert)                # these demos have no idle to trim
    assert np.abs(seen_non_expert[:, 3:5] - non_expert.force[:, :2]).max() > 0.01
    np.testing.assert_allclose(dataset.normaliser.restore_output(seen_non_expert, seen_non_expert),
                               non_expert.channels(), atol=1e-9)
    heading = stroke_heading(seen_non_expert, variant.sample_rate_hz)
    assert np.ptp(heading) > 1.0                           # a path that turns
    np.testing.assert_allclose(np.linalg.norm(seen_expert[:, 3:5], axis=1),
                               np.linalg.norm(turn_lateral_force(seen_expert, heading, 1.0)
                                              [:, 3:5], axis=1), atol=1e-12)
    result = train(experts, non_experts, variant, tmp_path, progress=False)
    translator = Translator.load(result.checkpoint_path)
    assert translator.normaliser.force_frame == 'stroke'
    assert translator.config.force_frame == 'stroke'
    out = translator.translate(non_experts[0])
    assert len(out) == len(non_experts[0]) and out.is_finite()
    # the same weights read in the paper's frame give another force: the frame is applied
    translator.normaliser.force_frame = 'paper'
    other = translator.translate(non_experts[0])
    assert np.abs(other.force[:, :2] - out.force[:, :2]).max() > 1e-3


def test_a_smoothed_correction_moves_a_path_without_wiggling_it(config):
    """correction_smoothing_s > 0: whatever the U-Net adds to x, y, z is low-passed first, so
    an alternating (2-sample) correction is all but removed and a constant one passes
    unchanged; force channels and the checkpoint's tensors are as without it."""
    from mo2mo_ros.translators.gan.networks import CorrectionFilter1d, define_G
    smooth = CorrectionFilter1d(6, (0, 1, 2), sigma=5.0)
    wiggle = torch.zeros(1, 6, 200)
    wiggle[:, :, ::2] = 1.0
    wiggle[:, :, 1::2] = -1.0
    out = smooth(wiggle)
    assert out[:, :3, 20:-20].abs().max() < 1e-3 and torch.equal(out[:, 3:], wiggle[:, 3:])
    constant = torch.full((1, 6, 200), 0.3)
    assert torch.allclose(smooth(constant), constant)
    plain = define_G(config.replace(correction_smoothing_s=0.0))
    filtered = define_G(config.replace(correction_smoothing_s=0.05))
    assert isinstance(filtered.correction_filter, CorrectionFilter1d)
    assert plain.state_dict().keys() == filtered.state_dict().keys()
    filtered.load_state_dict(plain.state_dict())
    plain.eval(), filtered.eval()
    x = torch.rand(2, 6, config.window)
    with torch.no_grad():
        a, b = plain(x), filtered(x)
    # the same weights: the force channels agree, the positions differ only by the filter
    assert torch.allclose(a[:, 3:], b[:, 3:]) and not torch.allclose(a[:, :3], b[:, :3])
    with pytest.raises(ValueError, match='correction_smoothing_s'):
        config.replace(correction_smoothing_s=-0.1)


def test_rotation_augmentation_turns_positions_and_lateral_forces_together(config, demos):
    experts, non_experts = demos
    variant = config.replace(augment_rotation_deg=40.0, time_warp=0.0)
    dataset = build_paired_dataset(experts, non_experts, variant)
    before = dataset.inputs.clone()
    dataset.rewarp(np.random.default_rng(5))
    assert dataset.inputs.shape == before.shape and not torch.equal(dataset.inputs, before)
    # one pair by hand: lengths about the centre and the lateral force magnitude are kept
    non_expert, expert = dataset.physical[0]
    a, b = dataset._rotated(non_expert, expert, np.random.default_rng(1))
    bounds = dataset.normaliser.stats_for(non_expert)
    a, b = bounds.rescale(a), bounds.rescale(b)
    centre = ShapeMap.centre(non_expert)
    np.testing.assert_allclose(np.linalg.norm(a[:, :2] - centre, axis=1),
                               np.linalg.norm(non_expert[:, :2] - centre, axis=1), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(b[:, 3:5], axis=1),
                               np.linalg.norm(expert[:, 3:5], axis=1), atol=1e-9)
    np.testing.assert_allclose(a[:, [2, 5]], non_expert[:, [2, 5]], atol=1e-12)
    # the same turn for both: the offset between expert and non-expert turns with them
    turn_a = np.arctan2(*(a[-1, :2] - centre)[::-1]) - np.arctan2(*(non_expert[-1, :2] - centre)[::-1])
    turn_b = np.arctan2(*(b[-1, :2] - centre)[::-1]) - np.arctan2(*(expert[-1, :2] - centre)[::-1])
    assert np.angle(np.exp(1j * (turn_a - turn_b))) == pytest.approx(0.0, abs=1e-9)
    assert abs(turn_a) <= np.radians(40.0)


def test_shift_augmentation_moves_each_pair_as_one_within_the_dataset_bounds(config, demos):
    """augment_shift_m > 0: every epoch each training pair is moved on the paper by one random
    x-y offset, the same for the non-expert and its aligned expert (so the correction G learns,
    expert minus non-expert, is kept), z and force untouched, never beyond the dataset's
    position bounds; with 0 (and no rotation or warp) rewarp leaves the windows as they were."""
    experts, non_experts = demos
    still = build_paired_dataset(experts, non_experts, config.replace(time_warp=0.0))
    unmoved = still.inputs.clone()
    still.rewarp(np.random.default_rng(5))
    assert torch.equal(still.inputs, unmoved)
    dataset = build_paired_dataset(experts, non_experts,
                                   config.replace(augment_shift_m=0.02, time_warp=0.0))
    inputs, targets = dataset.inputs.clone(), dataset.targets.clone()
    dataset.rewarp(np.random.default_rng(5))
    moved_a, moved_b = dataset.inputs - inputs, dataset.targets - targets
    # x, y of every window moved by one offset, the expert's as the non-expert's; the rest kept
    assert moved_a[:, :2].abs().amax() > 0.01
    spread = moved_a[:, :2] - moved_a[:, :2].mean(dim=2, keepdim=True)
    assert spread.abs().amax() < 1e-5
    torch.testing.assert_close(moved_b[:, :2], moved_a[:, :2], atol=1e-5, rtol=0)
    assert torch.equal(dataset.inputs[:, 2:], inputs[:, 2:])
    assert torch.equal(dataset.targets[:, 2:], targets[:, 2:])
    # pairs differ in their offset (one draw each), each within +-augment_shift_m in metres
    span = torch.as_tensor(dataset.normaliser.dataset_bounds.high[:2]
                           - dataset.normaliser.dataset_bounds.low[:2], dtype=torch.float32)
    metres = moved_a[:, :2, 0] * span
    assert metres.abs().amax() <= 0.02 + 1e-6
    assert len({tuple(np.round(m.numpy(), 6)) for m in metres}) > 1
    # a shift far larger than the paper is clipped at the bounds: still inside [0, 1]
    non_expert, expert = dataset.physical[0]
    wide = build_paired_dataset(experts, non_experts,
                                config.replace(augment_shift_m=5.0, time_warp=0.0))
    origin = wide.normaliser.stats_for(non_expert).normalise(non_expert)[:, :2]
    moved = []
    for seed in range(4):
        a, b = wide._moved(non_expert, expert, np.random.default_rng(seed))
        for channels in (a, b):
            assert channels[:, :2].min() >= -1e-9 and channels[:, :2].max() <= 1 + 1e-9
        moved.append(np.abs(a[:, :2] - origin).max())
    assert max(moved) > 0.05
    with pytest.raises(ValueError, match='augment_shift_m'):
        config.replace(augment_shift_m=-0.01)


# --- training -------------------------------------------------------------------------------

def test_jerk_loss_holds_the_generated_paths_third_difference_to_the_targets(config, demos):
    from mo2mo_ros.translators.gan.model import third_difference
    ramp = torch.arange(10.0).view(1, 1, 10)
    assert torch.allclose(third_difference(ramp ** 2), torch.zeros(1, 1, 7))   # a parabola: 0
    assert torch.allclose(third_difference(ramp ** 3), torch.full((1, 1, 7), 6.0))
    experts, non_experts = demos
    dataset = build_paired_dataset(experts, non_experts, config)
    batch = {'A': dataset.inputs[:8], 'B': dataset.targets[:8]}
    for weight in (0.0, 1000.0):
        torch.manual_seed(0)
        model = Pix2Pix1d(config.replace(lambda_jerk=weight))
        model.set_input(batch)
        model.forward()
        model.backward_G()
        expected = (model.loss_G_GAN + config.lambda_l1 * model.loss_G_L1_position
                    + config.effective_lambda_l1_force * model.loss_G_L1_force
                    + weight * model.loss_G_jerk)
        assert model.loss_G_jerk > 0 and torch.isclose(model.loss_G, expected)


def test_a_trained_model_translates_with_other_translation_keys_only(trained, demos):
    """Translator.load(path, overrides): the keys that act at translation (TRANSLATION_KEYS)
    may differ from training's, and do; any other is refused by name."""
    path = trained.checkpoint_path
    non_expert = demos[1][0]
    kept = Translator.load(path, overrides={'xy_source': 'input'})
    assert kept.config.xy_source == 'input' and Translator.load(path).config.xy_source == 'generated'
    assert np.abs(kept.translate(non_expert).position[:, :2]
                  - Translator.load(path).translate(non_expert).position[:, :2]).max() > 1e-5
    with pytest.raises(ValueError, match='timeline cannot change once a model is trained'):
        Translator.load(path, overrides={'timeline': 'expert'})
    with pytest.raises(ValueError, match='xy_source'):
        Translator.load(path, overrides={'xy_source': 'both'})


def test_short_training_lowers_the_l1_loss(trained):
    l1 = trained.history['G_L1']
    assert len(l1) == 14
    assert l1[-1] < 0.75 * l1[0]
    assert (trained.output_dir / 'loss_curves.png').stat().st_size > 1000
    assert json.loads((trained.output_dir / 'history.json').read_text())['G_L1'] == l1
    assert trained.history['lr'][-1] < trained.history['lr'][0]  # linear decay reached


def test_same_seed_same_model_and_resume_equals_uninterrupted(tmp_path, config, demos):
    experts, non_experts = demos
    straight = train(experts, non_experts, config, tmp_path / 'a', seed=3, progress=False)
    again = train(experts, non_experts, config, tmp_path / 'b', seed=3, progress=False)
    other = train(experts, non_experts, config, tmp_path / 'c', seed=4, epochs=1, epochs_decay=0,
                  progress=False)
    first_half = train(experts, non_experts, config, tmp_path / 'd', seed=3, epochs=2,
                       epochs_decay=0, progress=False)
    assert first_half.epochs_done == 2
    resumed = train(experts, non_experts, config, tmp_path / 'd', resume=True, epochs=3,
                    epochs_decay=1, progress=False)

    def weights(result):
        return [p.detach() for p in result.model.netG.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(weights(straight), weights(again)))
    assert all(torch.equal(a, b) for a, b in zip(weights(straight), weights(resumed)))
    assert not all(torch.equal(a, b) for a, b in zip(weights(straight), weights(other)))
    assert resumed.history['G_L1'] == straight.history['G_L1']


# --- checkpoints ----------------------------------------------------------------------------

def test_checkpoint_round_trip(trained, demos):
    checkpoint = load_checkpoint(trained.checkpoint_path)
    assert checkpoint.epoch == 14 and checkpoint.has_training_state
    assert checkpoint.config == trained.model.config
    assert checkpoint.normaliser.to_dict() == trained.dataset.normaliser.to_dict()
    assert checkpoint.history['G_L1'] == trained.history['G_L1']
    netG, _ = load_generator(trained.checkpoint_path)
    for name, value in trained.model.netG.state_dict().items():
        assert torch.equal(netG.state_dict()[name], value), name
    # A generator-only export loads as well and translates identically.
    export = save_checkpoint(trained.output_dir / 'g_only.safetensors', checkpoint.config,
                             checkpoint.normaliser, netG)
    non_expert = demos[1][0]
    a = Translator.load(trained.checkpoint_path).translate(non_expert)
    b = Translator.load(export).translate(non_expert)
    assert np.array_equal(a.channels(), b.channels())
    assert not load_checkpoint(export).has_training_state


class _Exploit:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), 'w'))  # would create the marker file if unpickled


def test_malicious_and_corrupt_checkpoints_are_refused(tmp_path, trained):
    marker = tmp_path / 'pwned'
    pickled = tmp_path / 'evil.safetensors'
    pickled.write_bytes(pickle.dumps({'G.weight': _Exploit(marker)}))
    torch_zip = tmp_path / 'torch_save.pt'
    torch.save({'G.w': torch.zeros(2), 'exploit': _Exploit(marker)}, torch_zip)
    truncated = tmp_path / 'truncated.safetensors'
    truncated.write_bytes(trained.checkpoint_path.read_bytes()[:2000])
    huge_header = tmp_path / 'huge_header.safetensors'
    huge_header.write_bytes(struct.pack('<Q', 2 ** 40) + b'{}')
    foreign = tmp_path / 'foreign.safetensors'
    save_file({'weight': torch.zeros(3)}, str(foreign), metadata={'format': 'pt'})

    for bad in (pickled, torch_zip, truncated, huge_header, foreign):
        with pytest.raises(ValueError, match=bad.name):
            load_checkpoint(bad)
        with pytest.raises(ValueError):
            Translator.load(bad)
    assert not marker.exists()
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / 'missing.safetensors')


def test_a_zero_span_normaliser_and_files_that_are_not_files_are_refused(tmp_path, trained):
    """Issue 19 item 7: a checkpoint whose normaliser's dataset bounds span nothing on a channel
    was accepted (every input then scaled by 1 / MIN_SPAN = 1e9, the output channel constant);
    /dev/zero read as 'no checkpoint file' (and a named pipe would block an open). Each is
    refused with a ValueError saying what it is."""
    from safetensors import safe_open
    with safe_open(str(trained.checkpoint_path), framework='pt') as reader:
        metadata = dict(reader.metadata())
        tensors = {name: reader.get_tensor(name) for name in reader.keys()}
    normaliser = json.loads(metadata['normaliser'])
    channel = normaliser['modes'].index('dataset')
    bounds = normaliser['dataset_bounds']
    bounds['high'][channel] = bounds['low'][channel]
    metadata['normaliser'] = json.dumps(normaliser)
    flat = tmp_path / 'flat.safetensors'
    save_file(tensors, str(flat), metadata=metadata)
    axis = ('x', 'y', 'z', 'fx', 'fy', 'fz')[channel]
    with pytest.raises(ValueError, match=f'damaged checkpoint metadata.*span nothing on {axis} '):
        load_checkpoint(flat)
    with pytest.raises(ValueError, match='span nothing'):
        Translator.load(flat)
    pipe = tmp_path / 'pipe.safetensors'
    os.mkfifo(pipe)
    for path, kind in (('/dev/zero', 'a character device'), (pipe, 'a named pipe'),
                       (tmp_path, 'a folder')):
        with pytest.raises(ValueError, match=f'is {kind}, not a checkpoint file'):
            load_checkpoint(path)
    assert load_checkpoint(trained.checkpoint_path).normaliser.dataset_bounds is not None


# --- translation ----------------------------------------------------------------------------

def test_translate_keeps_length_and_time_stamps(trained, demos):
    translator = Translator.load(trained.checkpoint_path)
    non_expert = demos[1][2]
    out = translator.translate(non_expert)
    assert len(out) == len(non_expert) and np.array_equal(out.t, non_expert.t)
    assert out.is_finite() and out.labels['skill'] == 'generated'
    # A 250 Hz recording of an odd length comes back at 250 Hz, same stamps.
    fast = non_expert.resampled(250.0)
    fast = Motion(fast.t[:-3], fast.position[:-3], fast.force[:-3], fast.labels)
    out_fast = translator.translate(fast)
    assert len(out_fast) == len(fast) and np.array_equal(out_fast.t, fast.t)
    # Position stays within the bounds it is rescaled with: the input's extent with 'input'
    # scaling (paper 3.1), the training set's (quantile) range with 'dataset' scaling.
    bounds = translator.normaliser.stats_for(
        non_expert.resampled(translator.config.sample_rate_hz).channels())
    assert np.all(out.position >= bounds.low[:3] - 1e-9)
    assert np.all(out.position <= bounds.high[:3] + 1e-9)
    paper = Translator(translator.netG, translator.config, type(translator.normaliser)(
        ('input',) * 6, translator.normaliser.dataset_bounds))
    out_paper = paper.translate(non_expert)
    assert out_paper.position.min() >= non_expert.position.min() - 1e-9
    assert out_paper.position.max() <= non_expert.position.max() + 1e-9


def test_translate_refuses_short_and_non_finite_motions(trained, demos):
    translator = Translator.load(trained.checkpoint_path)
    non_expert = demos[1][0]
    short = Motion(non_expert.t[:40], non_expert.position[:40], non_expert.force[:40])
    with pytest.raises(ValueError, match='shorter than one model window'):
        translator.translate(short)
    broken = Motion(non_expert.t, non_expert.position.copy(), non_expert.force)
    broken.position[10, 2] = np.nan
    with pytest.raises(ValueError, match='NaN'):
        translator.translate(broken)


# --- command line: train on bags, evaluate on the held-out ones ---------------------------------

def test_strip_ros_args():
    from mo2mo_ros.tools.train import strip_ros_args
    assert strip_ros_args(['--bags', 'b', '--ros-args', '-r', '__node:=t', '--', '--seed', '1']) \
        == ['--bags', 'b', '--seed', '1']
    assert strip_ros_args(['--epochs', '2', '--ros-args', '--log-level', 'warn']) == ['--epochs',
                                                                                      '2']


def test_dtw_table_ratios(demos):
    from mo2mo_ros.tools.evaluate import PAPER_RATIOS, dtw_table, format_table
    experts, non_experts = demos
    closer = Motion(non_experts[0].t, 0.5 * (non_experts[0].position + np.interp(
        non_experts[0].t, experts[0].t, experts[0].position[:, 0])[:, None]), non_experts[0].force)
    table = dtw_table(experts[0], {'non-expert': non_experts[0], GENERATED: closer,
                                   'expert itself': experts[0]})
    assert set(table['ratios']) == {GENERATED, 'expert itself'}
    for axis, d in table['distances'][GENERATED].items():
        assert table['ratios'][GENERATED][axis] == pytest.approx(
            d / table['distances']['non-expert'][axis])
    assert all(v == 0.0 for v in table['distances']['expert itself'].values())
    assert table['ratios'][GENERATED]['fz'] == pytest.approx(1.0)  # force left unchanged
    assert PAPER_RATIOS['fx'] == pytest.approx(9.95 / 7.07)
    text = format_table(table)
    assert 'Fz' in text and 'paper ratio' in text and 'not met' in text
    json.dumps(table)  # JSON-ready


def bags_and_config(tmp_path, config, trials: int, seed: int):
    """tmp_path/bags/<skill>_<trial> of `trials` synthetic demonstrations per skill, and the
    config written to tmp_path/small.yaml (returned)."""
    import yaml
    from mo2mo_ros.bags import write_motion
    experts, non_experts = demonstrations(n_expert=trials, n_non_expert=trials, expert_s=1.6, seed=seed)
    for motion in experts + non_experts:
        write_motion(tmp_path / 'bags' / f"{motion.labels['skill']}_{motion.labels['trial']}",
                     motion)
    small = tmp_path / 'small.yaml'
    small.write_text(yaml.safe_dump(config.to_dict()))
    return small


def test_evaluate_scores_each_character_against_its_own_experts(trained, demos):
    from mo2mo_ros.tools.evaluate import evaluate_motions
    experts, non_experts = demos
    translator = Translator.load(trained.checkpoint_path)
    # the same demonstrations as two characters, the second drawn 5 cm to the side
    def as_task(motions, task, shift):
        return [Motion(m.t, m.position + [shift, 0.0, 0.0], m.force, {**m.labels, 'task': task})
                for m in motions]
    result = evaluate_motions(translator, as_task(experts, 'a', 0.0) + as_task(experts, 'b', 0.05),
                              as_task(non_experts, 'a', 0.0) + as_task(non_experts, 'b', 0.05))
    assert [t['task'] for t in result['trials']] == ['a'] * 3 + ['b'] * 3
    assert set(result['characters']) == {'a', 'b'}
    a, b = result['characters']['a'], result['characters']['b']
    assert a['trials'] == b['trials'] == 3
    # a character moved as a whole scores as the original did; the mean counts each once
    for axis in ('x', 'y', 'z', 'fx', 'fy', 'fz'):
        assert b['distances']['non-expert'][axis] == pytest.approx(
            a['distances']['non-expert'][axis], rel=1e-6)
    for axis, value in result['character_mean'][GENERATED].items():
        assert value == pytest.approx(0.5 * (a['ratios'][GENERATED][axis]
                                             + b['ratios'][GENERATED][axis]))


def test_train_and_evaluate_commands_on_bags(tmp_path, monkeypatch, demos, config):
    import sys
    # mo2mo_ros.bags finds the RobotState definition through the ament index of this environment
    monkeypatch.setenv('AMENT_PREFIX_PATH', __import__('os').environ.get('AMENT_PREFIX_PATH')
                       or sys.prefix)
    from mo2mo_ros.tools import evaluate, train as train_cli
    small = bags_and_config(tmp_path, config.replace(epochs=1, epochs_decay=1), 3, seed=1)
    out = tmp_path / 'out'
    assert train_cli.main(['--translator', 'gan', '--bags', str(tmp_path / 'bags'), '--config', str(small),
                           '--output-dir', str(out), '--no-progress',
                           '--ros-args', '-r', '__node:=trainer']) == 0
    split = json.loads((out / 'split.json').read_text())
    assert [Path(b).name for b in split['heldout_expert']] == ['expert_2']
    assert [Path(b).name for b in split['heldout_non-expert']] == ['non-expert_2']
    assert load_checkpoint(out / LAST_CHECKPOINT).epoch == 2
    assert evaluate.main(['--model', str(out / LAST_CHECKPOINT), '--split',
                          str(out / 'split.json')]) == 0
    result = json.loads((out / 'evaluation.json').read_text())
    assert result['trials'][0]['non_expert'].endswith('non-expert_2')
    assert set(result['mean']['distances']) == {'non-expert', GENERATED}
    # bad input: an error message and exit code 2, not a traceback
    assert train_cli.main(['--bags', str(tmp_path / 'nothing-here')]) == 2
    assert evaluate.main(['--model', str(small), '--split', str(out / 'split.json')]) == 2


def test_progress_bar_draws_on_a_terminal_only():
    import os
    import pty
    import tempfile
    from mo2mo_ros.core.progress import progress_bar, progress_line
    master, slave = pty.openpty()
    with open(slave, 'w') as terminal, tempfile.TemporaryFile('w+') as log:
        for stream in (terminal, log):
            for _ in progress_bar(range(3), file=stream, desc='bar', mininterval=0):
                pass
            progress_line('epoch 1/1', file=stream)
        log.seek(0)
        assert log.read() == 'epoch 1/1\n'
    drawn = b''
    while True:   # the terminal side is closed: read to its end (EIO on Linux)
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        drawn += chunk
    os.close(master)
    drawn = drawn.decode()
    assert 'bar' in drawn and '3/3' in drawn and 'epoch 1/1' in drawn


def test_train_into_a_log_writes_a_line_per_epoch_and_no_bar(tmp_path, config):
    import os
    import subprocess
    import sys
    small = bags_and_config(tmp_path, config.replace(epochs=2, epochs_decay=1), 2, seed=2)
    env = {**os.environ, 'AMENT_PREFIX_PATH': os.environ.get('AMENT_PREFIX_PATH') or sys.prefix}
    run = subprocess.run([sys.executable, '-m', 'mo2mo_ros.tools.train', '--translator', 'gan', '--bags',
                          str(tmp_path / 'bags'), '--config', str(small), '--holdout', '0',
                          '--output-dir', str(tmp_path / 'out')],
                         capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    for output in (run.stdout, run.stderr):
        assert '\r' not in output and '\x1b' not in output
    lines = run.stdout.splitlines()
    assert [line.split()[:2] for line in lines[:-1]] == [['epoch', f'{k}/3'] for k in (1, 2, 3)]
    assert lines[-1].startswith('[train] 3 epochs')
