"""Training loop: paired windows -> Pix2Pix1d, with loss history and curves, a checkpoint every
epoch, exact resume and seeded reproducibility; progress is a bar on a terminal only (stdout)
and one line per epoch.

Output folder:
  checkpoint_last.safetensors   weights + optimiser/RNG state after the latest epoch (resume)
  checkpoint_epoch_NNNN.safetensors   one per epoch when config.keep_epoch_checkpoints
  history.json                  per-epoch mean losses and learning rate
  loss_curves.png               the same, plotted
"""
from __future__ import annotations

import json
import random
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from ...core.motion import Motion
from ...core.progress import progress_bar, progress_line
from .checkpoint import load_checkpoint, load_state_strict, save_checkpoint
from .config import GanConfig
from .dataset import PairedWindowDataset, build_paired_dataset
from .model import LOSS_NAMES, Pix2Pix1d

LAST_CHECKPOINT = 'checkpoint_last.safetensors'
#: Epochs between loss-curve redraws (it is also drawn at the end); plotting is not free.
PLOT_EVERY_EPOCHS = 10


@dataclass
class TrainResult:
    model: Pix2Pix1d
    dataset: PairedWindowDataset
    history: dict
    checkpoint_path: Path
    output_dir: Path
    epochs_done: int
    windows_per_second: float


def resolve_device(name: str | None) -> torch.device:
    """'auto' (or None): CUDA when present, else CPU."""
    if name in (None, '', 'auto'):
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    device = torch.device(name)
    if device.type == 'cuda' and not torch.cuda.is_available():
        raise ValueError(f'device {name} requested but CUDA is not available')
    return device


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2 ** 32)
    torch.manual_seed(seed)  # also seeds every CUDA device
    torch.backends.cudnn.deterministic = True
    torch.backends.cudnn.benchmark = False


def _rng_states(loader_generator: torch.Generator, device: torch.device) -> dict:
    states = {'torch_cpu': torch.get_rng_state(), 'loader': loader_generator.get_state()}
    if device.type == 'cuda':
        states['torch_cuda'] = torch.cuda.get_rng_state(device)
    return states


