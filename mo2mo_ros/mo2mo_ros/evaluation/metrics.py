"""The skill card's metrics: one function each, registered with @metric in METRICS (table order),
and writing_metrics, every registered metric of one analysed trial. A new metric is one function
here with its @metric line; the card, its table and its figure pick it up. ROS-free."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..operator.features import HESITATION_SPEED_FRACTION, TREMOR_BAND_HZ
from .endings import _arc
from .strokes import Stroke, Writing, _gaussian, _runs, _writing_mask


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
