"""Planning a trial: plan_writing (one character written with one skill profile and seed),
plan_counterpart (the expert writing another trial's task) and the draws behind them.

A trial: hold at rest, approach, then for each stroke hover pause, touchdown, press-in, body,
stroke ending, lift, pen-up travel; finally return to rest and hold; the hand's tremor over it
all. The random draws come in a fixed order from the trial's streams (_trial_rng, trial_layout),
so a plan is a pure function of its arguments."""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from ..characters import Character, StrokeSpec, as_character
from .builder import PlanBuilder
from .geometry import smooth_noise, smoothstep, stroke_path
from .plan import HandPlan, StrokeSpan, TrialTask
from .profiles import OperatorProfile, as_profile

# Speed floor of a stroke's start/end ramps, relative to its steady speed: keeps time finite.
_RAMP_FLOOR = 0.15
# A corner's influence along the path [m] on speed and pressure (wide enough to stay < 6 Hz).
_CORNER_WIDTH_M = 0.005

# ----------------------------------------------------------------------------------------------
# Shape and layout of a writer and of a trial
# ----------------------------------------------------------------------------------------------

#: Neutral values of the systematic shape keys of a profile's `shape` section (an expert's).
SHAPE_DEFAULTS = {'width_factor': 1.0, 'height_factor': 1.0, 'slant': 0.0,
                  'harai_length_factor': 1.0, 'hane_length_factor': 1.0}


def systematic_shape(points: np.ndarray, shape: dict) -> np.ndarray:
    """Control points (normalised box) as a writer with this `shape` section draws them every
    time: proportions scaled about the box centre (width_factor in x, height_factor in y), then
    sheared by `slant` (x moves by slant * (y - 0.5): > 0 leans the verticals to the right at the
    top). Identity for the neutral values (SHAPE_DEFAULTS)."""
    get = lambda key: float(shape.get(key, SHAPE_DEFAULTS[key]))  # noqa: E731
    centred = np.asarray(points, float) - 0.5
    x = centred[:, 0] * get('width_factor')
    y = centred[:, 1] * get('height_factor')
    return np.column_stack([x + get('slant') * y, y]) + 0.5


#: Trial-to-trial layout keys of a profile's `shape` section (0 = the same layout every trial).
TRIAL_LAYOUT_DEFAULTS = {'trial_offset_m': 0.0, 'trial_aspect_cv': 0.0, 'trial_slant_sd': 0.0}


def trial_layout(shape: dict, seed: int, character: str, profile: str, stream: tuple = ()):
    """This trial's placement offset (2,) [m] and its shape section ({width_factor,
    height_factor, slant}) for systematic_shape: a writer places, proportions and slants a
    character a little differently every time (trial_offset_m: std of the placement per axis;
    trial_aspect_cv: log-normal width/height ratio at constant area; trial_slant_sd: std of an
    extra shear). Drawn from a stream of its own, so with the defaults (0) every other random
    choice of the trial is what it was without them. `stream`: more entropy words, () for an
    ordinary trial (a counterpart's, _counterpart_stream, gives it streams of its own)."""
    get = lambda key: float(shape.get(key, TRIAL_LAYOUT_DEFAULTS[key]))  # noqa: E731
    rng = np.random.default_rng([int(seed), zlib.crc32(character.encode()),
                                 zlib.crc32(profile.encode()), zlib.crc32(b'layout'), *stream])
    offset, aspect, slant = rng.standard_normal(2), rng.standard_normal(), rng.standard_normal()
    ratio = float(np.exp(get('trial_aspect_cv') * aspect))
    return (get('trial_offset_m') * offset,
            {'width_factor': np.sqrt(ratio), 'height_factor': 1 / np.sqrt(ratio),
             'slant': get('trial_slant_sd') * slant})


