"""Skill report card: what a calligraphy teacher judges, measured from the motion alone.

    python -m mo2mo_ros.core.skill_card BAG... --character NAME --reference-label L --out DIR

Per stroke and per character, for any labelled lists of motions (non-expert, generated,
counterpart ...): the ending achieved (tome / hane / harai, recognised from the lift, never read
from a plan), the pressure shape (correlation with the reference label's), the writing duration,
hesitations, tremor, pace unevenness, stroke continuity (one contact per stroke), smoothness (rms
jerk) and blots. The character (its StrokeSpecs: how many strokes, which ending each) is used to
*score* what was found, never to steer what is found.

Pipeline, each step a function of its own with its law in its docstring:
  1. pressing_force: the down-force on the paper whatever the robot's sign convention;
  2. segment_strokes: contacts robust to force-sensor noise and to the leader's inertial force
     spikes (smoothing, hysteresis, a height gate, minimum contact / gap durations), grouped into
     strokes at the pen-up travels;
  3. match_strokes: found strokes against the character's, in order, or by a monotone alignment
     of their start / end points when the counts differ;
  4. classify_ending: tome / hane / harai from the lift's speed, the dwell before it and the
     hook turn at the end of the path;
  5. the metrics (METRICS): each one a function registered with @metric, summarised over trials
     by skill_card(), written as markdown by format_card() and drawn by plot_card().

Conventions: SI units (m, s, N) in every computed value unless the key or the metric's unit says
otherwise (`tremor_mm`, rates in %); the paper surface at z = 0, z up; motions are resampled onto a
uniform grid at their own median sample rate before anything is differentiated. ROS-free.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .motion import Motion
from .names import FOLLOWER_MOTION, LEADER_MOTION
from ..operator.features import HESITATION_SPEED_FRACTION, TREMOR_BAND_HZ
from ..characters import ENDINGS, Character, find_character



# ----------------------------------------------------------------------------------------------
# Signals
# ----------------------------------------------------------------------------------------------

def _gaussian(x: np.ndarray, sigma_samples: float, order: int = 0) -> np.ndarray:
    """Gaussian low-pass of x (edges held), or its order-th derivative per sample (order 1-3).
    A Gaussian has no side lobes: with sigma 0.01 s it keeps 85 % of a 9 Hz tremor."""
    from scipy.ndimage import gaussian_filter1d
    if sigma_samples < 0.5 and order == 0:
        return np.asarray(x, float).copy()
    return gaussian_filter1d(np.asarray(x, float), max(sigma_samples, 0.5), order=order,
                             mode='nearest')


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[(start, end_exclusive)] of the True runs of mask."""
    d = np.diff(np.concatenate([[0], np.asarray(mask, np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def uniform(motion: Motion) -> Motion:
    """The motion on a uniform time grid at its own median rate (1 kHz for recorded bags), so
    that derivatives and spectra mean what they say; a uniform motion is returned as it is."""
    dt = np.diff(motion.t)
    if len(dt) == 0 or np.allclose(dt, dt[0], rtol=1e-6, atol=1e-9):
        return motion
    return motion.resampled(1.0 / float(np.median(dt)))


def pressing_force(motion: Motion) -> np.ndarray:
    """(N,) the brush's down-force on the paper [N], > 0 when pressing.

    A follower's external force is the paper pushing up (Fz > 0 when writing); a leader's is the
    hand pushing down (Fz < 0), and a translation keeps the leader's convention. The sign is read
    from the motion itself: that of the median Fz where the tip is below the paper surface
    (z < 0: it can only be there pressed), else that of the larger of the 2nd / 98th percentiles."""
    fz = motion.force[:, 2]
    below = motion.position[:, 2] < 0.0
    if below.sum() >= 10:
        sign = 1.0 if np.median(fz[below]) >= 0 else -1.0
    else:
        lo, hi = np.percentile(fz, [2, 98]) if len(fz) else (0.0, 0.0)
        sign = 1.0 if abs(hi) >= abs(lo) else -1.0
    return sign * fz


# ----------------------------------------------------------------------------------------------
# 1. Contacts and strokes
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SegmentationParams:
    """Laws and thresholds of segment_strokes (units in the names)."""
    smoothing_s: float = 0.01        # Gaussian sigma applied to the down-force and the height
    contact_on_n: float = 0.25       # a contact starts when the smoothed down-force rises above
    contact_off_n: float = 0.08      # ... and ends when it falls below this (hysteresis)
    height_gate_m: float = 0.001     # tip higher than this above the paper: in the air, whatever
                                     # the force says (the leader's force spikes while it moves)
    min_gap_s: float = 0.04          # shorter breaks of a contact are bridged (sensor chatter)
    min_contact_s: float = 0.04      # shorter contacts are dropped (a touch, not writing)
    stroke_lift_m: float = 0.003     # two contacts belong to one stroke when the tip stays below
                                     # this between them (a pen-up travel rises to hover, 8-12 mm)
    speed_sigma_s: float = 0.02      # Gaussian sigma of the brush speed used at the ending


@dataclass
class Stroke:
    """One stroke found in a motion: its contacts [(start, end_exclusive)] sample ranges."""
    contacts: list
    ending: str = ''                     # recognised (classify_ending)
    ending_features: dict = field(default_factory=dict)
    spec_index: int | None = None        # the character's stroke it was matched to
    metrics: dict = field(default_factory=dict)

    @property
    def start(self) -> int:
        return self.contacts[0][0]

    @property
    def end(self) -> int:
        return self.contacts[-1][1]


@dataclass
class Writing:
    """A motion analysed: uniform, its down-force, smoothed signals and the strokes found."""
    motion: Motion
    pressure: np.ndarray        # (N,) [N] pressing_force, smoothed
    speed: np.ndarray           # (N,) [m/s] x-y speed, smoothed with params.speed_sigma_s
    contact: np.ndarray         # (N,) bool, samples in a contact
    strokes: list               # [Stroke] in time order
    character: Character | None
    params: SegmentationParams
    metrics: dict = field(default_factory=dict)   # writing_metrics' values
    cache: dict = field(default_factory=dict)     # signals computed once (band, jerk)

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.motion.t))) if len(self.motion) > 1 else 1e-3

    def matched(self) -> dict:
        """{spec index: Stroke} of the strokes matched to the character's."""
        return {s.spec_index: s for s in self.strokes if s.spec_index is not None}


def _hysteresis(x: np.ndarray, on: float, off: float) -> np.ndarray:
    """True from where x rises above `on` until it falls below `off` (off < on)."""
    state = np.zeros(len(x), bool)
    above, below = x > on, x < off
    k, n = 0, len(x)
    while k < n:
        starts = np.flatnonzero(above[k:])
        if not len(starts):
            break
        a = k + int(starts[0])
        ends = np.flatnonzero(below[a:])
        b = a + int(ends[0]) if len(ends) else n
        state[a:b] = True
        k = b
    return state


def segment_contacts(motion: Motion, params: SegmentationParams | None = None):
    """[(start, end_exclusive)] sample ranges where the brush is on the paper, robust to noise.

    Law: p = pressing_force smoothed (Gaussian, sigma smoothing_s), h = z smoothed the same way;
    the brush is in contact from where p rises above contact_on_n until it falls below
    contact_off_n, and never while h > height_gate_m (the leader's force carries the hand's push on
    both robots' masses: +-1.7 N spikes at every touchdown and lift, 0.6 N bumps during pen-up
    travel, all with the tip in the air); breaks shorter than min_gap_s are bridged, then contacts
    shorter than min_contact_s dropped. The motion must be uniform (see uniform()).
    Not seen: a lift that stays under height_gate_m while the hand's push on the masses keeps the
    leader's force above contact_off_n (a 1 mm, 150 ms lift does; a 2 mm one is seen)."""
    params = params or SegmentationParams()
    t = motion.t
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1e-3
    sigma = params.smoothing_s / dt
    p = _gaussian(pressing_force(motion), sigma)
    h = _gaussian(motion.position[:, 2], sigma)
    gated = np.where(h <= params.height_gate_m, p, 0.0)
    runs = _runs(_hysteresis(gated, params.contact_on_n, params.contact_off_n))
    merged = []
    for a, b in runs:
        if merged and (a - merged[-1][1]) * dt < params.min_gap_s:
            merged[-1] = (merged[-1][0], b)
        else:
            merged.append((a, b))
    return [(a, b) for a, b in merged if (b - a) * dt >= params.min_contact_s]


def segment_strokes(motion: Motion, params: SegmentationParams | None = None) -> list:
    """[Stroke]: the contacts of segment_contacts grouped into strokes. Two consecutive contacts
    are one stroke when the tip stays below stroke_lift_m above the paper between them (a brush
    lifted mid-stroke and set down again); a pen-up travel between strokes rises to hover height.
    The character's stroke count is not used: a stroke broken by a high lift counts twice."""
    params = params or SegmentationParams()
    contacts = segment_contacts(motion, params)
    dt = float(np.median(np.diff(motion.t))) if len(motion) > 1 else 1e-3
    h = _gaussian(motion.position[:, 2], params.smoothing_s / dt)
    strokes = []
    for a, b in contacts:
        if strokes and h[strokes[-1].end:a].max(initial=-np.inf) < params.stroke_lift_m:
            strokes[-1].contacts.append((a, b))
        else:
            strokes.append(Stroke([(a, b)]))
    return strokes


# ----------------------------------------------------------------------------------------------
# 2. Found strokes against the character's
# ----------------------------------------------------------------------------------------------

def _unit_box(points: np.ndarray) -> np.ndarray:
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (points - lo) / max(float(np.max(hi - lo)), 1e-9)


def match_strokes(writing: Writing) -> None:
    """Set each found stroke's spec_index (None: matched to none of the character's strokes).

    Same count: in order (strokes are written in stroke order). Otherwise a monotone alignment
    (dynamic programming, skips allowed) minimising the distance of start and end points, the
    found strokes' and the character's each scaled into their own unit box; an unmatched stroke
    costs SKIP_COST (0.35 box units). Scoring only: segmentation is never redone to fit."""
    strokes = writing.strokes
    if writing.character is None or not strokes:
        return
    specs = writing.character.strokes
    if len(strokes) == len(specs):
        for k, s in enumerate(strokes):
            s.spec_index = k
        return
    xy = writing.motion.position[:, :2]
    found = _unit_box(np.vstack([[xy[s.start], xy[s.end - 1]] for s in strokes]))
    found = found.reshape(-1, 2, 2)
    wanted = _unit_box(np.vstack([[p.points[0], p.points[-1]] for p in specs])).reshape(-1, 2, 2)
    n, m = len(strokes), len(specs)
    cost = np.full((n + 1, m + 1), np.inf)
    cost[0, :] = np.arange(m + 1) * SKIP_COST
    cost[:, 0] = np.arange(n + 1) * SKIP_COST
    step = np.zeros((n + 1, m + 1), int)   # 0 match, 1 skip found, 2 skip spec
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            d = float(np.linalg.norm(found[i - 1] - wanted[j - 1], axis=1).mean())
            options = (cost[i - 1, j - 1] + d, cost[i - 1, j] + SKIP_COST,
                       cost[i, j - 1] + SKIP_COST)
            step[i, j] = int(np.argmin(options))
            cost[i, j] = options[step[i, j]]
    i, j = n, m
    while i > 0 and j > 0:
        if step[i, j] == 0:
            strokes[i - 1].spec_index = j - 1
            i, j = i - 1, j - 1
        elif step[i, j] == 1:
            i -= 1
        else:
            j -= 1


SKIP_COST = 0.35


# ----------------------------------------------------------------------------------------------
# 3. The ending
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class EndingParams:
    """Thresholds of ending_features / classify_ending (units in the names)."""
    lift_window_s: float = 0.03          # the lift speed: mean speed within this of the lift
    moving_fraction: float = 0.35        # moving at the lift: above this x the stroke's speed
    moving_floor_mps: float = 0.04       # ... and above this (a straight lift sways 0.01-0.03)
    still_fraction: float = 0.15         # the dwell: time before the lift below this x its speed
    tome_dwell_s: float = 0.08           # a dwell this long is a stop (tome) whatever follows
    hook_chord_m: float = 0.0025         # direction of the last this much of the path ...
    hook_reach_m: float = 0.010          # ... against the path's direction up to this far back
    hook_reach_share: float = 0.5        # ... and no further back than this share of the
                                         # stroke's length (its start is the touchdown's)
    hook_turn_deg: float = 75.0          # a turn this sharp near the end is a hook (hane)
    press_window_s: tuple = (0.12, 0.04)  # the end's down-force: from this long before the lift
                                          # to this long before it (the release left out)


def _arc(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])


