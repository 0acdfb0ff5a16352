"""The modelled skill features measured again on a plan or on any recorded Motion: contact
segments, pace, pressure, tremor, hesitations and the stroke endings (measure_features), and
the strokes' end points (stroke_endpoints), so a translation is judged on the features the
expert was modelled with."""
from __future__ import annotations

import numpy as np

from ..characters import as_character
from ..core.motion import Motion
from ..core.runs import mask_runs
from .plan import HandPlan

#: Band of physiological tremor [Hz] used by tremor_rms_mm / tremor_band_power_m2.
TREMOR_BAND_HZ = (6.0, 12.0)
#: A stop inside a stroke counts as a hesitation when the brush stays under this fraction of the
#: stroke's median speed for at least HESITATION_MIN_S, with motion before and after it. Stops at
#: a stroke's start (press-in) and end (tome) are skill, not hesitation; the expert's hane gather
#: is shorter than HESITATION_MIN_S.
HESITATION_SPEED_FRACTION = 0.2
HESITATION_MIN_S = 0.12


def _gaussian_smooth(x: np.ndarray, sigma_samples: float) -> np.ndarray:
    """Gaussian low-pass (edges held). A Gaussian, unlike a moving average, has no side lobes:
    with sigma 0.05 s it leaves 4 % of an 8 Hz tremor and 17 % at 6 Hz."""
    if sigma_samples < 0.5 or len(x) < 3:
        return x.copy()
    half = int(np.ceil(3 * sigma_samples))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_samples) ** 2)
    k /= k.sum()
    return np.convolve(np.pad(x, half, mode='edge'), k, mode='valid')


def contact_segments(motion: Motion, contact_threshold_n: float = 0.1,
                     merge_gap_s: float = 0.05, min_length_s: float = 0.03):
    """Strokes of a motion as [(start, end_exclusive)] sample ranges where Fz > threshold; short
    gaps (contact chatter) are bridged and specks dropped."""
    t = motion.t
    runs = mask_runs(motion.force[:, 2] > contact_threshold_n)
    merged = []
    for a, b in runs:
        if merged and t[a] - t[merged[-1][1] - 1] <= merge_gap_s:
            merged[-1] = (merged[-1][0], b)
        else:
            merged.append((a, b))
    return [(a, b) for a, b in merged if t[b - 1] - t[a] >= min_length_s]


def measure_features(motion_or_plan, character=None, contact_threshold_n: float = 0.1) -> dict:
    """The modelled skill features of a plan or a recorded Motion, as plain floats.

    A plan is measured as the ideal follower motion (HandPlan.as_ideal_motion). Strokes are found
    from contact (Fz > contact_threshold_n). Ending features (harai / hane / tome) need the stroke
    order: from `character` (name or Character), else the plan's or the motion's labels ('task');
    they are NaN when the number of contacts does not match the character's strokes.

    Keys: total_duration_s, writing_duration_s (first touch to last lift), stroke_count,
    mean_stroke_speed_mps, pace_unevenness_cv (cv of the smoothed brush speed over the middle
    70 % of each stroke's length), pressure_mean_n, pressure_within_stroke_std_n (mean over strokes),
    pressure_max_n, tremor_band_power_m2 and tremor_rms_mm (x-y position power in 6-12 Hz during
    strokes), hesitation_count, harai_taper_slope_n_per_s (slope of Fz over time over the moving
    last quarter of each harai; negative = tapering), harai_end_force_ratio (Fz over the last
    10 % of a harai's length / its middle), hane_lift_speed_mps (peak upward speed around the end
    of a hane), tome_end_press_ratio (peak Fz of a tome's end / its middle). The systematic
    shape (proportions, slant, short harai / hane) is measured by stroke_endpoints().
    """
    if isinstance(motion_or_plan, HandPlan):
        character = character or motion_or_plan.character
        motion = motion_or_plan.as_ideal_motion()
    else:
        motion = motion_or_plan
        character = character or motion.labels.get('task') or motion.labels.get('character')
    endings = None
    if character:
        try:
            endings = [s.ending for s in as_character(character).strokes]
        except KeyError:
            endings = None
    t, pos, fz = motion.t, motion.position, motion.force[:, 2]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1e-3
    nan = float('nan')
    segments = contact_segments(motion, contact_threshold_n)
    out = {'total_duration_s': motion.duration, 'stroke_count': len(segments)}
    if not segments:
        out.update(dict.fromkeys(
            ['writing_duration_s', 'mean_stroke_speed_mps', 'pace_unevenness_cv',
             'pressure_mean_n', 'pressure_within_stroke_std_n', 'pressure_max_n',
             'tremor_band_power_m2', 'tremor_rms_mm', 'harai_taper_slope_n_per_s',
             'harai_end_force_ratio', 'hane_lift_speed_mps', 'tome_end_press_ratio'], nan))
        out['hesitation_count'] = 0
        return out

    speed = _brush_speed(pos, t, dt)
    out.update(_stroke_features(t, pos, fz, speed, segments, dt))
    out.update(_ending_features(t, pos, fz, speed, segments, dt, endings))
    return out


def _brush_speed(pos: np.ndarray, t: np.ndarray, dt: float) -> np.ndarray:
    """Brush speed in the plane, low-passed (Gaussian, sigma 0.05 s) so that tremor (6-12 Hz)
    does not count as pace (the velocity vector is smoothed, not its magnitude: |tremor
    velocity| would not average out)."""
    vxy = np.gradient(pos[:, :2], t, axis=0)
    sigma = 0.05 / dt
    return np.hypot(_gaussian_smooth(vxy[:, 0], sigma), _gaussian_smooth(vxy[:, 1], sigma))