def _shorten_ending(path, ending: str, shape: dict):
    """A stroke path (xy, s, corner_s) cut short where the writer ends the stroke early: a harai
    keeps harai_length_factor of its length measured from the last corner (the whole stroke when
    it has none), a hane keeps hane_length_factor of its hook (the piece after the last corner)."""
    xy, s, corner_s = path
    key = {'harai': 'harai_length_factor', 'hane': 'hane_length_factor'}.get(ending)
    factor = float(shape.get(key, 1.0)) if key else 1.0
    if factor >= 1.0:
        return path
    if not 0.0 < factor:
        raise ValueError(f'{key} must be in (0, 1], got {factor}')
    last_corner = corner_s[-1] if corner_s else 0.0
    keep = last_corner + factor * (s[-1] - last_corner)
    n = max(2, int(np.searchsorted(s, keep)) + 1)
    return xy[:n].copy(), s[:n].copy(), corner_s


# ----------------------------------------------------------------------------------------------
# A trial's random streams and its trial-level draws
# ----------------------------------------------------------------------------------------------

def _trial_rng(seed: int, character: str, profile: str, stream: tuple = ()):
    """The main random stream of a trial (the same seed gives a different but fixed trial for
    another character or profile); `stream` as in trial_layout."""
    return np.random.default_rng([int(seed), zlib.crc32(character.encode()),
                                  zlib.crc32(profile.encode()), *stream])


def _counterpart_stream(task: TrialTask) -> tuple:
    """Entropy words that give a counterpart of `task`'s trial streams of its own: never an
    ordinary trial's, and another for every trial it is the counterpart of. (Ends in a crc,
    never 0: SeedSequence treats trailing zero words as absent.)"""
    return (int(task.seed) & 0xFFFFFFFF, zlib.crc32(task.profile.encode()),
            zlib.crc32(b'counterpart'))


def _draw_trial(rng, char: Character, prof: OperatorProfile, seed: int, size: float,
                stream: tuple = ()):
    """(TrialTask, trial shape section) of a trial: its scale is the first draw of its main
    stream `rng`, its placement and trial shape come from trial_layout."""
    scale = size * (1 + prof.shape['scale_cv'] * rng.standard_normal())
    placement, trial_shape = trial_layout(prof.shape, seed, char.name, prof.name, stream)
    task = TrialTask(char.name, prof.name, int(seed), float(scale),
                     (float(placement[0]), float(placement[1])))
    return task, trial_shape


def trial_task(character, profile, seed: int, size: float = 0.08) -> TrialTask:
    """The task draws of trial `seed` of `profile` writing `character` at nominal `size` [m]
    (the values plan_writing gives that trial), without planning it."""
    char, prof = as_character(character), as_profile(profile)
    return _draw_trial(_trial_rng(seed, char.name, prof.name), char, prof, seed, size)[0]


@dataclass
class _TrialDraws:
    """The trial-level draws of one plan, in the order they are drawn from its main stream."""
    task: TrialTask             # the task written: the trial's own draws, or a counterpart's task
    pace_factor: float          # this trial's pace relative to the profile's
    level: float                # [N] this trial's pressure level
    paths: list                 # [(xy, s, corner_s)] per stroke, in metres on the paper
    hesitation_strokes: np.ndarray  # the stroke index of each hesitation (repeats allowed)


def _draw_trial_skill(rng, char: Character, prof: OperatorProfile, seed: int, size: float,
                      stream: tuple, task: TrialTask | None, origin: np.ndarray) -> _TrialDraws:
    """The task draws first (the trial's own, or the given task's in their place), then the
    skill's: pace, pressure level, how many hesitations, each stroke's jittered path (the
    writer's systematic shape, then this trial's), and which strokes the hesitations fall on."""
    own_task, trial_shape = _draw_trial(rng, char, prof, seed, size, stream)
    task_drawn = own_task if task is None else task
    scale, placement = task_drawn.scale_m, np.asarray(task_drawn.placement_m, float)
    pace_factor = float(np.exp(prof.pace['trial_pace_cv'] * rng.standard_normal()))
    level = prof.pressure['level_n'] * (1 + prof.pressure['trial_level_cv'] * rng.standard_normal())
    lo, hi = prof.hesitation['count']
    n_hesitations = int(rng.integers(lo, hi + 1))
    paths = []
    for spec in char.strokes:
        # systematic shape of the writer (same every trial), then this trial's random jitter
        pts = systematic_shape(systematic_shape(spec.points, prof.shape), trial_shape)
        pts = pts + prof.shape['jitter'] * rng.standard_normal(spec.points.shape)
        pts_m = origin + placement + (pts - 0.5) * scale
        paths.append(_shorten_ending(stroke_path(pts_m, spec.corners), spec.ending, prof.shape))
    # Hesitations fall on strokes in proportion to their length (long strokes invite a pause).
    lengths = [path[1][-1] for path in paths]
    weights = np.array(lengths) / np.sum(lengths)
    hesitation_strokes = rng.choice(len(char.strokes), size=n_hesitations, p=weights)
    return _TrialDraws(task_drawn, pace_factor, level, paths, hesitation_strokes)