def save_loss_curves(history: dict, path: Path) -> Path:
    """Loss curves PNG, drawn with the Agg canvas directly (no pyplot, no global backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    figure = Figure(figsize=(9, 6), dpi=100)
    FigureCanvasAgg(figure)
    epochs = np.arange(1, len(history.get('G_L1', [])) + 1)
    gan_axes, l1_axes = figure.subplots(2, 1, sharex=True)
    for name in ('D_real', 'D_fake', 'G_GAN'):
        gan_axes.plot(epochs, history.get(name, []), label=name)
    gan_axes.set_ylabel('BCE')
    gan_axes.legend()
    for name in ('G_L1', 'G_L1_position', 'G_L1_force'):
        l1_axes.plot(epochs, history.get(name, []), label=name)
    l1_axes.set_yscale('log')
    l1_axes.set_ylabel('L1 (normalised units)')
    l1_axes.set_xlabel('epoch')
    l1_axes.legend()
    figure.tight_layout()
    figure.savefig(path)
    return path


def train(expert: list[Motion], non_expert: list[Motion], config: GanConfig, output_dir,
          *, epochs: int | None = None, epochs_decay: int | None = None, seed: int | None = None,
          resume=None, device: str | None = None, progress: bool = True,
          info: dict | None = None) -> TrainResult:
    """Train the translation GAN on demonstrations; returns the model and where it was saved.

    epochs / epochs_decay / seed / device override the config's. resume: a checkpoint path, or
    True for output_dir's last checkpoint; the run continues with the checkpoint's config (its
    epochs may be raised by the overrides) and restores weights, optimisers and RNG states, so
    an interrupted run ends where an uninterrupted one would.
    """
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    overrides = {k: v for k, v in (('epochs', epochs), ('epochs_decay', epochs_decay),
                                   ('seed', seed), ('device', device)) if v is not None}
    checkpoint = None
    if resume:
        resume_path = output_dir / LAST_CHECKPOINT if resume is True else Path(resume)
        checkpoint = load_checkpoint(resume_path)
        # Architecture and data settings come from the checkpoint; only the run length, the
        # device and the seed may be changed on resume.
        config = checkpoint.config.replace(**overrides)
    else:
        config = config.replace(**overrides)

    torch_device = resolve_device(config.device)
    seed_everything(config.seed)
    dataset = build_paired_dataset(expert, non_expert, config,
                                   normaliser=checkpoint.normaliser if checkpoint else None)
    model = Pix2Pix1d(config, torch_device)
    loader_generator = torch.Generator().manual_seed(config.seed)
    history = {name: [] for name in LOSS_NAMES + ('lr',)}
    start_epoch = 0
    if checkpoint is not None:
        if not checkpoint.has_training_state:
            raise ValueError(f'{checkpoint.path} holds no optimiser state: cannot resume from it')
        load_state_strict(model.netG, checkpoint.generator_state, 'generator', checkpoint.path)
        load_state_strict(model.netD, checkpoint.discriminator_state, 'discriminator',
                          checkpoint.path)
        model.optimizer_G.load_state_dict(checkpoint.optimizer_states['opt_G'])
        model.optimizer_D.load_state_dict(checkpoint.optimizer_states['opt_D'])
        start_epoch = checkpoint.epoch
        with warnings.catch_warnings():  # stepping schedulers to the saved epoch, no training
            warnings.simplefilter('ignore', UserWarning)
            for _ in range(start_epoch):
                model.update_learning_rate()
        history = {name: list(checkpoint.history.get(name, [])) for name in history}
        torch.set_rng_state(checkpoint.rng_states['torch_cpu'])
        loader_generator.set_state(checkpoint.rng_states['loader'])
        if torch_device.type == 'cuda' and 'torch_cuda' in checkpoint.rng_states:
            torch.cuda.set_rng_state(checkpoint.rng_states['torch_cuda'], torch_device)

    loader = DataLoader(dataset, batch_size=config.batch_size, shuffle=True,
                        generator=loader_generator, num_workers=0, drop_last=False)
    info = {**(checkpoint.info if checkpoint else {}), **(info or {}),
            'windows': len(dataset), 'pairs': [vars(p) for p in dataset.pairs]}
    last_path = output_dir / LAST_CHECKPOINT
    total = config.total_epochs
    windows_seen, seconds_training = 0, 0.0

    for epoch in range(start_epoch, total):
        if config.time_warp > 0 or config.augment_rotation_deg > 0 or config.augment_shift_m > 0:
            # seeded by (seed, epoch), so a resumed run warps its epochs as an uninterrupted one
            dataset.rewarp(np.random.default_rng([config.seed, epoch]))
        sums = {name: 0.0 for name in LOSS_NAMES}
        batches = 0
        bar = progress_bar(loader, enabled=progress, desc=f'epoch {epoch + 1}/{total}',
                           leave=False, unit='batch')
        started = time.perf_counter()
        for batch in bar:
            model.set_input(batch)
            losses = model.optimize_parameters()
            for name in LOSS_NAMES:
                sums[name] += losses[name]
            batches += 1
            windows_seen += len(batch['A'])
            bar.set_postfix(D=f"{losses['D_real'] + losses['D_fake']:.3f}",
                            G_GAN=f"{losses['G_GAN']:.3f}", L1=f"{losses['G_L1']:.4f}")
        seconds_training += time.perf_counter() - started
        for name in LOSS_NAMES:
            history[name].append(sums[name] / max(batches, 1))
        history['lr'].append(model.optimizer_G.param_groups[0]['lr'])
        model.update_learning_rate()
        if progress:   # the bar on a terminal only; this line everywhere
            progress_line(f"epoch {epoch + 1}/{total}  L1 {history['G_L1'][-1]:.4f} "
                          f"(pos {history['G_L1_position'][-1]:.4f}, "
                          f"force {history['G_L1_force'][-1]:.4f})  "
                          f"G_GAN {history['G_GAN'][-1]:.3f}  "
                          f"D {history['D_real'][-1] + history['D_fake'][-1]:.3f}")
        state = dict(config=config, normaliser=dataset.normaliser, netG=model.netG,
                     netD=model.netD,
                     optimizers={'opt_G': model.optimizer_G, 'opt_D': model.optimizer_D},
                     epoch=epoch + 1, history=history,
                     rng_states=_rng_states(loader_generator, torch_device), info=info)
        save_checkpoint(last_path, **state)
        if config.keep_epoch_checkpoints:
            save_checkpoint(output_dir / f'checkpoint_epoch_{epoch + 1:04d}.safetensors', **state)
        (output_dir / 'history.json').write_text(json.dumps(history, indent=1))
        if (epoch + 1) % PLOT_EVERY_EPOCHS == 0:
            save_loss_curves(history, output_dir / 'loss_curves.png')

    if history['G_L1']:
        save_loss_curves(history, output_dir / 'loss_curves.png')
    return TrainResult(model=model, dataset=dataset, history=history, checkpoint_path=last_path,
                       output_dir=output_dir, epochs_done=max(total, start_epoch),
                       windows_per_second=windows_seen / seconds_training
                       if seconds_training > 0 else 0.0)