def ending_features(writing: Writing, stroke: Stroke, params: EndingParams | None = None) -> dict:
    """The lift's signature of one stroke (SI units; the lift: the stroke's last contact end):
    stroke_speed_mps: 90th percentile of the x-y speed over the stroke's contact samples;
    lift_speed_mps: mean x-y speed within lift_window_s either side of the lift (a harai or a
        hane sweeps through the lift, a tome lifts straight up);
    dwell_s: how long the brush stayed still (below still_fraction x stroke speed) just before
        the lift;
    hook_turn_deg: the largest angle between the direction of the last hook_chord_m of the path
        (moving samples only) and that of any chord of the same length ending up to hook_reach_m
        (at most hook_reach_share of the stroke's length) before it;
    end_press_ratio: mean down-force over press_window_s before the lift over the stroke's
        median (a tome presses: > 1; a harai tapers: < 1)."""
    params = params or EndingParams()
    dt = writing.dt
    a, b = stroke.start, stroke.end
    on = _writing_mask(writing, stroke)[a:b]
    speed = writing.speed[a:b]
    v_ref = float(np.percentile(speed[on], 90)) if on.any() else 0.0
    w = max(1, int(round(params.lift_window_s / dt)))
    lift_speed = float(writing.speed[max(a, b - w):min(len(writing.speed), b + w)].mean())
    still = speed < params.still_fraction * v_ref
    dwell = 0
    while dwell < len(still) and still[len(still) - 1 - dwell]:
        dwell += 1
    moving = speed >= params.still_fraction * v_ref
    xy = writing.motion.position[a:b, :2][moving]
    turn = 0.0
    if len(xy) > 2:
        s = _arc(xy)
        if s[-1] > 2 * params.hook_chord_m:
            at = lambda d: xy[min(int(np.searchsorted(s, d)), len(s) - 1)]   # noqa: E731
            last = xy[-1] - at(s[-1] - params.hook_chord_m)
            reach = min(params.hook_reach_m, params.hook_reach_share * s[-1])
            for back in np.arange(params.hook_chord_m, reach + 1e-12, 0.0005):
                lo = s[-1] - back - params.hook_chord_m
                if lo < 0:
                    break
                chord = at(s[-1] - back) - at(lo)
                norms = np.linalg.norm(last) * np.linalg.norm(chord)
                if norms > 0:
                    cos = float(np.clip(np.dot(last, chord) / norms, -1, 1))
                    turn = max(turn, float(np.degrees(np.arccos(cos))))
    p = writing.pressure[a:b]
    median = float(np.median(p[on])) if on.any() else float('nan')
    lo, hi = (b - a) - int(round(params.press_window_s[0] / dt)), \
        (b - a) - int(round(params.press_window_s[1] / dt))
    tail = p[max(lo, 0):max(hi, 1)]
    ratio = float(tail.mean()) / median if len(tail) and median > 0 else float('nan')
    return {'stroke_speed_mps': v_ref, 'lift_speed_mps': lift_speed, 'dwell_s': dwell * dt,
            'hook_turn_deg': turn, 'end_press_ratio': ratio}