# ----------------------------------------------------------------------------------------------
# One stroke: its speed and down-force along the path, then its timeline
# ----------------------------------------------------------------------------------------------

def _body_end_s(spec: StrokeSpec, s: np.ndarray, corner_s: list) -> float:
    """Arc length where the stroke's body ends: a hane's hook after its last corner is the flick."""
    return corner_s[-1] if spec.ending == 'hane' else s[-1]


def _sweeps_out(spec: StrokeSpec, prof: OperatorProfile) -> bool:
    """A harai that leaves the paper while still sweeping (lift_start < 1) rather than stopping."""
    return spec.ending == 'harai' and prof.endings['harai']['lift_start'] < 1.0


def _stroke_speed(rng, spec: StrokeSpec, path, prof: OperatorProfile,
                  draws: _TrialDraws) -> np.ndarray:
    """Brush speed [m/s] per path sample: start / end ramps, corner slow-downs, the profile's
    unevenness (one smooth noise draw), a harai's sweep speed-up, a hane's flick."""
    _, s, corner_s = path
    pace, end = prof.pace, prof.endings
    length = s[-1]
    u = s / length
    body_end_s = _body_end_s(spec, s, corner_s)
    body_u = np.clip(s / max(body_end_s, 1e-9), 0, 1)
    ramp = pace['ramp_fraction']
    g_up = _RAMP_FLOOR + (1 - _RAMP_FLOOR) * smoothstep(body_u / ramp)
    g_down = (np.ones_like(u) if _sweeps_out(spec, prof) else
              _RAMP_FLOOR + (1 - _RAMP_FLOOR) * smoothstep((1 - body_u) / ramp))
    speed = pace['stroke_speed_mps'] * draws.pace_factor * np.minimum(g_up, g_down)
    for cs in corner_s:
        if spec.ending == 'hane' and cs == corner_s[-1]:
            continue  # the ramp-down into the gather already stops the brush there
        speed *= 1 - (1 - pace['corner_speed_factor']) * np.exp(-((s - cs) / _CORNER_WIDTH_M) ** 2)
    speed *= np.exp(pace['unevenness_cv'] * smooth_noise(rng, s, pace['unevenness_wavelength_m']))
    if spec.ending == 'harai':
        taper_start_u = 1 - end['harai']['taper_fraction']
        taper = smoothstep((u - taper_start_u) / max(1 - taper_start_u, 1e-9))
        speed *= 1 + (end['harai']['speed_factor'] - 1) * taper
    if spec.ending == 'hane':
        hook_speed = end['hane']['flick_speed_mps'] * draws.pace_factor * (
            _RAMP_FLOOR + (1 - _RAMP_FLOOR) * smoothstep(_hook_u(s, body_end_s) / 0.25))
        speed = np.where(s > body_end_s, hook_speed, speed)
    return speed


def _hook_u(s: np.ndarray, body_end_s: float) -> np.ndarray:
    """Position along a hane's hook, 0 at its corner to 1 at its tip (0 before the corner)."""
    return np.clip((s - body_end_s) / max(s[-1] - body_end_s, 1e-9), 0, 1)


