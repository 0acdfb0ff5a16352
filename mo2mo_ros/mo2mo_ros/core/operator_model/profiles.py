"""Moved to mo2mo_ros.operator.profiles (issue 32), the characters' names to mo2mo_ros.characters:
the names importers of this old path use, re-exported until the last of them moves."""
from mo2mo_ros.characters import (ENDINGS, Character, StrokeSpec, as_character,  # noqa: F401
                                  find_character, load_characters)
from mo2mo_ros.operator.profiles import (PROFILE_SECTIONS, OperatorProfile,  # noqa: F401
                                         as_profile, load_profiles)
