"""Translate a non-expert Motion into an expert-like one with a trained generator.

Resample to the model rate, normalise (paper 3.1), cut windows of n with step d, generate,
rescale with the *input's* min/max (per channel, see dataset.Normaliser), rebuild the full length
with the Eq. (6) cross-fade, and interpolate back onto the input's own time stamps: the result
has exactly the input's length and time stamps, so it can replace the input wherever it is used.
With config.timeline 'expert' the generated pace re-times it instead (retime): it starts at the
input's first stamp, at the input's sample rate, and lasts as long as the expert would take.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ...core.motion import Motion
from ...core.windowing import cut_windows, gaussian_smoothed, merge_windows, window_anchors
from .config import GanConfig, translation_overrides
from .dataset import PACE_SCALE, Normaliser, ShapeMap, resample_at, with_pace
from .networks import PACE_CHANNEL
from .stroke_features import stroke_features

#: Windows per generator call: bounds memory for long recordings without slowing short ones.
GENERATOR_BATCH = 64
#: The least pace replayed (output samples per input sample): where the expert would not move
#: on at all the output still does, by this much, so that its clock always runs forward.
PACE_FLOOR = 0.02


def retime(channels: np.ndarray, pace: np.ndarray, rate_hz: float) -> np.ndarray:
    """(N, C) channels on the input's clock replayed on the expert's: sample i of the input
    happens at the expert's time tau_i = sum of the pace up to i / rate_hz (pace (N,), expert
    samples per input sample, at least PACE_FLOOR), and the result is tau sampled at rate_hz:
    (M, C), M ~ sum of the pace. Where the pace is 0 (the input lingers where an expert would
    not) the output passes on at once; where it is 0.5 it takes half the input's time."""
    pace = np.maximum(np.asarray(pace, float), PACE_FLOOR)
    clock = np.concatenate([[0.0], np.cumsum(0.5 * (pace[1:] + pace[:-1]))])
    count = max(2, int(np.floor(clock[-1])) + 1)
    positions = np.interp(np.arange(count, dtype=float), clock, np.arange(len(pace), dtype=float))
    return resample_at(channels, positions)


def along_path(xy: np.ndarray, reached: np.ndarray, smoothing: float, breaks=()) -> np.ndarray:
    """(M, 2) points of the (N, 2) path `xy` at the arc length each of `reached` (M,) has got to,
    that arc length first averaged over a Gaussian of `smoothing` samples: the path is kept
    (corners and all), only the speed along it is smoothed. Replayed on the expert's clock, the
    output's speed is the input's divided by the pace, 0 / 0 where the input slows into a stop:
    a flickering pace there is a jerk of the path, which this removes (config
    .path_speed_smoothing_s). `breaks` (indices into reached, e.g. where the brush touches down
    or lifts): the arc length is smoothed between them only and is exact at them, so the path
    is where the input's was whenever the brush changes (no stroke dragged into a lift)."""
    along = np.array(reached, dtype=float)
    edges = [0, *sorted(int(b) for b in breaks if 0 < b < len(along)), len(along)]
    for first, end in zip(edges[:-1], edges[1:]):
        piece = gaussian_smoothed(along[first:end], smoothing)
        span = piece[-1] - piece[0]
        if end - first > 2 and span > 0:   # monotone, with both ends where they were
            low, high = along[first], along[end - 1]
            along[first:end] = low + (piece - piece[0]) * ((high - low) / span)
    key = arc_length(xy) + 1e-12 * np.arange(len(xy))   # increasing where the path stands still
    return np.column_stack([np.interp(along, key, xy[:, k]) for k in (0, 1)])