def _stroke_press(rng, spec: StrokeSpec, path, prof: OperatorProfile,
                  draws: _TrialDraws) -> np.ndarray:
    """The hand's down-force [N] per path sample: the character's pressure shape at this trial's
    level, the entry press (kihitsu), corner presses, one smooth noise draw, clipped to the
    profile's range; a harai tapers to its end press, a hane's hook from its gather to its end."""
    _, s, corner_s = path
    pres, end = prof.pressure, prof.endings
    u = s / s[-1]
    body_end_s = _body_end_s(spec, s, corner_s)
    body_u = np.clip(s / max(body_end_s, 1e-9), 0, 1)
    shape = np.interp(body_u, spec.pressure[:, 0], spec.pressure[:, 1])
    press = draws.level * (1 + pres['shape_gain'] * (shape - 1))
    press += pres['entry_press_n'] * np.exp(-s / 0.004)      # kihitsu, fades over ~4 mm
    for cs in corner_s:
        press += pres['corner_press_n'] * np.exp(-((s - cs) / _CORNER_WIDTH_M) ** 2)
    press += pres['noise_n'] * smooth_noise(rng, s, 0.015)
    press = np.clip(press, pres['min_n'], pres['max_n'])
    if spec.ending == 'harai':
        taper_start_u = 1 - end['harai']['taper_fraction']
        w = np.clip((1 - u) / max(1 - taper_start_u, 1e-9), 0, 1)
        press = end['harai']['end_press_n'] + (press - end['harai']['end_press_n']) * w
    if spec.ending == 'hane':   # the hook's force tapers along the flick
        p_gather = press[int(np.searchsorted(s, body_end_s))] + end['hane']['gather_press_n']
        hook_press = p_gather + (end['hane']['end_press_n'] - p_gather) * _hook_u(s, body_end_s)
        press = np.where(s > body_end_s, hook_press, press)
    return press


def _write_body(b: PlanBuilder, rng, spec: StrokeSpec, path, speed, press, prof: OperatorProfile,
                n_stops: int, hesitation_log: list) -> np.ndarray:
    """Press in, then write the body up to where its ending begins, stopping at the stroke's
    n_stops hesitations (their places and durations drawn here; each logged as (sample index,
    duration)). Returns the speed with the slow-downs into the stops, which the ending goes on
    with."""
    xy, s, corner_s = path
    body_end_s = _body_end_s(spec, s, corner_s)
    b.hold(prof.pressure['entry_press_s'], press_to=press[0])
    stops = sorted(int(np.searchsorted(s, rng.uniform(0.25, 0.75) * body_end_s))
                   for _ in range(n_stops))
    for k in stops:   # decelerate into each hesitation, a human's stop is not a jump
        speed = speed * (1 - 0.85 * np.exp(-((s - s[k]) / 0.004) ** 2))
    durations = [rng.uniform(*prof.hesitation['duration_s']) for _ in stops]
    cursor = 0
    for k, d in zip(stops, durations):
        b.along(xy, s, speed, press, cursor, k)
        hesitation_log.append((b.count, float(d)))
        b.hold(d, press_to=press[k] * 1.05)   # resting brush soaks: a little heavier
        cursor = k
    if spec.ending == 'harai':
        body_to = int(np.searchsorted(s, (1 - prof.endings['harai']['taper_fraction']) * s[-1]))
    else:
        body_to = int(np.searchsorted(s, body_end_s))
    b.along(xy, s, speed, press, cursor, body_to)
    return speed


