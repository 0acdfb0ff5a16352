"""The characters room: what a character is (Character, its StrokeSpecs, the ENDINGS), KanjiVG's
~6,700 kanji as Characters (kanjivg), and the library that finds one by name, glyph or hex key
(library: config/characters.yaml first, then KanjiVG). ROS-free; stands on core/ only.

The seam: `from mo2mo_ros.characters import Character, find_character`.
"""
from mo2mo_ros.characters.character import ENDINGS, Character, StrokeSpec
from mo2mo_ros.characters.kanjivg import KanjiNotFound, available, elements, load_kanji
from mo2mo_ros.characters.library import as_character, find_character, load_characters

__all__ = ['ENDINGS', 'Character', 'KanjiNotFound', 'StrokeSpec', 'as_character', 'available',
           'elements', 'find_character', 'load_characters', 'load_kanji']