def classify_ending(features: dict, params: EndingParams | None = None) -> str:
    """tome / hane / harai from ending_features, the way a teacher reads the lift:
    * the brush stopped before it lifted (dwell >= tome_dwell_s, or lift speed below
      max(moving_fraction x stroke speed, moving_floor_mps)): tome, a stop;
    * it lifted while moving after a sharp turn (hook_turn_deg >= hook_turn_deg): hane, a flick;
    * it lifted while moving, no hook: harai, a sweep.
    Measured on recorded 永 (leader): the lift speed is 0.008-0.015 m/s at an expert's tome,
    0.05-0.07 at its hane, 0.07-0.16 at its harai, 0.002-0.032 at every non-expert ending (all
    stops). The down-force is no separate cue here: an expert's harai tapers within the last
    ~80 ms, where every lift's force falls (end_press_ratio is reported, not used)."""
    params = params or EndingParams()
    moving = max(params.moving_fraction * features['stroke_speed_mps'], params.moving_floor_mps)
    if features['dwell_s'] >= params.tome_dwell_s or features['lift_speed_mps'] < moving:
        return 'tome'
    if features['hook_turn_deg'] >= params.hook_turn_deg:
        return 'hane'
    return 'harai'


# ----------------------------------------------------------------------------------------------
# 4. Metrics: one function each, registered in one place
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Metric:
    """A skill metric. `per`: 'stroke' (fn(writing, stroke, context) -> float, one value per
    stroke of the character; a stroke not found gives NaN, or 0 for a rate) or 'writing'
    (fn(writing, context) -> float, one per trial). `summary`: how the card sums it up over a
    label's trials: 'mean' (of the stroke or trial values), 'rate' (% of the character's strokes,
    the values being 0 / 1), 'per_trial' (stroke values summed per trial, then the mean over
    trials). `versus`: the column against the reference label: 'ratio' (value / reference's),
    'difference' (value - reference's) or ''. `fmt`: how the table prints it."""
    key: str
    title: str
    unit: str
    per: str
    summary: str
    fn: Callable
    versus: str = ''
    fmt: str = '{:.2f}'
    doc: str = ''


#: Every metric of the card, in table order: register a new one with @metric, nothing else.
METRICS: dict[str, Metric] = {}


def metric(key: str, title: str, unit: str, per: str, summary: str, versus: str = '',
           fmt: str = '{:.2f}'):
    """Decorator: register fn as the metric `key` (see Metric); its docstring is its law."""
    def register(fn):
        if per not in ('stroke', 'writing') or summary not in ('mean', 'rate', 'per_trial'):
            raise ValueError(f'metric {key}: bad per {per!r} or summary {summary!r}')
        METRICS[key] = Metric(key, title, unit, per, summary, fn, versus, fmt,
                              (fn.__doc__ or '').strip())
        return fn
    return register


