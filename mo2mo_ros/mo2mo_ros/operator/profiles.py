"""The operator's skill profiles: their type (OperatorProfile) and their loading from
config/operator_profiles.yaml. What is written (Character, find_character) is the characters
room's (mo2mo_ros.characters)."""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

from ..core.names import IDEAL_WRITER, profile_key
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


#: Every random skill term of a profile, {section: {key: its value when the term is off}}: shape
#: jitter, trial aspect and slant, pace variation and unevenness, pressure noise and trial level,
#: tremor (and the hover pause's spread: its range shrunk to its middle, in ideal_profile). The
#: task terms (the trial's scale and placement, operator.plan.TrialTask) are not among them: a
#: counterpart takes those from the trial it writes.
RANDOM_SKILL = {'shape': {'jitter': 0.0, 'trial_aspect_cv': 0.0, 'trial_slant_sd': 0.0},
                'pace': {'trial_pace_cv': 0.0, 'unevenness_cv': 0.0},
                'pressure': {'noise_n': 0.0, 'trial_level_cv': 0.0},
                'tremor': {'amplitude_m': 0.0, 'force_amplitude_n': 0.0}}
#: The profile load_profiles adds beside 'expert' (unless the file has one of that name): the
#: expert with every random skill term off, the ceiling of a translation (issue 28; written as
#: a counterpart, the ideal expert of a trial's task: `mo2mo write --skill ideal-expert`)
IDEAL_PROFILE = profile_key(IDEAL_WRITER)


def ideal_profile(expert: OperatorProfile) -> OperatorProfile:
    """`expert` with every random skill term off (RANDOM_SKILL; the hover pause its range's
    middle): its systematic skill only. Planned as a counterpart (plan_writing's `task`), it
    writes the same trial whatever its jitter seed."""
    sections = {section: {**getattr(expert, section), **values}
                for section, values in RANDOM_SKILL.items()}
    low, high = expert.pace['hover_pause_s']
    sections['pace']['hover_pause_s'] = [(low + high) / 2] * 2
    return dataclasses.replace(expert, name=IDEAL_PROFILE,
                               description=f'{expert.name} with every random skill term off '
                                           '(the ceiling reference)', **sections)


def load_profiles(path: str | os.PathLike | None = None) -> dict:
    """{name: OperatorProfile} from operator_profiles.yaml, and IDEAL_PROFILE derived from its
    'expert' (ideal_profile) unless the file names its own."""
    data = read_config_yaml(path, 'operator_profiles.yaml')
    profiles = {}
    for name, p in data['profiles'].items():
        missing = [s for s in PROFILE_SECTIONS if s not in p]
        if missing:
            raise ValueError(f'profile {name!r} lacks sections {missing}')
        profiles[name] = OperatorProfile(name, str(p.get('description', '')),
                                         **{s: dict(p[s]) for s in PROFILE_SECTIONS})
    if 'expert' in profiles and IDEAL_PROFILE not in profiles:
        profiles[IDEAL_PROFILE] = ideal_profile(profiles['expert'])
    return profiles


def as_profile(profile) -> OperatorProfile:
    """An OperatorProfile as given, or the one of that name in operator_profiles.yaml."""
    return profile if isinstance(profile, OperatorProfile) else load_profiles()[profile]
