"""The operator's skill profiles: their type (OperatorProfile) and their loading from
config/operator_profiles.yaml. What is written (Character, find_character) is the characters
room's (mo2mo_ros.characters)."""
from __future__ import annotations

import os
from dataclasses import dataclass

from ..core.paths import read_config_yaml

#: The sections every profile of operator_profiles.yaml has (OperatorProfile's fields).
PROFILE_SECTIONS = ('pace', 'pressure', 'endings', 'lift', 'tremor', 'hesitation', 'shape',
                    'impedance')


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


def load_profiles(path: str | os.PathLike | None = None) -> dict:
    """{name: OperatorProfile} from operator_profiles.yaml."""
    data = read_config_yaml(path, 'operator_profiles.yaml')
    profiles = {}
    for name, p in data['profiles'].items():
        missing = [s for s in PROFILE_SECTIONS if s not in p]
        if missing:
            raise ValueError(f'profile {name!r} lacks sections {missing}')
        profiles[name] = OperatorProfile(name, str(p.get('description', '')),
                                         **{s: dict(p[s]) for s in PROFILE_SECTIONS})
    return profiles


def as_profile(profile) -> OperatorProfile:
    """An OperatorProfile as given, or the one of that name in operator_profiles.yaml."""
    return profile if isinstance(profile, OperatorProfile) else load_profiles()[profile]
