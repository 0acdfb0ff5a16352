"""List the characters the operator can write and render previews of their planned strokes.

    characters                       # the hand-written ones (config/characters.yaml) + KanjiVG count
    characters 心 木 --preview out/  # out/<key>.png: strokes by ending, and one planned trial
    characters ei --overlay out/ --trials 5   # out/<key>_<skill>_trials.png: trials overlaid

A character is named by a key of characters.yaml ('ei'), a glyph ('永', '心') or a KanjiVG hex
key ('u5fc3'); hand-written characters override KanjiVG's for the same glyph (so 'u6c38' is
KanjiVG's 永, 'ei' and '永' the hand-written one). Stroke data: KanjiVG (CC BY-SA 3.0).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mo2mo_ros.operator.planner import plan_writing
from mo2mo_ros.characters import find_character, load_characters


def key(character) -> str:
    """A file-name-safe, Latin name of a character (matplotlib here has no CJK font)."""
    name = character.name
    return name if name.isascii() else f'u{ord(character.glyph):04x}'


def describe(character) -> str:
    endings = ' '.join(f'{s.ending}' for s in character.strokes)
    return f'{key(character):8} {character.glyph}  {len(character.strokes):2} strokes: {endings}'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('names', nargs='*', help='characters to describe (key, glyph or uXXXX)')
    parser.add_argument('--preview', type=Path, metavar='DIR',
                        help='write DIR/<key>.png: planned strokes and one trial')
    parser.add_argument('--overlay', type=Path, metavar='DIR',
                        help='write DIR/<key>_<skill>_trials.png: --trials trials overlaid')
    parser.add_argument('--skill', default='expert', help='profile of the planned trials')
    parser.add_argument('--trials', type=int, default=5)
    parser.add_argument('--seed', type=int, default=1, help='first trial seed')
    args = parser.parse_args(argv)

    if not args.names:
        from mo2mo_ros.characters import KanjiNotFound, available
        for character in load_characters().values():
            print(describe(character))
        try:
            print(f'... and {len(available())} KanjiVG characters by glyph or uXXXX '
                  f'(KanjiVG, CC BY-SA 3.0, https://kanjivg.tagaini.net)')
        except KanjiNotFound as error:
            print(f'KanjiVG unavailable: {error.args[0]}')
        return 0
    status = 0
    for name in args.names:
        try:
            character = find_character(name)
        except (KeyError, ValueError) as error:
            print(f'{name}: {error.args[0] if error.args else error}', file=sys.stderr)
            status = 1
            continue
        print(describe(character))
        from mo2mo_ros.core import plots
        if args.preview:
            plan = plan_writing(character, args.skill, seed=args.seed)
            out = plots.plot_character_preview(character, plan, args.preview / f'{key(character)}.png',
                                               title=f'{key(character)}: {len(character.strokes)} strokes')
            print(f'  preview: {out}')
        if args.overlay:
            plans = [plan_writing(character, args.skill, seed=args.seed + k)
                     for k in range(args.trials)]
            out = plots.plot_trials_overlaid(
                plans, args.overlay / f'{key(character)}_{args.skill}_trials.png',
                title=f'{key(character)}: {args.trials} {args.skill} trials')
            print(f'  trials: {out}')
    return status


if __name__ == '__main__':
    sys.exit(main())
