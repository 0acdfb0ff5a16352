"""Strokes found in a motion: the down-force on the paper whatever the robot's sign convention
(pressing_force), contacts robust to force-sensor noise and the leader's inertial spikes grouped
into strokes at the pen-up travels (segment_strokes), and the found strokes matched against the
character's (match_strokes). Steps 1-3 of the skill card (docs/skill_card.md); SI units, the
paper at z = 0, z up; motions resampled onto a uniform grid before anything is differentiated.
ROS-free."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..characters import Character
from ..core.motion import Motion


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



def _writing_mask(writing: Writing, stroke: Stroke | None = None) -> np.ndarray:
    if stroke is None:
        return writing.contact
    mask = np.zeros(len(writing.contact), bool)
    for a, b in stroke.contacts:
        mask[a:b] = True
    return mask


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