def arc_length(xy: np.ndarray) -> np.ndarray:
    """(N,) arc length [m] of an (N, 2) path from its first point."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])


def translate_motion(netG: torch.nn.Module, normaliser: Normaliser, config: GanConfig,
                     motion: Motion, window_step: int | None = None) -> Motion:
    """Generated expert-like motion with `motion`'s time stamps (netG in inference mode)."""
    if len(motion) < 2:
        raise ValueError('cannot translate a motion of fewer than 2 samples')
    if not motion.is_finite():
        raise ValueError('motion contains NaN or inf samples')
    at_rate = motion.resampled(config.sample_rate_hz)
    if len(at_rate) < config.window:
        raise ValueError(
            f'motion of {motion.duration:.2f} s is shorter than one model window of '
            f'{config.window} samples ({config.window / config.sample_rate_hz:g} s)')
    step = window_step or config.translate_window_step

    prepared = normaliser.prepare_input(at_rate.channels())
    stats = normaliser.stats_for(prepared)
    normalised = stats.normalise(prepared)
    if config.timeline == 'expert':   # the identity pace, as in training (dataset.with_pace)
        normalised = with_pace(normalised, np.ones(len(normalised)))
    generated_nc = normalised.shape[1]
    if config.stroke_features != 'none':   # conditioning channels of the input (as in training)
        normalised = np.column_stack([normalised, stroke_features(
            prepared, config.sample_rate_hz, config.stroke_features)])
    windows, starts = cut_windows(normalised, config.window, step)
    anchors = window_anchors(windows, config.position_frame)
    windows = windows - anchors
    anchors = anchors[..., :generated_nc]
    device = next(netG.parameters()).device
    generated = []
    with torch.inference_mode():
        for first in range(0, len(windows), GENERATOR_BATCH):
            batch = torch.as_tensor(windows[first:first + GENERATOR_BATCH].transpose(0, 2, 1),
                                    dtype=torch.float32, device=device)
            generated.append(netG(batch).cpu().numpy().transpose(0, 2, 1))
    merged = merge_windows(np.concatenate(generated) + anchors, starts, len(at_rate))
    physical = normaliser.restore_output(stats.rescale(merged[:, :6]), prepared)
    if config.xy_source == 'input':   # the shape map's x-y, not the generator's
        physical[:, :2] = prepared[:, :2]

    labels = {**motion.labels, 'skill': 'generated',
              'source_skill': motion.labels.get('skill', ''), 'timeline': config.timeline}
    if config.timeline == 'expert':
        pace = gaussian_smoothed(merged[:, PACE_CHANNEL] * PACE_SCALE,
                                 config.pace_smoothing_s * config.sample_rate_hz)
        if config.path_speed_smoothing_s > 0:   # the arc length replayed with the rest
            path = physical[:, :2].copy()
            physical = retime(np.column_stack([physical, arc_length(path)]), pace,
                              config.sample_rate_hz)
            touching = ShapeMap.on_paper(physical)   # exact where the brush touches down or lifts
            physical[:, :2] = along_path(path, physical[:, -1],
                                         config.path_speed_smoothing_s * config.sample_rate_hz,
                                         np.flatnonzero(np.diff(touching.astype(int))) + 1)
            physical = physical[:, :-1]
        else:
            physical = retime(physical, pace, config.sample_rate_hz)
    if config.xy_smoothing_s > 0:   # on the output's own clock: corners run through come out round
        physical[:, :2] = gaussian_smoothed(physical[:, :2],
                                            config.xy_smoothing_s * config.sample_rate_hz)
    if normaliser.lateral_force is not None:   # config.lateral_force 'dynamics'
        physical = normaliser.lateral_force.apply(physical, config.sample_rate_hz)
    if config.timeline == 'expert':
        out = Motion.from_channels(at_rate.t[0] + np.arange(len(physical)) / config.sample_rate_hz,
                                   physical, labels)
        return out.resampled((len(motion) - 1) / motion.duration)   # at the input's rate
    return Motion.from_channels(at_rate.t, physical, labels).at_times(motion.t.copy())


class Translator:
    """A loaded generator with its config and normaliser: ``Translator.load(path).translate(m)``
    (a translators.MotionTranslator)."""

    def __init__(self, netG: torch.nn.Module, config: GanConfig, normaliser: Normaliser,
                 path: Path | None = None, sha256: str | None = None):
        self.netG, self.config, self.normaliser = netG, config, normaliser
        self.path, self.sha256 = path, sha256

    @classmethod
    def load(cls, path, device: str = 'cpu', overrides: dict | None = None) -> 'Translator':
        """`overrides`: config.TRANSLATION_KEYS to translate with instead of the checkpoint's.
        Raises FileNotFoundError (no file) or ValueError (not a valid checkpoint, or an
        override of a key training fixed)."""
        from .checkpoint import file_sha256, load_generator
        netG, checkpoint = load_generator(path, device)
        config = translation_overrides(checkpoint.config, overrides)
        return cls(netG, config, checkpoint.normaliser, Path(path), file_sha256(path))

    @property
    def min_duration_s(self) -> float:
        return (self.config.window - 1) / self.config.sample_rate_hz

    def translate(self, motion: Motion, window_step: int | None = None) -> Motion:
        return translate_motion(self.netG, self.normaliser, self.config, motion, window_step)