def _writing_mask(writing: Writing, stroke: Stroke | None = None) -> np.ndarray:
    if stroke is None:
        return writing.contact
    mask = np.zeros(len(writing.contact), bool)
    for a, b in stroke.contacts:
        mask[a:b] = True
    return mask


def _band(writing: Writing) -> np.ndarray:
    """(N, 2) the x-y path band-passed to TREMOR_BAND_HZ (FFT, cosine edges 1 Hz wide, after
    removing the straight line through the ends so the edges do not ring), cached."""
    if 'tremor_band' not in writing.cache:
        xy = writing.motion.position[:, :2]
        n = len(xy)
        line = xy[0] + np.outer(np.linspace(0, 1, n), xy[-1] - xy[0])
        freqs = np.fft.rfftfreq(n, writing.dt)
        lo, hi = TREMOR_BAND_HZ
        gain = (np.clip((freqs - (lo - 0.5)), 0, 1) * np.clip(((hi + 0.5) - freqs), 0, 1))
        gain = 0.5 - 0.5 * np.cos(np.pi * gain)
        writing.cache['tremor_band'] = np.fft.irfft(np.fft.rfft(xy - line, axis=0)
                                                      * gain[:, None], n, axis=0)
    return writing.cache['tremor_band']


def _jerk(writing: Writing) -> np.ndarray:
    """(N,) |d^3 (x, y) / dt^3| [m/s^3], Gaussian-derivative filter with sigma JERK_SIGMA_S."""
    if 'jerk' not in writing.cache:
        sigma = JERK_SIGMA_S / writing.dt
        xy = writing.motion.position[:, :2]
        d3 = np.column_stack([_gaussian(xy[:, k], sigma, order=3) for k in (0, 1)])
        writing.cache['jerk'] = np.linalg.norm(d3, axis=1) / writing.dt ** 3
    return writing.cache['jerk']


#: Gaussian sigma of the jerk's derivative filter [s]: the 1 um encoder steps differentiated
#: three times at 1 kHz would read 1000 m/s^3; with 0.01 s they read < 0.1 m/s^3, and a 9 Hz
#: tremor keeps 85 % of its jerk.
JERK_SIGMA_S = 0.01
#: Blots: a down-force peak at least BLOT_EXCESS_N above the stroke's local level (a running
#: median over BLOT_BASELINE_S), more than BLOT_END_FRACTION of the stroke's length from either
#: end and BLOT_CORNER_M from a corner (a turn of more than BLOT_CORNER_DEG of the path over
#: 3 mm chords, corner_near).
BLOT_EXCESS_N = 0.6   # = 0.9 mm of extra ink width (calligraphy.py); an expert's leader force
                      # bumps 0.40-0.61 N as a long stroke reaches its pace (tuning characters)
BLOT_BASELINE_S = 0.3
BLOT_END_FRACTION = 0.12
BLOT_CORNER_M = 0.005
BLOT_CORNER_DEG = 45.0
#: Pressure shape: each stroke's down-force resampled at this many points of its length.
PROFILE_POINTS = 50


def pressure_profile(writing: Writing, stroke: Stroke) -> np.ndarray:
    """(PROFILE_POINTS,) the stroke's down-force [N] along its normalised length u in [0, 1]
    (contact samples only)."""
    mask = _writing_mask(writing, stroke)[stroke.start:stroke.end]
    xy = writing.motion.position[stroke.start:stroke.end, :2][mask]
    p = writing.pressure[stroke.start:stroke.end][mask]
    s = _arc(xy)
    if len(s) < 2 or s[-1] <= 0:
        return np.full(PROFILE_POINTS, np.nan)
    keep = np.concatenate([[True], np.diff(s) > 0])
    return np.interp(np.linspace(0, 1, PROFILE_POINTS), s[keep] / s[-1], p[keep])


@metric('ending_right', 'ending right', '%', 'stroke', 'rate', fmt='{:.0f}')
def _ending_right(writing, stroke, context):
    """1 when the ending recognised from the lift (classify_ending) is the character's ending
    for this stroke, else 0 (a stroke not found counts 0)."""
    spec = writing.character.strokes[stroke.spec_index]
    return float(stroke.ending == spec.ending)


@metric('one_contact', 'one contact per stroke', '%', 'stroke', 'rate', fmt='{:.0f}')
def _one_contact(writing, stroke, context):
    """1 when the stroke was written in one contact (no lift mid-stroke: segment_strokes found a
    single contact in it), else 0 (a stroke not found counts 0)."""
    return float(len(stroke.contacts) == 1)


def turn_at(xy: np.ndarray, s: np.ndarray, k: int, reach_m: float = 0.003,
            k_after: int | None = None) -> float:
    """The path's turn [deg] at sample k: the angle between the chords from reach_m of arc
    before k to k and from k_after (default k) to reach_m after it (0 on a straight line, 180
    doubling back). A stop's own wobble is left out by passing its first and last samples."""
    k_after = k if k_after is None else k_after
    before = xy[k] - xy[min(int(np.searchsorted(s, s[k] - reach_m)), k)]
    after = xy[min(int(np.searchsorted(s, s[k_after] + reach_m)), len(s) - 1)] - xy[k_after]
    norms = float(np.linalg.norm(before) * np.linalg.norm(after))
    if norms <= 0:
        return 0.0
    return float(np.degrees(np.arccos(np.clip(np.dot(before, after) / norms, -1, 1))))


#: Hesitations: a stop counts when it lasts HESITATION_S or more (operator_model's 0.12 s is the
#: plan's; on recorded motions the robot stretches an expert's 0.08 s hane gather to 0.06-0.14 s,
#: while the non-expert's hesitations last 0.19-0.45 s), has its middle between HESITATION_SPAN
#: shares of the stroke's length (the press-in after touchdown, at 3-7 %, is skill) and is not
#: the gather before the hook of a stroke recognised as a hane (in its last HOOK_SHARE).
HESITATION_S = 0.16
HESITATION_SPAN = (0.1, 0.9)
HOOK_SHARE = 0.25


