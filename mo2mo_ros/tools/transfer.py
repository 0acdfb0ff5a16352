"""transfer: does the translation hold on tasks never trained? Table II per unseen character.

    transfer [--output-dir output/transfer] [--model CKPT] [--upper K] [--epochs N --epochs-decay M]

The paper's claim is that the task comes from the input motion and the skill from the model. This
checks it on the characters of config/evaluation.yaml, which share no glyph with the training set:

1. record, through the node graph as `demo` does (resumable: finished bags are kept), the
   training set (training_characters x training_seeds) and the evaluation trials (every
   training and held-out character x evaluation_seeds, disjoint from the training seeds);
2. train a model on the training set (the `train` pipeline, config/gan.yaml; with C training
   characters 1/C of its epochs, see epochs_for), or use --model;
3. score each evaluation non-expert trial against the nearest expert trial of its own character
   (Table II, mo2mo_ros.core.dtw), beside two references on the same trials: the nearest
   training expert copied as is (no model: what replaying an expert gives), and with --upper K
   a model trained on that character itself (for the first K held-out characters);
4. write transfer_report.md and transfer.json: per character the ratio of the mean distances
   to the non-expert's, its worst trial, the mean over the held-out set and the targets.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import yaml

from ..core.motion import AXES, Motion
from .evaluate import AXIS_LABELS, BASELINE, dtw_table, mean_over_characters, mean_table

#: Targets of the transfer issue: mean over the held-out set, and every character.
TARGET_MEAN, TARGET_EACH = 0.70, 0.85
GENERATED, COPIED, UPPER = 'generated', 'copied expert', 'trained on it'
#: The floor of the metric: another expert trial of the same character, aligned onto the input.
ANOTHER_EXPERT = 'another expert trial'


def load_evaluation_config(path: str | Path | None = None) -> dict:
    """config/evaluation.yaml: training / held-out characters and their seeds."""
    if path is None:
        from ..core.operator_model import config_dir
        path = config_dir() / 'evaluation.yaml'
    data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    for key in ('training_characters', 'held_out_characters', 'training_seeds',
                'evaluation_seeds'):
        if key not in data:
            raise ValueError(f'{path}: missing {key!r}')
    for key in ('training_seeds', 'evaluation_seeds'):
        if set(data[key]) != {'expert', 'non_expert'}:
            raise ValueError(f'{path}: {key} needs expert and non_expert seed lists')
    from ..core.kanjivg import elements
    from ..core.operator_model import find_character
    parts = {name: elements(find_character(name).glyph)
             for name in data['training_characters'] + data['held_out_characters']}
    for name in data['held_out_characters']:
        shared = {p for c in data['training_characters'] for p in parts[c] & parts[name]}
        if shared:
            raise ValueError(f'{path}: held-out {name} shares {"".join(sorted(shared))} with the '
                             'training characters')
    used = set(data['training_seeds']['expert']) | set(data['training_seeds']['non_expert'])
    if used & (set(data['evaluation_seeds']['expert']) | set(data['evaluation_seeds']['non_expert'])):
        raise ValueError(f'{path}: evaluation seeds must be disjoint from training seeds')
    return data


class NearestExpertCopy:
    """The no-model reference: 'translates' a motion into the training expert nearest to it (the
    pairing distance of training), aligned onto the input's time axis as training targets are.
    On the training character this is what a model reproducing its targets reaches; on another
    character it writes the training character: the task is not taken from the input."""

    path = sha256 = None

    def __init__(self, experts: list[Motion], config):
        from ..core.gan.dataset import to_model_rate
        self.config = config
        self.experts = [to_model_rate(m, config) for m in experts]

    def translate(self, motion: Motion) -> Motion:
        from ..core.gan.dataset import align_onto, pair_with_experts
        at_rate = motion.resampled(self.config.sample_rate_hz)
        pair, = pair_with_experts([at_rate], self.experts, self.config.dtw_window_samples)
        aligned = align_onto(at_rate, self.experts[pair.expert_index],
                             self.config.dtw_window_samples, self.config.alignment_axes,
                             self.config.alignment_smoothing_samples)
        return Motion.from_channels(aligned.t, aligned.channels(),
                                    {'skill': 'generated'}).at_times(motion.t)


def epochs_for(config, characters: int) -> tuple[int, int]:
    """(epochs, epochs_decay) for a model trained on `characters` characters: config's divided
    by their number, so it takes about as many optimisation steps (and as long) as one trained
    on a single character with config's schedule."""
    return (max(1, round(config.epochs / characters)),
            max(0, round(config.epochs_decay / characters)))


