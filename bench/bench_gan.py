"""Benchmark of the translation GAN and its DTW (a script, not a test).

    python bench/bench_gan.py                     # latency, throughput, DTW timings
    python bench/bench_gan.py --model ckpt.safetensors
    python bench/bench_gan.py --ablation          # paper-like vs improved, Table II ratios
    python bench/bench_gan.py --ablation --ablation-data output/demo/bags   # on recorded bags
    python bench/bench_gan.py --ablation --ablation-data output/demo/bags --ablation-repeats 3

Prints
  * translation latency of 8 s and 60 s motions after the model is loaded (median of repeats),
  * training throughput in windows/s (optimize_parameters on batches of the config),
  * DTW of two 800-sample series: the project's plain-Python reference recurrence beside
    dtaidistance's C kernel, in the same run, with their ratio,
  * with --ablation: paper-like vs improved variants (ABLATION_VARIANTS) trained on the paper's
    protocol (2 expert + 5 non-expert trials of 'ei', the last of each held out) and scored on
    the held-out trials (Table II ratios); data from recorded demo bags, or synthetic: the
    operator's ideal plan motion or a recorded-like simulation of the leader (recorded_like).
    On bags, --ablation-repeats K cross-validates over K folds (every trial held out once).
    A nearest-expert reference (tools.transfer.NearestExpertCopy, no model) is scored beside them.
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
sys.path.insert(0, str(ROOT / 'mo2mo_ros'))   # the package folder: mo2mo_ros from this source tree

from mo2mo_ros.evaluation import dtw  # noqa: E402
from mo2mo_ros.translators.gan.checkpoint import save_checkpoint  # noqa: E402
from mo2mo_ros.translators.gan.config import load_config  # noqa: E402
from mo2mo_ros.translators.gan.dataset import Normaliser  # noqa: E402
from mo2mo_ros.translators.gan.model import Pix2Pix1d  # noqa: E402
from mo2mo_ros.translators.gan.trainer import resolve_device  # noqa: E402
from mo2mo_ros.translators.gan.translate import Translator  # noqa: E402
from mo2mo_ros.robots.robot_model import HOME  # noqa: E402
from mo2mo_ros.core.motion import Motion  # noqa: E402
from mo2mo_ros.core.names import AXES, AXIS_LABELS  # noqa: E402
from mo2mo_ros.core.windowing import MinMax  # noqa: E402
from mo2mo_ros.tools.transfer import NearestExpertCopy  # noqa: E402
from mo2mo_ros.tools.scoring import GENERATED  # noqa: E402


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
        normaliser = Normaliser(('input',) * 3 + (config.effective_force_scaling,) * 3, bounds,
                                force_frame=config.force_frame, rate_hz=config.sample_rate_hz)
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


#: Variants of the ablation: name -> config overrides of config/gan.yaml. Same data, seed and
#: epochs for each. 'paper-like' is the paper's setup (section 3 / Table II): per-input min/max
#: of every channel, one discriminator, one L1 weight, a plain (non-residual) U-Net, and the
#: nearest expert as the only target, aligned in steps, windows of the recorded pace.
PAPER_DATA = dict(pairing='nearest', time_warp=0.0, alignment_smoothing_s=0.0,
                  upsampling='transpose', correction_smoothing_s=0.0, xy_smoothing_s=0.0)
ABLATION_VARIANTS = {
    'paper-like': dict(force_aware=False, residual_generator=False, position_scaling='input',
                       **PAPER_DATA),
    'force-aware': dict(force_aware=True, residual_generator=False, position_scaling='input',
                        **PAPER_DATA),
    '+ residual G, dataset scaling': dict(PAPER_DATA),
    'improved (config/gan.yaml)': dict(),
}

#: The paper's protocol as the demo records it (mo2mo_ros.tools.demo): 'ei', expert trials 1-3
#: (seeds 1-3) and non-expert trials 1-6 (seeds 101-106); the last trial of each is held out.
PROTOCOL_SEEDS = {'expert': (1, 2, 3), 'non_expert': (101, 102, 103, 104, 105, 106)}
#: Where the demo writes (config/operator.yaml) and the leader's rest pose at the start.
DEMO_ORIGIN, DEMO_SIZE, DEMO_REST = (0.10, 0.10), 0.08, HOME
#: Moving masses the hand accelerates under bilateral control: leader + follower, each the
#: controller's nominal mass (config/bilateral_controller.yaml, 1.2 / 0.7 / 0.3 kg in x / y / z).
PAIR_MASS_KG = (2.4, 1.4, 0.6)


def recorded_like(plan, mass=PAIR_MASS_KG, paper_stiffness=1000.0, paper_damping=10.0,
                  friction=0.3, rate_hz: float = 100.0) -> Motion:
    """A cheap stand-in for the leader motion the node graph records (/motion/leader): the hand
    impedance (HandImpedance of the plan's profile) drives the combined mass of leader and
    follower, the paper (config/sim_follower.yaml: 1000 N/m, 10 N s/m, friction 0.3) pushes on
    the follower, and the recorded force is the hand's (pushing down: Fz < 0; it includes the
    push that accelerates the masses). Against a recorded demo of the same plan it tracks the
    position to ~1 mm and the force with correlation ~0.7; it is for benchmarking only."""
    from mo2mo_ros.operator.hand import HandImpedance
    hand = HandImpedance.from_profile(plan.profile)
    mass = np.asarray(mass, float)
    dt = 1.0 / plan.rate_hz
    x, v = plan.position[0].copy(), np.zeros(3)
    positions, forces = np.empty_like(plan.position), np.empty_like(plan.position)
    for i in range(len(plan.t)):
        f = hand.force(plan.position[i], plan.velocity[i], plan.press_force[i], x, v)
        env = np.zeros(3)
        if x[2] < 0:
            normal = max(0.0, -paper_stiffness * x[2] - paper_damping * v[2])
            env[2] = normal
            env[:2] = -friction * normal * v[:2] / max(np.hypot(v[0], v[1]), 1e-4)
        v = v + (f + env) / mass * dt
        x = x + v * dt
        positions[i], forces[i] = x, f
    labels = {'skill': plan.profile, 'task': plan.character, 'trial': plan.seed,
              'source': 'recorded_like'}
    return Motion(plan.t.copy(), positions, forces, labels).resampled(rate_hz)


def crossval_folds(experts: list[Motion], non_experts: list[Motion], folds: int):
    """Fold k of `folds` holds out the k-th share of the expert and of the non-expert trials
    (in trial order; with 3 experts and 6 non-experts and 3 folds: expert k and non-experts
    2k-1, 2k) and trains on the rest: every trial is held out once."""
    if not 1 <= folds <= min(len(experts), len(non_experts)):
        raise ValueError(f'{folds} folds need at least as many expert and non-expert trials '
                         f'(have {len(experts)}, {len(non_experts)})')
    def share(motions, k):
        return set(np.array_split(np.arange(len(motions)), folds)[k].tolist())
    draws = []
    for k in range(folds):
        held_e, held_n = share(experts, k), share(non_experts, k)
        draws.append((([m for i, m in enumerate(experts) if i not in held_e],
                       [m for i, m in enumerate(non_experts) if i not in held_n]),
                      ([experts[i] for i in sorted(held_e)], [non_experts[i] for i in sorted(held_n)])))
    return draws


def protocol_draws(data: str, draws: int = 1, character: str = 'ei'):
    """[((train experts, train non-experts), (held-out experts, held-out non-experts)), ...]
    of the paper protocol. data: 'ideal' (HandPlan.as_ideal_motion, drag 0.3) or
    'recorded-like' (recorded_like): `draws` independent draws, seeds shifted by 1000 each, the
    last trial of each skill held out; or a folder of recorded bags (the demo's bags/):
    `draws` cross-validation folds (crossval_folds; 1 = the split of `train --holdout 1`)."""
    if data not in ('ideal', 'recorded-like'):
        from mo2mo_ros.bags import find_bags
        from mo2mo_ros.tools.train import load_demonstrations, split_holdout
        demos = load_demonstrations(find_bags([data]))
        # the protocol's character only (the demo's bags also hold its unseen character)
        experts, non_experts = ([m for m in split_holdout(demos[k], 0)[0]
                             if m.labels.get('task') == character] for k in ('expert', 'non-expert'))
        if draws == 1:
            return [((experts[:-1], non_experts[:-1]), (experts[-1:], non_experts[-1:]))]
        return crossval_folds(experts, non_experts, draws)
    return [protocol_motions(data, 1000 * k, character) for k in range(draws)]


def protocol_motions(data: str, seed_offset: int = 0, character: str = 'ei'):
    """((train experts, train non-experts), (held-out experts, held-out non-experts)) of the
    paper protocol on synthetic data: 'ideal' or 'recorded-like' (see protocol_draws).
    seed_offset shifts every seed (another draw of the same protocol)."""
    from mo2mo_ros.operator.planner import plan_writing

    def trial(profile, seed):
        plan = plan_writing(character, profile, seed=seed + seed_offset, origin=DEMO_ORIGIN,
                            size=DEMO_SIZE, rest=DEMO_REST)
        motion = (plan.as_ideal_motion(0.3).resampled(100.0) if data == 'ideal'
                  else recorded_like(plan))
        motion.labels['bag'] = f'{profile}#{seed + seed_offset}'
        return motion
    experts = [trial('expert', s) for s in PROTOCOL_SEEDS['expert']]
    non_experts = [trial('non_expert', s) for s in PROTOCOL_SEEDS['non_expert']]
    return (experts[:-1], non_experts[:-1]), (experts[-1:], non_experts[-1:])


RETRIEVAL = 'nearest expert (no model)'


def bench_ablation(config, device: str, data: str = 'recorded-like', repeats: int = 1,
                   epochs: int | None = None, epochs_decay: int | None = None, variants=None):
    """Train and score each variant (default ABLATION_VARIANTS) on the paper protocol's data;
    Table II on the held-out trials, and the mean ratio over `repeats` draws of the protocol."""
    from mo2mo_ros.translators.gan.trainer import train
    from mo2mo_ros.tools.evaluate import evaluate_motions, format_table, mean_table
    draws = protocol_draws(data, repeats)
    (e_train, n_train), (e_held, n_held) = draws[0]
    kind = 'draw(s)' if data in ('ideal', 'recorded-like') else 'cross-validation fold(s)'
    print(f'\nablation on {data!r} data: {len(e_train)} expert + {len(n_train)} non-expert '
          f'training trials, held out {len(e_held)} + {len(n_held)}; {len(draws)} {kind}')
    summary, worst = {}, {}
    tables = []
    for (e_train, n_train), (e_held, n_held) in draws:
        tables += evaluate_motions(NearestExpertCopy(e_train, config), e_held,
                                   n_held)['trials']
    summary[RETRIEVAL] = mean_table(tables)['ratios'][GENERATED]
    worst[RETRIEVAL] = {a: max(t['ratios'][GENERATED][a] for t in tables) for a in AXES}
    for name, overrides in (variants or ABLATION_VARIANTS).items():
        variant = config.replace(**overrides)
        tables, seconds = [], []
        for (e_train, n_train), (e_held, n_held) in draws:
            started = time.perf_counter()
            result = train(e_train, n_train, variant, tempfile.mkdtemp(), epochs=epochs,
                           epochs_decay=epochs_decay, device=device, progress=False)
            seconds.append(time.perf_counter() - started)
            translator = Translator.load(result.checkpoint_path)
            tables += evaluate_motions(translator, e_held, n_held)['trials']
        table = mean_table(tables)
        summary[name] = table['ratios'][GENERATED]
        worst[name] = {a: max(t['ratios'][GENERATED][a] for t in tables) for a in AXES}
        run_epochs = variant.total_epochs if epochs is None else epochs + (epochs_decay or 0)
        print(format_table(table, f'\n{name} {overrides or ""}: window {variant.window}, '
                                  f'ngf {variant.ngf}, {run_epochs} epochs, '
                                  f'{len(result.dataset)} windows, {statistics.mean(seconds):.0f} '
                                  f's training per run, final L1 '
                                  f'{result.history["G_L1"][-1]:.4f}'))
        for trial in tables:
            print(f"  held out {Path(trial['non_expert']).name} vs {Path(trial['expert']).name}: "
                  + ' '.join(f"{AXIS_LABELS[a]} {trial['ratios'][GENERATED][a]:.2f}"
                             for a in AXES))
    print(f'\nsummary: generated / non-expert DTW ratio on held-out trials (target <= 0.70), '
          f'ratio of the mean distances over {len(tables)} trial(s) | worst trial')
    print('  '.join(['variant'.ljust(30)] + [AXIS_LABELS[a].rjust(5) for a in AXES] + ['|']
                    + [AXIS_LABELS[a].rjust(5) for a in AXES]))
    for name, ratios in summary.items():
        print('  '.join([name.ljust(30)] + [f'{ratios[a]:5.2f}' for a in AXES] + ['|']
                        + [f'{worst[name][a]:5.2f}' for a in AXES]))
    return summary


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--config', help='GAN YAML (default config/gan.yaml)')
    parser.add_argument('--model', type=Path, help='trained checkpoint for the latency runs')
    parser.add_argument('--device', default='auto')
    parser.add_argument('--threads', type=int, default=2, help='torch CPU threads')
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--train-steps', type=int, default=5)
    parser.add_argument('--ablation', action='store_true')
    parser.add_argument('--ablation-data', default='recorded-like',
                        help="'ideal', 'recorded-like' (default) or a folder of demo bags")
    parser.add_argument('--ablation-repeats', type=int, default=1,
                        help='draws of the synthetic protocol (seeds shifted by 1000 each), or '
                             'cross-validation folds of the recorded bags (every trial held '
                             'out once; 1 = the last trial of each skill)')
    parser.add_argument('--ablation-epochs', type=int, help='default: the config')
    parser.add_argument('--ablation-epochs-decay', type=int, help='default: the config')
    parser.add_argument('--ablation-variants', nargs='+', help='names of ABLATION_VARIANTS')
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    device = str(resolve_device(args.device))
    config = load_config(args.config)
    print(f'device {device}, torch {torch.__version__}, {torch.get_num_threads()} CPU threads')
    bench_translation(config, args.model, device, args.repeats)
    bench_training(config, device, args.train_steps)
    bench_dtw(800, args.repeats)
    if args.ablation:
        variants = ({k: ABLATION_VARIANTS[k] for k in args.ablation_variants}
                    if args.ablation_variants else None)
        bench_ablation(config, device, args.ablation_data, args.ablation_repeats,
                       args.ablation_epochs, args.ablation_epochs_decay, variants)

if __name__ == '__main__':
    main()
