"""Hyper-parameters of the translation GAN, read from config/gan.yaml (their only home).

Every field is required in the YAML and unknown keys are rejected, so a typo cannot silently fall
back to a value written somewhere in the code. ``GanConfig.effective_*`` resolve the
``force_aware`` ablation switch: with it off the model is the paper's setup.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, fields
from pathlib import Path

import yaml

from ...core.names import POSITION_AXES

SCALINGS = ('input', 'dataset')
NORMS = ('batch', 'instance', 'none')
PAIRINGS = ('nearest', 'all')
UPSAMPLINGS = ('transpose', 'linear')
POSITION_FRAMES = ('absolute', 'window')
SHAPE_CORRECTIONS = ('none', 'affine')
FORCE_FRAMES = ('paper', 'stroke')
TIMELINES = ('input', 'expert')
LATERAL_FORCES = ('generated', 'dynamics')
XY_SOURCES = ('generated', 'input')
#: stroke_features.FEATURE_CHANNELS' names (config must not import the skill card)
STROKE_FEATURES = ('none', 'phase', 'phase_ending')
#: networks.GENERATORS' names (config must not import torch)
GENERATOR_NAMES = ('unet', 'resnet')


@dataclass(frozen=True)
class GanConfig:
    # data
    sample_rate_hz: float
    window: int
    train_window_step: int
    translate_window_step: int
    dtw_window_s: float | None
    pairing: str
    alignment_axes: tuple
    alignment_smoothing_s: float
    trim_idle_s: float | None
    time_warp: float
    augment_rotation_deg: float
    augment_shift_m: float
    timeline: str
    lateral_force: str
    xy_source: str
    pace_smoothing_s: float
    path_speed_smoothing_s: float
    xy_smoothing_s: float
    stroke_features: str
    # normalisation
    position_scaling: str
    position_frame: str
    shape_correction: str
    force_frame: str
    dataset_range_margin: float
    dataset_range_quantile: float
    # networks
    generator: str
    ngf: int
    ndf: int
    unet_levels: int
    n_layers_d: int
    kernel_size: int
    norm: str
    leaky_slope: float
    dropout: float
    dropout_levels: int
    dropout_at_inference: bool
    init_gain: float
    residual_generator: bool | str
    correction_smoothing_s: float
    upsampling: str
    # optimisation
    epochs: int
    epochs_decay: int
    batch_size: int
    lr: float
    beta1: float
    beta2: float
    lambda_l1: float
    lambda_jerk: float
    seed: int
    device: str
    keep_epoch_checkpoints: bool
    # force (ablation)
    force_aware: bool
    force_scaling: str
    lambda_l1_force: float
    split_discriminator: bool

    def __post_init__(self):
        object.__setattr__(self, 'alignment_axes', tuple(self.alignment_axes))
        problems = self._type_problems()
        if problems:   # (the checks below compare numbers)
            raise ValueError('invalid GAN config: ' + '; '.join(problems))
        if not self.alignment_axes or not set(self.alignment_axes) <= set(POSITION_AXES):
            problems.append(f'alignment_axes must be a non-empty subset of {POSITION_AXES}')
        for name in ('window', 'train_window_step', 'translate_window_step', 'ngf', 'ndf',
                     'unet_levels', 'n_layers_d', 'batch_size', 'kernel_size'):
            if int(getattr(self, name)) < 1:
                problems.append(f'{name} must be >= 1')
        for name in ('train_window_step', 'translate_window_step'):
            if getattr(self, name) > self.window:
                problems.append(f'{name} must not exceed window (samples would be skipped)')
        choices = {'position_scaling': SCALINGS, 'force_scaling': SCALINGS,
                   'position_frame': POSITION_FRAMES, 'shape_correction': SHAPE_CORRECTIONS,
                   'force_frame': FORCE_FRAMES, 'timeline': TIMELINES,
                   'generator': GENERATOR_NAMES, 'lateral_force': LATERAL_FORCES, 'xy_source': XY_SOURCES,
                   'stroke_features': STROKE_FEATURES,
                   'upsampling': UPSAMPLINGS, 'pairing': PAIRINGS, 'norm': NORMS}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                problems.append(f'{name} must be one of {allowed}')
        if self.residual_generator not in (True, False, 'position'):
            problems.append("residual_generator must be true, false or 'position'")
        if self.lambda_jerk < 0:
            problems.append('lambda_jerk must be >= 0')
        for name in ('correction_smoothing_s', 'pace_smoothing_s', 'path_speed_smoothing_s',
                     'xy_smoothing_s'):
            if getattr(self, name) < 0:
                problems.append(f'{name} must be >= 0')
        if self.alignment_smoothing_s < 0:
            problems.append('alignment_smoothing_s must be >= 0')
        if not 0.0 <= self.augment_rotation_deg <= 180.0:
            problems.append('augment_rotation_deg must be in [0, 180]')
        if self.augment_shift_m < 0:
            problems.append('augment_shift_m must be >= 0')
        if not 0.0 <= self.time_warp <= 1.0:
            problems.append('time_warp must be in [0, 1]')
        if not 0.0 <= self.dataset_range_quantile < 0.5:
            problems.append('dataset_range_quantile must be in [0, 0.5)')
        if not 0.0 <= self.dropout < 1.0:
            problems.append('dropout must be in [0, 1)')
        if self.sample_rate_hz <= 0 or self.lr <= 0:
            problems.append('sample_rate_hz and lr must be positive')
        if self.epochs < 0 or self.epochs_decay < 0 or self.epochs + self.epochs_decay < 1:
            problems.append('epochs + epochs_decay must be >= 1')
        if self.window < 2 ** self.unet_levels:
            problems.append(f'window {self.window} is shorter than the U-Net bottleneck '
                            f'2^{self.unet_levels}')
        if self.timeline != 'expert' and (self.pace_smoothing_s or self.path_speed_smoothing_s):
            problems.append('pace_smoothing_s and path_speed_smoothing_s act on timeline expert '
                            'only: set them to 0 or the timeline to expert')
        if self.correction_smoothing_s and not self.residual_generator:
            problems.append('correction_smoothing_s smooths a residual generator\'s correction: '
                            'residual_generator is false')
        if problems:
            raise ValueError('invalid GAN config: ' + '; '.join(problems))

    def _type_problems(self) -> list:
        """A value of the wrong type per field (a command line's --set reads YAML: 'abc' is a
        string, '' None): numbers are numbers (not booleans), counts integers, flags booleans."""
        problems = []
        for spec in fields(self):
            value, kind = getattr(self, spec.name), str(spec.type)
            if value is None and 'None' in kind:
                continue
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if kind.startswith('float') and not number:
                problems.append(f'{spec.name} must be a number, not {value!r}')
            elif kind == 'int' and not (number and float(value).is_integer()):
                problems.append(f'{spec.name} must be a whole number, not {value!r}')
            elif kind == 'int':
                object.__setattr__(self, spec.name, int(value))   # 256.0 -> 256
            elif kind == 'bool' and not isinstance(value, bool):
                problems.append(f'{spec.name} must be true or false, not {value!r}')
        return problems

    # --- the force_aware ablation switch, resolved ------------------------------------------
    @property
    def effective_force_scaling(self) -> str:
        return self.force_scaling if self.force_aware else 'input'

    @property
    def effective_lambda_l1_force(self) -> float:
        return self.lambda_l1_force if self.force_aware else self.lambda_l1

    @property
    def effective_split_discriminator(self) -> bool:
        return self.split_discriminator if self.force_aware else False

    @property
    def total_epochs(self) -> int:
        return self.epochs + self.epochs_decay

    @property
    def dtw_window_samples(self) -> int | None:
        if self.dtw_window_s is None:
            return None
        return max(1, int(round(self.dtw_window_s * self.sample_rate_hz)))

    @property
    def alignment_smoothing_samples(self) -> int:
        return int(round(self.alignment_smoothing_s * self.sample_rate_hz))

    def to_dict(self) -> dict:
        data = dataclasses.asdict(self)
        data['alignment_axes'] = list(self.alignment_axes)   # YAML / JSON friendly
        return data

    def replace(self, **changes) -> 'GanConfig':
        return config_from_dict({**self.to_dict(), **changes})


def config_from_dict(data: dict) -> GanConfig:
    """Build a GanConfig from a mapping holding exactly the dataclass fields."""
    if not isinstance(data, dict):
        raise ValueError(f'GAN config must be a mapping, got {type(data).__name__}')
    names = [f.name for f in fields(GanConfig)]
    unknown = sorted(set(data) - set(names))
    missing = [n for n in names if n not in data]
    if unknown or missing:
        raise ValueError(f'GAN config keys: unknown {unknown}, missing {missing}')
    return GanConfig(**{n: data[n] for n in names})


def default_config_path() -> Path:
    """config/gan.yaml of the package's config folder (core.paths.config_dir)."""
    from ...core.paths import config_dir
    return config_dir() / 'gan.yaml'


