"""Benchmark of transfer to unseen characters on synthetic data (a script, not a test).

    python bench/bench_transfer.py                          # config/gan.yaml as it is
    python bench/bench_transfer.py --set position_frame=absolute residual_generator=position
    python bench/bench_transfer.py --characters 心 木 --epochs 10 --epochs-decay 5
    python bench/bench_transfer.py --oracle --no-model     # what a perfect shape correction reaches
    python bench/bench_transfer.py --no-model --characters 手 人   # the references alone

The `transfer` command's protocol (config/evaluation.yaml: train on the training characters,
score on characters never trained with the nearest training expert copied as the no-model
reference), on the recorded-like stand-in of bench_gan.recorded_like instead of the node graph:
seconds per trial instead of ~10 s, for comparing variants. It scores evaluation.yaml's
tuning_characters by default, never its held-out ones (those judge the targets, in `transfer`).
--seeds tuning (default) uses seeds of its own, neither the training nor the evaluation seeds of
config/evaluation.yaml, so what is tuned here is judged by `transfer` on characters and trials
never looked at.

Every run also scores the ideal expert (scoring.IDEAL_EXPERT, IdealExpert below) as the ceiling
row: the counterpart's task planned with the expert's systematic skill and every random skill
term at zero. The floor of the gap closed is one random expert trial of the task, so the ideal
expert closes more than 1 of the gap, and 1 means "as close as another expert trial".
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'mo2mo_ros'))   # the package folder: mo2mo_ros from this source tree
sys.path.insert(0, str(ROOT / 'bench'))

from bench_gan import DEMO_ORIGIN, DEMO_REST, DEMO_SIZE, recorded_like  # noqa: E402
from mo2mo_ros.translators.gan.config import load_config, parse_overrides  # noqa: E402
from mo2mo_ros.translators.gan.trainer import train  # noqa: E402
from mo2mo_ros.translators.gan.translate import Translator  # noqa: E402
from mo2mo_ros.operator.planner import plan_counterpart, plan_writing, trial_task  # noqa: E402
from mo2mo_ros.characters import find_character  # noqa: E402
from mo2mo_ros.operator.profiles import RANDOM_SKILL, ideal_profile, load_profiles  # noqa: E402,F401
from mo2mo_ros.tools.scoring import EXPERT_HAND, IDEAL_EXPERT, candidate_floors  # noqa: E402
from mo2mo_ros.translators.expert_hand import ExpertHand  # noqa: E402
from mo2mo_ros.tools.transfer import (COPIED, GENERATED, NearestExpertCopy,  # noqa: E402
                                      epochs_for, floor_for, format_paired_report, format_report,
                                      load_evaluation_config, score_trials, skill_cards,
                                      summarise, summarise_paired)

TUNING_SEEDS = {'expert': [7001, 7002], 'non_expert': [7101, 7102]}
#: The non-expert's shape errors that are the same in every trial (config/operator_profiles.yaml),
#: and those of its trial-to-trial variation that are skill (operator.TrialTask: how
#: consistently a writer proportions and slants a character is skill)
SYSTEMATIC_SHAPE = ('width_factor', 'height_factor', 'slant', 'harai_length_factor',
                    'hane_length_factor')
RANDOM_SHAPE = ('jitter', 'trial_aspect_cv', 'trial_slant_sd')
#: The shape keys whose draws TrialTask defines as task (the trial's scale and placement): an
#: oracle or reference that changed them would write another task than the trial's counterpart
TASK_SHAPE = ('scale_cv', 'trial_offset_m')
ORACLE_SYSTEMATIC = 'oracle: systematic shape corrected'
ORACLE_BOTH = 'oracle: ... and as consistent as the expert'
def trials(character: str, profile: str, seeds) -> list:
    motions = []
    for seed in seeds:
        plan = plan_writing(character, profile, seed=seed, origin=DEMO_ORIGIN, size=DEMO_SIZE,
                            rest=DEMO_REST)
        motion = recorded_like(plan)
        motion.labels['bag'] = f'{character}/{profile}#{seed}'
        motions.append(motion)
    return motions


def counterparts(character: str, seeds, jitter_seeds=(1, 2)) -> dict:
    """{bag label of each non-expert trial: [its counterparts]} (operator_model.plan_counterpart,
    recorded-like)."""
    out = {}
    for seed in seeds:
        motions = []
        for jitter in jitter_seeds:
            plan = plan_counterpart(character, 'non_expert', seed, jitter, size=DEMO_SIZE,
                                    origin=DEMO_ORIGIN, rest=DEMO_REST)
            motions.append(recorded_like(plan))
            motions[-1].labels['bag'] = f'{character}/counterpart#{seed}.{jitter}'
        out[f'{character}/non_expert#{seed}'] = motions
    return out


class ShapeOracle:
    """Not a translator but a bound on one: the same non-expert trial (character, seed, so the
    same random draws) planned again with the expert's values of some shape keys. With
    SYSTEMATIC_SHAPE it is a translation that corrects every systematic error of the shape
    perfectly and takes the rest, this trial's own placement, size and jitter, from the input;
    with RANDOM_SHAPE too, its trial-to-trial jitter, aspect and slant are the expert's. The task
    (TrialTask: the trial's scale and placement, TASK_SHAPE) is always the input's: a key of
    TASK_SHAPE is refused, since the oracle would then write another task than the counterpart
    it is scored against."""

    def __init__(self, keys):
        task = [k for k in keys if k in TASK_SHAPE]
        if task:
            raise ValueError(f'ShapeOracle keys {task} are task (operator.TrialTask: the '
                             "trial's scale and placement), not skill: leave them out of keys")
        profiles = load_profiles()
        non_expert, expert = profiles['non_expert'], profiles['expert']
        self.profile = dataclasses.replace(
            non_expert, shape={**non_expert.shape, **{k: expert.shape[k] for k in keys}})

    def translate(self, motion):
        plan = plan_writing(motion.labels['task'], self.profile, seed=int(motion.labels['trial']),
                            origin=DEMO_ORIGIN, size=DEMO_SIZE, rest=DEMO_REST)
        return recorded_like(plan)


def ideal_expert_profile(expert=None):
    """operator.profiles.ideal_profile of the expert (config/operator_profiles.yaml's, or
    `expert`): its systematic skill only, every random term (RANDOM_SKILL) off."""
    return ideal_profile(load_profiles()['expert'] if expert is None else expert)


class IdealExpert:
    """The ceiling reference (scoring.IDEAL_EXPERT), not a translator: the counterpart's task
    of the input trial (trial_task of its character and seed: scale and placement) planned with
    ideal_expert_profile, recorded-like. It reads only the input's labels (task, trial)."""

    def __init__(self, trial_profile: str = 'non_expert', jitter_seed: int = 1):
        self.profile = ideal_expert_profile()
        self.trial_profile, self.jitter_seed = trial_profile, jitter_seed

    def plan(self, character: str, seed: int):
        task = trial_task(character, self.trial_profile, seed, DEMO_SIZE)
        return plan_writing(character, self.profile, self.jitter_seed, origin=DEMO_ORIGIN,
                            size=DEMO_SIZE, rest=DEMO_REST, task=task)

    def translate(self, motion):
        return recorded_like(self.plan(motion.labels['task'], int(motion.labels['trial'])))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--set', nargs='*', default=[], metavar='KEY=VALUE',
                        help='GAN config overrides (YAML values)')
    parser.add_argument('--characters', nargs='*',
                        help="characters never trained (default: evaluation.yaml's "
                             'tuning_characters; its held-out ones are for transfer only)')
    parser.add_argument('--train-characters', nargs='*', help='default: config')
    parser.add_argument('--seeds', choices=('tuning', 'evaluation'), default='tuning')
    parser.add_argument('--epochs', type=int)
    parser.add_argument('--epochs-decay', type=int)
    parser.add_argument('--oracle', action='store_true',
                        help='also score ShapeOracle: what a perfect shape correction reaches')
    parser.add_argument('--no-model', action='store_true', help='train none (with --oracle)')
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    evaluation = load_evaluation_config()
    overrides = parse_overrides(args.set)
    config = load_config(overrides=overrides)
    training = args.train_characters or evaluation['training_characters']
    held = [find_character(c).name for c in (args.characters or evaluation['tuning_characters'])]
    seeds = TUNING_SEEDS if args.seeds == 'tuning' else evaluation['evaluation_seeds']
    tr_seeds = evaluation['training_seeds']
    experts = [m for c in training for m in trials(c, 'expert', tr_seeds['expert'])]
    non_experts = [m for c in training for m in trials(c, 'non_expert', tr_seeds['non_expert'])]
    translators = {COPIED: NearestExpertCopy(experts, config),
                   EXPERT_HAND: ExpertHand.fit(experts, non_experts, config.sample_rate_hz)}
    if not args.no_model:
        started = time.perf_counter()
        epochs, decay = epochs_for(config, len(training))
        result = train(experts, non_experts, config, tempfile.mkdtemp(),
                       epochs=epochs if args.epochs is None else args.epochs,
                       epochs_decay=decay if args.epochs_decay is None else args.epochs_decay,
                       device='cpu', progress=False)
        print(f'trained on {training} with {overrides or "config/gan.yaml"}: '
              f'{time.perf_counter() - started:.0f} s, {len(result.dataset)} windows', flush=True)
        translators = {GENERATED: Translator.load(result.checkpoint_path), **translators}
    if args.oracle:
        translators[ORACLE_SYSTEMATIC] = ShapeOracle(SYSTEMATIC_SHAPE)
        translators[ORACLE_BOTH] = ShapeOracle(SYSTEMATIC_SHAPE + RANDOM_SHAPE)
    translators[IDEAL_EXPERT] = IdealExpert()   # the ceiling row
    per_character, paired, recorded = {}, {}, {}
    for character in [find_character(c).name for c in training] + held:
        non_experts = trials(character, 'non_expert', seeds['non_expert'])
        own = counterparts(character, seeds['non_expert'])
        scored = score_trials(translators, trials(character, 'expert', seeds['expert']),
                              non_experts, config.sample_rate_hz, config, counterparts=own)
        per_character[character], paired[character] = scored['paper'], scored['paired']
        recorded[character] = {'non-expert': non_experts, 'counterparts': own}
    print(format_report(summarise(per_character, held), training,
                        title=f'Transfer on recorded-like data ({args.seeds} seeds)'))
    # each row against its own timeline's floor, as transfer's (the expert hand and the ideal
    # expert as written); the oracles, on the input's timeline, against floor_for(config)
    print(format_paired_report(summarise_paired(paired, held, floor_for(config),
                                                floors=candidate_floors(config))))
    if GENERATED in translators:
        cards, _ = skill_cards(recorded, translators[GENERATED], held,
                               Path(tempfile.mkdtemp()))
        print(cards.split('\n### ')[0])   # the mean over the characters, not each card
    return 0


if __name__ == '__main__':
    sys.exit(main())
