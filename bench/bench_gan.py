"""Benchmark of the translation GAN and its DTW (a script, not a test).

    python bench/bench_gan.py                     # latency, throughput, DTW timings
    python bench/bench_gan.py --model ckpt.safetensors
    python bench/bench_gan.py --ablation          # paper-like vs force-aware, Table II ratios

Prints
  * translation latency of 8 s and 60 s motions after the model is loaded (median of repeats),
  * training throughput in windows/s (optimize_parameters on batches of the config),
  * DTW of two 800-sample series: the project's plain-Python reference recurrence beside
    dtaidistance's C kernel, in the same run, with their ratio,
  * with --ablation: the force ablation (config force_aware false = paper-like, true = improved)
    trained on the synthetic operator's demonstrations and scored on held-out trials.
Numbers depend on the machine and its load; the script prints the device and thread count.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mo2mo_ros.core import dtw  # noqa: E402
from mo2mo_ros.core.gan.checkpoint import save_checkpoint  # noqa: E402
from mo2mo_ros.core.gan.config import load_config  # noqa: E402
from mo2mo_ros.core.gan.dataset import Normaliser  # noqa: E402
from mo2mo_ros.core.gan.model import Pix2Pix1d  # noqa: E402
from mo2mo_ros.core.gan.trainer import resolve_device  # noqa: E402
from mo2mo_ros.core.gan.translate import Translator  # noqa: E402
from mo2mo_ros.core.motion import Motion  # noqa: E402
from mo2mo_ros.core.windowing import MinMax  # noqa: E402


def timed(function, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return times


def smooth_motion(duration_s: float, rate_hz: float, seed: int = 0) -> Motion:
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    freqs = rng.uniform(0.1, 1.5, (6, 3))
    channels = np.stack([sum(np.sin(2 * np.pi * f * t + p) for f, p in
                             zip(freqs[k], rng.uniform(0, 6, 3))) for k in range(6)], axis=1)
    return Motion.from_channels(t, channels * [0.02, 0.02, 0.002, 0.3, 0.3, 1.0] + [0, 0, 0, 0,
                                                                                    0, 1.5])


def bench_translation(config, model_path: Path | None, device: str, repeats: int):
    if model_path is None:
        # Latency does not depend on the weight values: an untrained model of the config.
        model = Pix2Pix1d(config, 'cpu')
        bounds = MinMax([-0.1, -0.1, -0.01, -2, -2, 0], [0.1, 0.1, 0.03, 2, 2, 4])
        normaliser = Normaliser(('input',) * 3 + (config.effective_force_scaling,) * 3, bounds)
        model_path = Path(tempfile.mkdtemp()) / 'untrained.safetensors'
        save_checkpoint(model_path, config, normaliser, model.netG)
    started = time.perf_counter()
    translator = Translator.load(model_path, device)
    print(f'model load: {1e3 * (time.perf_counter() - started):.1f} ms ({model_path.name})')
    config = translator.config
    for seconds in (8.0, 60.0):
        motion = smooth_motion(seconds + 0.01, config.sample_rate_hz)
        translator.translate(motion)  # warm-up: first call allocates
        times = timed(lambda: translator.translate(motion), repeats)
        windows = len(range(0, len(motion) - config.window + 1, config.translate_window_step))
        print(f'translate {seconds:4.0f} s motion ({len(motion)} samples, ~{windows} windows of '
              f'{config.window}, step {config.translate_window_step}): median '
              f'{1e3 * statistics.median(times):.1f} ms, min {1e3 * min(times):.1f} ms '
              f'over {repeats}')


def bench_training(config, device: str, steps: int):
    model = Pix2Pix1d(config, device)
    batch = {'A': torch.rand(config.batch_size, 6, config.window),
             'B': torch.rand(config.batch_size, 6, config.window)}
    model.set_input(batch)
    model.optimize_parameters()  # warm-up

    def step():
        model.set_input(batch)
        model.optimize_parameters()
        if model.device.type == 'cuda':
            torch.cuda.synchronize()
    times = timed(step, steps)
    per_step = statistics.median(times)
    print(f'training: {config.batch_size / per_step:.1f} windows/s (batch {config.batch_size} '
          f'of {config.window} samples, ngf {config.ngf}, ndf {config.ndf}, split D '
          f'{config.effective_split_discriminator}; median step {1e3 * per_step:.0f} ms over '
          f'{steps})')


def bench_dtw(length: int, repeats: int):
    rng = np.random.default_rng(0)
    a = np.cumsum(rng.standard_normal(length))
    b = np.cumsum(rng.standard_normal(length))
    c_times = timed(lambda: dtw.axis_distance(a, b), max(repeats, 20))
    reference_times = timed(lambda: dtw.reference_distance(a, b), 1)
    assert abs(dtw.axis_distance(a, b) - dtw.reference_distance(a, b)) < 1e-9
    c_path = timed(lambda: dtw.path(np.stack([a, b], 1), np.stack([b, a], 1)), max(repeats, 20))
    ref, fast = reference_times[0], statistics.median(c_times)
    print(f'DTW {length}x{length}: reference (plain Python) {1e3 * ref:.0f} ms, dtaidistance C '
          f'kernel {1e3 * fast:.2f} ms -> C is {ref / fast:.0f}x faster (same distance); '
          f'2-D path (C) {1e3 * statistics.median(c_path):.2f} ms')


#: Variants of the ablation: name -> config overrides. Same data, seed and epochs for each.
ABLATION_VARIANTS = {
    'paper-like': dict(force_aware=False, residual_generator=False),
    'force-aware': dict(force_aware=True, residual_generator=False),
    'force-aware + residual G': dict(force_aware=True, residual_generator=True),
}


def bench_ablation(config, epochs: int, epochs_decay: int, device: str, n_train: int,
                   character: str, variants=None):
    """Train and score each variant (default ABLATION_VARIANTS) on the same data."""
    from mo2mo_ros.core.gan.trainer import train
    from mo2mo_ros.core.operator_model import plan_writing
    from mo2mo_ros.tools.evaluate import evaluate_motions, format_table

    def trials(profile, seeds):
        return [plan_writing(character, profile, seed=s, rate_hz=config.sample_rate_hz)
                .as_ideal_motion(0.3) for s in seeds]
    experts, novices = trials('expert', range(n_train)), trials('non_expert', range(n_train))
    held_experts = trials('expert', [100])
    held_novices = trials('non_expert', [100, 101])
    for motion in experts + novices + held_experts + held_novices:
        motion.labels['bag'] = f"{motion.labels['skill']}#{motion.labels['trial']}"
    print(f'ablation: character {character!r}, {n_train} expert + {n_train} non-expert '
          f'training trials, held out: 1 expert, 2 non-expert; {epochs}+{epochs_decay} epochs')
    for name, overrides in (variants or ABLATION_VARIANTS).items():
        variant = config.replace(**overrides)
        started = time.perf_counter()
        result = train(experts, novices, variant, tempfile.mkdtemp(), epochs=epochs,
                       epochs_decay=epochs_decay, device=device, progress=False)
        translator = Translator.load(result.checkpoint_path)
        table = evaluate_motions(translator, held_experts, held_novices)['mean']
        print(format_table(table, f'\n{name} ({overrides}): '
                                  f'{len(result.dataset)} windows, '
                                  f'{time.perf_counter() - started:.0f} s training, final L1 '
                                  f"{result.history['G_L1'][-1]:.4f}"))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--config', help='GAN YAML (default config/gan.yaml)')
    parser.add_argument('--model', type=Path, help='trained checkpoint for the latency runs')
    parser.add_argument('--device', default='auto')
    parser.add_argument('--threads', type=int, default=2, help='torch CPU threads')
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--train-steps', type=int, default=5)
    parser.add_argument('--ablation', action='store_true')
    parser.add_argument('--ablation-epochs', type=int, default=30)
    parser.add_argument('--ablation-epochs-decay', type=int, default=10)
    parser.add_argument('--ablation-trials', type=int, default=4)
    parser.add_argument('--ablation-character', default='ei')
    parser.add_argument('--ablation-window', type=int, help='override window (and steps /4)')
    parser.add_argument('--ablation-ngf', type=int)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    device = str(resolve_device(args.device))
    config = load_config(args.config)
    print(f'device {device}, torch {torch.__version__}, {torch.get_num_threads()} CPU threads')
    bench_translation(config, args.model, device, args.repeats)
    bench_training(config, device, args.train_steps)
    bench_dtw(800, args.repeats)
    if args.ablation:
        overrides = {}
        if args.ablation_window:
            overrides.update(window=args.ablation_window,
                             train_window_step=max(1, args.ablation_window // 8),
                             translate_window_step=max(1, args.ablation_window // 4))
        if args.ablation_ngf:
            overrides.update(ngf=args.ablation_ngf, ndf=args.ablation_ngf)
        bench_ablation(config.replace(**overrides), args.ablation_epochs,
                       args.ablation_epochs_decay, device, args.ablation_trials,
                       args.ablation_character)


if __name__ == '__main__':
    main()