def hesitation_runs(writing: Writing, stroke: Stroke) -> list:
    """[(start, end_exclusive)] sample ranges (in the motion) of the stroke's hesitations, the
    law of the 'hesitations' metric."""
    a, b = stroke.start, stroke.end
    xy = writing.motion.position[a:b, :2]
    sigma = 0.05 / writing.dt
    vel = np.gradient(xy, writing.dt, axis=0) if len(xy) > 1 else np.zeros_like(xy)
    speed = np.hypot(_gaussian(vel[:, 0], sigma), _gaussian(vel[:, 1], sigma))
    moving = speed > HESITATION_SPEED_FRACTION * np.median(speed)
    if not moving.any():
        return []
    s = _arc(xy)
    first, last = np.flatnonzero(moving)[[0, -1]]
    out = []
    for ra, rb in _runs(~moving[first:last + 1]):
        ra, rb = ra + first, rb + first
        middle = (ra + rb) // 2
        if (rb - ra) * writing.dt < HESITATION_S or s[-1] <= 0:
            continue
        if not HESITATION_SPAN[0] < s[middle] / s[-1] < HESITATION_SPAN[1]:
            continue
        if stroke.ending == 'hane' and s[middle] / s[-1] > 1 - HOOK_SHARE:
            continue
        out.append((a + ra, a + rb))
    return out


@metric('hesitations', 'hesitations / trial', '', 'stroke', 'per_trial')
def _hesitations(writing, stroke, context):
    """Stops mid-stroke with the brush down (hesitation_runs): runs where the x-y speed
    (Gaussian sigma 0.05 s) stays under HESITATION_SPEED_FRACTION (0.2) of the stroke's median
    for HESITATION_S (0.16 s) or more, with motion before and after (operator_model's law),
    in the middle of the stroke (HESITATION_SPAN of its length), not a hane's gather."""
    return float(len(hesitation_runs(writing, stroke)))


def corner_near(xy: np.ndarray, s: np.ndarray, k: int, window_m: float,
                reach_m: float = 0.003) -> float:
    """The sharpest turn [deg] of the path (turn_at with reach_m chords) within window_m of arc
    either side of sample k, sampled every 0.5 mm: a corner's re-press peaks a few mm off the
    corner itself."""
    at = np.searchsorted(s, s[k] + np.arange(-window_m, window_m + 1e-12, 0.0005))
    return max(turn_at(xy, s, int(j), reach_m) for j in np.clip(at, 0, len(s) - 1))


def blot_peaks(writing: Writing, stroke: Stroke) -> list:
    """Sample indices (in the motion) of the stroke's blots, the law of the 'blots' metric."""
    from scipy.ndimage import median_filter
    from scipy.signal import find_peaks
    a, b = stroke.start, stroke.end
    p = writing.pressure[a:b]
    width = max(3, int(round(BLOT_BASELINE_S / writing.dt)) | 1)
    excess = p - median_filter(p, size=width, mode='nearest')
    peaks, _ = find_peaks(excess, height=BLOT_EXCESS_N,
                          distance=max(1, int(round(0.1 / writing.dt))))
    xy = writing.motion.position[a:b, :2]
    s = _arc(xy)
    if s[-1] <= 0:
        return []
    return [a + int(k) for k in peaks
            if BLOT_END_FRACTION < s[k] / s[-1] < 1 - BLOT_END_FRACTION
            and corner_near(xy, s, int(k), BLOT_CORNER_M) <= BLOT_CORNER_DEG]


@metric('blots', 'blots / trial', '', 'stroke', 'per_trial', versus='difference')
def _blots(writing, stroke, context):
    """Down-force peaks away from the stroke's ends and corners (blot_peaks): local maxima of
    the smoothed down-force exceeding its running median (BLOT_BASELINE_S) by BLOT_EXCESS_N,
    further than BLOT_END_FRACTION of the length from either end and BLOT_CORNER_M from a
    corner (a corner's re-press is skill). A wider footprint where the brush bears down: ink
    pooling where no stroke ends."""
    return float(len(blot_peaks(writing, stroke)))


@metric('pressure_r', 'pressure shape r', '', 'stroke', 'mean')
def _pressure_r(writing, stroke, context):
    """Pearson correlation of the stroke's down-force along its length (pressure_profile) with
    the reference label's mean profile of the same stroke (for a reference trial itself: the mean
    of the other reference trials). NaN without a reference."""
    reference = context.get('reference_profiles', {}).get(stroke.spec_index)
    if reference is None:
        return float('nan')
    ref = reference(id(writing)) if callable(reference) else reference
    mine = pressure_profile(writing, stroke)
    if ref is None or not np.isfinite(ref).all() or not np.isfinite(mine).all() \
            or ref.std() == 0 or mine.std() == 0:
        return float('nan')
    return float(np.corrcoef(mine, ref)[0, 1])


@metric('stroke_duration_s', 'stroke duration', 's', 'stroke', 'mean')
def _stroke_duration(writing, stroke, context):
    """First touchdown to last lift of the stroke [s]."""
    return (stroke.end - 1 - stroke.start) * writing.dt


@metric('stroke_count_right', 'stroke count right', '%', 'writing', 'mean', fmt='{:.0f}')
def _stroke_count_right(writing, context):
    """100 when segment_strokes found as many strokes as the character has, else 0."""
    return 100.0 * (len(writing.strokes) == len(writing.character.strokes))


@metric('duration_s', 'writing duration', 's', 'writing', 'mean', versus='ratio')
def _duration(writing, context):
    """First touchdown to last lift of the trial [s] (segment_contacts)."""
    if not writing.strokes:
        return float('nan')
    return float(writing.motion.t[writing.strokes[-1].end - 1]
                 - writing.motion.t[writing.strokes[0].start])


@metric('jerk_rms', 'rms jerk', 'm/s^3', 'writing', 'mean', versus='ratio', fmt='{:.1f}')
def _jerk_rms(writing, context):
    """rms over the contact samples of |d^3 (x, y) / dt^3| [m/s^3] (Gaussian derivative,
    sigma JERK_SIGMA_S): smoothness of the path while writing."""
    mask = writing.contact
    return float(np.sqrt(np.mean(_jerk(writing)[mask] ** 2))) if mask.any() else float('nan')


