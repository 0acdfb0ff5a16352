"""Characters from KanjiVG stroke data: any of its ~6,700 kanji as Characters.

KanjiVG (https://kanjivg.tagaini.net, Ulrich Apel, CC BY-SA 3.0; the `kanjivg` wheel) draws each
kanji as SVG stroke centrelines in stroke order on a 109 x 109 box, each path typed with a CJK
Strokes code point (docs/characters.md has the table used here). A path becomes a StrokeSpec:

* sampled densely along its arc (svgpathtools), y flipped (SVG rows grow down, the box's y is up);
* corners where the heading turns by more than CORNER_TURN_DEG within CORNER_SPAN of arc;
* simplified to control points (Ramer-Douglas-Peucker, SIMPLIFY_TOLERANCE), corners kept, so the
  operator's per-trial jitter moves a few points of a stroke, as on the hand-written characters;
* the stroke type sets the ending (hooks -> hane, falling and rising strokes -> harai, the rest
  -> tome) and the nominal pressure shape of its body.

Suffix letters of a type (㇐a, ㇑b, ㇆v) mark variants of one shape and map as the base type;
"㇔/㇏" (either) maps as the first. ROS-free.
"""
from __future__ import annotations

import importlib.metadata
import re
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..core.runs import mask_runs
from .character import Character, StrokeSpec

#: Side of KanjiVG's view box (its SVG coordinates run over [0, 109]).
BOX = 109.0
CORNER_TURN_DEG = 50.0
CORNER_SPAN = 3.0 / BOX          # half-width of arc over which a corner's turn is measured
SIMPLIFY_TOLERANCE = 0.6 / BOX   # control points keep the path within this (box units)
_SAMPLE_STEP = 0.25 / BOX

# type -> (romanised name, ending): Unicode CJK Strokes (U+31C0-U+31E3)
STROKE_TYPES = {
    '㇀': ('hane-age', 'harai'),          # T: rising stroke, swept out up-right
    '㇁': ('sori-hane', 'hane'),         # WG
    '㇂': ('sori-hane', 'hane'),         # XG: slanting hook (戈)
    '㇃': ('tate-ore-sori-hane', 'hane'),  # BXG (心)
    '㇄': ('tate-ore', 'tome'),          # SW
    '㇅': ('yoko-ore-ore', 'tome'),      # HZZ
    '㇆': ('yoko-tate-hane', 'hane'),    # HZG
    '㇇': ('yoko-hidari-harai', 'harai'),  # HP
    '㇈': ('yoko-ore-sori-hane', 'hane'),  # HZWG
    '㇉': ('tate-ore-ore-hane', 'hane'),  # SZWG
    '㇊': ('yoko-ore-hane-age', 'harai'),  # HZT
    '㇋': ('yoko-ore-ore-harai', 'harai'),  # HZZP
    '㇌': ('yoko-harai-hane', 'hane'),   # HPWG
    '㇍': ('yoko-ore-magari', 'tome'),   # HZW
    '㇎': ('yoko-ore-ore-ore', 'tome'),  # HZZZ
    '㇏': ('migi-harai', 'harai'),       # N: right-falling sweep
    '㇐': ('yoko', 'tome'),              # H
    '㇑': ('tate', 'tome'),              # S
    '㇒': ('hidari-harai', 'harai'),     # P: left-falling sweep
    '㇓': ('tate-hidari-harai', 'harai'),  # SP
    '㇔': ('ten', 'tome'),               # D: dot
    '㇕': ('yoko-ore', 'tome'),          # HZ
    '㇖': ('yoko-hane', 'hane'),         # HG
    '㇗': ('tate-ore', 'tome'),          # SZ
    '㇘': ('tate-ore-magari', 'tome'),   # SWZ
    '㇙': ('tate-hane-age', 'hane'),     # ST
    '㇚': ('tate-hane', 'hane'),         # SG: vertical hook
    '㇛': ('kunoji', 'tome'),            # PD
    '㇜': ('hidari-ore', 'tome'),        # PZ
    '㇝': ('hane-age-harai', 'harai'),   # TN
    '㇞': ('tate-ore-ore', 'tome'),      # SZZ
    '㇟': ('tate-magari-hane', 'hane'),  # SWG (乚)
    '㇠': ('yoko-ore-sori-hane', 'hane'),  # HXWG
    '㇡': ('yoko-ore-ore-ore-hane', 'hane'),  # HZZZG
    '㇢': ('maru', 'tome'),              # Q
    '㇣': ('maru', 'tome'),
}