def score_character(translators: dict, experts: list[Motion], non_experts: list[Motion],
                    rate_hz: float, config=None, extra: dict | None = None) -> list[dict]:
    """Table II of each non-expert trial against the nearest expert trial of the same character
    (of its own, with trials of several: pairing stays within a task), with every translator's
    output as a candidate ({name: object with .translate}) and the Motions of `extra`; with a
    GAN config and more than one expert trial, also ANOTHER_EXPERT: the next expert trial of the
    character aligned onto the input, the best any translation can expect while experts vary."""
    from ..core.gan.dataset import pair_with_experts
    at_rate = [m.resampled(rate_hz) for m in experts]
    tables = []
    for pair in pair_with_experts([m.resampled(rate_hz) for m in non_experts], at_rate):
        novice = non_experts[pair.non_expert_index]
        candidates = {BASELINE: novice}
        candidates.update({name: t.translate(novice) for name, t in translators.items()})
        candidates.update(extra or {})
        others = [m for k, m in enumerate(experts) if k != pair.expert_index]
        if others and config is not None:
            # how close a real expert comes: the floor the expert's own variation sets
            candidates[ANOTHER_EXPERT] = NearestExpertCopy(others, config).translate(novice)
        table = dtw_table(experts[pair.expert_index], candidates, rate_hz)
        table['expert'] = str(experts[pair.expert_index].labels.get('bag', pair.expert_index))
        table['non_expert'] = str(novice.labels.get('bag', pair.non_expert_index))
        table['task'] = str(novice.labels.get('task', ''))
        tables.append(table)
    return tables


def summarise(per_character: dict, held_out: list[str]) -> dict:
    """{'characters': {c: {candidate: {'mean': ratios, 'worst': ratios}}}, 'held_out_mean':
    {candidate: ratios (mean over held-out characters of their ratio)}, 'verdict': ...}."""
    characters, means = {}, {}
    for character, tables in per_character.items():
        mean = means[character] = mean_table(tables)
        characters[character] = {
            name: {'mean': mean['ratios'][name],
                   'worst': {a: max(t['ratios'][name][a] for t in tables) for a in AXES},
                   'trials': len(tables)}
            for name in mean['ratios']}
        characters[character]['distances'] = mean['distances']
    held = [c for c in held_out if c in characters]
    held_mean = mean_over_characters({c: means[c] for c in held})
    verdict = {}
    if GENERATED in held_mean:
        worst_char = {a: max(characters[c][GENERATED]['mean'][a] for c in held) for a in AXES}
        verdict = {'mean_ok': all(v <= TARGET_MEAN for v in held_mean[GENERATED].values()),
                   'each_ok': all(v <= TARGET_EACH for v in worst_char.values()),
                   'worst_character': worst_char}
    return {'characters': characters, 'held_out': held, 'held_out_mean': held_mean,
            'verdict': verdict, 'targets': {'mean': TARGET_MEAN, 'each': TARGET_EACH}}


def format_report(summary: dict, training: list[str], title: str = 'Transfer') -> str:
    def row(label, ratios):
        return f'| {label} | ' + ' | '.join(f'{ratios[a]:.2f}' for a in AXES) + ' |'
    header = '| | ' + ' | '.join(AXIS_LABELS[a] for a in AXES) + ' |\n|---|' + '---|' * len(AXES)
    lines = [f'# {title}', '',
             f'Ratio of the mean DTW distance to the expert (same character) over the '
             f'non-expert\'s: < 1 is closer to the expert. Trained on {", ".join(training)}; '
             f'held out: {" ".join(summary["held_out"])}.', '']
    for name in summary['held_out_mean']:
        lines += [f'## {name}', '', header]
        for character, result in summary['characters'].items():
            if name in result:
                mark = '' if character in summary['held_out'] else ' (training character, fresh seeds)'
                lines.append(row(f'{character}{mark}', result[name]['mean']))
        count = sum(name in summary['characters'][c] for c in summary['held_out'])
        lines.append(row(f'**mean over {count} held out**', summary['held_out_mean'][name]))
        worst = {a: max(summary['characters'][c][name]['worst'][a] for c in summary['held_out']
                        if name in summary['characters'][c]) for a in AXES}
        lines += [row('worst single held-out trial', worst), '']
    verdict = summary['verdict']
    if verdict:
        lines.append(f"Targets (generated): mean <= {TARGET_MEAN} on every axis: "
                     f"{'met' if verdict['mean_ok'] else 'not met'}; no character above "
                     f"{TARGET_EACH}: {'met' if verdict['each_ok'] else 'not met'} (worst "
                     + ', '.join(f'{AXIS_LABELS[a]} {v:.2f}'
                                 for a, v in verdict['worst_character'].items()) + ').')
    return '\n'.join(lines) + '\n'


# ----------------------------------------------------------------------------------------------
# The command: record through the graph, train, score
# ----------------------------------------------------------------------------------------------

def _trials(characters, seeds: dict, number_from: int = 1):
    from .characters import key
    from .demo import Trial
    from ..core.operator_model import find_character
    out = []
    for name in characters:
        character = key(find_character(name))
        for skill, profile in (('expert', 'expert'), ('non-expert', 'non_expert')):
            out += [Trial(skill, number_from + k, character, seed=s)
                    for k, s in enumerate(seeds[profile])]
    return out