def _write_ending(b: PlanBuilder, spec: StrokeSpec, path, speed, press, prof: OperatorProfile):
    """The stroke's ending and its lift: a tome dwells and presses before lifting; a hane gathers
    at its corner and flicks out along the hook, leaving the paper during the flick when
    flick_lift_start < 1; a harai sweeps out along its taper, leaving the paper while still
    moving when lift_start < 1."""
    xy, s, corner_s = path
    end, lift = prof.endings, prof.lift
    hover, liftoff = lift['hover_height_m'], lift['liftoff_s']
    length = s[-1]
    if spec.ending == 'tome':
        e = end['tome']
        b.hold(e['dwell_s'], press_to=b.last_press + e['extra_press_n'])
        b.hold(lift['release_s'], press_to=0.0)
        b.lift_overlay(b.count, hover, liftoff)
    elif spec.ending == 'hane':
        e = end['hane']
        body_end = int(np.searchsorted(s, _body_end_s(spec, s, corner_s)))
        if e['gather_s'] > 0:
            b.hold(e['gather_s'], press_to=press[min(body_end + 1, len(s) - 1)])
        hook_start = b.count
        b.along(xy, s, speed, press, body_end, len(s) - 1)
        if e['flick_lift_start'] < 1.0:
            lift_at = hook_start + int(e['flick_lift_start'] * (b.count - hook_start))
            b.lift_overlay(lift_at, hover, liftoff)
        else:
            b.hold(lift['release_s'], press_to=0.0)
            b.lift_overlay(b.count, hover, liftoff)
    else:
        e = end['harai']
        taper_index = int(np.searchsorted(s, (1 - e['taper_fraction']) * length))
        lift_index = int(np.searchsorted(s, min(e['lift_start'], 1.0) * length))
        if _sweeps_out(spec, prof):
            b.along(xy, s, speed, press, taper_index, lift_index)
            lift_at = b.count
            b.along(xy, s, speed, press, lift_index, len(s) - 1)
            b.lift_overlay(lift_at, hover, liftoff)
        else:
            b.along(xy, s, speed, press, taper_index, len(s) - 1)
            b.hold(lift['release_s'], press_to=0.0)
            b.lift_overlay(b.count, hover, liftoff)


def _write_stroke(b: PlanBuilder, rng, spec: StrokeSpec, path, prof: OperatorProfile,
                  draws: _TrialDraws, n_stops: int, hesitation_log: list) -> StrokeSpan:
    """One stroke onto the timeline: pen-up travel to above its start, a hover pause (drawn),
    touchdown, then its body and its ending. Returns where it lies in the plan."""
    xy = path[0]
    pace, lift = prof.pace, prof.lift
    start_xyz = np.array([*xy[0], lift['hover_height_m']])
    dist = np.linalg.norm(start_xyz - b.last_xyz)
    b.move_to(start_xyz, max(0.25, dist / (pace['travel_speed_mps'] * draws.pace_factor)))
    b.hold(rng.uniform(*pace['hover_pause_s']))
    b.move_to([*xy[0], 0.0], lift['touchdown_s'])
    start_index = b.count
    speed = _stroke_speed(rng, spec, path, prof, draws)
    press = _stroke_press(rng, spec, path, prof, draws)
    speed = _write_body(b, rng, spec, path, speed, press, prof, n_stops, hesitation_log)
    ending_index = b.count
    _write_ending(b, spec, path, speed, press, prof)
    z_now, _, _ = b.arrays()
    end_index = start_index + int(np.argmax(z_now[start_index:] > 0))
    return StrokeSpan(spec.name, spec.ending, start_index, ending_index, end_index)


# ----------------------------------------------------------------------------------------------
# The whole trial
# ----------------------------------------------------------------------------------------------

def default_rest(origin, size: float) -> np.ndarray:
    """The bottom-right corner of the writing area 5 mm outside the character box (centred on
    origin, side size [m]), 0.02 m above the paper."""
    return np.array([origin[0] + 0.5 * size + 0.005, origin[1] - 0.5 * size - 0.005, 0.02])


def _add_tremor(rng, t: np.ndarray, xy: np.ndarray, press: np.ndarray, prof: OperatorProfile):
    """(xy, press) with the hand's physiological tremor: two close components around the
    profile's frequency in x and y, one in the down-force, faded in and out over the rest holds
    so the plan starts and ends still. Draws the phases."""
    tr, rest_hold = prof.tremor, prof.pace['rest_hold_s']
    envelope = (smoothstep(t / max(rest_hold, 1e-3))
                * smoothstep((t[-1] - t) / max(rest_hold, 1e-3)))
    for axis in range(2):
        ph = rng.uniform(0, 2 * np.pi, 3)
        xy[:, axis] += tr['amplitude_m'] * envelope * (
            np.sin(2 * np.pi * tr['frequency_hz'] * t + ph[0])
            + 0.5 * np.sin(2 * np.pi * 1.17 * tr['frequency_hz'] * t + ph[1]))
    ph = rng.uniform(0, 2 * np.pi)
    press = press + (tr['force_amplitude_n'] * np.sin(2 * np.pi * tr['frequency_hz'] * t + ph)
                     * np.clip(press / 0.3, 0, 1))
    return xy, np.maximum(press, 0.0)