#: Nominal pressure shape of a stroke body by ending ([u, relative pressure]; the profile adds
#: the ending behaviour on top, see config/characters.yaml). A dot widens as it is pressed in.
PRESSURE_SHAPES = {
    'tome': [[0.0, 0.9], [0.15, 1.1], [0.5, 1.0], [1.0, 1.1]],
    'hane': [[0.0, 0.9], [0.2, 1.05], [0.8, 1.05], [0.9, 1.2], [1.0, 0.9]],
    'harai': [[0.0, 1.15], [0.3, 1.0], [1.0, 0.9]],
    'dot': [[0.0, 0.4], [0.5, 0.9], [1.0, 1.15]],
    'migi-harai': [[0.0, 0.8], [0.55, 1.0], [0.75, 1.3], [1.0, 1.1]],
}


class KanjiNotFound(KeyError):
    """No KanjiVG entry for the requested character."""


@lru_cache(maxsize=1)
def kanji_folder() -> Path:
    """The SVG folder the `kanjivg` wheel installs (`kanji/` in site-packages)."""
    try:
        folder = Path(importlib.metadata.distribution('kanjivg').locate_file('kanji'))
    except importlib.metadata.PackageNotFoundError as error:
        raise KanjiNotFound('the kanjivg package is not installed (pip install kanjivg)') from error
    if not folder.is_dir():
        raise KanjiNotFound(f'kanjivg is installed but has no kanji/ folder at {folder}')
    return folder


def code_point(name: str) -> int | None:
    """The code point a KanjiVG name means: one glyph ('心') or its hex key ('u5fc3', '05fc3')."""
    if len(name) == 1:
        return ord(name)
    match = re.fullmatch(r'(?:u|U\+?)?([0-9a-fA-F]{4,5})', name)
    return int(match.group(1), 16) if match else None


def svg_path(name: str) -> Path:
    cp = code_point(name)
    path = kanji_folder() / f'{cp:05x}.svg' if cp is not None else None
    if path is None or not path.is_file():
        raise KanjiNotFound(f'no KanjiVG character {name!r}')
    return path


def available() -> list[str]:
    """Glyphs of every KanjiVG entry (base forms, no variant files)."""
    return sorted(chr(int(p.stem, 16)) for p in kanji_folder().glob('*.svg')
                  if re.fullmatch(r'[0-9a-f]{5}', p.stem))


def elements(glyph: str) -> set[str]:
    """The glyph and the components KanjiVG draws it from (kvg:element, e.g. 右: 右 丆 口);
    {glyph} for a glyph KanjiVG lacks."""
    try:
        text = svg_path(glyph).read_text(encoding='utf-8')
    except KanjiNotFound:
        return {glyph}
    return {glyph, *re.findall(r'kvg:element="([^"]+)"', text)}


def stroke_ending(stroke_type: str) -> tuple[str, str]:
    """(romanised name, ending) of a KanjiVG stroke type such as '㇆a' or '㇔/㇏'."""
    for char in stroke_type:
        if char in STROKE_TYPES:
            return STROKE_TYPES[char]
    return ('stroke', 'tome')   # untyped or unknown: a plain stop


def _dense_polyline(d: str) -> np.ndarray:
    """(M, 2) points uniformly spaced along an SVG path, box units, y up."""
    from svgpathtools import parse_path
    raw = []
    for segment in parse_path(d):
        t = np.linspace(0.0, 1.0, 64)
        raw.append(np.array([segment.point(v) for v in t]))
    points = np.concatenate(raw)
    xy = np.column_stack([points.real / BOX, 1.0 - points.imag / BOX])
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-12])
    xy, s = xy[keep], np.concatenate([[0.0], np.cumsum(seg[seg > 1e-12])])
    if len(xy) < 2 or s[-1] <= 0:
        raise ValueError('degenerate stroke path')
    u = np.linspace(0.0, s[-1], max(2, int(np.ceil(s[-1] / _SAMPLE_STEP)) + 1))
    return np.column_stack([np.interp(u, s, xy[:, 0]), np.interp(u, s, xy[:, 1])])


