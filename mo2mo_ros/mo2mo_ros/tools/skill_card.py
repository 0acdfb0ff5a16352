"""Skill report card: what a calligraphy teacher judges, measured from the motion alone.

    python -m mo2mo_ros.tools.skill_card BAG... --character NAME --reference-label L --out DIR

The command line of the skill card (mo2mo_ros.evaluation: the pipeline, the metrics, the card);
it writes skill_card.md, skill_card.json and one figure per character into --out.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

from ..core.names import LEADER_MOTION
from ..evaluation.card import format_card, skill_card
from ..evaluation.plot import plot_card
from ..evaluation.recorded import REPLAY_TOPIC, load_labelled


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='skill_card', description=__doc__.split('\n\n')[0])
    parser.add_argument('bags', nargs='+', help='bags, or folders searched for bags')
    parser.add_argument('--character', help="the character (default: each bag's task label)")
    parser.add_argument('--reference-label', help='label the versus columns and the pressure '
                        'shape compare with (e.g. expert, counterpart)')
    parser.add_argument('--label-key', default='skill', help='bag label to group by (default: '
                        '%(default)s)')
    parser.add_argument('--topic', default=LEADER_MOTION, help='default: %(default)s')
    parser.add_argument('--replay-topic', default=REPLAY_TOPIC,
                        help='topic of replay_* bags (default: %(default)s)')
    parser.add_argument('--trials', type=int, default=2, help='rows of the figure (default: 2)')
    parser.add_argument('--out', required=True, type=Path, help='folder for the card')
    args = parser.parse_args(argv)
    try:
        grouped = load_labelled(args.bags, args.topic, args.label_key, args.character,
                                args.replay_topic)
    except FileNotFoundError as error:
        print(f'skill_card: {error}', file=sys.stderr)
        return 1
    if not grouped:
        print('skill_card: no motion read', file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    texts, data = [], {}
    for task, motions in grouped.items():
        reference = args.reference_label if args.reference_label in motions else None
        if args.reference_label and reference is None:
            print(f'skill_card: {task}: no {args.reference_label!r} motions, no versus columns',
                  file=sys.stderr)
        card = skill_card(motions, task, reference)
        texts.append(format_card(card))
        data[card.character.name] = card.as_dict()
        plot_card(card, args.out / f'skill_card_{card.character.name}.png', args.trials)
        texts.append(f'![skill card](skill_card_{card.character.name}.png)\n')
    (args.out / 'skill_card.md').write_text('\n'.join(texts), encoding='utf-8')
    (args.out / 'skill_card.json').write_text(json.dumps(data, indent=1, default=float))
    print('\n'.join(texts))
    return 0


if __name__ == '__main__':
    sys.exit(main())
