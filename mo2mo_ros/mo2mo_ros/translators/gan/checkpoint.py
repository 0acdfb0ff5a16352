"""Checkpoints: safetensors weights + JSON metadata (config, normaliser, epoch, loss history).

Loading never executes code from the file: safetensors holds raw tensors and a JSON header, no
pickle. Anything that is not a checkpoint written by save_checkpoint (a pickle, a torch.save zip,
a truncated file, another model's safetensors) is refused with a ValueError naming the file.

Tensor names: ``G.<param>`` (generator), ``D.<param>`` (discriminator), ``opt_G.<index>.<key>``
and ``opt_D.<index>.<key>`` (Adam moments), ``rng.<name>`` (RNG states for an exact resume).
The translator needs only G and the metadata.
"""
from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from ...core.paths import file_sha256, not_a_regular_file  # noqa: F401 - importers of either
from .config import GanConfig, config_from_dict
from .dataset import Normaliser

FORMAT = 'mo2mo_ros.gan.pix2pix1d'
FORMAT_VERSION = '1'


@dataclass
class Checkpoint:
    path: Path
    config: GanConfig
    normaliser: Normaliser
    epoch: int                    # epochs completed
    history: dict                 # loss name -> list of per-epoch means
    generator_state: dict
    discriminator_state: dict = field(default_factory=dict)
    optimizer_states: dict = field(default_factory=dict)  # 'opt_G' / 'opt_D' -> state_dict
    rng_states: dict = field(default_factory=dict)        # name -> uint8 tensor
    info: dict = field(default_factory=dict)              # free-form metadata (e.g. data used)

    @property
    def has_training_state(self) -> bool:
        return bool(self.discriminator_state) and set(self.optimizer_states) == {'opt_G', 'opt_D'}


def _flatten_optimizer(name: str, state_dict: dict, tensors: dict) -> dict:
    """Moments into `tensors`; the rest (param groups, non-tensor state) returned for JSON."""
    plain_state = {}
    for index, slots in state_dict['state'].items():
        for key, value in slots.items():
            if torch.is_tensor(value):
                tensors[f'{name}.{index}.{key}'] = value.detach().cpu().contiguous()
            else:
                plain_state.setdefault(str(index), {})[key] = value
    return {'param_groups': state_dict['param_groups'], 'plain_state': plain_state}


def _unflatten_optimizer(name: str, described: dict, tensors: dict) -> dict:
    state = {}
    prefix = name + '.'
    for key, value in tensors.items():
        if key.startswith(prefix):
            index, slot = key[len(prefix):].split('.', 1)
            state.setdefault(int(index), {})[slot] = value
    for index, slots in described.get('plain_state', {}).items():
        state.setdefault(int(index), {}).update(slots)
    return {'state': state, 'param_groups': described['param_groups']}


