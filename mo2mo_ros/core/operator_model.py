"""Synthetic calligraphy operator: a planned hand path, the hand's impedance, and skill metrics.

The paper's demonstrations come from a human writing through the leader robot. Here a synthetic
hand stands in for the human: it follows a *plan* (a brush-tip path, its timing and a feed-forward
down-force) through an impedance,

    hand_force = K_h (p_plan - x) + D_h (v_plan - v) + [0, 0, -press_force_plan],

with x, v the leader's position and velocity. Under bilateral control the follower copies the
leader onto the paper, so at steady contact the paper pushes back with about press_force_plan.

Skill lives in the plan. A profile (config/operator_profiles.yaml) sets pace, pace unevenness,
pressure level and variation, stroke-end behaviour (tome, hane, harai), tremor and hesitations;
a character (config/characters.yaml) sets the stroke shapes. Every modelled feature can be
measured again with measure_features(), on a plan or on any recorded Motion, so the translation
can be judged on the same features the expert was modelled with.

Frame: SI units, z up, the paper surface at z = 0; the plan's z is exactly 0 while the brush is
meant to be on the paper and positive (hover) otherwise. Everything is deterministic given the seed.
ROS-free.
"""
from __future__ import annotations

import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .motion import Motion

ENDINGS = ('tome', 'hane', 'harai')

# Arc-length step of the dense stroke paths: fine against the narrowest stroke detail (1 mm).
_PATH_STEP_M = 5e-5
# Speed floor of a stroke's start/end ramps, relative to its steady speed: keeps time finite.
_RAMP_FLOOR = 0.15


# ----------------------------------------------------------------------------------------------
# Configuration
# ----------------------------------------------------------------------------------------------

def config_dir() -> Path:
    """The package's config/ folder: the source tree's, else the installed share/ one."""
    env = os.environ.get('MO2MO_CONFIG_DIR')
    if env:
        return Path(env)
    source = Path(__file__).resolve().parents[2] / 'config'
    if (source / 'characters.yaml').exists():
        return source
    try:  # installed with colcon / ament
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('mo2mo_ros')) / 'config'
    except Exception:  # noqa: BLE001 - no ament index: fall back to the prefix's share/
        import sys
        return Path(sys.prefix) / 'share' / 'mo2mo_ros' / 'config'


@dataclass
class StrokeSpec:
    name: str
    points: np.ndarray                  # (K, 2) control points, normalised box, y up
    corners: tuple = ()                 # indices into points of sharp turns
    ending: str = 'tome'
    pressure: np.ndarray = None         # (M, 2) [u, relative pressure]
    techniques: tuple = ()

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=float).reshape(-1, 2)
        if len(self.points) < 2:
            raise ValueError(f'stroke {self.name!r} needs at least 2 points')
        if self.ending not in ENDINGS:
            raise ValueError(f'stroke {self.name!r}: ending {self.ending!r} not in {ENDINGS}')
        self.corners = tuple(int(c) for c in self.corners)
        if any(not 0 < c < len(self.points) - 1 for c in self.corners):
            raise ValueError(f'stroke {self.name!r}: corners must be interior point indices')
        if self.ending == 'hane' and not self.corners:
            raise ValueError(f'stroke {self.name!r}: a hane needs a corner before its hook')
        if self.pressure is None:
            self.pressure = [[0.0, 1.0], [1.0, 1.0]]
        self.pressure = np.asarray(self.pressure, dtype=float).reshape(-1, 2)


@dataclass
class Character:
    name: str
    glyph: str
    strokes: list
    description: str = ''


@dataclass
class OperatorProfile:
    """One skill profile; each section is the YAML dict of the same name (units in the YAML)."""
    name: str
    description: str
    pace: dict
    pressure: dict
    endings: dict
    lift: dict
    tremor: dict
    hesitation: dict
    shape: dict
    impedance: dict


