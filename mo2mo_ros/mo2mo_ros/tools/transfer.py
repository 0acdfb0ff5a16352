"""transfer: does the translation hold on tasks never trained? Table II per unseen character.

    transfer [--output-dir output/transfer] [--translator expert_hand|gan] [--model CKPT]
             [--upper K] [--epochs N --epochs-decay M]

The paper's claim is that the task comes from the input motion and the skill from the model. This
checks it on the characters of config/evaluation.yaml, which share no glyph with the training set:

1. record (resumable: finished bags are kept) the training set (training_characters x
   training_seeds) and the evaluation trials (every training and held-out character x
   evaluation_seeds, disjoint from the training seeds): headless by default (control/headless.py:
   the same compiled loop, robots, operator plans and bag layout without a graph, --jobs trials
   in parallel), or with --record-with graph through the node graph as `demo` does;
2. train a model on the training set (the `train` pipeline, config/gan.yaml; with C training
   characters 1/C of its epochs, see epochs_for), or use --model;
3. score each evaluation non-expert trial against its *counterpart* (the paired reference: the
   expert writing this very trial's task, operator.TrialTask, recorded through the graph
   with counterpart_seeds; the ratio r = d(candidate, counterpart) / d(non-expert,
   counterpart) per axis, mo2mo_ros.evaluation.dtw), with the floor = the second counterpart (another
   jitter seed) scored the same way and the share of the gap closed (1 - r) / (1 - floor)
   (scoring.GAP_DEFINITION: the headline is the share of the mean gap; scoring.FLOOR_MEANING: a
   share of 1 is "as close as another expert trial", not the best, so more than 1 is reachable);
   and, as the paper-comparison row, against the nearest expert trial of its own character
   (Table II). Beside the model, on the same trials: the nearest training expert copied as is
   (no model: what replaying an expert gives), the expert hand (translators.expert_hand, issue
   28: each stroke written again with the training experts' hand, fitted on the same training
   bags in seconds and saved as expert_hand.json), and with --upper K a model trained on that
   character itself (for the first K held-out characters). Each row's gap is against the floor
   of the timeline it is written on (scoring.candidate_floors): the GAN's by its config (the
   input's timeline by default), the expert hand's and the ideal expert's as written (the
   expert's timeline), the copied expert's on the input's (it is aligned onto it);
4. write transfer_report.md and transfer.json: per character the ratios of the mean distances
   to the non-expert's, its worst trial, the gap closed, the mean over the held-out set with its
   interval for every row, and the targets of issues 18 and 28 for the judged translator
   (--translator: the project's default, translators.DEFAULT_TRANSLATOR, as `mo2mo train`'s;
   the other one keeps its rows beside it): paired gap closed >= 0.6 on every axis on the
   held-out mean, no held-out character below 0.3, on the training characters with fresh seeds
   closer to the counterpart than the copied expert on >= 27 of 30 character-axes; its skill
   card of the held-out characters; the ink of the first --calligraphy held-out characters
   (non-expert, translation, counterpart: calligraphy_<character>_*.png).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from ..core.names import IDEAL_WRITER, LEADER_MOTION, NON_EXPERT, SKILLS, profile_key
from ..translators.base import DEFAULT_TRANSLATOR
from .scoring import (ANOTHER_EXPERT, BASELINE, COPIED, EXPERT_HAND, FLOOR,  # noqa: F401
                      FLOOR_AS_WRITTEN, GENERATED, TARGET_EACH, TARGET_GAP_EACH, TARGET_GAP_MEAN,
                      TARGET_MEAN, UPPER, NearestExpertCopy, candidate_floors, dtw_table,
                      epochs_for, floor_for, format_paired_report, format_report, gap_closed,
                      load_evaluation_config, mean_over_characters, mean_table, score_character,
                      score_trials, summarise, summarise_paired)

#: --translator: the kinds transfer judges (translators.TRANSLATORS' names) and their rows
JUDGED_ROWS = {'expert_hand': EXPERT_HAND, 'gan': GENERATED}
assert DEFAULT_TRANSLATOR in JUDGED_ROWS, 'transfer has no row for the default translator'

# ----------------------------------------------------------------------------------------------
# The command: record through the graph, train, score
# ----------------------------------------------------------------------------------------------

def transfer_trials(characters, seeds: dict, number_from: int = 1, counterpart_seeds=(),
                    ideal: bool = False):
    """The trials of `characters` with these seeds; with counterpart_seeds, each non-expert
    trial followed by its counterparts, and with `ideal` by the ideal expert of its task too
    (the ceiling: operator.profiles.ideal_profile, with the first counterpart seed)."""
    from .characters import key
    from ..client.console import Trial, counterparts
    from ..characters import find_character
    out = []
    for name in characters:
        character = key(find_character(name))
        for skill in SKILLS:
            for k, seed in enumerate(seeds[profile_key(skill)]):
                trial = Trial(skill, number_from + k, character, seed=seed)
                out.append(trial)
                if skill == NON_EXPERT:
                    out += counterparts(trial, counterpart_seeds)
                    if ideal and counterpart_seeds:
                        out += counterparts(trial, counterpart_seeds[:1], IDEAL_WRITER)
    return out


def recorded_motions(bags: Path, trials) -> dict:
    """{character: {'expert': [...], 'non-expert': [...], 'counterparts': {non-expert bag:
    [its counterparts in order]}, 'ideals': {non-expert bag: its ideal expert}}} of the
    recorded trials (leader motions)."""
    from ..bags import read_motion
    found = {}
    for trial in trials:
        motion = read_motion(bags / trial.bag_name, LEADER_MOTION)
        motion.labels['bag'] = trial.bag_name
        own = found.setdefault(trial.character,
                               {'expert': [], 'non-expert': [], 'counterparts': {}, 'ideals': {}})
        if trial.counterpart_of is not None and trial.skill == IDEAL_WRITER:
            own['ideals'][trial.counterpart_of.bag_name] = motion
        elif trial.counterpart_of is not None:
            own['counterparts'].setdefault(trial.counterpart_of.bag_name, []).append(motion)
        else:
            own[trial.skill].append(motion)
    return found


def fit_expert_hand(recorded: dict, characters, rate_hz: float, out: Path):
    """translators.expert_hand.ExpertHand fitted on the recorded training trials of
    `characters` (recorded_motions' dict), saved as out/expert_hand.json (data, never code)."""
    from ..translators.builtin import fit_expert_hand as fit
    from ..translators.expert_hand import ExpertHand
    return ExpertHand.load(fit([m for c in characters for m in recorded[c]['expert']],
                               [m for c in characters for m in recorded[c]['non-expert']], out,
                               rate_hz))


#: The skill card's columns the transfer report averages over the held-out characters
CARD_KEYS = ('ending_right', 'one_contact', 'hesitations', 'blots', 'pressure_r', 'duration_s',
             'jerk_rms', 'tremor_mm', 'pace_cv')


def skill_cards(recorded: dict, model, characters, figures: Path,
                label: str = GENERATED) -> tuple[str, dict]:
    """The skill card (mo2mo_ros.evaluation) of each of `characters` that has counterparts: its
    non-expert trials, their translations by `model` (labelled `label`: the GAN's 'generated',
    the expert hand's row name) and their first counterparts, scored against the counterpart,
    with a figure each (figures/skill_card_<character>.png); then the mean over those characters
    of each label's CARD_KEYS (and of the ratios to the counterpart). Markdown and {character:
    card data, 'mean': ...}."""

    from ..evaluation import METRICS, format_card, skill_card
    from ..evaluation.plot import plot_card
    sections, data, rows = [], {}, {}
    for character in characters:
        motions = recorded.get(character)
        if not motions or not motions['counterparts']:
            continue
        non_experts = [m for m in motions['non-expert'] if motions['counterparts'].get(m.labels['bag'])]
        card = skill_card({'non-expert': non_experts,
                           label: [model.translate(m) for m in non_experts],
                           'counterpart': [motions['counterparts'][m.labels['bag']][0]
                                           for m in non_experts]},
                          character, reference_label='counterpart')
        plot_card(card, figures / f'skill_card_{character}.png', title=character)
        sections.append(f'### {character}\n\n{format_card(card)}')
        data[character] = card.as_dict()
        for written_by, entry in card.labels.items():   # (not `label`: the translation's)
            row = rows.setdefault(written_by, {})
            for key in CARD_KEYS:
                row.setdefault(key, []).append(entry.summary.get(key, np.nan))
                if key in entry.versus:
                    row.setdefault(f'{key} / counterpart', []).append(entry.versus[key])
    if not rows:
        return '', data
    def mean_of(values):
        finite = [v for v in values if np.isfinite(v)]
        return float(np.mean(finite)) if finite else float('nan')
    mean = {name: {k: mean_of(v) for k, v in row.items()} for name, row in rows.items()}
    data['mean'] = mean
    columns = [k for k in mean['counterpart'] if k in CARD_KEYS] + [
        k for k in mean[label] if k not in CARD_KEYS]
    head = [METRICS[k].title if k in METRICS else
            f'{METRICS[k.split(" / ")[0]].title} / counterpart' for k in columns]
    lines = [f'Skill card, mean over {len(data) - 1} held-out characters (mo2mo_ros.evaluation; '
             'measured from the motions alone, the counterpart as reference):', '',
             '| label | ' + ' | '.join(head) + ' |', '|---' * (len(columns) + 1) + '|']
    for name, values in mean.items():
        lines.append(f'| {name} | ' + ' | '.join(
            '' if k not in values or not np.isfinite(values[k]) else f'{values[k]:.3g}'
            for k in columns) + ' |')
    return '\n'.join(lines) + '\n\n' + '\n'.join(sections), data


def calligraphy(recorded: dict, model, characters, figures: Path, label: str = GENERATED,
                count: int = 3) -> str:
    """The ink (core.calligraphy) of the first non-expert trial of each of the first `count` of
    `characters` that have counterparts, of its translation by `model` (the `label` row) as it
    commands the brush, and of its first counterpart, on the counterpart's extent:
    figures/calligraphy_<character>_{non_expert,translation,counterpart}.png. Markdown: a table,
    a row per character."""
    from ..core.calligraphy import default_extent, render_calligraphy
    from ..core.motion import Motion
    from ..evaluation.strokes import pressing_force

    def pressing(motion):
        """The down-force where the tip is on the paper (z <= 0), 0 elsewhere: the leader's and a
        translation's Fz is the hand's (< 0 pressing, and not 0 while it carries the brush)."""
        down = np.where(motion.position[:, 2] <= 0.0, pressing_force(motion), 0.0)
        return Motion(motion.t, motion.position, np.column_stack([motion.force[:, :2], down]),
                      motion.labels)
    rows = []
    for character in characters:
        motions = recorded.get(character)
        if len(rows) >= count:
            break
        if not motions:
            continue
        trial = next((m for m in motions['non-expert'] if motions['counterparts'].get(
            m.labels['bag'])), None)
        if trial is None:
            continue
        counterpart = pressing(motions['counterparts'][trial.labels['bag']][0])
        extent = default_extent(counterpart)
        files = []
        for name, motion in (('non_expert', pressing(trial)),
                             ('translation', pressing(model.translate(trial))),
                             ('counterpart', counterpart)):
            path = figures / f'calligraphy_{character}_{name}.png'
            render_calligraphy(motion, path, extent=extent)
            files.append(path.name)
        rows.append(f'| {character} `{trial.labels["bag"]}` | '
                    + ' | '.join(f'![{f}]({f})' for f in files) + ' |')
    if not rows:
        return ''
    return ('| character, trial | non-expert | ' + label + ' (as it commands the brush) | '
            'counterpart |\n|---|---|---|---|\n' + '\n'.join(rows) + '\n')


def build_parser() -> argparse.ArgumentParser:
    # prog: the program's name as called (transfer, or `mo2mo transfer`: cli/verbs/tools.py)
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--output-dir', default='output/transfer', help='default: %(default)s')
    parser.add_argument('--evaluation-config', help='default: config/evaluation.yaml')
    parser.add_argument('--translator', choices=tuple(JUDGED_ROWS), default=DEFAULT_TRANSLATOR,
                        help='the translator the targets, the per-character table and the skill '
                             'card are about (the other is scored beside it); default: '
                             '%(default)s, as `mo2mo train`\'s')
    parser.add_argument('--model', type=Path,
                        help='GAN checkpoint to score (default: train one)')
    parser.add_argument('--gan-config', help='GAN YAML (default: config/gan.yaml)')
    parser.add_argument('--set', nargs='+', action='extend', default=[], metavar='KEY=VALUE',
                        help='override GAN config keys, e.g. --set timeline=expert xy_source=input '
                             '(with --model: only the keys that act at translation)')
    parser.add_argument('--epochs', type=int)
    parser.add_argument('--epochs-decay', type=int)
    parser.add_argument('--upper', type=int, default=0, metavar='K',
                        help='also train a model on each of the first K held-out characters '
                             '(the upper reference; records their training seeds too)')
    parser.add_argument('--record-with', choices=RECORDERS, default=HEADLESS,
                        help='how missing bags are recorded: headless (the compiled loop without '
                             'a graph, control/headless.py) or graph (the node graph, as demo); '
                             'default: %(default)s')
    parser.add_argument('--jobs', type=int, default=None, metavar='N',
                        help='headless: trials recorded in parallel (default: min(2, CPUs))')
    parser.add_argument('--calligraphy', type=int, default=3, metavar='N',
                        help='the ink of the first N held-out characters: non-expert, '
                             'translation, counterpart (default: %(default)s)')
    parser.add_argument('--domain-id', type=int)
    return parser


#: how `transfer` records its missing bags (--record-with)
HEADLESS, GRAPH = 'headless', 'graph'
RECORDERS = (HEADLESS, GRAPH)


def record_missing(trials, bags: Path, record_with: str, jobs: int | None, domain_id, log) -> str:
    """Record the trials whose bag is missing or incomplete, headless or through the graph;
    what recorded them ('headless (N trials)', 'graph (N trials)', or 'none: ...')."""
    from ..client.console import trials_to_record
    missing = trials_to_record(trials, bags, redo=False)
    if not missing:
        log(f'all {len(trials)} bags recorded already: the graph is not started')
        return f'none (all {len(trials)} bags recorded already)'
    if record_with == HEADLESS:
        from ..control.headless import TrialSpec, record_trials as record_headless
        record_headless([TrialSpec.of(t) for t in trials], bags, jobs=jobs, say=log)
        return f'headless ({len(missing)} trials, control/headless.py)'
    from ..client.console import console, record_trials
    from ..client.graph import Graph
    # Ctrl-C / SIGTERM raise KeyboardInterrupt here (not rclpy's handlers, which would
    # shut rclpy down under the recording and leave the node processes running)
    with console(domain_id, 'mo2mo_transfer', ros_signal_handlers=False) as client:
        with Graph(bags.parent, say=log) as graph:
            client.wait_ready(graph)
            record_trials(client, trials, bags, redo=False)
    return f'graph ({len(missing)} trials)'


def main(argv: list[str] | None = None) -> int:
    from .train import strip_ros_args   # light: torch and the graph only once parsed (--help)
    args = build_parser().parse_args(strip_ros_args(list(sys.argv[1:] if argv is None else argv)))
    import torch

    from ..translators.gan.config import load_config, parse_overrides
    from ..translators.gan.translate import Translator
    from ..characters import find_character
    from ..client.graph import log
    from ..client.watch import LoopStalled
    from .characters import key
    from .train import train_from_motions

    torch.set_num_threads(1)
    try:   # before anything is recorded: a typo in --set costs nothing
        overrides = parse_overrides(args.set)   # with --model: its translation keys only
        config = load_config(args.gan_config, None if args.model else overrides)
        model = Translator.load(args.model, overrides=overrides) if args.model else None
    except (OSError, ValueError) as error:
        log(f'error: {error}')
        return 2
    evaluation = load_evaluation_config(args.evaluation_config)
    out = Path(args.output_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    training = evaluation['training_characters']
    held_out = [key(find_character(c)) for c in evaluation['held_out_characters']]
    upper = held_out[:args.upper]
    train_trials = transfer_trials(training + upper, evaluation['training_seeds'])
    eval_trials = transfer_trials(training + evaluation['held_out_characters'],
                                  evaluation['evaluation_seeds'], number_from=1001,
                                  counterpart_seeds=evaluation['counterpart_seeds'], ideal=True)
    t_start = time.monotonic()
    trials = train_trials + eval_trials
    try:
        recorded_with = record_missing(trials, out / 'bags', args.record_with, args.jobs,
                                       args.domain_id, log)
        log(f'bags recorded with: {recorded_with}')
    except KeyboardInterrupt:
        log('interrupted: recorded bags are kept (a trial cut short is labelled so and recorded '
            'again); run the same command to resume')
        return 130
    except (RuntimeError, TimeoutError, LoopStalled, OSError, ValueError) as error:
        log(f'failed: {error}')
        return 1

    recorded_train = recorded_motions(out / 'bags', train_trials)
    recorded_eval = recorded_motions(out / 'bags', eval_trials)
    def trained(characters, folder):
        experts = [m for c in characters for m in recorded_train[c]['expert']]
        non_experts = [m for c in characters for m in recorded_train[c]['non-expert']]
        epochs, decay = epochs_for(config, len(characters))
        epochs = epochs if args.epochs is None else args.epochs
        decay = decay if args.epochs_decay is None else args.epochs_decay
        log(f'train on {characters}: {len(experts)} expert + {len(non_experts)} non-expert trials, '
            f'{epochs} + {decay} epochs')
        # a bar on a terminal, a line per epoch in a log
        result = train_from_motions(experts, non_experts, out / folder, config, epochs=epochs,
                                    epochs_decay=decay, device='cpu', progress=True)
        return Translator.load(result.checkpoint_path), experts

    train_keys = [key(find_character(c)) for c in training]
    judged = JUDGED_ROWS[args.translator]
    # the expert hand first: it fits in seconds, and when it is the judged one and cannot be
    # fitted the run stops here, before the GAN's training
    try:
        hand = fit_expert_hand(recorded_train, train_keys,
                               (config if model is None else model.config).sample_rate_hz, out)
    except ValueError as error:   # e.g. no training pair with as many strokes: a row less
        if judged == EXPERT_HAND:
            log(f'failed: the {EXPERT_HAND} (--translator expert_hand) cannot be fitted on the '
                f'training bags ({error}); judge the GAN with --translator gan')
            return 1
        log(f'{EXPERT_HAND}: not fitted ({error}); its row is left out')
        hand = None
    if model is not None:   # --model (with --set's translation keys, if any)
        experts = [m for c in train_keys for m in recorded_train[c]['expert']]
    else:
        model, experts = trained(train_keys, 'gan')
    references = {GENERATED: model, COPIED: NearestExpertCopy(experts, model.config)}
    if hand is not None:
        references[EXPERT_HAND] = hand
    per_character, paired = {}, {}
    for character, motions in recorded_eval.items():
        translators = dict(references)
        if character in upper:
            translators[UPPER] = trained([character], f'gan_{character}')[0]
        scored = score_trials(translators, motions['expert'], motions['non-expert'],
                              model.config.sample_rate_hz, model.config,
                              counterparts=motions['counterparts'], ideals=motions['ideals'])
        per_character[character], paired[character] = scored['paper'], scored['paired']
        for what, tables in (('paired', paired[character]), ('paper', per_character[character])):
            if tables:
                log(f'{character} {what}: ' + ', '.join(
                    f'{name} ' + ' '.join(f'{v:.2f}' for v in ratios.values())
                    for name, ratios in mean_table(tables)['ratios'].items()))
    summary = summarise(per_character, held_out)
    summary['model'] = str(model.path)
    # each row against its own timeline's floor; the targets are the judged translator's
    paired_summary = summarise_paired(paired, held_out, floor_for(model.config),
                                      floors=candidate_floors(model.config), judged=judged)
    cards, card_data = skill_cards(recorded_eval, references[judged], held_out, out, judged)
    (out / 'transfer.json').write_text(json.dumps(
        {**summary, 'translator': args.translator, 'judged': judged, 'trials': per_character,
         'paired': {**paired_summary, 'trials': paired}, 'skill_cards': card_data},
        indent=1, default=float))
    report = format_report(summary, train_keys)
    if paired_summary['characters']:
        title, paper = report.split('\n', 1)
        report = (f'{title}\n\n' + format_paired_report(paired_summary)
                  + '\n## Paper metric: against the nearest expert trial of the character\n'
                  + paper.replace('\n## ', '\n### '))
    ink = calligraphy(recorded_eval, references[judged], held_out, out, judged,
                      max(args.calligraphy, 0))
    if ink:
        report += '\n## Calligraphy of held-out characters\n\n' + ink
    if cards:
        report += '\n## Skill card of the held-out characters\n\n' + cards + '\n'
    report += f'\nBags recorded with: {recorded_with}.\n'
    (out / 'transfer_report.md').write_text(report, encoding='utf-8')
    print(report)
    log(f'done in {(time.monotonic() - t_start) / 60:.1f} min: {out / "transfer_report.md"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