def save_checkpoint(path, config: GanConfig, normaliser: Normaliser, netG: torch.nn.Module,
                    netD: torch.nn.Module | None = None, optimizers: dict | None = None,
                    epoch: int = 0, history: dict | None = None, rng_states: dict | None = None,
                    info: dict | None = None) -> Path:
    """Write a checkpoint atomically (a reader never sees half a file). Returns the path.

    optimizers: {'opt_G': Adam, 'opt_D': Adam} to allow resuming; omit for a G-only export.
    """
    path = Path(path)
    tensors = {f'G.{k}': v.detach().cpu().contiguous() for k, v in netG.state_dict().items()}
    if netD is not None:
        tensors.update({f'D.{k}': v.detach().cpu().contiguous()
                        for k, v in netD.state_dict().items()})
    described_optimizers = {name: _flatten_optimizer(name, opt.state_dict(), tensors)
                            for name, opt in (optimizers or {}).items()}
    for name, value in (rng_states or {}).items():
        tensors[f'rng.{name}'] = value.detach().cpu().contiguous()
    metadata = {
        'format': FORMAT, 'format_version': FORMAT_VERSION,
        'config': json.dumps(config.to_dict()),
        'normaliser': json.dumps(normaliser.to_dict()),
        'epoch': str(int(epoch)),
        'history': json.dumps(history or {}),
        'optimizers': json.dumps(described_optimizers),
        'info': json.dumps(info or {}),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + '.', suffix='.tmp', dir=path.parent)
    os.close(fd)
    try:
        save_file(tensors, tmp, metadata=metadata)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def load_checkpoint(path, device: str | torch.device = 'cpu') -> Checkpoint:
    """Read a checkpoint written by save_checkpoint.

    Raises FileNotFoundError if there is no file, ValueError if it is not such a checkpoint
    (anything but a regular file included: a device, a pipe, a folder).
    """
    path = Path(path)
    kind = not_a_regular_file(path)
    if kind is not None:
        raise ValueError(f'{path} is {kind}, not a checkpoint file')
    if not path.is_file():
        raise FileNotFoundError(f'no checkpoint file at {path}')
    try:
        # safetensors parses a JSON header and copies raw buffers: no code can run.
        with safe_open(str(path), framework='pt', device=str(device)) as reader:
            metadata = reader.metadata() or {}
            tensors = {name: reader.get_tensor(name) for name in reader.keys()}
    except (SafetensorError, OSError, RuntimeError, ValueError) as error:
        raise ValueError(f'{path} is not a readable safetensors checkpoint ({error})') from None
    if metadata.get('format') != FORMAT:
        raise ValueError(f'{path} is a safetensors file but not a {FORMAT} checkpoint')
    if metadata.get('format_version') != FORMAT_VERSION:
        raise ValueError(f'{path}: checkpoint format version {metadata.get("format_version")} '
                         f'is not supported (expected {FORMAT_VERSION})')
    try:
        config_data = json.loads(metadata['config'])
        # checkpoints written before alignment_axes was configurable aligned on x, y
        config_data.setdefault('alignment_axes', ['x', 'y'])
        config_data.setdefault('trim_idle_s', None)
        config_data.setdefault('dataset_range_quantile', 0.0)
        config_data.setdefault('pairing', 'nearest')
        config_data.setdefault('alignment_smoothing_s', 0.0)
        config_data.setdefault('time_warp', 0.0)
        config_data.setdefault('upsampling', 'transpose')
        config_data.setdefault('position_frame', 'absolute')
        config_data.setdefault('shape_correction', 'none')
        config_data.setdefault('augment_rotation_deg', 0.0)
        config_data.setdefault('augment_shift_m', 0.0)
        config_data.setdefault('timeline', 'input')
        config_data.setdefault('lateral_force', 'generated')
        config_data.setdefault('generator', 'unet')
        config_data.setdefault('lambda_jerk', 0.0)
        config_data.setdefault('correction_smoothing_s', 0.0)
        config_data.setdefault('xy_source', 'generated')
        config_data.setdefault('pace_smoothing_s', 0.0)
        config_data.setdefault('path_speed_smoothing_s', 0.0)
        config_data.setdefault('xy_smoothing_s', 0.0)
        config_data.setdefault('stroke_features', 'none')
        config = config_from_dict(config_data)
        normaliser = Normaliser.from_dict(json.loads(metadata['normaliser']))
        epoch = int(metadata['epoch'])
        history = json.loads(metadata['history'])
        described_optimizers = json.loads(metadata['optimizers'])
        info = json.loads(metadata.get('info', '{}'))
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f'{path}: damaged checkpoint metadata ({error})') from None

    def with_prefix(prefix):
        return {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}

    generator_state = with_prefix('G.')
    if not generator_state:
        raise ValueError(f'{path}: checkpoint holds no generator weights')
    return Checkpoint(
        path=path, config=config, normaliser=normaliser, epoch=epoch, history=history,
        generator_state=generator_state, discriminator_state=with_prefix('D.'),
        optimizer_states={name: _unflatten_optimizer(name, described, tensors)
                          for name, described in described_optimizers.items()},
        rng_states=with_prefix('rng.'), info=info)


def load_state_strict(net: torch.nn.Module, state: dict, what: str, path) -> None:
    """load_state_dict, with a mismatch reported as a ValueError about the file."""
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as error:
        raise ValueError(f'{path}: {what} weights do not fit the configured network '
                         f'({str(error).splitlines()[0]})') from None


def load_generator(path, device: str | torch.device = 'cpu'):
    """(generator ready for inference, Checkpoint): what translation needs."""
    from . import networks
    from .model import prepare_generator_for_inference
    checkpoint = load_checkpoint(path, device='cpu')
    netG = networks.define_G(checkpoint.config)
    load_state_strict(netG, checkpoint.generator_state, 'generator', path)
    netG = prepare_generator_for_inference(netG.to(device), checkpoint.config)
    return netG, checkpoint