def load_characters(path: str | os.PathLike | None = None) -> dict:
    """{name: Character} from characters.yaml."""
    path = Path(path) if path else config_dir() / 'characters.yaml'
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    characters = {}
    for name, c in data['characters'].items():
        strokes = [StrokeSpec(name=s['name'], points=s['points'], corners=s.get('corners') or (),
                              ending=s['ending'], pressure=s.get('pressure'),
                              techniques=tuple(s.get('techniques') or ()))
                   for s in c['strokes']]
        characters[name] = Character(name, c.get('glyph', name), strokes,
                                     str(c.get('description', '')).strip())
    return characters


def load_profiles(path: str | os.PathLike | None = None) -> dict:
    """{name: OperatorProfile} from operator_profiles.yaml."""
    path = Path(path) if path else config_dir() / 'operator_profiles.yaml'
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    sections = ('pace', 'pressure', 'endings', 'lift', 'tremor', 'hesitation', 'shape', 'impedance')
    profiles = {}
    for name, p in data['profiles'].items():
        missing = [s for s in sections if s not in p]
        if missing:
            raise ValueError(f'profile {name!r} lacks sections {missing}')
        profiles[name] = OperatorProfile(name, str(p.get('description', '')),
                                         **{s: dict(p[s]) for s in sections})
    return profiles


def find_character(name: str, characters: dict | None = None) -> Character:
    """The character `name` means: a key of characters.yaml ('ei'), the glyph of one ('永'), else
    any KanjiVG kanji by glyph ('心') or hex key ('u5fc3'); the hand-written characters of
    characters.yaml override KanjiVG's. Raises KeyError naming what was looked for."""
    from .kanjivg import KanjiNotFound, load_kanji
    characters = load_characters() if characters is None else characters
    if name in characters:
        return characters[name]
    by_glyph = [c for c in characters.values() if c.glyph == name]
    if by_glyph:
        return by_glyph[0]
    try:
        return load_kanji(name)
    except KanjiNotFound as error:
        raise KeyError(f'unknown character {name!r}: not in characters.yaml '
                       f'({sorted(characters)}) and {error.args[0]}') from None


def _character(character) -> Character:
    return character if isinstance(character, Character) else find_character(character)


def _profile(profile) -> OperatorProfile:
    return profile if isinstance(profile, OperatorProfile) else load_profiles()[profile]


# ----------------------------------------------------------------------------------------------
# Hand impedance
# ----------------------------------------------------------------------------------------------

@dataclass
class HandImpedance:
    """The synthetic hand: a spring-damper to the planned path plus the feed-forward down-force.

    The plan's z is 0 (the paper surface) during strokes, so when the tip sinks d into paper of
    stiffness k the hand's z spring pulls back by K_z d: the steady paper force is
    press_force * k / (k + K_z), e.g. 83 % on 2000 N/m paper with the expert's K_z = 400 N/m.
    """
    stiffness: np.ndarray = field(default_factory=lambda: np.array([500.0, 500.0, 400.0]))
    damping: np.ndarray = field(default_factory=lambda: np.array([25.0, 25.0, 20.0]))
    max_force_n: float = 15.0

    def __post_init__(self):
        self.stiffness = np.broadcast_to(np.asarray(self.stiffness, float), (3,)).copy()
        self.damping = np.broadcast_to(np.asarray(self.damping, float), (3,)).copy()

    @classmethod
    def from_profile(cls, profile) -> 'HandImpedance':
        imp = _profile(profile).impedance
        return cls(imp['stiffness_n_per_m'], imp['damping_ns_per_m'],
                   float(imp.get('max_force_n', 15.0)))

    def force(self, plan_position, plan_velocity, press_force, x, v) -> np.ndarray:
        """(3,) force of the hand on the leader [N]. Saturated: a real hand cannot push without
        bound, and a saturated pull keeps a lost leader from being yanked back violently."""
        f = (self.stiffness * (np.asarray(plan_position, float) - np.asarray(x, float))
             + self.damping * (np.asarray(plan_velocity, float) - np.asarray(v, float)))
        f[2] -= float(press_force)
        norm = float(np.linalg.norm(f))
        if norm > self.max_force_n:
            f *= self.max_force_n / norm
        return f


