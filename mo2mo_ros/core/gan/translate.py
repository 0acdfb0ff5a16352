"""Translate a non-expert Motion into an expert-like one with a trained generator.

Resample to the model rate, normalise (paper 3.1), cut windows of n with step d, generate,
rescale with the *input's* min/max (per channel, see dataset.Normaliser), rebuild the full length
with the Eq. (6) cross-fade, and interpolate back onto the input's own time stamps: the result
has exactly the input's length and time stamps, so it can replace the input wherever it is used.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..motion import Motion
from ..windowing import cut_windows, merge_windows, window_anchors
from .config import GanConfig
from .dataset import Normaliser

#: Windows per generator call: bounds memory for long recordings without slowing short ones.
GENERATOR_BATCH = 64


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
    windows, starts = cut_windows(stats.normalise(prepared), config.window, step)
    anchors = window_anchors(windows, config.position_frame)
    windows = windows - anchors
    device = next(netG.parameters()).device
    generated = []
    with torch.inference_mode():
        for first in range(0, len(windows), GENERATOR_BATCH):
            batch = torch.as_tensor(windows[first:first + GENERATOR_BATCH].transpose(0, 2, 1),
                                    dtype=torch.float32, device=device)
            generated.append(netG(batch).cpu().numpy().transpose(0, 2, 1))
    merged = merge_windows(np.concatenate(generated) + anchors, starts, len(at_rate))
    physical = normaliser.restore_output(stats.rescale(merged), prepared)

    labels = {**motion.labels, 'skill': 'generated',
              'source_skill': motion.labels.get('skill', '')}
    return Motion.from_channels(at_rate.t, physical, labels).at_times(motion.t.copy())


class Translator:
    """A loaded generator with its config and normaliser: ``Translator.load(path).translate(m)``."""

    def __init__(self, netG: torch.nn.Module, config: GanConfig, normaliser: Normaliser,
                 path: Path | None = None, sha256: str | None = None):
        self.netG, self.config, self.normaliser = netG, config, normaliser
        self.path, self.sha256 = path, sha256

    @classmethod
    def load(cls, path, device: str = 'cpu') -> 'Translator':
        """Raises FileNotFoundError (no file) or ValueError (not a valid checkpoint)."""
        from .checkpoint import file_sha256, load_generator
        netG, checkpoint = load_generator(path, device)
        return cls(netG, checkpoint.config, checkpoint.normaliser, Path(path), file_sha256(path))

    @property
    def min_duration_s(self) -> float:
        return (self.config.window - 1) / self.config.sample_rate_hz

    def translate(self, motion: Motion, window_step: int | None = None) -> Motion:
        return translate_motion(self.netG, self.normaliser, self.config, motion, window_step)