def _stroke_features(t, pos, fz, speed, segments, dt) -> dict:
    """Writing duration, pace, pressure, hesitations and tremor over the contact segments."""
    nan = float('nan')
    contact = np.zeros(len(t), bool)
    for a, b in segments:
        contact[a:b] = True

    # Tremor lives in what is left of the path once everything slow is removed; removed over the
    # whole motion, not per stroke, so that a stroke's own start and end do not leak into the band.
    fast_xy = np.column_stack([pos[:, k] - _gaussian_smooth(pos[:, k], 0.06 / dt) for k in (0, 1)])
    cv_num, cv_den, stds, hesitations, band_power, band_w = 0.0, 0, [], 0, 0.0, 0.0
    for a, b in segments:
        n = b - a
        # the middle 70 % of the stroke's length (not its time: the press-in and tome stops are skill)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos[a:b, :2], axis=0), axis=1))])
        u = arc / max(arc[-1], 1e-12)
        core = speed[a:b][(u >= 0.15) & (u <= 0.85)]
        if len(core) > 2 and core.mean() > 1e-6:
            cv_num += core.std() / core.mean() * len(core)
            cv_den += len(core)
        stds.append(float(fz[a:b].std()))
        seg_speed = speed[a:b]
        moving = seg_speed > HESITATION_SPEED_FRACTION * np.median(seg_speed)
        if moving.any():
            first, last = np.flatnonzero(moving)[[0, -1]]
            for ra, rb in mask_runs(~moving[first:last + 1]):
                if (rb - ra) * dt >= HESITATION_MIN_S:
                    hesitations += 1
        if n * dt >= 0.5:   # tremor: band power of the de-trended x-y path of this stroke
            window = np.hanning(n)
            freqs = np.fft.rfftfreq(n, dt)
            band = (freqs >= TREMOR_BAND_HZ[0]) & (freqs <= TREMOR_BAND_HZ[1])
            power = 0.0
            for axis in range(2):
                x = fast_xy[a:b, axis]
                spec = np.abs(np.fft.rfft(x * window)) ** 2
                # one-sided periodogram normalised to mean square (Hann power gain 3/8)
                power += 2 * spec[band].sum() / (n * n * 0.375)
            band_power += power * n
            band_w += n
    out = {
        'writing_duration_s': float(t[segments[-1][1] - 1] - t[segments[0][0]]),
        'mean_stroke_speed_mps': float(speed[contact].mean()),
        'pace_unevenness_cv': cv_num / cv_den if cv_den else nan,
        'pressure_mean_n': float(fz[contact].mean()),
        'pressure_within_stroke_std_n': float(np.mean(stds)),
        'pressure_max_n': float(fz[contact].max()),
        'tremor_band_power_m2': band_power / band_w if band_w else nan,
        'hesitation_count': int(hesitations),
    }
    out['tremor_rms_mm'] = (float(np.sqrt(out['tremor_band_power_m2']) * 1e3)
                            if band_w else nan)
    return out


def _ending_features(t, pos, fz, speed, segments, dt, endings) -> dict:
    """Harai taper and end force, hane lift speed and tome end press, averaged over the strokes
    of each ending; NaN where none is measurable (or the contacts do not match `endings`)."""
    nan = float('nan')
    slopes, ratios, lifts, tomes = [], [], [], []
    if endings is not None and len(endings) == len(segments):
        vz = _gaussian_smooth(np.gradient(pos[:, 2], t), 0.01 / dt)
        for ending, (a, b) in zip(endings, segments):
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos[a:b, :2], axis=0),
                                                                  axis=1))])
            u = arc / max(arc[-1], 1e-9)
            moving = speed[a:b] > HESITATION_SPEED_FRACTION * np.median(speed[a:b])
            middle = fz[a:b][(u > 0.25) & (u < 0.75)]
            mid = float(np.median(middle)) if len(middle) else nan
            if ending == 'harai':
                tail = (u >= 0.75) & moving
                if tail.sum() > 3:
                    slopes.append(float(np.polyfit(t[a:b][tail], fz[a:b][tail], 1)[0]))
                tip = (u >= 0.9) & moving
                if tip.any() and mid > 0:
                    ratios.append(float(fz[a:b][tip].mean()) / mid)
            elif ending == 'hane':
                window = (t >= t[b - 1] - 0.05) & (t <= t[b - 1] + 0.4)
                lifts.append(float(vz[window].max()))
            elif ending == 'tome':
                n = b - a
                if mid > 0:
                    tomes.append(float(fz[a + int(0.7 * n):b].max()) / mid)
    return {'harai_taper_slope_n_per_s': float(np.mean(slopes)) if slopes else nan,
            'harai_end_force_ratio': float(np.mean(ratios)) if ratios else nan,
            'hane_lift_speed_mps': float(np.mean(lifts)) if lifts else nan,
            'tome_end_press_ratio': float(np.mean(tomes)) if tomes else nan}


def stroke_endpoints(motion_or_plan, contact_threshold_n: float = 0.1) -> np.ndarray:
    """(strokes, 2, 2) x-y [m] where each stroke touches down and where it leaves the paper
    (contact_segments of the motion, or of the plan's ideal motion): the systematic shape of a
    writer shows in these points as an offset that repeats every trial (a short harai ends
    early, a missing hane ends near its corner, a slanted tate ends displaced in x), the random
    jitter as their trial-to-trial spread."""
    motion = (motion_or_plan.as_ideal_motion() if isinstance(motion_or_plan, HandPlan)
              else motion_or_plan)
    segments = contact_segments(motion, contact_threshold_n)
    return np.array([[motion.position[a, :2], motion.position[b - 1, :2]] for a, b in segments])