def find_corners(xy: np.ndarray, turn_deg: float = CORNER_TURN_DEG,
                 span: float = CORNER_SPAN) -> list[int]:
    """Indices of the sharp turns of a uniformly sampled path: the heading changes by more
    than turn_deg between `span` of arc before and after; one index (the largest turn) per turn."""
    step = np.linalg.norm(xy[1] - xy[0])
    h = max(1, int(round(span / max(step, 1e-12))))
    if len(xy) < 2 * h + 3:
        return []
    heading = np.unwrap(np.arctan2(*np.diff(xy, axis=0).T[::-1]))
    turn = np.full(len(xy), 0.0)
    # heading of the segment before point i over h samples vs after it
    for i in range(h, len(xy) - h):
        turn[i] = abs(heading[min(i + h - 1, len(heading) - 1)] - heading[i - h])
    sharp = turn > np.radians(turn_deg)
    corners = []
    for a, b in mask_runs(sharp):
        corners.append(int(a + np.argmax(turn[a:b])))
    return [c for c in corners if 2 <= c <= len(xy) - 3]


def simplify(xy: np.ndarray, tolerance: float = SIMPLIFY_TOLERANCE) -> list[int]:
    """Indices of the Ramer-Douglas-Peucker simplification of a polyline (first and last kept)."""
    keep = {0, len(xy) - 1}
    stack = [(0, len(xy) - 1)]
    while stack:
        a, b = stack.pop()
        if b <= a + 1:
            continue
        chord = xy[b] - xy[a]
        length = np.linalg.norm(chord)
        rel = xy[a + 1:b] - xy[a]
        dist = (np.abs(chord[0] * rel[:, 1] - chord[1] * rel[:, 0]) / length if length > 1e-12
                else np.linalg.norm(rel, axis=1))
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            keep.add(a + 1 + k)
            stack += [(a, a + 1 + k), (a + 1 + k, b)]
    return sorted(keep)


def stroke_spec(d: str, stroke_type: str, number: int):
    """One KanjiVG path as a StrokeSpec (see the module docstring)."""
    xy = _dense_polyline(d)
    name, ending = stroke_ending(stroke_type)
    corners = find_corners(xy)
    if ending == 'hane' and not corners:
        # a hook needs the turn before it: the sharpest turn of the last half, if it is one
        relaxed = [c for c in find_corners(xy, turn_deg=25.0) if c > len(xy) // 2]
        if relaxed:
            corners = relaxed[-1:]
        else:
            ending = 'tome'
    # control points: each piece between corners simplified on its own, corners kept exact
    bounds = [0, *corners, len(xy) - 1]
    indices = [0]
    for a, b in zip(bounds, bounds[1:]):
        indices += [a + i for i in simplify(xy[a:b + 1])[1:]]
    points = xy[indices]
    corner_points = [indices.index(c) for c in corners]
    base = next((c for c in stroke_type if c in STROKE_TYPES), '')
    shape = ('dot' if base == '㇔' else 'migi-harai' if base == '㇏' else ending)
    return StrokeSpec(name=f'{number}:{name}', points=points, corners=tuple(corner_points),
                      ending=ending, pressure=PRESSURE_SHAPES[shape])


@lru_cache(maxsize=256)
def load_kanji(name: str):
    """The KanjiVG character `name` (a glyph or its hex key) as a Character."""
    path = svg_path(name)
    root = ET.parse(path).getroot()
    strokes = []
    for element in root.iter('{http://www.w3.org/2000/svg}path'):
        number = re.search(r'-s(\d+)$', element.get('id', ''))
        if number is None:
            continue
        # the kvg namespace URI differs between releases: match the local name
        stroke_type = next((v for k, v in element.attrib.items() if k.endswith('}type')), '')
        strokes.append((int(number.group(1)), element.get('d'), stroke_type))
    if not strokes:
        raise KanjiNotFound(f'KanjiVG file {path.name} has no stroke paths')
    strokes.sort()
    cp = code_point(name)
    specs = [stroke_spec(d, t, n) for n, d, t in strokes]
    # named by its hex key: ASCII, so it can stand in bag names and labels
    return Character(name=f'u{cp:04x}', glyph=chr(cp), strokes=specs,
                     description=f'KanjiVG {path.stem} ({len(specs)} strokes), CC BY-SA 3.0')
