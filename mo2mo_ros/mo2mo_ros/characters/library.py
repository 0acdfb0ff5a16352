"""The character library: the hand-written characters of config/characters.yaml, and any KanjiVG
kanji beyond them, looked up by name, glyph or hex key. ROS-free."""
from __future__ import annotations

import os

from ..core.paths import read_config_yaml
from .character import Character, StrokeSpec
from .kanjivg import KanjiNotFound, load_kanji


def load_characters(path: str | os.PathLike | None = None) -> dict:
    """{name: Character} from characters.yaml (path, else the package's config/)."""
    data = read_config_yaml(path, 'characters.yaml')
    characters = {}
    for name, c in data['characters'].items():
        strokes = [StrokeSpec(name=s['name'], points=s['points'], corners=s.get('corners') or (),
                              ending=s['ending'], pressure=s.get('pressure'),
                              techniques=tuple(s.get('techniques') or ()))
                   for s in c['strokes']]
        characters[name] = Character(name, c.get('glyph', name), strokes,
                                     str(c.get('description', '')).strip())
    return characters


def find_character(name: str, characters: dict | None = None) -> Character:
    """The character `name` means: a key of characters.yaml ('ei'), the glyph of one ('永'), else
    any KanjiVG kanji by glyph ('心') or hex key ('u5fc3'); the hand-written characters of
    characters.yaml override KanjiVG's. Raises KeyError naming what was looked for."""
    characters = load_characters() if characters is None else characters
    if name in characters:
        return characters[name]
    by_glyph = [c for c in characters.values() if c.glyph == name]
    if by_glyph:
        return by_glyph[0]
    try:
        return load_kanji(name)
    except KanjiNotFound as error:
        raise KeyError(f'unknown character {name!r}: not in characters.yaml '
                       f'({sorted(characters)}) and {error.args[0]}') from None


def as_character(character) -> Character:
    """A Character as given, or the one its name means (find_character)."""
    return character if isinstance(character, Character) else find_character(character)
