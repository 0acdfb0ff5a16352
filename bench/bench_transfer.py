"""Benchmark of transfer to unseen characters on synthetic data (a script, not a test).

    python bench/bench_transfer.py                          # config/gan.yaml as it is
    python bench/bench_transfer.py --set position_frame=absolute residual_generator=position
    python bench/bench_transfer.py --characters 心 木 --epochs 10 --epochs-decay 5

The `transfer` command's protocol (config/evaluation.yaml: train on the training characters,
score on held-out ones with the nearest training expert copied as the no-model reference), on
the recorded-like stand-in of bench_gan.recorded_like instead of the node graph: seconds per
trial instead of ~10 s, for comparing variants. --seeds tuning (default) uses seeds of its own,
neither the training nor the evaluation seeds of config/evaluation.yaml, so what is tuned here
is judged by `transfer` on trials never looked at.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'bench'))

from bench_gan import DEMO_ORIGIN, DEMO_REST, DEMO_SIZE, recorded_like  # noqa: E402
from mo2mo_ros.core.gan.config import load_config  # noqa: E402
from mo2mo_ros.core.gan.trainer import train  # noqa: E402
from mo2mo_ros.core.gan.translate import Translator  # noqa: E402
from mo2mo_ros.core.operator_model import find_character, plan_writing  # noqa: E402
from mo2mo_ros.tools.transfer import (COPIED, GENERATED, NearestExpertCopy,  # noqa: E402
                                      epochs_for, format_report, load_evaluation_config,
                                      score_character, summarise)

TUNING_SEEDS = {'expert': [7001, 7002], 'non_expert': [7101, 7102]}


def trials(character: str, profile: str, seeds) -> list:
    motions = []
    for seed in seeds:
        plan = plan_writing(character, profile, seed=seed, origin=DEMO_ORIGIN, size=DEMO_SIZE,
                            rest=DEMO_REST)
        motion = recorded_like(plan)
        motion.labels['bag'] = f'{character}/{profile}#{seed}'
        motions.append(motion)
    return motions


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--set', nargs='*', default=[], metavar='KEY=VALUE',
                        help='GAN config overrides (YAML values)')
    parser.add_argument('--characters', nargs='*', help='held-out characters (default: config)')
    parser.add_argument('--train-characters', nargs='*', help='default: config')
    parser.add_argument('--seeds', choices=('tuning', 'evaluation'), default='tuning')
    parser.add_argument('--epochs', type=int)
    parser.add_argument('--epochs-decay', type=int)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    evaluation = load_evaluation_config()
    overrides = {k: yaml.safe_load(v) for k, v in (item.split('=', 1) for item in args.set)}
    config = load_config(overrides=overrides)
    training = args.train_characters or evaluation['training_characters']
    held = [find_character(c).name for c in (args.characters or evaluation['held_out_characters'])]
    seeds = TUNING_SEEDS if args.seeds == 'tuning' else evaluation['evaluation_seeds']
    tr_seeds = evaluation['training_seeds']
    experts = [m for c in training for m in trials(c, 'expert', tr_seeds['expert'])]
    novices = [m for c in training for m in trials(c, 'non_expert', tr_seeds['non_expert'])]
    started = time.perf_counter()
    epochs, decay = epochs_for(config, len(training))
    result = train(experts, novices, config, tempfile.mkdtemp(),
                   epochs=epochs if args.epochs is None else args.epochs,
                   epochs_decay=decay if args.epochs_decay is None else args.epochs_decay,
                   device='cpu', progress=False)
    print(f'trained on {training} with {overrides or "config/gan.yaml"}: '
          f'{time.perf_counter() - started:.0f} s, {len(result.dataset)} windows', flush=True)
    translators = {GENERATED: Translator.load(result.checkpoint_path),
                   COPIED: NearestExpertCopy(experts, config)}
    per_character = {}
    for character in [find_character(c).name for c in training] + held:
        per_character[character] = score_character(
            translators, trials(character, 'expert', seeds['expert']),
            trials(character, 'non_expert', seeds['non_expert']), config.sample_rate_hz, config)
    print(format_report(summarise(per_character, held), training,
                        title=f'Transfer on recorded-like data ({args.seeds} seeds)'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
