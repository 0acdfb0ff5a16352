"""Does a trained model key its generated force on where on the paper a stroke lies? (a script)

    python bench/bench_force_probe.py --model output/transfer/gan/checkpoint_last.safetensors \
        --bags output/transfer_tuning/bags --evaluation-config output/transfer_tuning/evaluation_tuning.yaml \
        --set xy_source=input pace_smoothing_s=0.2 path_speed_smoothing_s=0.1 xy_smoothing_s=0.02

Re-scores a checkpoint on bags `transfer` recorded (no graph, no training): every evaluation
non-expert trial of the config's training and held-out characters that has counterparts, on the
paired metric (tools.scoring: r against the first counterpart, the floor of floor_for, the share of
the gap closed), once as translated and once per --shift with the generator shown the input moved
on the paper by that offset [m] (the output's x-y moved back, so only what G generates from the
position changes: z, force, pace). A model whose lateral force on its training characters falls
apart when the input moves by a centimetre has learnt where those characters' strokes lie, which
no unseen character can use (docs/translation.md, "Lateral force on characters never seen").
Prints the gap closed per axis, mean over the held-out characters and over the training ones.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'mo2mo_ros'))   # the package folder: mo2mo_ros from this source tree

from mo2mo_ros.translators.gan.config import parse_overrides  # noqa: E402
from mo2mo_ros.translators.gan.translate import Translator  # noqa: E402
from mo2mo_ros.core.motion import Motion  # noqa: E402
from mo2mo_ros.core.names import AXES, AXIS_LABELS, NON_EXPERT  # noqa: E402
from mo2mo_ros.characters import find_character  # noqa: E402
from mo2mo_ros.tools.characters import key  # noqa: E402
from mo2mo_ros.tools.scoring import (GENERATED, floor_for, gap_closed,  # noqa: E402
                                     load_evaluation_config, score_trials, summarise_paired)
from mo2mo_ros.tools.transfer import recorded_motions, transfer_trials  # noqa: E402


class MovedInput:
    """A MotionTranslator: `translator` shown the input moved by `offset` (x, y) [m], its output's
    x-y moved back."""

    def __init__(self, translator, offset):
        self.translator, self.offset = translator, np.array([*offset, 0.0])

    def translate(self, motion: Motion) -> Motion:
        moved = Motion(motion.t, motion.position + self.offset, motion.force, motion.labels)
        out = self.translator.translate(moved)
        return Motion(out.t, out.position - self.offset, out.force, out.labels)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--model', type=Path, required=True)
    parser.add_argument('--bags', type=Path, required=True, help="a transfer run's bags folder")
    parser.add_argument('--evaluation-config', required=True)
    parser.add_argument('--set', nargs='+', action='extend', default=[], metavar='KEY=VALUE',
                        help='translation keys (config.TRANSLATION_KEYS)')
    parser.add_argument('--shift', nargs='+', type=float, default=[0.005, 0.01, 0.02],
                        metavar='M', help='offsets [m], each along x and along y (default: %(default)s)')
    args = parser.parse_args(argv)
    model = Translator.load(args.model, overrides=parse_overrides(args.set))
    evaluation = load_evaluation_config(args.evaluation_config)
    held_out = [key(find_character(c)) for c in evaluation['held_out_characters']]
    characters = evaluation['training_characters'] + evaluation['held_out_characters']
    trials = [t for t in transfer_trials(characters, evaluation['evaluation_seeds'],
                                         number_from=1001,
                                         counterpart_seeds=evaluation['counterpart_seeds'])
              if t.skill == NON_EXPERT or t.counterpart_of is not None]
    recorded = recorded_motions(args.bags, trials)
    translators = {GENERATED: model}
    for d in args.shift:
        translators[f'input moved {d * 100:g} cm in x'] = MovedInput(model, (d, 0.0))
        translators[f'input moved {d * 100:g} cm in y'] = MovedInput(model, (0.0, d))
    paired = {c: score_trials(translators, [], m['non-expert'], model.config.sample_rate_hz,
                              model.config, counterparts=m['counterparts'])['paired']
              for c, m in recorded.items()}
    floor = floor_for(model.config)
    summary = summarise_paired(paired, held_out, floor)
    training = [c for c in summary['characters'] if c not in held_out]

    def mean_gap(characters, name):
        having = [c for c in characters if name in summary['characters'][c]
                  and floor in summary['characters'][c]]
        return {a: gap_closed(np.mean([summary['characters'][c][name]['mean'][a] for c in having]),
                              np.mean([summary['characters'][c][floor]['mean'][a] for c in having]))
                for a in AXES}
    axes = ' | '.join(AXIS_LABELS[a] for a in AXES)
    print(f'{args.model}: gap closed (paired, floor: {floor}), mean over characters\n')
    print(f'| candidate | held out ({len(summary["held_out"])}): {axes} | '
          f'training, fresh seeds ({len(training)}): {axes} |')
    print('|---|' + '---|' * (2 * len(AXES)))
    for name in translators:
        cells = [mean_gap(summary['held_out'], name), mean_gap(training, name)]
        print(f'| {name} | ' + ' | '.join(f'{g[a]:.2f}' for g in cells for a in AXES) + ' |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
