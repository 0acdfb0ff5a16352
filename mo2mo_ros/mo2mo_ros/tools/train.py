"""Train the non-expert -> expert translation GAN (or another translator) on recorded bags.

    ros2 run mo2mo_ros train --bags data/demos --output-dir output/gan   # the expert hand, seconds
    train --bags data/demos --translator gan --epochs 50 --seed 1 --resume   # the paper's GAN

--translator names a kind of translators.TRANSLATORS: expert_hand by default (each stroke written
again with the training experts' hand; on thirty held-out characters it closes more of the gap
than the GAN on five axes of six: docs/results/2026-12-22-expert-hand-graph-physics.md), gan the
paper's. A kind other than the GAN is fitted by its own `fit` on the same split; the GAN's
options (--config, --set, --epochs, ...) are refused with it, naming --translator gan.

Each bag's custom metadata 'skill' ('expert' | 'non-expert') says which side it is on. By
default the last trial of each skill is held out (paper: one trial of each for evaluation); the
split is written to <output-dir>/split.json, which `evaluate --split` reads.

From Python, skip the bags: train_from_motions(expert_motions, non_expert_motions, output_dir).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..core.names import LEADER_MOTION, SKILLS, skill_of_label

if TYPE_CHECKING:   # torch (seconds to import) only once a command line asks to train
    from ..translators.gan.config import GanConfig
    from ..translators.gan.trainer import TrainResult
    from ..core.motion import Motion


def strip_ros_args(argv: list[str]) -> list[str]:
    """Drop `--ros-args ... [--]` blocks that `ros2 run` / launch append."""
    kept, inside = [], False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif inside and arg == '--':
            inside = False
        elif not inside:
            kept.append(arg)
    return kept


def skill_of(motion: Motion) -> str | None:
    """'expert' / 'non-expert' from the labels, tolerant of spelling ('non_expert', 'Novice')."""
    return skill_of_label(motion.labels.get('skill'))


def load_demonstrations(bags, topic: str = LEADER_MOTION) -> dict[str, list[Motion]]:
    """{'expert': [...], 'non-expert': [...]} read with bags; unlabelled bags are reported."""
    from ..bags import cut_short_reason, read_motion  # lazy: not needed to train from Motions
    found = {skill: [] for skill in SKILLS}
    for bag in bags:
        motion = read_motion(bag, topic=topic)
        if why := cut_short_reason(motion.labels):   # its trial never ended: no demonstration
            print(f'[train] skipping {bag}: {why}', file=sys.stderr)
            continue
        skill = skill_of(motion)
        if skill is None:
            print(f'[train] skipping {bag}: custom_data skill={motion.labels.get("skill")!r} '
                  f'is neither expert nor non-expert', file=sys.stderr)
            continue
        found[skill].append(motion)
    return found


def _trial_key(motion: Motion):
    trial = motion.labels.get('trial', '')
    # numeric trials in numeric order, then anything else by name, then by bag path
    return (0, int(trial), '') if str(trial).lstrip('-').isdigit() else (1, 0, str(trial)), \
        str(motion.labels.get('bag', ''))


def split_holdout(motions: list[Motion], holdout: int) -> tuple[list[Motion], list[Motion]]:
    """(train, held_out): the `holdout` last trials (by trial label) are held out."""
    ordered = sorted(motions, key=_trial_key)
    if holdout <= 0:
        return ordered, []
    if len(ordered) <= holdout:
        raise ValueError(f'{len(ordered)} trial(s) cannot spare {holdout} for evaluation '
                         f'(use --holdout 0 to train on all)')
    return ordered[:-holdout], ordered[-holdout:]


def train_from_motions(expert: list[Motion], non_expert: list[Motion], output_dir,
                       config: GanConfig | str | Path | None = None, **options) -> TrainResult:
    """Python entry: train on Motion lists. config: a GanConfig, a YAML path or None (default
    config/gan.yaml). options: epochs, epochs_decay, seed, resume, device, progress, info."""
    from ..translators.gan.config import GanConfig, load_config
    from ..translators.gan.trainer import train
    if not isinstance(config, GanConfig):
        config = load_config(config)
    return train(expert, non_expert, config, output_dir, **options)


#: the options only the GAN's training takes (refused with another --translator)
GAN_ONLY = ('epochs', 'epochs_decay', 'seed', 'resume', 'device')


def build_parser() -> argparse.ArgumentParser:
    # prog: the program's name as called (train, or `mo2mo train`: cli/verbs/tools.py)
    from ..translators import DEFAULT_TRANSLATOR, TRANSLATORS
    kinds = ['gan'] + [name for name, kind in TRANSLATORS.items() if kind.fit is not None]
    parser = argparse.ArgumentParser(
        description='Train the non-expert -> expert motion translation GAN (or --translator).')
    parser.add_argument('--translator', choices=kinds, default=DEFAULT_TRANSLATOR,
                        help='what to train: expert_hand (each stroke written again with the '
                             'training experts\' hand, fitted in seconds; issue 28) or gan (the '
                             'paper\'s; the options below marked GAN are its); default: '
                             '%(default)s')
    parser.add_argument('--bags', nargs='+', required=True,
                        help='bag folders, or folders containing them (labelled by custom_data '
                             'skill=expert|non-expert)')
    parser.add_argument('--config', help='GAN YAML (default: config/gan.yaml)')
    parser.add_argument('--set', nargs='+', action='extend', default=[], metavar='KEY=VALUE',
                        help='override GAN config keys, e.g. --set timeline=expert')
    parser.add_argument('--output-dir', default='output/gan',
                        help='checkpoints, loss curves, split.json (default: %(default)s)')
    parser.add_argument('--epochs', type=int, help='GAN: epochs at constant learning rate')
    parser.add_argument('--epochs-decay', type=int, help='GAN: epochs of linear learning-rate decay')
    parser.add_argument('--seed', type=int, help='GAN: random seed (default: from the config)')
    parser.add_argument('--resume', nargs='?', const=True, default=None, metavar='CHECKPOINT',
                        help='GAN: continue from CHECKPOINT, or from the output dir\'s last one')
    parser.add_argument('--device', help='GAN: auto | cpu | cuda | cuda:N (default: from the config)')
    parser.add_argument('--topic', default=LEADER_MOTION,
                        help='RobotState topic holding the demonstration (default: %(default)s)')
    parser.add_argument('--holdout', type=int, default=1,
                        help='last trials of each skill kept out for evaluation (default: 1)')
    parser.add_argument('--no-progress', action='store_true',
                        help='no progress output (default: a bar while stdout is a terminal, '
                             'and a line per epoch)')
    parser.add_argument('--threads', type=int, default=1,
                        help='torch CPU threads (default: %(default)s: on 2 cores with any other '
                             'process busy, 2 threads ran 7-9x slower per batch than 1)')
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(strip_ros_args(sys.argv[1:] if argv is None else argv))
    if args.threads < 1:
        print('[train] error: --threads must be at least 1', file=sys.stderr)
        return 2
    gan_only = [f'--{name.replace("_", "-")}' for name in GAN_ONLY
                if getattr(args, name) is not None]
    if args.translator != 'gan' and gan_only:
        from ..translators import DEFAULT_TRANSLATOR
        print(f'[train] error: {" ".join(gan_only)} train(s) the GAN, not the {args.translator}: '
              f'add --translator gan (the default is {DEFAULT_TRANSLATOR})', file=sys.stderr)
        return 2
    from ..bags import find_bags
    from ..translators.gan.config import load_config, parse_overrides
    try:
        config = load_config(args.config, parse_overrides(args.set))
        demos = load_demonstrations(find_bags(args.bags), args.topic)
        split = {skill: split_holdout(demos[skill], args.holdout) for skill in SKILLS}
        for skill in SKILLS:
            if not split[skill][0]:
                raise ValueError(f'no {skill} demonstration left to train on')
    except (OSError, ValueError) as error:
        print(f'[train] error: {error}', file=sys.stderr)
        return 2
    output_dir = Path(args.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    split_record = {f'{part}_{skill}': [str(m.labels.get('bag', '')) for m in motions]
                    for skill in SKILLS for part, motions in zip(('train', 'heldout'),
                                                                 split[skill])}
    split_record['topic'] = args.topic
    (output_dir / 'split.json').write_text(json.dumps(split_record, indent=1))
    for skill in SKILLS:
        print(f'[train] {skill}: {len(split[skill][0])} for training, '
              f'{len(split[skill][1])} held out', file=sys.stderr)
    if args.translator != 'gan':
        from ..translators import TRANSLATORS
        try:
            path = TRANSLATORS[args.translator].fit(split['expert'][0], split['non-expert'][0],
                                                    output_dir, config.sample_rate_hz)
        except (OSError, ValueError) as error:
            print(f'[train] error: {error}', file=sys.stderr)
            return 2
        print(f'[train] {args.translator} fitted on {len(split["expert"][0])} expert and '
              f'{len(split["non-expert"][0])} non-expert trials; model: {path}')
        return 0
    import torch   # only to train the GAN: --help and the other kinds answer without it

    from ..translators.gan.trainer import train
    torch.set_num_threads(args.threads)
    try:
        result = train(split['expert'][0], split['non-expert'][0], config, output_dir,
                       epochs=args.epochs, epochs_decay=args.epochs_decay, seed=args.seed,
                       resume=args.resume, device=args.device, progress=not args.no_progress,
                       info={'split': split_record})
    except (OSError, ValueError) as error:
        print(f'[train] error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'[train] interrupted; resume with --resume (last complete epoch is in '
              f'{output_dir})', file=sys.stderr)
        return 130
    print(f'[train] {result.epochs_done} epochs, {len(result.dataset)} windows, '
          f'{result.windows_per_second:.0f} windows/s; model: {result.checkpoint_path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
