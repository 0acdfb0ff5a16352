"""Stroke-aware conditioning channels of the generator (config.stroke_features), computed from
the input motion alone: never from the plan, never from the expert.

'phase': contact (1 while the brush is on the paper, evaluation.strokes' noise-robust contact
segmentation) and the phase within the stroke (0 at its touchdown, rising linearly to 1 at its
lift, 0 in the air). 'phase_ending': and three one-hot channels of the ending the stroke is meant
to have (tome, hane, harai), recognised from the input stroke's geometry by intended_ending,
held over the stroke and ENDING_TAIL_S after its lift (where the lift is written). They are
inputs only: the generator's output keeps its 6 (+ pace) channels. docs/translation.md,
"Conditioning on the stroke", has why and what they gave.
"""
from __future__ import annotations

import numpy as np

from ...core.motion import Motion
from ...evaluation.strokes import segment_strokes

#: config.stroke_features' values and the channels each adds
FEATURE_CHANNELS = {'none': 0, 'phase': 2, 'phase_ending': 5}
ENDINGS = ('tome', 'hane', 'harai')
#: The ending channel is held this long after the lift [s]: the lift is where an ending is written.
ENDING_TAIL_S = 0.15

# intended_ending's thresholds, chosen on the non-expert strokes of the five training characters
# (95 % of 133 strokes right against the plan's endings; 77 % on the tuning characters' 22)
#: A stroke shorter than this [m] is a dot (tome), whatever its direction
HARAI_MIN_LENGTH_M = 0.020
#: Directions [deg, x right, y up] of the chord over a stroke's last HARAI_CHORD_M that sweep
#: (falling left or right, rising right), as (low, high) ranges; horizontals, verticals: no
HARAI_DIRECTIONS_DEG = ((-170.0, -115.0), (-65.0, -15.0), (15.0, 75.0), (150.0, 180.0),
                        (-180.0, -170.0))
HARAI_CHORD_M = 0.030
#: A hook: the last HOOK_CHORD_M of the path turned against the HOOK_BEFORE_M before it by an
#: angle within HOOK_TURN_DEG (beyond it, a dwell's back-and-forth jitter), on a stroke at
#: least HOOK_MIN_LENGTH_M long (a non-expert's hook is a 3-4 mm stub)
HOOK_CHORD_M = 0.004
HOOK_BEFORE_M = 0.008
HOOK_TURN_DEG = (45.0, 155.0)
HOOK_MIN_LENGTH_M = 0.030
#: The path is read through points at least this far apart [m]: a dwell's or a tremor's jitter
#: adds no length (and no turn) to it
PATH_STEP_M = 0.0005


def feature_count(mode: str) -> int:
    if mode not in FEATURE_CHANNELS:
        raise ValueError(f'unknown stroke_features {mode!r}; known: {sorted(FEATURE_CHANNELS)}')
    return FEATURE_CHANNELS[mode]


def _arc(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])


def _direction_deg(v: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(v[1], v[0])))


def _thinned(xy: np.ndarray, step: float) -> np.ndarray:
    """The points of a path each at least `step` from the one kept before it (and the last)."""
    kept = [xy[0]] if len(xy) else []
    for point in xy[1:]:
        if np.linalg.norm(point - kept[-1]) >= step:
            kept.append(point)
    return np.array(kept).reshape(-1, 2)


def intended_ending(xy: np.ndarray) -> str:
    """tome / hane / harai a stroke's (N, 2) x-y path [m] (x right, y up on the paper) is meant
    to end with, from its geometry only (a non-expert's endings are all stops, so its lift says
    nothing): a stroke of HARAI_MIN_LENGTH_M or more whose last HARAI_CHORD_M heads in one of
    HARAI_DIRECTIONS_DEG is a sweep (harai); else one whose last HOOK_CHORD_M turns by
    HOOK_TURN_DEG against the path before it is a hook (hane); the rest (horizontals, verticals,
    dots) a stop (tome)."""
    xy = _thinned(np.asarray(xy, float), PATH_STEP_M)
    if len(xy) < 2:
        return 'tome'
    s = _arc(xy)
    length = s[-1]
    key = s + 1e-12 * np.arange(len(s))   # increasing where the path stands still

    def at(d):
        return np.array([np.interp(d, key, xy[:, 0]), np.interp(d, key, xy[:, 1])])

    end = at(length)
    heading = _direction_deg(end - at(max(length - HARAI_CHORD_M, 0.0)))
    if length >= HARAI_MIN_LENGTH_M and any(lo <= heading <= hi
                                            for lo, hi in HARAI_DIRECTIONS_DEG):
        return 'harai'
    if length >= HOOK_MIN_LENGTH_M:
        last = end - at(length - HOOK_CHORD_M)
        before = at(length - HOOK_CHORD_M) - at(length - HOOK_CHORD_M - HOOK_BEFORE_M)
        turn = abs((_direction_deg(last) - _direction_deg(before) + 180.0) % 360.0 - 180.0)
        if HOOK_TURN_DEG[0] <= turn <= HOOK_TURN_DEG[1]:
            return 'hane'
    return 'tome'


def stroke_features(channels: np.ndarray, rate_hz: float, mode: str) -> np.ndarray:
    """(N, feature_count(mode)) channels in [0, 1] of an (N, 6) motion sampled at rate_hz
    (x, y, z [m], Fx, Fy, Fz [N], as Motion.channels()); see the module docstring."""
    count = feature_count(mode)
    channels = np.asarray(channels, float)
    out = np.zeros((len(channels), count))
    if count == 0 or len(channels) < 2:
        return out
    motion = Motion.from_channels(np.arange(len(channels)) / float(rate_hz), channels)
    tail = int(round(ENDING_TAIL_S * rate_hz))
    strokes = segment_strokes(motion)
    for k, stroke in enumerate(strokes):
        a, b = stroke.start, stroke.end
        for first, end in stroke.contacts:
            out[first:end, 0] = 1.0
        out[a:b, 1] = np.linspace(0.0, 1.0, b - a) if b - a > 1 else 1.0
        if mode == 'phase_ending':
            ending = ENDINGS.index(intended_ending(channels[a:b, :2]))
            stop = strokes[k + 1].start if k + 1 < len(strokes) else len(out)
            out[a:min(stop, b + tail), 2 + ending] = 1.0
    return out