def plan_writing(character, profile, seed: int = 0, origin=(0.0, 0.0), size: float = 0.08,
                 rest=None, rate_hz: float = 1000.0, start=None,
                 task: TrialTask | None = None) -> HandPlan:
    """Plan one trial of writing `character` with skill `profile` (names or loaded objects).

    The character's unit box is centred on `origin` (x0, y0) [m] and scaled to `size` [m]. The hand
    starts and ends at `rest` (x, y, z) [m], by default the bottom-right corner of the writing area
    5 mm outside the character box, 0.02 m above the paper (the paper's "round trip from the initial
    position"). A trial: hold at rest, approach, then for each stroke hover pause, touchdown,
    press-in, body, stroke ending, lift, pen-up travel; finally return to rest and hold.
    `seed` varies the shape, pace, pressure, hesitations and tremor phases reproducibly.
    `start` (x, y, z) [m]: where the hand is when the trial begins, if not at rest; the plan then
    first brings it to rest (minimum jerk), so that trial after trial starts from the same place
    instead of wherever the last one left the leader (a few tenths of a mm each, which add up).

    `task` (trial_task of another trial of the same character, usually a non-expert's): plan its
    *counterpart*, `profile` writing that trial's task (TrialTask says what is task: its
    placement and scale, which replace this plan's own draws; `size` then only places the
    default rest) with the profile's own skill, every other draw from streams of the
    counterpart's own keyed by `seed` (its jitter seed) and the task's trial. Two counterparts
    with other seeds differ as two trials of the profile do. None (an ordinary trial): the
    trial's own draws, the same as before counterparts existed.
    """
    char, prof = as_character(character), as_profile(profile)
    if task is not None and task.character != char.name:
        raise ValueError(f'a counterpart writes its trial\'s character: {task.character!r}, '
                         f'not {char.name!r}')
    origin = np.asarray(origin, float)
    rest = default_rest(origin, size) if rest is None else np.asarray(rest, float)
    stream = () if task is None else _counterpart_stream(task)
    rng = _trial_rng(seed, char.name, prof.name, stream)
    draws = _draw_trial_skill(rng, char, prof, seed, size, stream, task, origin)
    pace = prof.pace

    start = rest if start is None else np.asarray(start, float)
    b = PlanBuilder(rate_hz, start)
    if np.linalg.norm(start - rest) > 1e-4:
        b.move_to(rest, max(0.3, float(np.linalg.norm(start - rest)) / (pace['travel_speed_mps'])))
    b.hold(pace['rest_hold_s'])
    spans, hesitation_log = [], []
    for i, (spec, path) in enumerate(zip(char.strokes, draws.paths)):
        n_stops = int(np.count_nonzero(draws.hesitation_strokes == i))
        spans.append(_write_stroke(b, rng, spec, path, prof, draws, n_stops, hesitation_log))
    dist = np.linalg.norm(rest - b.last_xyz)
    b.move_to(rest, max(0.4, dist / (pace['travel_speed_mps'] * draws.pace_factor)))
    b.hold(pace['rest_hold_s'])

    z, press, xy = b.arrays()
    t = np.arange(len(z)) / rate_hz
    xy, press = _add_tremor(rng, t, xy, press, prof)
    position = np.column_stack([xy, z])
    velocity = np.gradient(position, 1.0 / rate_hz, axis=0)
    return HandPlan(t, position, velocity, press, z <= 0.0, spans, hesitation_log, char.name,
                    prof.name, int(seed), float(rate_hz), task)


def plan_counterpart(character, trial_profile, trial_seed: int, jitter_seed: int,
                     profile='expert', size: float = 0.08, **kwargs) -> HandPlan:
    """The counterpart of trial `trial_seed` of `trial_profile`: `profile` (the expert) writing
    that trial's task with its own skill and jitter seed `jitter_seed` (plan_writing's `task`);
    kwargs (origin, rest, rate_hz, start) as plan_writing's, the same as the trial's."""
    return plan_writing(character, profile, jitter_seed, size=size,
                        task=trial_task(character, trial_profile, trial_seed, size), **kwargs)
