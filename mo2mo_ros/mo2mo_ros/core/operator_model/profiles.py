"""The operator's configuration: characters (their strokes) and skill profiles, their types and
their loading from config/characters.yaml and config/operator_profiles.yaml."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..paths import config_dir

ENDINGS = ('tome', 'hane', 'harai')

#: The sections every profile of operator_profiles.yaml has (OperatorProfile's fields).
PROFILE_SECTIONS = ('pace', 'pressure', 'endings', 'lift', 'tremor', 'hesitation', 'shape',
                    'impedance')


@dataclass
class StrokeSpec:
    name: str
    points: np.ndarray                  # (K, 2) control points, normalised box, y up
    corners: tuple = ()                 # indices into points of sharp turns
    ending: str = 'tome'
    pressure: np.ndarray = None         # (M, 2) [u, relative pressure]
    techniques: tuple = ()

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=float).reshape(-1, 2)
        if len(self.points) < 2:
            raise ValueError(f'stroke {self.name!r} needs at least 2 points')
        if self.ending not in ENDINGS:
            raise ValueError(f'stroke {self.name!r}: ending {self.ending!r} not in {ENDINGS}')
        self.corners = tuple(int(c) for c in self.corners)
        if any(not 0 < c < len(self.points) - 1 for c in self.corners):
            raise ValueError(f'stroke {self.name!r}: corners must be interior point indices')
        if self.ending == 'hane' and not self.corners:
            raise ValueError(f'stroke {self.name!r}: a hane needs a corner before its hook')
        if self.pressure is None:
            self.pressure = [[0.0, 1.0], [1.0, 1.0]]
        self.pressure = np.asarray(self.pressure, dtype=float).reshape(-1, 2)


@dataclass
class Character:
    name: str
    glyph: str
    strokes: list
    description: str = ''


@dataclass
class OperatorProfile:
    """One skill profile; each section is the YAML dict of the same name (units in the YAML)."""
    name: str
    description: str
    pace: dict
    pressure: dict
    endings: dict
    lift: dict
    tremor: dict
    hesitation: dict
    shape: dict
    impedance: dict


def _read_yaml(path: str | os.PathLike | None, default_name: str) -> dict:
    """The YAML file at path, or config_dir()'s default_name when path is None or ''."""
    with open(Path(path) if path else config_dir() / default_name, encoding='utf-8') as f:
        return yaml.safe_load(f)


def load_characters(path: str | os.PathLike | None = None) -> dict:
    """{name: Character} from characters.yaml."""
    data = _read_yaml(path, 'characters.yaml')
    characters = {}
    for name, c in data['characters'].items():
        strokes = [StrokeSpec(name=s['name'], points=s['points'], corners=s.get('corners') or (),
                              ending=s['ending'], pressure=s.get('pressure'),
                              techniques=tuple(s.get('techniques') or ()))
                   for s in c['strokes']]
        characters[name] = Character(name, c.get('glyph', name), strokes,
                                     str(c.get('description', '')).strip())
    return characters


def load_profiles(path: str | os.PathLike | None = None) -> dict:
    """{name: OperatorProfile} from operator_profiles.yaml."""
    data = _read_yaml(path, 'operator_profiles.yaml')
    profiles = {}
    for name, p in data['profiles'].items():
        missing = [s for s in PROFILE_SECTIONS if s not in p]
        if missing:
            raise ValueError(f'profile {name!r} lacks sections {missing}')
        profiles[name] = OperatorProfile(name, str(p.get('description', '')),
                                         **{s: dict(p[s]) for s in PROFILE_SECTIONS})
    return profiles


def find_character(name: str, characters: dict | None = None) -> Character:
    """The character `name` means: a key of characters.yaml ('ei'), the glyph of one ('永'), else
    any KanjiVG kanji by glyph ('心') or hex key ('u5fc3'); the hand-written characters of
    characters.yaml override KanjiVG's. Raises KeyError naming what was looked for."""
    from ..kanjivg import KanjiNotFound, load_kanji   # kanjivg builds Characters: imported late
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


def as_profile(profile) -> OperatorProfile:
    """An OperatorProfile as given, or the one of that name in operator_profiles.yaml."""
    return profile if isinstance(profile, OperatorProfile) else load_profiles()[profile]