#: Keys that act only when a trained model translates: they may differ from the training run's
#: (Translator.load(..., overrides)); every other key is fixed by the weights.
TRANSLATION_KEYS = ('translate_window_step', 'xy_source', 'pace_smoothing_s',
                    'path_speed_smoothing_s', 'xy_smoothing_s')


def translation_overrides(config: GanConfig, overrides: dict | None) -> GanConfig:
    """config with `overrides` of TRANSLATION_KEYS applied (and checked); ValueError naming any
    other key, which only training can set."""
    fixed = sorted(set(overrides or {}) - set(TRANSLATION_KEYS))
    if fixed:
        raise ValueError(f'{", ".join(fixed)} cannot change once a model is trained (only '
                         f'{", ".join(TRANSLATION_KEYS)} can): train another')
    return config.replace(**overrides) if overrides else config


def parse_overrides(items) -> dict:
    """{key: value} from ['key=value', ...] (a command line's --set), each value read as YAML
    (true, 0.05, [x, y], expert). Raises ValueError naming an item without '='."""
    overrides = {}
    for item in items or ():
        key, sep, value = item.partition('=')
        if not sep or not key:
            raise ValueError(f'--set takes KEY=VALUE, not {item!r}')
        overrides[key] = yaml.safe_load(value)
    return overrides


def load_config(path: str | os.PathLike | None = None, overrides: dict | None = None) -> GanConfig:
    """Read a GAN config YAML (default: config/gan.yaml) and apply overrides (e.g. from a CLI)."""
    path = Path(path) if path is not None else default_config_path()
    with open(path, encoding='utf-8') as stream:
        data = yaml.safe_load(stream)
    if not isinstance(data, dict):
        raise ValueError(f'{path}: expected a mapping of hyper-parameters')
    return config_from_dict({**data, **(overrides or {})})