# ----------------------------------------------------------------------------------------------
# The plan
# ----------------------------------------------------------------------------------------------

@dataclass
class StrokeSpan:
    """Where one stroke lies in a plan, by sample index."""
    name: str
    ending: str
    start_index: int    # first sample with the brush set down on the paper
    ending_index: int   # first sample of the stroke-end behaviour (tome dwell, hane gather, harai taper)
    end_index: int      # one past the last sample on the paper (the lift has begun)


@dataclass
class HandPlan:
    t: np.ndarray               # (N,) [s] from 0, uniform at rate_hz
    position: np.ndarray        # (N, 3) planned brush-tip position [m]
    velocity: np.ndarray        # (N, 3) its derivative [m/s]
    press_force: np.ndarray     # (N,) feed-forward down-force of the hand [N], >= 0
    pen_down: np.ndarray        # (N,) bool: the plan means the brush to touch the paper
    strokes: list               # [StrokeSpan] in stroke order
    hesitations: list = field(default_factory=list)  # [(start_index, duration_s)] mid-stroke stops
    character: str = ''
    profile: str = ''
    seed: int = 0               # the trial's seed; a counterpart's jitter seed
    rate_hz: float = 1000.0
    counterpart_of: TrialTask | None = None   # the task a counterpart writes (None: its own)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def sample(self, time_s: float):
        """(position (3,), velocity (3,), press_force) at any time by linear interpolation; before
        the start and after the end the plan holds its first / last pose at rest."""
        if time_s <= self.t[0]:
            return self.position[0].copy(), np.zeros(3), float(self.press_force[0])
        if time_s >= self.t[-1]:
            return self.position[-1].copy(), np.zeros(3), float(self.press_force[-1])
        k = int(np.searchsorted(self.t, time_s) - 1)
        a = (time_s - self.t[k]) / (self.t[k + 1] - self.t[k])
        lerp = lambda y: (1 - a) * y[k] + a * y[k + 1]  # noqa: E731
        return lerp(self.position), lerp(self.velocity), float(lerp(self.press_force))

    def as_ideal_motion(self, drag_coefficient: float = 0.0) -> Motion:
        """The motion of a follower that tracks this plan perfectly: its position is the plan and
        the paper pushes up with the hand's down-force wherever the brush is down. The brush drag
        on the paper (opposing the motion, drag_coefficient x Fz) is optional."""
        fz = np.where(self.pen_down, self.press_force, 0.0)
        force = np.zeros((len(self.t), 3))
        force[:, 2] = fz
        if drag_coefficient:
            vxy = self.velocity[:, :2]
            speed = np.linalg.norm(vxy, axis=1, keepdims=True)
            force[:, :2] = -drag_coefficient * fz[:, None] * vxy / np.maximum(speed, 1e-3)
        labels = {'skill': self.profile, 'task': self.character, 'trial': self.seed,
                  'source': 'operator_plan'}
        if self.counterpart_of is not None:
            labels.update(skill='counterpart', profile=self.profile,
                          task_skill=self.counterpart_of.profile,
                          task_seed=self.counterpart_of.seed)
        return Motion(self.t.copy(), self.position.copy(), force, labels)


def _min_jerk(n: int) -> np.ndarray:
    """n samples of the minimum-jerk profile from 0 (exclusive) to 1 (inclusive)."""
    tau = np.arange(1, n + 1) / n
    return 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5