@metric('tremor_mm', 'tremor', 'mm', 'writing', 'mean', versus='ratio', fmt='{:.3f}')
def _tremor(writing, context):
    """rms over the moving contact samples (smoothed speed > 0.01 m/s) of the x-y path
    band-passed to 6-12 Hz (_band) and projected across the path's direction (Gaussian sigma
    0.05 s) [mm]: physiological tremor, planned 0.03 mm for the expert and 0.2 mm for the
    non-expert at the hand. Across the path only, since a quick stroke's own speed changes along
    it fall in the band too; corners still leave a floor (~0.07 mm on a planned expert 永). The
    robot filters the hand (its mass on the hand's stiffness: a ~2 Hz low-pass), so recorded
    motions read ~10x less than their plans."""
    band = _band(writing)
    sigma = 0.05 / writing.dt
    vel = np.gradient(writing.motion.position[:, :2], writing.dt, axis=0)
    v = np.column_stack([_gaussian(vel[:, 0], sigma), _gaussian(vel[:, 1], sigma)])
    speed = np.linalg.norm(v, axis=1)
    normal = np.column_stack([-v[:, 1], v[:, 0]]) / np.maximum(speed, 1e-9)[:, None]
    mask = writing.contact & (speed > 0.01)
    if not mask.any():
        return float('nan')
    return float(np.sqrt(np.mean(np.sum(band[mask] * normal[mask], axis=1) ** 2)) * 1e3)


@metric('pace_cv', 'pace unevenness', 'cv', 'writing', 'mean', versus='ratio')
def _pace_cv(writing, context):
    """Coefficient of variation of the x-y speed (Gaussian sigma 0.05 s) over the middle 70 %
    of each stroke's length, the strokes weighted by their samples (operator_model's law)."""
    sigma = 0.05 / writing.dt
    vel = np.gradient(writing.motion.position[:, :2], writing.dt, axis=0)
    speed = np.hypot(_gaussian(vel[:, 0], sigma), _gaussian(vel[:, 1], sigma))
    num = den = 0.0
    for stroke in writing.strokes:
        a, b = stroke.start, stroke.end
        u = _arc(writing.motion.position[a:b, :2])
        u = u / max(u[-1], 1e-12)
        core = speed[a:b][(u >= 0.15) & (u <= 0.85)]
        if len(core) > 2 and core.mean() > 1e-6:
            num += core.std() / core.mean() * len(core)
            den += len(core)
    return num / den if den else float('nan')


# ----------------------------------------------------------------------------------------------
# 5. A motion analysed, and the card
# ----------------------------------------------------------------------------------------------

def analyse(motion: Motion, character=None, params: SegmentationParams | None = None,
            ending_params: EndingParams | None = None) -> Writing:
    """A motion (or a HandPlan, as its ideal follower motion) segmented into strokes, each
    stroke's ending recognised and matched to the character's strokes (a name, a Character, or
    None: the motion's 'task' label). Metrics are computed by skill_card / writing_metrics."""
    if hasattr(motion, 'as_ideal_motion'):
        character = character or motion.character
        motion = motion.as_ideal_motion()
    params = params or SegmentationParams()
    motion = uniform(motion)
    if character is None:
        character = motion.labels.get('task') or motion.labels.get('character') or None
    if character is not None and not isinstance(character, Character):
        character = find_character(str(character))
    dt = float(np.median(np.diff(motion.t))) if len(motion) > 1 else 1e-3
    strokes = segment_strokes(motion, params)
    contact = np.zeros(len(motion), bool)
    for s in strokes:
        for a, b in s.contacts:
            contact[a:b] = True
    sigma = params.speed_sigma_s / dt
    vel = np.gradient(motion.position[:, :2], dt, axis=0) if len(motion) > 1 else \
        np.zeros((len(motion), 2))
    speed = np.hypot(_gaussian(vel[:, 0], sigma), _gaussian(vel[:, 1], sigma))
    writing = Writing(motion, _gaussian(pressing_force(motion), params.smoothing_s / dt), speed,
                      contact, strokes, character, params)
    for s in strokes:
        s.ending_features = ending_features(writing, s, ending_params)
        s.ending = classify_ending(s.ending_features, ending_params)
    match_strokes(writing)
    return writing


def writing_metrics(writing: Writing, context: dict | None = None) -> dict:
    """Every registered metric of one analysed trial: {key: value} for 'writing' metrics, and
    {key: [value per character stroke]} for 'stroke' metrics (NaN for a stroke not found, 0 for
    a rate). Also stored in writing.metrics and in each matched stroke's .metrics."""
    context = context or {}
    matched = writing.matched()
    n_specs = len(writing.character.strokes) if writing.character else 0
    out = {}
    for m in METRICS.values():
        if m.per == 'writing':
            out[m.key] = float(m.fn(writing, context))
            continue
        values = []
        for k in range(n_specs):
            if k in matched:
                value = float(m.fn(writing, matched[k], context))
                matched[k].metrics[m.key] = value
            else:
                value = 0.0 if m.summary == 'rate' else float('nan')
            values.append(value)
        out[m.key] = values
    writing.metrics.update({k: v for k, v in out.items()})
    return out


def _summarise(metric_: Metric, per_trial: list) -> float:
    if metric_.per == 'writing':
        values = np.array(per_trial, float)
    elif metric_.summary == 'per_trial':
        values = np.array([np.nansum(v) for v in per_trial], float)
    else:
        values = np.array([x for v in per_trial for x in v], float)
        if metric_.summary == 'rate':
            values = 100.0 * values
    values = values[np.isfinite(values)]
    return float(values.mean()) if len(values) else float('nan')


@dataclass
class LabelCard:
    """The card of one label: its trials analysed, per-trial metrics and their summary."""
    label: str
    writings: list                      # [Writing]
    trials: list                        # [writing_metrics dict] per trial
    summary: dict                       # {metric key: value} (see Metric.summary)
    versus: dict                        # {metric key: ratio or difference to the reference}
    per_stroke: list                    # per character stroke: {metric key: value, 'endings': {}}