def _motions(bags: Path, trials) -> dict:
    from ..core.bag_io import read_motion
    found = {}
    for trial in trials:
        motion = read_motion(bags / trial.bag_name, '/motion/leader')
        motion.labels['bag'] = trial.bag_name
        found.setdefault(trial.character, {'expert': [], 'non-expert': []})[trial.skill].append(motion)
    return found


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='transfer', description=__doc__.split('\n\n')[0])
    parser.add_argument('--output-dir', default='output/transfer', help='default: %(default)s')
    parser.add_argument('--evaluation-config', help='default: config/evaluation.yaml')
    parser.add_argument('--model', type=Path, help='checkpoint to score (default: train one)')
    parser.add_argument('--gan-config', help='GAN YAML (default: config/gan.yaml)')
    parser.add_argument('--epochs', type=int)
    parser.add_argument('--epochs-decay', type=int)
    parser.add_argument('--upper', type=int, default=0, metavar='K',
                        help='also train a model on each of the first K held-out characters '
                             '(the upper reference; records their training seeds too)')
    parser.add_argument('--domain-id', type=int)
    return parser


def main(argv: list[str] | None = None) -> int:
    import torch

    from ..core.gan.config import load_config
    from ..core.gan.translate import Translator
    from ..core.operator_model import find_character
    from ..testing import LoopStalled
    from .characters import key
    from .demo import PACKAGE_ROOT, Graph, console, log, record_trials
    from .train import strip_ros_args, train_from_motions

    args = build_parser().parse_args(strip_ros_args(list(sys.argv[1:] if argv is None else argv)))
    torch.set_num_threads(1)
    evaluation = load_evaluation_config(args.evaluation_config)
    out = Path(args.output_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    training = evaluation['training_characters']
    held_out = [key(find_character(c)) for c in evaluation['held_out_characters']]
    upper = held_out[:args.upper]
    train_trials = _trials(training + upper, evaluation['training_seeds'])
    eval_trials = _trials(training + evaluation['held_out_characters'],
                          evaluation['evaluation_seeds'], number_from=1001)
    t_start = time.monotonic()
    with console(args.domain_id) as client:
        try:
            with Graph(out, PACKAGE_ROOT / 'config') as graph:
                client.wait_ready(graph)
                record_trials(client, train_trials + eval_trials, out / 'bags', redo=False)
        except KeyboardInterrupt:
            log('interrupted: recorded bags are kept; run the same command to resume')
            return 130
        except (RuntimeError, TimeoutError, LoopStalled) as error:
            log(f'failed: {error}')
            return 1

    config = load_config(args.gan_config)
    recorded_train = _motions(out / 'bags', train_trials)
    recorded_eval = _motions(out / 'bags', eval_trials)
    def trained(characters, folder):
        experts = [m for c in characters for m in recorded_train[c]['expert']]
        novices = [m for c in characters for m in recorded_train[c]['non-expert']]
        epochs, decay = epochs_for(config, len(characters))
        epochs = epochs if args.epochs is None else args.epochs
        decay = decay if args.epochs_decay is None else args.epochs_decay
        log(f'train on {characters}: {len(experts)} expert + {len(novices)} non-expert trials, '
            f'{epochs} + {decay} epochs')
        # a bar on a terminal, a line per epoch in a log
        result = train_from_motions(experts, novices, out / folder, config, epochs=epochs,
                                    epochs_decay=decay, device='cpu', progress=True)
        return Translator.load(result.checkpoint_path), experts

    train_keys = [key(find_character(c)) for c in training]
    if args.model:
        model = Translator.load(args.model)
        experts = [m for c in train_keys for m in recorded_train[c]['expert']]
    else:
        model, experts = trained(train_keys, 'gan')
    references = {GENERATED: model, COPIED: NearestExpertCopy(experts, model.config)}
    per_character = {}
    for character, motions in recorded_eval.items():
        translators = dict(references)
        if character in upper:
            translators[UPPER] = trained([character], f'gan_{character}')[0]
        per_character[character] = score_character(
            translators, motions['expert'], motions['non-expert'], model.config.sample_rate_hz,
            model.config)
        log(f'{character}: ' + ', '.join(
            f'{name} ' + ' '.join(f'{v:.2f}' for v in mean_table(per_character[character])
                                  ['ratios'][name].values())
            for name in translators))
    summary = summarise(per_character, held_out)
    summary['model'] = str(model.path)
    (out / 'transfer.json').write_text(json.dumps({**summary, 'trials': per_character},
                                                  indent=1, default=float))
    report = format_report(summary, train_keys)
    (out / 'transfer_report.md').write_text(report, encoding='utf-8')
    print(report)
    log(f'done in {(time.monotonic() - t_start) / 60:.1f} min: {out / "transfer_report.md"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