def _smoothstep(x) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _catmull_rom(points: np.ndarray, samples_per_segment: int = 60) -> np.ndarray:
    """Centripetal Catmull-Rom spline through points (no overshoot or cusps at uneven spacing)."""
    if len(points) == 2:
        return np.linspace(points[0], points[1], samples_per_segment + 1)
    ext = np.vstack([2 * points[0] - points[1], points, 2 * points[-1] - points[-2]])
    out = [points[:1]]
    for i in range(1, len(ext) - 2):
        p0, p1, p2, p3 = ext[i - 1:i + 3]
        t0 = 0.0
        t1 = t0 + np.linalg.norm(p1 - p0) ** 0.5 + 1e-9
        t2 = t1 + np.linalg.norm(p2 - p1) ** 0.5 + 1e-9
        t3 = t2 + np.linalg.norm(p3 - p2) ** 0.5 + 1e-9
        t = np.linspace(t1, t2, samples_per_segment + 1)[1:, None]
        a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
        a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
        a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
        b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
        b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
        out.append((t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2)
    return np.vstack(out)


def _stroke_path(points_m: np.ndarray, corners: tuple):
    """Dense path of a stroke, uniform in arc length: (xy (M, 2), s (M,), corner arc lengths)."""
    pieces, start = [], 0
    for c in list(corners) + [len(points_m) - 1]:
        piece = _catmull_rom(points_m[start:c + 1])
        pieces.append(piece if not pieces else piece[1:])
        start = c
    raw = np.vstack(pieces)
    seg = np.linalg.norm(np.diff(raw, axis=0), axis=1)
    s_raw = np.concatenate([[0.0], np.cumsum(seg)])
    length = s_raw[-1]
    s = np.linspace(0.0, length, max(2, int(np.ceil(length / _PATH_STEP_M)) + 1))
    xy = np.stack([np.interp(s, s_raw, raw[:, 0]), np.interp(s, s_raw, raw[:, 1])], axis=1)
    # the corner's arc length: nearest raw sample to the corner point
    corner_s = [float(s_raw[np.argmin(np.linalg.norm(raw - points_m[c], axis=1))]) for c in corners]
    return xy, s, corner_s


def _smooth_noise(rng, s: np.ndarray, wavelength: float, components: int = 4) -> np.ndarray:
    """Zero-mean, unit-variance smooth random field over s with features of about `wavelength`."""
    waves = wavelength * rng.uniform(0.6, 1.6, components)
    phases = rng.uniform(0, 2 * np.pi, components)
    amp = np.sqrt(2.0 / components)
    return amp * np.sum(np.sin(2 * np.pi * s[:, None] / waves + phases), axis=1)


class _PlanBuilder:
    """Accumulates the plan sample by sample-block at the plan rate."""

    def __init__(self, rate_hz: float, start_xyz):
        self.dt = 1.0 / rate_hz
        self.xy = [np.asarray(start_xyz[:2], float)[None]]
        self.z = [np.array([float(start_xyz[2])])]
        self.press = [np.zeros(1)]
        self.count = 1

    @property
    def last_xy(self):
        return self.xy[-1][-1]

    @property
    def last_z(self):
        return float(self.z[-1][-1])

    @property
    def last_press(self):
        return float(self.press[-1][-1])

    def add(self, xy, z, press):
        n = len(press)
        self.xy.append(np.broadcast_to(xy, (n, 2)).astype(float))
        self.z.append(np.broadcast_to(z, (n,)).astype(float))
        self.press.append(np.maximum(np.broadcast_to(press, (n,)).astype(float), 0.0))
        self.count += n

    def samples(self, duration: float) -> int:
        return max(1, int(round(duration / self.dt)))

    def hold(self, duration: float, press_to=None):
        """Stay put; the down-force moves smoothly to press_to (None: keep it)."""
        n = self.samples(duration)
        p0 = self.last_press
        p1 = p0 if press_to is None else press_to
        self.add(self.last_xy, self.last_z, p0 + (p1 - p0) * _smoothstep(np.arange(1, n + 1) / n))

    def move_to(self, xyz, duration: float):
        """Minimum-jerk move in the air (no down-force)."""
        n = self.samples(duration)
        a = _min_jerk(n)[:, None]
        start = np.array([*self.last_xy, self.last_z])
        p = start + a * (np.asarray(xyz, float) - start)
        self.add(p[:, :2], p[:, 2], np.zeros(n))

    def along(self, xy_path, s_path, speed, press, s_from_index: int, s_to_index: int):
        """Move along the dense path from one index to another with the given speed [m/s] and
        down-force [N] per path sample, time-parameterised by integrating ds / v."""
        idx = np.arange(s_from_index, s_to_index + 1)
        if len(idx) < 2:
            return
        ds = np.diff(s_path[idx])
        v = 0.5 * (speed[idx[:-1]] + speed[idx[1:]])
        t_path = np.concatenate([[0.0], np.cumsum(ds / v)])
        n = self.samples(t_path[-1])
        t = np.arange(1, n + 1) * (t_path[-1] / n)   # lands exactly on the last path sample
        s = np.interp(t, t_path, s_path[idx])
        xy = np.stack([np.interp(s, s_path, xy_path[:, 0]), np.interp(s, s_path, xy_path[:, 1])], 1)
        self.add(xy, 0.0, np.interp(s, s_path, press))

    def lift_overlay(self, from_index: int, height: float, duration: float):
        """Raise z from 0 to height with minimum jerk starting at sample from_index (which may lie
        inside the last move, so the brush leaves the paper while still moving) and fade the
        down-force out as it rises; holds position once the samples run out."""
        z, press, xy = self.arrays()
        n_lift = self.samples(duration)
        extra = from_index + n_lift - len(z)
        if extra > 0:
            self.add(self.last_xy, self.last_z, np.full(extra, self.last_press))
            z, press, xy = self.arrays()
        rise = _min_jerk(n_lift)
        z[from_index:from_index + n_lift] = height * rise
        z[from_index + n_lift:] = height
        # the down-force is let go during the first 30 % of the lift: pushing down while pulling
        # up would only fight the hand's own stiffness
        press[from_index:from_index + n_lift] *= np.clip(
            1 - np.arange(1, n_lift + 1) / (0.3 * n_lift), 0.0, 1.0)
        press[from_index + n_lift:] = 0.0
        self.xy, self.z, self.press = [xy], [z], [press]

    def arrays(self):
        return (np.concatenate(self.z).copy(), np.concatenate(self.press).copy(),
                np.vstack(self.xy).copy())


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


@dataclass(frozen=True)
class TrialTask:
    """What a trial was asked to write, apart from how it was written: its task draws.

    The line between task and skill, as a counterpart (plan_writing's `task`) draws it:
    - task (taken from the trial): the character, where it lies on the paper (the plan's
      `origin`, `rest` and `size`, and this trial's placement offset, trial_layout's first draw)
      and how big it is written (its scale, size * (1 + scale_cv * N(0, 1)), the first draw of
      the trial's stream). No translation may change these: they come with the input.
    - skill (the writer's own): everything else. The systematic shape of the profile
      (proportions, slant, harai / hane lengths), its trial-to-trial aspect and slant
      (trial_aspect_cv, trial_slant_sd: how consistently it proportions a character is part of
      the skill), the control points' jitter, pace and its unevenness, pressure level and
      shape, endings, hesitations, hover pauses and tremor.
    """
    character: str              # the character's name (Character.name)
    profile: str                # the profile that wrote the trial
    seed: int                   # the trial's seed
    scale_m: float              # [m] side of the character box as written in this trial
    placement_m: tuple          # (dx, dy) [m] offset of the box centre from the plan's origin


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
    char, prof = _character(character), _profile(profile)
    return _draw_trial(_trial_rng(seed, char.name, prof.name), char, prof, seed, size)[0]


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
    char, prof = _character(character), _profile(profile)
    if task is not None and task.character != char.name:
        raise ValueError(f'a counterpart writes its trial\'s character: {task.character!r}, '
                         f'not {char.name!r}')
    origin = np.asarray(origin, float)
    rest = (np.array([origin[0] + 0.5 * size + 0.005, origin[1] - 0.5 * size - 0.005, 0.02])
            if rest is None else np.asarray(rest, float))
    stream = () if task is None else _counterpart_stream(task)
    rng = _trial_rng(seed, char.name, prof.name, stream)
    pace, pres, end, lift = prof.pace, prof.pressure, prof.endings, prof.lift

    # Trial-level variation: the task draws first (the trial's own, or the task's), then skill.
    own_task, trial_shape = _draw_trial(rng, char, prof, seed, size, stream)
    task_drawn = own_task if task is None else task
    scale, placement = task_drawn.scale_m, np.asarray(task_drawn.placement_m, float)
    pace_factor = float(np.exp(pace['trial_pace_cv'] * rng.standard_normal()))
    level = pres['level_n'] * (1 + pres['trial_level_cv'] * rng.standard_normal())
    lo, hi = prof.hesitation['count']
    n_hesitations = int(rng.integers(lo, hi + 1))
    stroke_lengths = []
    strokes_m = []
    for spec in char.strokes:
        # systematic shape of the writer (same every trial), then this trial's random jitter
        pts = systematic_shape(systematic_shape(spec.points, prof.shape), trial_shape)
        pts = pts + prof.shape['jitter'] * rng.standard_normal(spec.points.shape)
        pts_m = origin + placement + (pts - 0.5) * scale
        path = _stroke_path(pts_m, spec.corners)
        strokes_m.append(_shorten_ending(path, spec.ending, prof.shape))
        stroke_lengths.append(strokes_m[-1][1][-1])
    # Hesitations fall on strokes in proportion to their length (long strokes invite a pause).
    weights = np.array(stroke_lengths) / np.sum(stroke_lengths)
    hesitation_strokes = rng.choice(len(char.strokes), size=n_hesitations, p=weights)
    hover = lift['hover_height_m']
    v_stroke = pace['stroke_speed_mps'] * pace_factor
    v_travel = pace['travel_speed_mps'] * pace_factor

    start = rest if start is None else np.asarray(start, float)
    b = _PlanBuilder(rate_hz, start)
    if np.linalg.norm(start - rest) > 1e-4:
        b.move_to(rest, max(0.3, float(np.linalg.norm(start - rest)) / (pace['travel_speed_mps'])))
    b.hold(pace['rest_hold_s'])
    spans, hesitation_log = [], []
    for i, (spec, (xy, s, corner_s)) in enumerate(zip(char.strokes, strokes_m)):
        length = s[-1]
        u = s / length
        # --- pen-up travel to above the stroke start, pause, touchdown
        start_xyz = np.array([*xy[0], hover])
        dist = np.linalg.norm(start_xyz - np.array([*b.last_xy, b.last_z]))
        b.move_to(start_xyz, max(0.25, dist / v_travel))
        b.hold(rng.uniform(*pace['hover_pause_s']))
        b.move_to([*xy[0], 0.0], lift['touchdown_s'])
        start_index = b.count

        # --- where the body ends and the ending begins
        if spec.ending == 'hane':
            body_end_s = corner_s[-1]             # the hook after the last corner is the flick
        else:
            body_end_s = length
        body_end = int(np.searchsorted(s, body_end_s))
        body_u = np.clip(s / max(body_end_s, 1e-9), 0, 1)
        sweep_out = spec.ending == 'harai' and end['harai']['lift_start'] < 1.0

        # --- speed along the body: ramps, corner slow-downs, unevenness, harai sweep speed-up
        ramp = pace['ramp_fraction']
        g_up = _RAMP_FLOOR + (1 - _RAMP_FLOOR) * _smoothstep(body_u / ramp)
        g_down = (np.ones_like(u) if sweep_out else
                  _RAMP_FLOOR + (1 - _RAMP_FLOOR) * _smoothstep((1 - body_u) / ramp))
        speed = v_stroke * np.minimum(g_up, g_down)
        width = 0.005  # a corner's influence along the path [m] (wide enough to stay < 6 Hz)
        for cs in corner_s:
            if spec.ending == 'hane' and cs == corner_s[-1]:
                continue  # the ramp-down into the gather already stops the brush there
            speed *= 1 - (1 - pace['corner_speed_factor']) * np.exp(-((s - cs) / width) ** 2)
        speed *= np.exp(pace['unevenness_cv']
                        * _smooth_noise(rng, s, pace['unevenness_wavelength_m']))
        taper_start_u = 1 - end['harai']['taper_fraction']
        if spec.ending == 'harai':
            taper = _smoothstep((u - taper_start_u) / max(1 - taper_start_u, 1e-9))
            speed *= 1 + (end['harai']['speed_factor'] - 1) * taper

        # --- down-force along the body
        shape = np.interp(body_u, spec.pressure[:, 0], spec.pressure[:, 1])
        press = level * (1 + pres['shape_gain'] * (shape - 1))
        press += pres['entry_press_n'] * np.exp(-s / 0.004)      # kihitsu, fades over ~4 mm
        for cs in corner_s:
            press += pres['corner_press_n'] * np.exp(-((s - cs) / width) ** 2)
        press += pres['noise_n'] * _smooth_noise(rng, s, 0.015)
        press = np.clip(press, pres['min_n'], pres['max_n'])
        if spec.ending == 'harai':
            w = np.clip((1 - u) / max(1 - taper_start_u, 1e-9), 0, 1)
            press = end['harai']['end_press_n'] + (press - end['harai']['end_press_n']) * w
        if spec.ending == 'hane':   # the hook's force tapers along the flick
            hook_u = np.clip((s - body_end_s) / max(length - body_end_s, 1e-9), 0, 1)
            p_gather = press[body_end] + end['hane']['gather_press_n']
            hook_press = p_gather + (end['hane']['end_press_n'] - p_gather) * hook_u
            press = np.where(s > body_end_s, hook_press, press)
            hook_speed = end['hane']['flick_speed_mps'] * pace_factor * (
                _RAMP_FLOOR + (1 - _RAMP_FLOOR) * _smoothstep(hook_u / 0.25))
            speed = np.where(s > body_end_s, hook_speed, speed)

        # --- press in, then the body with its hesitations
        b.hold(pres['entry_press_s'], press_to=press[0])
        stops = sorted(int(np.searchsorted(s, rng.uniform(0.25, 0.75) * body_end_s))
                       for k in hesitation_strokes if k == i)
        for k in stops:   # decelerate into each hesitation, a human's stop is not a jump
            speed *= 1 - 0.85 * np.exp(-((s - s[k]) / 0.004) ** 2)
        durations = [rng.uniform(*prof.hesitation['duration_s']) for _ in stops]
        cursor = 0
        for k, d in zip(stops, durations):
            b.along(xy, s, speed, press, cursor, k)
            hesitation_log.append((b.count, float(d)))
            b.hold(d, press_to=press[k] * 1.05)   # resting brush soaks: a little heavier
            cursor = k
        b.along(xy, s, speed, press, cursor, body_end if spec.ending == 'hane' else
                (int(np.searchsorted(s, taper_start_u * length)) if spec.ending == 'harai'
                 else body_end))

        # --- the ending
        ending_index = b.count
        if spec.ending == 'tome':
            e = end['tome']
            b.hold(e['dwell_s'], press_to=b.last_press + e['extra_press_n'])
            b.hold(lift['release_s'], press_to=0.0)
            b.lift_overlay(b.count, hover, lift['liftoff_s'])
        elif spec.ending == 'hane':
            e = end['hane']
            if e['gather_s'] > 0:
                b.hold(e['gather_s'], press_to=press[min(body_end + 1, len(s) - 1)])
            hook_start = b.count
            b.along(xy, s, speed, press, body_end, len(s) - 1)
            if e['flick_lift_start'] < 1.0:
                lift_at = hook_start + int(e['flick_lift_start'] * (b.count - hook_start))
                b.lift_overlay(lift_at, hover, lift['liftoff_s'])
            else:
                b.hold(lift['release_s'], press_to=0.0)
                b.lift_overlay(b.count, hover, lift['liftoff_s'])
        else:
            e = end['harai']
            taper_index = int(np.searchsorted(s, taper_start_u * length))
            lift_index = int(np.searchsorted(s, min(e['lift_start'], 1.0) * length))
            if sweep_out:
                b.along(xy, s, speed, press, taper_index, lift_index)
                lift_at = b.count
                b.along(xy, s, speed, press, lift_index, len(s) - 1)
                b.lift_overlay(lift_at, hover, lift['liftoff_s'])
            else:
                b.along(xy, s, speed, press, taper_index, len(s) - 1)
                b.hold(lift['release_s'], press_to=0.0)
                b.lift_overlay(b.count, hover, lift['liftoff_s'])
        z_now, _, _ = b.arrays()
        end_index = start_index + int(np.argmax(z_now[start_index:] > 0))
        spans.append(StrokeSpan(spec.name, spec.ending, start_index, ending_index, end_index))

    dist = np.linalg.norm(rest - np.array([*b.last_xy, b.last_z]))
    b.move_to(rest, max(0.4, dist / v_travel))
    b.hold(pace['rest_hold_s'])

    z, press, xy = b.arrays()
    n = len(z)
    t = np.arange(n) / rate_hz
    # Tremor: the hand's physiological tremor, two close components around the profile's
    # frequency, faded in and out at rest so the plan starts and ends still.
    tr = prof.tremor
    envelope = (_smoothstep(t / max(pace['rest_hold_s'], 1e-3))
                * _smoothstep((t[-1] - t) / max(pace['rest_hold_s'], 1e-3)))
    for axis in range(2):
        ph = rng.uniform(0, 2 * np.pi, 3)
        xy[:, axis] += tr['amplitude_m'] * envelope * (
            np.sin(2 * np.pi * tr['frequency_hz'] * t + ph[0])
            + 0.5 * np.sin(2 * np.pi * 1.17 * tr['frequency_hz'] * t + ph[1]))
    ph = rng.uniform(0, 2 * np.pi)
    press = press + (tr['force_amplitude_n'] * np.sin(2 * np.pi * tr['frequency_hz'] * t + ph)
                     * np.clip(press / 0.3, 0, 1))
    press = np.maximum(press, 0.0)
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


# ----------------------------------------------------------------------------------------------
# Measuring the modelled features
# ----------------------------------------------------------------------------------------------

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


def _runs(mask: np.ndarray):
    """[(start, end_exclusive)] of the True runs of mask."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def contact_segments(motion: Motion, contact_threshold_n: float = 0.1,
                     merge_gap_s: float = 0.05, min_length_s: float = 0.03):
    """Strokes of a motion as [(start, end_exclusive)] sample ranges where Fz > threshold; short
    gaps (contact chatter) are bridged and specks dropped."""
    t = motion.t
    runs = _runs(motion.force[:, 2] > contact_threshold_n)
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
            endings = [s.ending for s in _character(character).strokes]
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

    # Brush speed in the plane, low-passed (Gaussian, sigma 0.05 s) so that tremor (6-12 Hz) does not count as pace.
    # (the velocity vector is smoothed, not its magnitude: |tremor velocity| would not average out)
    vxy = np.gradient(pos[:, :2], t, axis=0)
    sigma = 0.05 / dt
    speed = np.hypot(_gaussian_smooth(vxy[:, 0], sigma), _gaussian_smooth(vxy[:, 1], sigma))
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
            for ra, rb in _runs(~moving[first:last + 1]):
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
    out.update({
        'writing_duration_s': float(t[segments[-1][1] - 1] - t[segments[0][0]]),
        'mean_stroke_speed_mps': float(speed[contact].mean()),
        'pace_unevenness_cv': cv_num / cv_den if cv_den else nan,
        'pressure_mean_n': float(fz[contact].mean()),
        'pressure_within_stroke_std_n': float(np.mean(stds)),
        'pressure_max_n': float(fz[contact].max()),
        'tremor_band_power_m2': band_power / band_w if band_w else nan,
        'hesitation_count': int(hesitations),
    })
    out['tremor_rms_mm'] = (float(np.sqrt(out['tremor_band_power_m2']) * 1e3)
                            if band_w else nan)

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
    out['harai_taper_slope_n_per_s'] = float(np.mean(slopes)) if slopes else nan
    out['harai_end_force_ratio'] = float(np.mean(ratios)) if ratios else nan
    out['hane_lift_speed_mps'] = float(np.mean(lifts)) if lifts else nan
    out['tome_end_press_ratio'] = float(np.mean(tomes)) if tomes else nan
    return out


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