@dataclass
class SkillCard:
    character: Character
    reference_label: str | None
    labels: dict                        # {label: LabelCard} in the order given

    def as_dict(self) -> dict:
        """Plain data for JSON: per label the summary, the versus columns and the per-stroke
        rows, plus per trial the strokes found with their recognised endings."""
        return {
            'character': self.character.name, 'glyph': self.character.glyph,
            'reference_label': self.reference_label,
            'strokes': [{'name': s.name, 'ending': s.ending} for s in self.character.strokes],
            'labels': {label: {
                'summary': card.summary, 'versus': card.versus, 'per_stroke': card.per_stroke,
                'trials': [{'bag': str(w.motion.labels.get('bag', '')),
                            'strokes': [{'ending': s.ending, 'spec_index': s.spec_index,
                                         'contacts': len(s.contacts),
                                         **{k: float(v) for k, v in s.ending_features.items()}}
                                        for s in w.strokes]}
                           for w in card.writings]}
                for label, card in self.labels.items()}}


def skill_card(motions: dict, character, reference_label: str | None = None,
               params: SegmentationParams | None = None,
               ending_params: EndingParams | None = None) -> SkillCard:
    """The skill card of one character: motions {label: [Motion]} (e.g. 'non-expert',
    'generated', 'counterpart'), each trial analysed (analyse) and measured by every metric
    (METRICS), summarised per label and per character stroke; reference_label (default: none)
    gives the pressure-shape reference and the 'versus' columns (ratio or difference, as each
    metric says), the issue's relative targets: duration within 15 %, jerk within 1.5x, blots
    no more than the reference's."""
    character = character if isinstance(character, Character) else find_character(character)
    if reference_label is not None and reference_label not in motions:
        raise KeyError(f'reference label {reference_label!r} not among {list(motions)}')
    analysed = {label: [analyse(m, character, params, ending_params) for m in ms]
                for label, ms in motions.items()}
    context = {}
    if reference_label is not None:
        profiles = {}   # spec index -> [(writing id, profile)]
        for w in analysed[reference_label]:
            for k, s in w.matched().items():
                profiles.setdefault(k, []).append((id(w), pressure_profile(w, s)))

        def reference_for(k):
            def mean_without(own_id):
                rest = [p for i, p in profiles[k] if i != own_id and np.isfinite(p).all()]
                return np.mean(rest, axis=0) if rest else None
            return mean_without
        context['reference_profiles'] = {k: reference_for(k) for k in profiles}
    cards = {}
    for label, writings in analysed.items():
        trials = [writing_metrics(w, context) for w in writings]
        summary = {key: _summarise(m, [t[key] for t in trials]) for key, m in METRICS.items()}
        per_stroke = []
        for k, spec in enumerate(character.strokes):
            row = {'name': spec.name, 'ending': spec.ending,
                   'endings': {e: 0 for e in ENDINGS + ('missing',)}}
            for w in writings:
                s = w.matched().get(k)
                row['endings'][s.ending if s else 'missing'] += 1
            for key, m in METRICS.items():
                if m.per == 'stroke':
                    values = np.array([t[key][k] for t in trials], float)
                    values = values[np.isfinite(values)]
                    scale = 100.0 if m.summary == 'rate' else 1.0
                    row[key] = float(values.mean() * scale) if len(values) else float('nan')
            per_stroke.append(row)
        cards[label] = LabelCard(label, writings, trials, summary, {}, per_stroke)
    if reference_label is not None:
        ref = cards[reference_label].summary
        for card in cards.values():
            for key, m in METRICS.items():
                if m.versus == 'ratio':
                    card.versus[key] = (card.summary[key] / ref[key] if ref[key] else float('nan'))
                elif m.versus == 'difference':
                    card.versus[key] = card.summary[key] - ref[key]
    return SkillCard(character, reference_label, cards)


# ----------------------------------------------------------------------------------------------
# 6. Table and figure
# ----------------------------------------------------------------------------------------------

def _fmt(m: Metric, value: float) -> str:
    return '-' if value is None or not np.isfinite(value) else m.fmt.format(value)


