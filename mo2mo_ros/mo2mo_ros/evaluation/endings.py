"""The ending of a stroke, recognised from the motion alone (never read from a plan): the lift's
signature (ending_features: lift speed, the dwell before it, the hook turn, the end's press) and
its class tome / hane / harai (classify_ending). Step 4 of the skill card. ROS-free."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .strokes import Stroke, Writing, _writing_mask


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
