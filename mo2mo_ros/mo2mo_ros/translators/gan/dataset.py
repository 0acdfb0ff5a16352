"""Paired training windows from expert and non-expert demonstrations (paper section 3.1).

1. Every motion is resampled to config.sample_rate_hz (paper: 100 Hz).
2. Each non-expert demonstration is paired with the expert demonstration at the smallest
   pairing distance (per-axis DTW on x plus y, the definition of mo2mo_ros.evaluation.dtw), or with
   every expert demonstration (config.pairing: all).
3. The expert is aligned onto the non-expert's time axis along the joint DTW path of the
   brush-tip position (config.alignment_axes: x, y as the pairing, or x, y, z so that touchdown,
   press-in and lift, where x-y stand still, are aligned too), so sample i of both corresponds
   in the motion (same place in the character), not in clock time; smoothly interpolated with
   config.alignment_smoothing_s > 0.
   With config.timeline 'expert' the target also holds the expert's pace (pace_of): how many
   expert samples the path advances per non-expert sample, which translate.retime replays.
4. Both are normalised per channel (see Normaliser) and cut into windows of n samples, step d;
   with config.time_warp > 0 the trainer cuts each epoch's windows from randomly re-paced
   copies of the pairs instead (PairedWindowDataset.rewarp).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from ...core.motion import Motion
from ...core.names import AXES
from ...core.windowing import MIN_SPAN, MinMax, cut_windows, gaussian_smoothed, window_anchors
from ...evaluation import dtw
from .config import GanConfig
from .dynamics import LateralForce
from .stroke_features import stroke_features


#: A sample is on the paper (for ShapeMap) when its z is within this of the motion's lowest z [m]:
#: the brush presses ~1 mm into the paper and hovers 8-12 mm above it.
ON_PAPER_BAND_M = 0.003


class ShapeMap:
    """A learned correction of a writer's proportions, the same for any character: x-y relative
    to the character's centre (the middle of the x-y extent of the samples on the paper) mapped
    by a 2 x 2 matrix, plus an offset,

        p' = c + M (p - c) + b,

    fitted by least squares from the non-expert's samples on the paper to the aligned expert's
    (config.shape_correction: affine). A too-wide, squat or slanted writer is corrected about the
    centre of whatever they write, which a network seeing absolute coordinates can only learn
    for the characters it was trained on."""

    def __init__(self, matrix, offset):
        self.matrix = np.asarray(matrix, float).reshape(2, 2)
        self.offset = np.asarray(offset, float).reshape(2)

    @staticmethod
    def on_paper(channels: np.ndarray) -> np.ndarray:
        z = channels[:, 2]
        return z <= z.min() + ON_PAPER_BAND_M

    @classmethod
    def centre(cls, channels: np.ndarray) -> np.ndarray:
        xy = channels[cls.on_paper(channels), :2]
        return 0.5 * (xy.min(axis=0) + xy.max(axis=0))

    @classmethod
    def fit(cls, pairs) -> 'ShapeMap':
        """From [(non-expert (N, 6), expert aligned onto it (N, 6))] channel arrays."""
        rows, targets = [], []
        for non_expert, expert in pairs:
            mask = cls.on_paper(non_expert) & cls.on_paper(expert)
            c = cls.centre(non_expert)
            rows.append(np.column_stack([non_expert[mask, :2] - c, np.ones(mask.sum())]))
            targets.append(expert[mask, :2] - c)
        solution, *_ = np.linalg.lstsq(np.vstack(rows), np.vstack(targets), rcond=None)
        return cls(solution[:2].T, solution[2])

    @classmethod
    def writing_weight(cls, channels: np.ndarray, ramp: int = 30) -> np.ndarray:
        """(N,) 1 from the first to the last sample on the paper, falling linearly to 0 over
        `ramp` samples outside: the approach from and the return to the rest pose (where the
        hand waits, not part of the character) keep their place."""
        on = np.flatnonzero(cls.on_paper(channels))
        index = np.arange(len(channels))
        outside = np.maximum(on[0] - index, index - on[-1]).clip(min=0)
        return np.clip(1.0 - outside / ramp, 0.0, 1.0)

    def apply(self, channels: np.ndarray) -> np.ndarray:
        out = np.array(channels, dtype=float)
        c = self.centre(out)
        mapped = c + (out[:, :2] - c) @ self.matrix.T + self.offset
        w = self.writing_weight(out)[:, None]
        out[:, :2] = w * mapped + (1 - w) * out[:, :2]
        return out

    def to_dict(self) -> dict:
        return {'matrix': self.matrix.tolist(), 'offset': self.offset.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> 'ShapeMap':
        return cls(data['matrix'], data['offset'])


#: The stroke direction is held where the brush tip moves slower than this [m/s] (at rest, in a
#: corner, pressing in): a direction there would be noise.
HEADING_SPEED_MPS = 0.01
#: The x-y velocity is averaged over a Gaussian of this standard deviation before its direction is
#: taken [s]
HEADING_SMOOTHING_S = 0.03


def stroke_heading(channels: np.ndarray, rate_hz: float) -> np.ndarray:
    """(N,) direction [rad] of an (N, >=2) motion's x-y path, from its smoothed x-y velocity;
    where the tip is slower than HEADING_SPEED_MPS, the direction of the last faster sample
    (before the first, the first's; 0 for a motion that never moves)."""
    xy = np.asarray(channels, dtype=float)[:, :2]
    velocity = np.gradient(xy, axis=0) * rate_hz if len(xy) > 1 else np.zeros_like(xy)
    velocity = gaussian_smoothed(velocity, HEADING_SMOOTHING_S * rate_hz)
    moving = np.hypot(velocity[:, 0], velocity[:, 1]) > HEADING_SPEED_MPS
    if not moving.any():
        return np.zeros(len(xy))
    last = np.maximum.accumulate(np.where(moving, np.arange(len(xy)), -1))
    last[last < 0] = np.flatnonzero(moving)[0]
    return np.arctan2(velocity[last, 1], velocity[last, 0])


def turn_lateral_force(channels: np.ndarray, heading: np.ndarray, sign: float) -> np.ndarray:
    """Fx, Fy turned by sign * heading (per sample): sign -1 takes them from the paper's axes to
    the stroke's (along the path, across it to the left), +1 back."""
    out = np.array(channels, dtype=float)
    c, s = np.cos(heading), sign * np.sin(heading)
    fx, fy = out[:, 3].copy(), out[:, 4].copy()
    out[:, 3], out[:, 4] = c * fx - s * fy, s * fx + c * fy
    return out


class Normaliser:
    """Per-channel min/max scaling with a mode per channel.

    'input': a motion is scaled by its own min/max (paper); translation output is rescaled
    with the input's. 'dataset': fixed bounds fitted on the training motions, stored with the
    model, so an amplitude can be learned instead of copied from the input.

    force_frame 'stroke' (config.force_frame): the model sees the lateral force along and across
    the input's path (stroke_heading) instead of along the paper's x and y, for the input and its
    target alike, and what it generates is turned back with the input's heading. The brush's
    friction and the hand's push follow the stroke, so the force of a stroke reads the same in
    whatever direction a character draws it.
    """

    def __init__(self, modes, dataset_bounds: MinMax | None = None,
                 shape_map: ShapeMap | None = None, force_frame: str = 'paper',
                 rate_hz: float | None = None, lateral_force: LateralForce | None = None):
        self.modes = tuple(modes)
        self.shape_map = shape_map  # applied to an input before it is normalised
        self.lateral_force = lateral_force  # replaces the generated Fx, Fy (config.lateral_force)
        self.force_frame, self.rate_hz = force_frame, rate_hz
        if force_frame not in ('paper', 'stroke'):
            raise ValueError(f'unknown force frame {force_frame!r}')
        if force_frame == 'stroke' and not (isinstance(rate_hz, (int, float)) and rate_hz > 0):
            raise ValueError(f"force frame 'stroke' needs a positive sample rate, not {rate_hz!r}")
        if len(self.modes) != len(AXES):
            raise ValueError(f'need one scaling mode per axis {AXES}')
        if 'dataset' in self.modes and dataset_bounds is None:
            raise ValueError("'dataset' scaling needs bounds fitted on training data")
        self.dataset_bounds = dataset_bounds

    def check_spans(self) -> None:
        """Refuse 'dataset' bounds that span nothing on a channel (high == low, within
        MIN_SPAN): normalising divides by the span, so every input would be scaled by 1e9 and
        the generated channel squashed to a constant. A checkpoint holding them is damaged."""
        if self.dataset_bounds is None:
            return
        spans = self.dataset_bounds.high - self.dataset_bounds.low
        flat = [f'{AXES[i]} ({self.dataset_bounds.low[i]:g} to {self.dataset_bounds.high[i]:g})'
                for i, mode in enumerate(self.modes) if mode == 'dataset' and spans[i] < MIN_SPAN]
        if flat:
            raise ValueError(f"normaliser's dataset bounds span nothing on {', '.join(flat)}: "
                             'no motion can be scaled into them')

    @classmethod
    def fit(cls, motions, config: GanConfig) -> 'Normaliser':
        modes = (config.position_scaling,) * 3 + (config.effective_force_scaling,) * 3
        frame = {'force_frame': config.force_frame, 'rate_hz': config.sample_rate_hz}
        everything = np.concatenate([cls._turned(m.channels(), m.channels(), -1.0, **frame)
                                     for m in motions])
        # quantiles, not min/max: one force spike of a recording (hundreds of N for a sample)
        # would otherwise squeeze the real +-5 N into a few hundredths of the unit range
        q = config.dataset_range_quantile
        low, high = np.quantile(everything, q, axis=0), np.quantile(everything, 1 - q, axis=0)
        margin = config.dataset_range_margin * (high - low)
        return cls(modes, MinMax(low - margin, high + margin), **frame)

    def stats_for(self, channels: np.ndarray) -> MinMax:
        """Bounds used to normalise this (N, 6) motion and to rescale what is generated from it."""
        own = MinMax.of(channels)
        use_dataset = np.array([mode == 'dataset' for mode in self.modes])
        bounds = self.dataset_bounds if self.dataset_bounds is not None else own
        return MinMax(np.where(use_dataset, bounds.low, own.low),
                      np.where(use_dataset, bounds.high, own.high))

    @staticmethod
    def _turned(channels, prepared_input, sign: float, force_frame: str, rate_hz) -> np.ndarray:
        if force_frame == 'paper':
            return channels
        return turn_lateral_force(channels, stroke_heading(prepared_input, rate_hz), sign)

    def _to_model_frame(self, channels: np.ndarray, prepared_input: np.ndarray) -> np.ndarray:
        return self._turned(channels, prepared_input, -1.0, self.force_frame, self.rate_hz)

    def prepare_input(self, channels: np.ndarray) -> np.ndarray:
        """(N, 6) input channels as the generator was trained to see them (shape map applied,
        lateral force in the force frame)."""
        shaped = channels if self.shape_map is None else self.shape_map.apply(channels)
        return self._to_model_frame(shaped, shaped)

    def prepare_target(self, channels: np.ndarray, prepared_input: np.ndarray) -> np.ndarray:
        """(N, 6) target (an expert aligned onto the input) in the input's force frame."""
        return self._to_model_frame(channels, prepared_input)

    def restore_output(self, channels: np.ndarray, prepared_input: np.ndarray) -> np.ndarray:
        """(N, 6) generated channels (physical units) back in the paper's axes."""
        return self._turned(channels, prepared_input, 1.0, self.force_frame, self.rate_hz)

    def to_dict(self) -> dict:
        data = {'modes': list(self.modes),
                'dataset_bounds': None if self.dataset_bounds is None
                else self.dataset_bounds.to_dict(),
                'force_frame': self.force_frame, 'rate_hz': self.rate_hz}
        if self.shape_map is not None:
            data['shape_map'] = self.shape_map.to_dict()
        if self.lateral_force is not None:
            data['lateral_force'] = self.lateral_force.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> 'Normaliser':
        bounds, shape = data.get('dataset_bounds'), data.get('shape_map')
        lateral = data.get('lateral_force')
        normaliser = cls(data['modes'], MinMax.from_dict(bounds) if bounds is not None else None,
                         ShapeMap.from_dict(shape) if shape is not None else None,
                         data.get('force_frame', 'paper'), data.get('rate_hz'),
                         LateralForce.from_dict(lateral) if lateral is not None else None)
        normaliser.check_spans()  # what a checkpoint holds: never scale by 1 / 0
        return normaliser


@dataclass
class Pair:
    non_expert_index: int
    expert_index: int
    distance: float   # pairing_distance (DTW x + y) between the two


def to_model_rate(motion: Motion, config: GanConfig) -> Motion:
    if not motion.is_finite():
        raise ValueError(f'motion {_describe(motion)} contains NaN or inf samples')
    return motion.resampled(config.sample_rate_hz)


#: Brush-tip speed [m/s] above which a demonstration counts as moving (trim_idle).
IDLE_SPEED_MPS = 0.005


def trim_idle(motion: Motion, keep_s: float | None) -> Motion:
    """`motion` without the idle stretches at its start and end beyond keep_s seconds before
    its first / after its last movement (x-y-z speed above IDLE_SPEED_MPS). A recording that
    waited long at rest (a slow start of the writing) would otherwise fill the training set
    with windows of a drifting, resting leader. None: unchanged."""
    if keep_s is None or len(motion) < 3:
        return motion
    speed = np.linalg.norm(np.gradient(motion.position, motion.t, axis=0), axis=1)
    moving = np.flatnonzero(speed > IDLE_SPEED_MPS)
    if not len(moving):
        return motion
    first = int(np.searchsorted(motion.t, motion.t[moving[0]] - keep_s))
    last = int(np.searchsorted(motion.t, motion.t[moving[-1]] + keep_s, side='right'))
    if first == 0 and last >= len(motion):
        return motion
    keep = slice(first, last)
    return Motion(motion.t[keep] - motion.t[first], motion.position[keep], motion.force[keep],
                  dict(motion.labels))


def pair_with_experts(non_expert: list[Motion], expert: list[Motion],
                      window: int | None = None, pairing: str = 'nearest') -> list[Pair]:
    """For each non-expert motion, the expert motion at the minimum x+y DTW distance
    (pairing='nearest', the paper), or every expert motion, nearest first (pairing='all');
    among the experts of the same task (labels['task']) when there are any: a training set of
    several characters never pairs one character with another's expert."""
    if not expert:
        raise ValueError('no expert demonstration to pair with')
    pairs = []
    for i, non_expert_motion in enumerate(non_expert):
        # a demonstration is paired with experts of its own task when the labels say which
        task = non_expert_motion.labels.get('task')
        same = [j for j, expert_motion in enumerate(expert) if expert_motion.labels.get('task') == task]
        candidates = same if task and same else list(range(len(expert)))
        distances = {j: dtw.pairing_distance(non_expert_motion, expert[j], window) for j in candidates}
        order = sorted(candidates, key=lambda j: distances[j])
        pairs += [Pair(i, j, float(distances[j]))
                  for j in (order[:1] if pairing == 'nearest' else order)]
    return pairs


def alignment_map(reference: Motion, other: Motion, window: int | None = None,
                  axes=dtw.ALIGNMENT_AXES, smoothing: int = 0) -> tuple:
    """The joint DTW path of `reference` and `other` on the position `axes` (squared Euclidean
    distance of the samples, in metres) as (idx_ref, idx_other, index): index is the mean
    `other` sample per `reference` sample, a non-decreasing map, averaged over `smoothing`
    samples when > 0 (see align_onto)."""
    columns = [AXES.index(axis) for axis in axes]
    idx_ref, idx_other = dtw.path(reference.channels()[:, columns],
                                  other.channels()[:, columns], window)
    counts = np.bincount(idx_ref, minlength=len(reference))
    index = np.bincount(idx_ref, weights=idx_other, minlength=len(reference)) / counts
    if smoothing > 0:
        # point-symmetric padding keeps the map non-decreasing and its slope at both ends
        padded = np.pad(index, (smoothing // 2, smoothing - 1 - smoothing // 2), mode='reflect',
                        reflect_type='odd')
        index = np.clip(np.convolve(padded, np.full(smoothing, 1.0 / smoothing), mode='valid'),
                        0, len(other) - 1)
    return idx_ref, idx_other, index


def align_onto(reference: Motion, other: Motion, window: int | None = None,
               axes=dtw.ALIGNMENT_AXES, smoothing: int = 0) -> Motion:
    """`other` re-timed onto `reference`'s time stamps along their joint DTW path on the
    position `axes` (default x, y; alignment_map).

    smoothing = 0: where the path maps one reference sample to several samples of `other`
    (other lingers), their mean is taken; where it maps several reference samples to one
    (other is faster, an expert usually is), that sample repeats: a staircase.
    smoothing = k > 0 samples: the path's mean `other` index per reference sample, a
    non-decreasing map, is averaged over k samples and `other` is interpolated at it, so a
    faster `other` is stretched smoothly instead of in steps (the steps would be high-frequency
    content of the training target, which the generator learns to imitate as jitter).
    """
    return aligned_along(reference, other, alignment_map(reference, other, window, axes,
                                                         smoothing), smoothing)


def aligned_along(reference: Motion, other: Motion, mapping: tuple, smoothing: int) -> Motion:
    """align_onto along a given alignment_map (its smoothing the same)."""
    idx_ref, idx_other, index = mapping
    labels = {**other.labels, 'aligned_to': reference.labels.get('trial')}
    if smoothing <= 0:
        counts = np.bincount(idx_ref, minlength=len(reference))
        channels = other.channels()[idx_other]
        aligned = np.stack([np.bincount(idx_ref, weights=channels[:, k],
                                        minlength=len(reference))
                            for k in range(channels.shape[1])], axis=1) / counts[:, None]
        return Motion.from_channels(reference.t, aligned, labels)
    return Motion.from_channels(reference.t, resample_at(other.channels(), index), labels)


#: The pace channel stores pace / PACE_SCALE: paces in [0, PACE_SCALE] fill the unit range,
#: the identity pace 1 (the input's own, given to the generator) is 1 / PACE_SCALE.
PACE_SCALE = 4.0
#: The pace target is the slope of the alignment map averaged over a Gaussian of this standard
#: deviation [s]: the DTW path's single steps are no pace.
PACE_SMOOTHING_S = 0.05


def with_pace(channels: np.ndarray, pace: np.ndarray) -> np.ndarray:
    """(N, C + 1): normalised channels with the pace channel appended."""
    return np.column_stack([channels, np.asarray(pace, float) / PACE_SCALE])


def pace_of(index: np.ndarray, rate_hz: float) -> np.ndarray:
    """(N,) the expert's pace along a non-expert motion: the slope of the alignment map `index`
    (expert samples per non-expert sample; 0 where the non-expert lingers and the expert did
    not, 0.5 where the expert took half the time), smoothed, within [0, PACE_SCALE]."""
    slope = np.gradient(np.asarray(index, float)) if len(index) > 1 else np.ones(len(index))
    return np.clip(gaussian_smoothed(slope, PACE_SMOOTHING_S * rate_hz), 0.0, PACE_SCALE)


def random_time_warp(length: int, strength: float, rate_hz: float,
                     rng: np.random.Generator) -> np.ndarray:
    """Fractional sample positions into a series of `length` samples that replay it at a
    randomly varying pace: log(pace) = strength * (a constant + a smooth wave of a few random
    sinusoids below 1 Hz), each of unit standard deviation. Monotone, starts at 0, ends at
    length - 1; the warped series has length / mean pace samples."""
    t = np.arange(length) / rate_hz
    frequencies = rng.uniform(0.1, 1.0, 3)
    phases = rng.uniform(0.0, 2 * np.pi, 3)
    # three unit sinusoids of variance 1/2 each, scaled to a unit-variance sum
    wave = np.sqrt(2.0 / 3.0) * np.sin(2 * np.pi * frequencies[:, None] * t
                                       + phases[:, None]).sum(0)
    pace = np.exp(strength * (rng.standard_normal() + wave))
    clock = np.concatenate([[0.0], np.cumsum(0.5 * (pace[1:] + pace[:-1]))])
    count = max(2, int(round(clock[-1])) + 1)
    return np.interp(np.linspace(0.0, clock[-1], count), clock, np.arange(length, dtype=float))


def resample_at(channels: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(N, C) channels linearly interpolated at fractional sample positions."""
    index = np.arange(len(channels), dtype=float)
    return np.stack([np.interp(positions, index, channels[:, k])
                     for k in range(channels.shape[1])], axis=1)


class PairedWindowDataset(Dataset):
    """Windows A (non-expert) and B (aligned expert), float32 tensors (W, C, n) in [0, 1]:
    C = 6, or 7 with `paces` (config.timeline 'expert': A carries the identity pace, B the
    expert's, see pace_of); A also carries `features` (config.stroke_features: per pair (N, K)
    conditioning channels of the non-expert, stroke_features), B does not.

    Keeps the full normalised pairs (`sequences`) so that `rewarp` can cut a fresh set of
    windows from randomly time-warped copies (config.time_warp, beyond the paper).
    """

    def __init__(self, sequences: list[tuple[np.ndarray, np.ndarray]], pairs: list[Pair],
                 normaliser: Normaliser, config: GanConfig, physical=None, paces=None,
                 features=None):
        self.sequences = sequences  # (non-expert, aligned expert) (N, 6) arrays, one per pair
        self.physical = physical    # the same in physical units (for rotated copies)
        self.paces = paces          # the expert's pace along each pair's non-expert, or None
        self.features = features    # conditioning channels of each pair's non-expert, or None
        self.pairs = pairs
        self.normaliser = normaliser
        self.config = config
        self._cut(sequences, paces, features)

    def _cut(self, sequences, paces=None, features=None):
        inputs, targets, sources = [], [], []
        paces = paces if paces is not None else [None] * len(sequences)
        features = features if features is not None else [None] * len(sequences)
        for (a, b), pace, feature, pair in zip(sequences, paces, features, self.pairs):
            if pace is not None:   # the generator is given the identity pace (translate)
                a, b = with_pace(a, np.ones(len(a))), with_pace(b, pace)
            if feature is not None:   # conditioning only: never a target
                a = np.column_stack([a, feature])
            windows_a, _ = cut_windows(a, self.config.window, self.config.train_window_step)
            windows_b, _ = cut_windows(b, self.config.window, self.config.train_window_step)
            anchors = window_anchors(windows_a, self.config.position_frame)
            windows_a, windows_b = windows_a - anchors, windows_b - anchors[..., :b.shape[1]]
            inputs.append(windows_a)
            targets.append(windows_b)
            sources += [pair.non_expert_index] * len(windows_a)
        # (W, n, C) -> (W, C, n): channels first for Conv1d
        self.inputs = torch.as_tensor(np.concatenate(inputs).transpose(0, 2, 1),
                                      dtype=torch.float32)
        self.targets = torch.as_tensor(np.concatenate(targets).transpose(0, 2, 1),
                                       dtype=torch.float32)
        self.window_sources = sources  # non-expert index of each window

    def rewarp(self, rng: np.random.Generator) -> None:
        """Replace the windows by windows of the pairs replayed at a random pace: the same
        warp for a non-expert and its aligned expert, so they stay aligned. The non-expert's
        pace surges and drags differently in every trial; the warp teaches the generator
        that pace, unlike the shape, is not what tells it where in the character it is. The
        expert's pace along a warped non-expert is its pace there times the warp's slope."""
        sequences = self.sequences
        if self.physical is not None and (self.config.augment_rotation_deg > 0
                                          or self.config.augment_shift_m > 0):
            sequences = [self._moved(a, b, rng) for a, b in self.physical]
        # the conditioning channels are the unmoved input's (a stroke's contacts and phase do not
        # change with where it lies; its ending's directions would turn with
        # augment_rotation_deg, which the recipe leaves at 0)
        if self.config.time_warp <= 0:
            self._cut(sequences, self.paces, self.features)
            return
        warped, paces, features = [], [], []
        for k, (a, b) in enumerate(sequences):
            pace = None if self.paces is None else self.paces[k]
            feature = None if self.features is None else self.features[k]
            positions = random_time_warp(len(a), self.config.time_warp,
                                         self.config.sample_rate_hz, rng)
            if len(positions) < self.config.window:  # warped shorter than a window: as is
                warped.append((a, b))
            else:
                warped.append((resample_at(a, positions), resample_at(b, positions)))
                if pace is not None:
                    pace = np.clip(np.interp(positions, np.arange(len(pace)), pace)
                                   * np.gradient(positions), 0.0, PACE_SCALE)
                if feature is not None:
                    feature = resample_at(feature, positions)
            paces.append(pace)
            features.append(feature)
        self._cut(warped, None if self.paces is None else paces,
                  None if self.features is None else features)

    def _moved(self, non_expert: np.ndarray, expert: np.ndarray, rng: np.random.Generator):
        """A pair turned (config.augment_rotation_deg, _rotated), then shifted
        (config.augment_shift_m, _shifted), each when > 0; normalised."""
        if self.config.augment_rotation_deg > 0:
            non_expert, expert = self._rotated(non_expert, expert, rng, normalised=False)
        if self.config.augment_shift_m > 0:
            non_expert, expert = self._shifted(non_expert, expert, rng)
        return tuple(self.normaliser.stats_for(c).normalise(c) for c in (non_expert, expert))

    def _shifted(self, non_expert: np.ndarray, expert: np.ndarray, rng: np.random.Generator):
        """A pair moved on the paper by one random x-y offset, uniform within
        +-config.augment_shift_m on each axis, the same for both (physical units). Where the
        positions are scaled by the dataset's bounds (position_scaling 'dataset') the offset is
        clipped so that the pair stays within them: the generator's sigmoid output could not
        reach a target beyond them. A generator that sees absolute x-y otherwise learns where
        the training characters' strokes lie, and keys their force on it."""
        offset = rng.uniform(-1, 1, 2) * self.config.augment_shift_m
        bounds = self.normaliser.dataset_bounds
        if bounds is not None and self.normaliser.modes[0] == 'dataset':
            both = np.concatenate([non_expert[:, :2], expert[:, :2]])
            low = np.minimum(bounds.low[:2] - both.min(axis=0), 0.0)
            high = np.maximum(bounds.high[:2] - both.max(axis=0), 0.0)
            offset = np.clip(offset, low, high)
        out = []
        for channels in (non_expert, expert):
            c = np.array(channels, dtype=float)
            c[:, :2] += offset
            out.append(c)
        return out[0], out[1]

    def _rotated(self, non_expert: np.ndarray, expert: np.ndarray, rng: np.random.Generator,
                 normalised: bool = True):
        """A pair turned on the paper by one random angle (uniform within
        config.augment_rotation_deg) about the non-expert's character centre: x-y positions and
        the lateral forces Fx, Fy turn together (friction and the hand's push follow the
        motion), so strokes of 永 come in directions its five strokes never had. Normalised
        (physical units with normalised=False)."""
        angle = np.radians(rng.uniform(-1, 1) * self.config.augment_rotation_deg)
        turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        centre = ShapeMap.centre(non_expert)
        out = []
        for channels in (non_expert, expert):
            c = np.array(channels, dtype=float)
            c[:, :2] = centre + (c[:, :2] - centre) @ turn.T
            if self.normaliser.force_frame == 'paper':   # in the stroke's frame they stay
                c[:, 3:5] = c[:, 3:5] @ turn.T
            out.append(self.normaliser.stats_for(c).normalise(c) if normalised else c)
        return out[0], out[1]

    def __len__(self):
        return len(self.inputs)

    def __getitem__(self, index):
        return {'A': self.inputs[index], 'B': self.targets[index]}


def build_paired_dataset(expert: list[Motion], non_expert: list[Motion], config: GanConfig,
                         normaliser: Normaliser | None = None) -> PairedWindowDataset:
    """The training set of paper section 3.1 (see module docstring).

    ``normaliser``: reuse fitted bounds (resuming a run); by default fitted on these motions.
    """
    if not non_expert:
        raise ValueError('no non-expert demonstration to learn from')
    expert = [trim_idle(to_model_rate(m, config), config.trim_idle_s) for m in expert]
    non_expert = [trim_idle(to_model_rate(m, config), config.trim_idle_s) for m in non_expert]
    for motion in non_expert:
        if len(motion) < config.window:
            raise ValueError(f'non-expert motion {_describe(motion)} has {len(motion)} samples '
                             f'at {config.sample_rate_hz:g} Hz, shorter than one window of '
                             f'{config.window}')
    if normaliser is None:
        normaliser = Normaliser.fit(expert + non_expert, config)

    window = config.dtw_window_samples
    pairs = pair_with_experts(non_expert, expert, window, config.pairing)
    physical, paces = [], []
    for pair in pairs:
        non_expert_motion = non_expert[pair.non_expert_index]
        smoothing = config.alignment_smoothing_samples
        mapping = alignment_map(non_expert_motion, expert[pair.expert_index], window,
                                config.alignment_axes, smoothing)
        aligned_expert = aligned_along(non_expert_motion, expert[pair.expert_index], mapping, smoothing)
        physical.append((non_expert_motion.channels(), aligned_expert.channels()))
        paces.append(pace_of(mapping[2], config.sample_rate_hz))
    if config.shape_correction == 'affine' and normaliser.shape_map is None:
        normaliser.shape_map = ShapeMap.fit(physical)
    if config.lateral_force == 'dynamics' and normaliser.lateral_force is None:
        normaliser.lateral_force = LateralForce.fit([m.channels() for m in expert],
                                                    config.sample_rate_hz)
    sequences, prepared, features = [], [], []
    for non_expert_channels, expert_channels in physical:
        non_expert_channels = normaliser.prepare_input(non_expert_channels)
        expert_channels = normaliser.prepare_target(expert_channels, non_expert_channels)
        prepared.append((non_expert_channels, expert_channels))
        sequences.append((normaliser.stats_for(non_expert_channels).normalise(non_expert_channels),
                          normaliser.stats_for(expert_channels).normalise(expert_channels)))
        features.append(stroke_features(non_expert_channels, config.sample_rate_hz, config.stroke_features))
    return PairedWindowDataset(sequences, pairs, normaliser, config, prepared,
                               paces if config.timeline == 'expert' else None,
                               features if config.stroke_features != 'none' else None)


def _describe(motion: Motion) -> str:
    labels = {k: motion.labels[k] for k in ('skill', 'task', 'trial', 'source')
              if k in motion.labels}
    return str(labels) if labels else f'of {len(motion)} samples'
