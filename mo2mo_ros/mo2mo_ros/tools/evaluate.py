"""Paper Table II: per-axis DTW distance to the expert of the non-expert and generated motions.

    evaluate --model output/gan/checkpoint_last.safetensors --split output/gan/split.json
    evaluate --model model.safetensors --bags heldout/expert_3 heldout/novice_6 \
             --replay replay_bag --output table.json

Each held-out non-expert trial is translated by the model and scored, with the non-expert
itself, against the held-out expert trial of its own character nearest to it (the pairing
distance of training). Bags of several characters give a table per character and the mean over
characters (`transfer` runs the whole held-out protocol).
Distances follow mo2mo_ros.evaluation.dtw.DEFINITION on motions resampled to the model's rate;
ratios are candidate / non-expert, beside the paper's. Target of the project: every ratio of
the generated motion <= 0.70.

Where the bags hold counterparts of the non-expert trials (skill label `counterpart`, recorded
by `transfer`: the expert writing that trial's task), every candidate is also scored against
its trial's counterpart (the paired reference, transfer.score_trials): r = d(candidate,
counterpart) / d(non-expert, counterpart) per axis, the floor = the second counterpart, and the
share of the gap closed (1 - r) / (1 - floor).

From Python: dtw_table(expert_motion, {'non-expert': m1, 'generated': m2}).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


from ..core.motion import Motion
from ..core.names import AXIS_LABELS, EXPERT, FOLLOWER_MOTION, LEADER_MOTION, NON_EXPERT
from .scoring import (BASELINE, GENERATED, PAPER_RATIOS, PAPER_TABLE_II,  # noqa: F401
                      TARGET_RATIO, dtw_table, floor_for, format_table, mean_over_characters,
                      mean_table, score_trials, summarise_paired)
from .train import skill_of, strip_ros_args

def evaluate_motions(translator, experts: list[Motion], non_experts: list[Motion],
                     extra: dict | None = None, counterparts: dict | None = None) -> dict:
    """Tables for each held-out non-expert trial against its nearest held-out expert.

    extra: {name: Motion} more candidates added to every trial's table (e.g. a replay).
    counterparts: {non-expert bag label: [its counterparts, the reference first]}: also
    'paired', the tables against the counterpart with their summary (transfer.summarise_paired).
    """
    scored = score_trials({GENERATED: translator}, experts, non_experts,
                          translator.config.sample_rate_hz, translator.config, extra=extra,
                          counterparts=counterparts)
    trials = scored['paper']
    result = {'trials': trials, 'mean': mean_table(trials), **per_character(trials),
              'model': str(translator.path), 'model_sha256': translator.sha256}
    if scored['paired']:
        by_task = {}
        for table in scored['paired']:
            by_task.setdefault(table['task'], []).append(table)
        result['paired'] = {'trials': scored['paired'],
                            **summarise_paired(by_task, list(by_task),
                                               floor_for(translator.config))}
    return result


def counterparts_of(motions: list[Motion]) -> dict:
    """{the bag name of a trial: [its counterparts by trial number]} among motions read from
    bags (labels: skill counterpart, counterpart_of)."""
    found = {}
    for motion in motions:
        if str(motion.labels.get('skill', '')) == 'counterpart':
            found.setdefault(str(motion.labels.get('counterpart_of', '')), []).append(motion)
    return {bag: sorted(own, key=lambda m: int(m.labels.get('trial', 0)))
            for bag, own in found.items()}


def per_character(trials: list[dict]) -> dict:
    """{'characters': {task: mean_table of its trials}, 'character_mean': {candidate: {axis:
    mean over the characters of their ratio}}}: every character counts once, however many
    trials it has (trials are paired within their task)."""
    tasks = list(dict.fromkeys(t['task'] for t in trials))
    characters = {task: mean_table([t for t in trials if t['task'] == task]) for task in tasks}
    return {'characters': characters, 'character_mean': mean_over_characters(characters)}


def split_heldout(path, given_bags: bool = False) -> list[Path]:
    """The held-out bags of train's split.json at path. ValueError, saying why and what to do,
    where it is not a split or (without --bags beside it) its held-out list is empty: a model
    trained with --holdout 0 kept nothing out."""
    try:
        split = json.loads(Path(path).read_text())
        listed = [Path(b) for b in split['heldout_expert'] + split['heldout_non-expert']]
    except json.JSONDecodeError as error:
        raise ValueError(f'--split {path} is not JSON ({error}): give the split.json that '
                         '`train` wrote') from None
    except (KeyError, TypeError):
        raise ValueError(f'--split {path} has no heldout_expert / heldout_non-expert lists: give '
                         'the split.json that `train` wrote') from None
    if not listed and not given_bags:
        raise ValueError(f'--split {path}: its held-out list is empty (the model was trained '
                         'with --holdout 0: nothing was kept out); give held-out bags with '
                         '--bags, or train with --holdout 1 or more')
    return listed


def build_parser() -> argparse.ArgumentParser:
    # prog: the program's name as called (evaluate, or `mo2mo evaluate`: cli/verbs/tools.py)
    parser = argparse.ArgumentParser(description='Paper Table II on held-out trials: DTW '
                                     'distance to the expert, per axis.')
    parser.add_argument('--model', required=True, help='checkpoint (.safetensors)')
    parser.add_argument('--bags', nargs='+', help='held-out bags (or folders of bags)')
    parser.add_argument('--split', help="train's split.json: use its held-out bags")
    parser.add_argument('--topic', default=LEADER_MOTION, help='default: %(default)s')
    parser.add_argument('--replay', help='bag recorded while the follower replayed the '
                        'generated motion: adds a "replay" column (one non-expert trial only)')
    parser.add_argument('--replay-topic', default=FOLLOWER_MOTION, help='default: %(default)s')
    parser.add_argument('--output', help='JSON path (default: evaluation.json beside the model)')
    parser.add_argument('--device', default='cpu')
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(strip_ros_args(sys.argv[1:] if argv is None else argv))
    from ..bags import cut_short_reason, find_bags, read_motion
    from ..translators.gan.translate import Translator
    try:
        bags = []
        if args.split:
            bags += split_heldout(args.split, given_bags=bool(args.bags))
        if args.bags:
            bags += find_bags(args.bags)
        if not bags:
            raise ValueError('give held-out bags with --bags or --split')
        motions = []
        for bag in dict.fromkeys(bags):
            motion = read_motion(bag, topic=args.topic)
            if why := cut_short_reason(motion.labels):   # its trial never ended
                print(f'[evaluate] skipping {bag}: {why}', file=sys.stderr)
                continue
            motions.append(motion)
            motions[-1].labels['bag'] = Path(bag).name   # what a counterpart names its trial by
        experts = [m for m in motions if skill_of(m) == EXPERT]
        non_experts = [m for m in motions if skill_of(m) == NON_EXPERT]
        if not experts or not non_experts:
            raise ValueError(f'need held-out expert and non-expert bags (got {len(experts)} '
                             f'expert, {len(non_experts)} non-expert)')
        extra = {}
        if args.replay:
            if len(non_experts) != 1:
                raise ValueError('--replay needs exactly one held-out non-expert trial')
            extra['replay'] = read_motion(args.replay, topic=args.replay_topic)
        translator = Translator.load(args.model, args.device)
        result = evaluate_motions(translator, experts, non_experts, extra, counterparts_of(motions))
    except (OSError, ValueError, KeyError) as error:
        print(f'[evaluate] error: {error}', file=sys.stderr)
        return 2
    for trial in result['trials']:
        print(format_table(trial, f"non-expert {trial['non_expert']}  vs  expert "
                                  f"{trial['expert']}"))
        print()
    if len(result['trials']) > 1:
        print(format_table(result['mean'], f"mean over {len(result['trials'])} trials"))
    if len(result['characters']) > 1:
        for task, table in result['characters'].items():
            print()
            print(format_table(table, f"character {task or '(unlabelled)'}: mean over "
                                      f"{table['trials']} trials"))
        print(f"\nratio to {BASELINE}, mean over {len(result['characters'])} characters: "
              + '; '.join(f'{name} ' + ' '.join(f'{AXIS_LABELS[a]} {v:.2f}' for a, v in r.items())
                          for name, r in result['character_mean'].items()))
    if 'paired' in result:
        from .scoring import format_paired_report
        print('\n' + format_paired_report(result['paired']))
    output = Path(args.output) if args.output else Path(args.model).parent / 'evaluation.json'
    output.write_text(json.dumps(result, indent=1))
    print(f'[evaluate] saved {output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