def format_card(card: SkillCard) -> str:
    """The card as markdown: one row per label (its rates and means), the 'versus' columns
    against the reference label, then one row per character stroke and label."""
    ref = card.reference_label
    keys = [k for k in METRICS if k != 'stroke_duration_s']
    head = ['label', 'trials'] + [f'{METRICS[k].title}' + (f' [{METRICS[k].unit}]'
                                                           if METRICS[k].unit else '')
                                  for k in keys]
    versus = [k for k in METRICS if METRICS[k].versus] if ref else []
    head += [f'{METRICS[k].title} {"/" if METRICS[k].versus == "ratio" else "-"} {ref}'
             for k in versus]
    lines = [f'Skill card of `{card.character.name}` ({len(card.character.strokes)} strokes: '
             + ', '.join(s.ending for s in card.character.strokes) + ')'
             + (f'; reference: {ref}' if ref else ''), '',
             '| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for label, c in card.labels.items():
        cells = [label, str(len(c.writings))] + [_fmt(METRICS[k], c.summary[k]) for k in keys]
        cells += [('-' if not np.isfinite(c.versus.get(k, np.nan)) else
                   f'{c.versus[k]:.2f}' if METRICS[k].versus == 'ratio' else
                   f'{c.versus[k]:+.2f}') for k in versus]
        lines.append('| ' + ' | '.join(cells) + ' |')
    stroke_keys = [k for k, m in METRICS.items() if m.per == 'stroke']
    lines += ['', '| stroke | ending | label | recognised | '
              + ' | '.join(METRICS[k].title for k in stroke_keys) + ' |',
              '|' + '---|' * (4 + len(stroke_keys))]
    for k, spec in enumerate(card.character.strokes):
        for label, c in card.labels.items():
            row = c.per_stroke[k]
            seen = ', '.join(f'{e} {n}' for e, n in row['endings'].items() if n)
            lines.append(f'| {k + 1} {spec.name} | {spec.ending} | {label} | {seen} | '
                         + ' | '.join(_fmt(METRICS[key], row[key]) for key in stroke_keys) + ' |')
    return '\n'.join(lines) + '\n'


#: Colours of the recognised endings in plot_card (as plots.plot_character_preview's).
ENDING_COLOURS = {'tome': (0.15, 0.3, 0.85), 'hane': (0.1, 0.6, 0.2), 'harai': (0.85, 0.1, 0.1)}


def plot_card(card: SkillCard, path, trials: int = 2, title: str | None = None) -> Path:
    """The figure a teacher reads: the x-y strokes of each label side by side (one column per
    label, up to `trials` rows), each stroke drawn where the brush is on the paper with its width
    following the down-force and its colour the ending recognised; at each lift a tick (right)
    or a cross (wrong) against the character's ending for that stroke, a stroke found but
    matched to none drawn dashed, and the stroke number at its start. Titles give the label's
    ending-right and one-contact rates."""
    from .plots import plt, _save
    from matplotlib.collections import LineCollection
    labels = list(card.labels)
    rows = max(1, min(trials, max(len(c.writings) for c in card.labels.values())))
    fig, axes = plt.subplots(rows, len(labels), figsize=(4.2 * len(labels), 4.2 * rows + 0.6),
                             squeeze=False)
    spans = []
    for c in card.labels.values():
        for w in c.writings[:rows]:
            if w.contact.any():
                xy = w.motion.position[w.contact, :2] * 1e3
                spans.append(xy.max(axis=0) - xy.min(axis=0))
    half = 0.5 * float(np.max(spans)) + 4.0 if spans else 50.0
    for col, label in enumerate(labels):
        c = card.labels[label]
        for row in range(rows):
            ax = axes[row, col]
            ax.set_aspect('equal')
            ax.set_xticks([])
            ax.set_yticks([])
            if row >= len(c.writings):
                ax.axis('off')
                continue
            w = c.writings[row]
            xy = w.motion.position[:, :2] * 1e3
            if w.contact.any():
                centre = 0.5 * (xy[w.contact].max(axis=0) + xy[w.contact].min(axis=0))
            else:
                centre = xy.mean(axis=0)
            for n, s in enumerate(w.strokes):
                colour = ENDING_COLOURS[s.ending]
                for a, b in s.contacts:
                    seg = np.stack([xy[a:b - 1], xy[a + 1:b]], axis=1)
                    widths = 0.8 + 2.2 * np.clip(w.pressure[a:b - 1], 0, 3)
                    ax.add_collection(LineCollection(
                        seg, colors=[colour], linewidths=widths, capstyle='round',
                        linestyles='solid' if s.spec_index is not None else 'dashed'))
                if len(s.contacts) > 1:   # a lift mid-stroke: mark where it happened
                    for a, _ in s.contacts[1:]:
                        ax.plot(*xy[a], 'o', mfc='none', mec='k', ms=6)
                end = xy[s.end - 1]
                if s.spec_index is not None:
                    right = s.ending == card.character.strokes[s.spec_index].ending
                    ax.plot(*end, marker='$\\checkmark$' if right else 'X', ms=11,
                            color='k' if right else (0.85, 0.0, 0.0))
                ax.annotate(str((s.spec_index if s.spec_index is not None else n) + 1),
                            xy[s.start], xytext=(-8, 4), textcoords='offset points', fontsize=8)
            ax.set_xlim(centre[0] - half, centre[0] + half)
            ax.set_ylim(centre[1] - half, centre[1] + half)
            right = [s.spec_index is not None and
                     s.ending == card.character.strokes[s.spec_index].ending for s in w.strokes]
            trial = w.motion.labels.get('bag') or w.motion.labels.get('trial', row)
            ax.set_title(f'{label}: {trial}\nendings {sum(right)}/{len(card.character.strokes)} '
                         f'right, {len(w.strokes)} strokes found', fontsize=9)
    for ending, colour in ENDING_COLOURS.items():
        axes[0, 0].plot([], [], color=colour, lw=3, label=f'recognised {ending}')
    axes[0, 0].plot([], [], marker='$\\checkmark$', ls='', color='k', label='right ending')
    axes[0, 0].plot([], [], 'X', color=(0.85, 0, 0), label='wrong ending')
    axes[0, 0].plot([], [], 'o', mfc='none', mec='k', label='lift mid-stroke')
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc='lower center',
               ncol=8, fontsize=8, frameon=False)
    expected = ', '.join(f'{k + 1} {s.ending}' for k, s in enumerate(card.character.strokes))
    fig.suptitle(title or f'{card.character.name}: strokes by the ending recognised '
                 f'(character: {expected})', fontsize=10)
    fig.tight_layout(rect=(0, 0.04, 1, 1 - 0.35 / (4.2 * rows + 0.6)))
    return _save(fig, path)


# ----------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------

#: Bags the demo writes when the follower replays a translation (controller ~/replay): their
#: 'skill' label is the translation's, so they are told apart by name and read on REPLAY_TOPIC.
REPLAY_PREFIX = 'replay_'
REPLAY_TOPIC = FOLLOWER_MOTION


def load_labelled(bags, topic: str = LEADER_MOTION, label_key: str = 'skill',
                  character: str | None = None, replay_topic: str = REPLAY_TOPIC) -> dict:
    """{task: {label: [Motion]}} from bags (folders searched), grouped by the bag's `task` and
    its label_key label ('skill': expert / non-expert / generated; a translation bag is
    labelled 'generated'); a replay bag (named replay_*) is read on replay_topic (the follower
    writing the translation) and labelled '<its label> replay'. Bags of another character than
    `character` (when given) and bags without the topic are skipped with a note on stderr."""
    from ..bags import BagError, find_bags, read_labels, read_motion
    grouped = {}
    wanted = find_character(character).name if character else None
    for bag in find_bags(bags):
        labels = read_labels(bag)
        task = labels.get('task') or labels.get('character') or ''
        if wanted is not None and task and find_character(task).name != wanted:
            continue
        replay = bag.name.startswith(REPLAY_PREFIX)
        try:
            motion = read_motion(bag, replay_topic if replay else topic)
        except BagError as error:
            print(f'skill_card: skipped {bag.name}: {error}', file=sys.stderr)
            continue
        motion.labels['bag'] = bag.name
        label = str(labels.get(label_key) or 'unlabelled') + (' replay' if replay else '')
        grouped.setdefault(character or task, {}).setdefault(label, []).append(motion)
    return grouped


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
