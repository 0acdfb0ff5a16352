"""The expert's hand: a translator that writes each stroke of the input again, as the training
experts write strokes like it (issue 28 item 2).

The task comes from the input, the skill from the model:

* **task, kept from the input:** its strokes (contact runs, z below the paper plane) and air
  moves, their order, the path each stroke draws, where it lies and how large it is, the rest
  pose it starts and ends at;
* **skill, regenerated:** each stroke's path made as steady as an expert's (the hand's tremor and
  the hesitations' wobble smoothed out along the arc length, corners kept), its systematic shape
  corrected (a linear map about the character's centroid, fitted on the training pairs), and it
  is re-timed, re-pressed and re-lifted as the training expert's stroke that pairs with the
  training non-expert stroke most like it: that expert stroke's progress along its path over
  time, its down-force and depth, its touchdown and lift, the duration the nearest few such
  strokes would take at the input stroke's length, and its tail (the last third: a sweep or a
  hook) stretched as much as the expert's is longer than its pair's; air moves the same from
  the expert's air moves. So a hook (hane) or a sweep
  (harai) of the input is written as the expert wrote the hooks and sweeps it resembles, and no
  hesitation survives;
* **the lateral force follows from the motion** it produces, through per-axis dynamics fitted on
  the training experts' own recordings: F = m a + c v + mu |Fz| v_hat + b (the hand accelerating
  the robots and dragging the brush over the paper).

Everything it knows is fitted from recorded training trials (`ExpertHand.fit`), nothing from the
operator model's profiles, and it reads none of the input's labels but its skill: it runs on an
unseen character as on a seen one. Its output is on the expert's timeline
(labels['timeline'] 'expert'). The fitted model is data (`save` / `load`: JSON), never code.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.motion import Motion

#: Samples per time-normalised template (progress, depth, down-force of one stroke or air move).
TEMPLATE_POINTS = 64
FORMAT = 'mo2mo_ros.expert_hand/1'


@dataclass
class Segment:
    """One stroke (brush on the paper) or air move of a trial, sample range [start, end)."""
    start: int
    end: int
    contact: bool


def segments(motion: Motion, paper_z_m: float = 0.0, merge_gap_s: float = 0.15,
             min_stroke_s: float = 0.03) -> list[Segment]:
    """The trial's strokes (z below the paper plane; gaps shorter than merge_gap_s bridged,
    specks shorter than min_stroke_s dropped) and the air moves around them, covering every
    sample in order: [air, stroke, air, ..., stroke, air]. A non-expert's brief lift inside a
    stroke (40-60 ms in graph bags) is no air move (those last 0.5 s or more): were it one, the
    trial would have more segments than the expert's and pair with none."""
    t, below = motion.t, motion.position[:, 2] < paper_z_m
    edges = np.diff(np.concatenate([[0], below.astype(np.int8), [0]]))
    runs = list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and t[a] - t[merged[-1][1] - 1] <= merge_gap_s:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    strokes = [(a, b) for a, b in merged if t[b - 1] - t[a] >= min_stroke_s]
    out, cursor = [], 0
    for a, b in strokes:
        out.append(Segment(cursor, a, False))
        out.append(Segment(a, b, True))
        cursor = b
    out.append(Segment(cursor, len(t), False))
    return out


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian low-pass along axis 0 (edges held), sigma in samples."""
    if sigma < 0.5 or len(x) < 3:
        return x.copy()
    half = int(np.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
    k /= k.sum()
    padded = np.pad(x, [(half, half)] + [(0, 0)] * (x.ndim - 1), mode='edge')
    return np.apply_along_axis(lambda c: np.convolve(c, k, mode='valid'), 0, padded)



def _corners(even: np.ndarray, reach: int, degrees: float) -> list[int]:
    """Indices of an evenly spaced path's corners: where its heading over `reach` samples
    before and after a sample turns by more than `degrees` (the sharpest sample of each run of
    such samples)."""
    n = len(even)
    if reach < 1 or n < 2 * reach + 3:
        return []
    k = np.arange(reach, n - reach)
    a, b = even[k] - even[k - reach], even[k + reach] - even[k]
    turn = np.degrees(np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(1))))
    edges = np.diff(np.concatenate([[0], (turn > degrees).astype(np.int8), [0]]))
    return [int(k[start + np.argmax(turn[start:end])])
            for start, end in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]


def _smooth_between(even: np.ndarray, sigma: float, corners: list[int]) -> np.ndarray:
    """An evenly spaced path low-passed (Gaussian, sigma samples) piece by piece between its
    corners: each piece's deviation from its chord, reflected oddly about the piece's ends, is
    smoothed, so every piece keeps its ends (the corners, the path's ends) exactly and no
    smoothing reaches across a corner."""
    out = even.copy()
    cuts = [0, *corners, len(even) - 1]
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b - a < 3:
            continue
        piece = even[a:b + 1]
        line = piece[0] + np.linspace(0, 1, len(piece))[:, None] * (piece[-1] - piece[0])
        dev = piece - line
        pad = min(len(dev) - 1, int(np.ceil(3 * sigma)))
        padded = np.concatenate([-dev[1:pad + 1][::-1], dev, -dev[-pad - 1:-1][::-1]])
        out[a:b + 1] = line + _smooth(padded, sigma)[pad:pad + len(dev)]
    return out

def _arc(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])


def _template(values: np.ndarray) -> np.ndarray:
    """values (n, ...) resampled onto TEMPLATE_POINTS points of normalised time."""
    u = np.linspace(0, 1, len(values))
    grid = np.linspace(0, 1, TEMPLATE_POINTS)
    values = values.reshape(len(values), -1)
    return np.column_stack([np.interp(grid, u, values[:, k]) for k in range(values.shape[1])])


def _progress(xy: np.ndarray) -> np.ndarray:
    """Normalised arc length over the samples, 0 -> 1 (a segment that does not move: linear)."""
    s = _arc(xy)
    return s / s[-1] if s[-1] > 1e-9 else np.linspace(0, 1, len(xy))


def stroke_features(xy: np.ndarray) -> np.ndarray:
    """What pairs an input stroke with the training strokes like it: its length [m], the unit
    vector from start to end, and the turn of its last third (the heading change, radians, signed;
    a hook's flick) and the straightness (chord / length)."""
    s = _arc(xy)
    length = s[-1]
    chord = xy[-1] - xy[0]
    direction = chord / max(np.linalg.norm(chord), 1e-9)
    if length < 1e-6 or len(xy) < 4:
        return np.array([length, *direction, 0.0, 1.0])
    at = lambda f: xy[np.searchsorted(s, f * length).clip(0, len(xy) - 1)]  # noqa: E731
    a, b, c = at(0.5), at(0.8), xy[-1]
    h1, h2 = b - a, c - b
    turn = np.arctan2(h1[0] * h2[1] - h1[1] * h2[0], h1 @ h2) if min(
        np.linalg.norm(h1), np.linalg.norm(h2)) > 1e-6 else 0.0
    return np.array([length, *direction, turn, np.linalg.norm(chord) / length])


@dataclass
class SegmentSkill:
    """How a training expert wrote one stroke or air move: duration [s], path length [m], its
    progress along the path over normalised time, and its depth z [m] and forces [N] over
    normalised time (templates of TEMPLATE_POINTS). `key`: the paired non-expert segment's
    stroke_features (what an input stroke is matched on)."""
    duration: float
    length: float
    progress: np.ndarray
    z: np.ndarray
    fz: np.ndarray
    key: np.ndarray

    def as_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in vars(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> 'SegmentSkill':
        return cls(float(d['duration']), float(d['length']),
                   *(np.asarray(d[k], float) for k in ('progress', 'z', 'fz', 'key')))


def _segment_skill(expert: Motion, seg: Segment, key: np.ndarray) -> SegmentSkill:
    """How the expert wrote `seg` (an air move holds its lift, hover pause and touchdown)."""
    a, b = seg.start, seg.end
    xy = expert.position[a:b, :2]
    return SegmentSkill(duration=float(expert.t[b - 1] - expert.t[a]), length=float(_arc(xy)[-1]),
                        progress=_template(_progress(xy))[:, 0],
                        z=_template(expert.position[a:b, 2])[:, 0],
                        fz=_template(expert.force[a:b, 2])[:, 0], key=key)


def _regressors(xy: np.ndarray, fz: np.ndarray, dt: float, sigma: float) -> np.ndarray:
    """(n, 2, 4) per sample and lateral axis the terms of F = m a + c v + mu |Fz| v_hat + b:
    [a, v, |Fz| v_hat, 1], velocity and acceleration from the position smoothed by sigma
    samples."""
    v = np.gradient(_smooth(xy, sigma), dt, axis=0)
    acc = np.gradient(v, dt, axis=0)
    v_hat = v / np.maximum(np.linalg.norm(v, axis=1), 1e-3)[:, None]
    return np.stack([acc, v, np.abs(fz)[:, None] * v_hat, np.ones_like(v)], axis=-1)


def _fit_dynamics(motions: list[Motion], sigma: float) -> np.ndarray:
    """(2, 4) per lateral axis [m, c, mu, b] (_regressors' terms), least squares over every
    sample of `motions`."""
    terms = [_regressors(m.position[:, :2], m.force[:, 2], float(np.median(np.diff(m.t))), sigma)
             for m in motions]
    rows, targets = np.concatenate(terms), np.concatenate([m.force[:, :2] for m in motions])
    return np.array([np.linalg.lstsq(rows[:, k], targets[:, k], rcond=None)[0]
                     for k in range(2)])


def _fit_shape_map(pairs: list[tuple[Motion, Motion]], paper_z_m: float) -> np.ndarray:
    """(2, 2) linear map A, expert ~= A @ non-expert, of the stroke samples about each trial's
    centroid, matched by stroke and normalised arc length (pairs with the same stroke count)."""
    src, dst = [], []
    for non_expert, expert in pairs:
        strokes_n = [s for s in segments(non_expert, paper_z_m) if s.contact]
        strokes_e = [s for s in segments(expert, paper_z_m) if s.contact]
        if len(strokes_n) != len(strokes_e) or not strokes_n:
            continue
        cn = np.concatenate([non_expert.position[s.start:s.end, :2] for s in strokes_n]).mean(0)
        ce = np.concatenate([expert.position[s.start:s.end, :2] for s in strokes_e]).mean(0)
        for sn, se in zip(strokes_n, strokes_e):
            for motion, seg, centre, out in ((non_expert, sn, cn, src), (expert, se, ce, dst)):
                xy = motion.position[seg.start:seg.end, :2]
                out.append(_resample_by_arc(xy, 16) - centre)
    if not src:
        return np.eye(2)
    x, y = np.concatenate(src), np.concatenate(dst)
    return np.linalg.lstsq(x, y, rcond=None)[0].T


def _slope(library: list[SegmentSkill]) -> float:
    """d duration / d length [s/m] over a library of segments (least squares; 0 if too few)."""
    if len(library) < 3:
        return 0.0
    lengths = np.array([s.length for s in library])
    durations = np.array([s.duration for s in library])
    if np.ptp(lengths) < 1e-6:
        return 0.0
    return float(np.polyfit(lengths, durations, 1)[0])


def _resample_by_arc(xy: np.ndarray, n: int) -> np.ndarray:
    s = _progress(xy)
    grid = np.linspace(0, 1, n)
    return np.column_stack([np.interp(grid, s, xy[:, k]) for k in range(2)])


#: A key's features (stroke_features: length, direction x, y, end turn, straightness) weighed in
#: the distance to the library's, each in units of its spread: the length counts three times
#: (the nearest segments then need less of a duration correction; tuning characters, 2026-12-22)
KEY_WEIGHTS = np.array([3.0, 1.0, 1.0, 1.0, 1.0])

#: The kinds of segment a trial is made of, in the library's keys.
KINDS = ('approach', 'stroke', 'air', 'return')


def _kind(k: int, segs: list[Segment]) -> str:
    return ('stroke' if segs[k].contact else 'approach' if k == 0 else
            'return' if k == len(segs) - 1 else 'air')


def _move_key(xy: np.ndarray) -> np.ndarray:
    """What pairs an air move (or the approach, the return) with the expert's: its stroke
    features with the turn and straightness of the start-to-end line (length, direction)."""
    gap = xy[-1] - xy[0]
    distance = float(np.linalg.norm(gap))
    return np.array([distance, *(gap / max(distance, 1e-9)), 0.0, 1.0])


def _limit_acceleration(t: np.ndarray, position: np.ndarray, limit: float,
                        rounds: int = 200) -> np.ndarray:
    """position (n, 3) with its acceleration (core.replay.acceleration) at most `limit` on every
    axis: each round, the samples where it is over (and two either side) take the value of the
    path low-passed by one sample; the rest stay as written. Rounds until none is over (or
    `rounds`: then as far as it got)."""
    from ..core.replay import acceleration
    p = position.copy()
    zeros = np.zeros_like(p)
    for _ in range(rounds):
        over = np.abs(acceleration(Motion(t, p, zeros))).max(axis=1) > limit
        if not over.any():
            break
        near = np.convolve(over, np.ones(5), mode='same') > 0
        p[near] = _smooth(p, 1.0)[near]
    return p


def _smoothstep(u: np.ndarray) -> np.ndarray:
    return 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5


@dataclass
class ExpertHand:
    """The fitted model (see the module docstring). Fields are plain arrays and numbers."""
    rate_hz: float
    paper_z_m: float
    #: {kind (KINDS): the training experts' segments of that kind, each keyed by its paired
    #: non-expert segment}
    library: dict
    shape_map: np.ndarray                       # (2, 2)
    dynamics: np.ndarray                        # (2, 4) [m kg, c N s/m, mu, b N] per axis
    #: {kind: d duration / d length [s/m] over its library (least squares)}: a matched
    #: segment's duration is moved by it to the input's length
    slopes: dict
    #: {kind: (5,) the spread of the library's keys, what a key distance is measured in}
    feature_scale: dict
    path_smoothing_m: float = 0.002             # arc-length sigma of the steadied path [m]
    #: [s] time sigma of the smoothing of the position before its velocity and acceleration
    #: are taken, for the lateral force (the same in fit and translate)
    force_smoothing_s: float = 0.05
    #: the last share of a stroke's arc length that is stretched as the expert's strokes like it
    #: are longer or shorter (sweeps and hooks: harai, hane) ...
    tail_fraction: float = 0.35
    #: ... beyond the typical expert / non-expert stroke length ratio (the training strokes'
    #: median, what the shape map already applies)
    typical_ratio: float = 1.0
    #: how many of the nearest training segments the duration is the mean of (the templates
    #: are the nearest one's)
    neighbours: int = 5
    #: how many of them the progress, depth and down-force templates are the mean of
    template_neighbours: int = 3
    #: a corner of the input's path, which _steady keeps sharp: its heading over
    #: corner_reach_m before and after turns by more than corner_deg
    corner_reach_m: float = 0.003
    corner_deg: float = 40.0
    #: [m/s^2] the written path's acceleration (core.replay.acceleration, the replay's own
    #: measure) is brought under this where the pieces meet at different speeds, by smoothing
    #: those samples alone: the replay refuses a trajectory past its replay_max_acceleration
    #: (config/bilateral_controller.yaml: 30 m/s^2); 0: not limited
    max_acceleration: float = 24.0
    #: [N] the largest lateral force (|Fx|, |Fy|) of the training experts: the dynamics' force
    #: is held within it (a fit on few trials can overshoot where the written pieces meet)
    max_lateral_force: float = float('inf')
    path = sha256 = None                        # a loaded model's file (translator node)

    # ------------------------------------------------------------------------------------------
    @classmethod
    def fit(cls, experts: list[Motion], non_experts: list[Motion], rate_hz: float = 100.0,
            paper_z_m: float = 0.0) -> 'ExpertHand':
        """Fit on recorded training trials: each non-expert trial is paired with the expert
        trials of its own character (labels['task']) that have as many strokes; segment k of
        one pairs with segment k of the other."""
        experts = [m.resampled(rate_hz) for m in experts]
        non_experts = [m.resampled(rate_hz) for m in non_experts]
        by_task: dict = {}
        for m in experts:
            by_task.setdefault(m.labels.get('task'), []).append(m)
        library: dict = {kind: [] for kind in KINDS}
        pairs = []
        for non_expert in non_experts:
            segs_n = segments(non_expert, paper_z_m)
            for expert in by_task.get(non_expert.labels.get('task'), []):
                segs_e = segments(expert, paper_z_m)
                if len(segs_e) != len(segs_n):
                    continue
                pairs.append((non_expert, expert))
                for k, (sn, se) in enumerate(zip(segs_n, segs_e)):
                    kind = _kind(k, segs_n)
                    xy = non_expert.position[sn.start:sn.end, :2]
                    if len(xy) < 2 or se.end - se.start < 2:
                        continue
                    key = stroke_features(xy) if kind == 'stroke' else _move_key(xy)
                    library[kind].append(_segment_skill(expert, se, key))
        if not library['stroke']:
            raise ValueError('ExpertHand.fit: no training pair with the same number of strokes '
                             '(the trials need labels["task"] and brush contact below '
                             f'paper_z_m={paper_z_m} m)')
        scale = {kind: (np.maximum(np.array([s.key for s in lib]).std(0), 1e-6) if lib else
                        np.ones(5)) for kind, lib in library.items()}
        return cls(rate_hz=rate_hz, paper_z_m=paper_z_m, library=library,
                   shape_map=_fit_shape_map(pairs, paper_z_m),
                   dynamics=_fit_dynamics(experts, sigma=cls.force_smoothing_s * rate_hz),
                   typical_ratio=float(np.median([s.length / s.key[0] for s in library['stroke']
                                                  if s.key[0] > 1e-6] or [1.0])),
                   slopes={kind: _slope(lib) for kind, lib in library.items()},
                   feature_scale=scale,
                   max_lateral_force=float(np.abs(np.concatenate(
                       [m.force[:, :2] for m in experts])).max()))

    # ------------------------------------------------------------------------------------------
    def _nearest(self, kind: str, key: np.ndarray) -> list[SegmentSkill]:
        """The library's segments of `kind` nearest to key, nearest first (neighbours of them)."""
        library = self.library[kind] or self.library['air'] or self.library['stroke']
        keys = np.array([s.key for s in library])
        d = (((keys - key) / self.feature_scale[kind] * KEY_WEIGHTS) ** 2).sum(1)
        return [library[k] for k in np.argsort(d, kind='stable')[:self.neighbours]]

    def translate(self, motion: Motion) -> Motion:
        m = motion.resampled(self.rate_hz)
        segs = segments(m, self.paper_z_m)
        contact = [s for s in segs if s.contact]
        if not contact:
            raise ValueError('ExpertHand.translate: the input never touches the paper (no z '
                             f'below paper_z_m={self.paper_z_m} m): nothing to write')
        # the task's geometry: the input's path, shape-corrected about the character's centroid
        # (the rest pose, layout, stays where it is: the correction fades in over the approach
        # and out over the return)
        centre = np.concatenate([m.position[s.start:s.end, :2] for s in contact]).mean(0)
        xy_in = m.position[:, :2]
        mapped = centre + (xy_in - centre) @ self.shape_map.T
        weight = np.ones(len(m))
        first, last = segs[0], segs[-1]
        weight[first.start:first.end] = _smoothstep(_progress(xy_in[first.start:first.end]))
        weight[last.start:last.end] = 1 - _smoothstep(_progress(xy_in[last.start:last.end]))
        geometry = xy_in + weight[:, None] * (mapped - xy_in)
        pieces = [self._write(_kind(k, segs), geometry[seg.start:seg.end])
                  for k, seg in enumerate(segs)]
        # pin the depth of each air piece's ends to its neighbours' (rest, strokes)
        for k, seg in enumerate(segs):
            if seg.contact:
                continue
            xy, z, fz = pieces[k]
            z_from = pieces[k - 1][1][-1] if k > 0 else m.position[0, 2]
            z_to = pieces[k + 1][1][0] if k + 1 < len(segs) else m.position[-1, 2]
            u = np.linspace(0, 1, len(z))
            pieces[k] = (xy, z + (z_from - z[0]) * (1 - u) + (z_to - z[-1]) * u, fz)
        xy = np.concatenate([p[0] for p in pieces])
        position = np.column_stack([xy, np.concatenate([p[1] for p in pieces])])
        t = m.t[0] + np.arange(len(position)) / self.rate_hz
        if self.max_acceleration > 0:
            position = _limit_acceleration(t, position, self.max_acceleration)
        fz = np.concatenate([p[2] for p in pieces])
        lateral = np.clip(self._lateral_force(position, fz), -self.max_lateral_force,
                          self.max_lateral_force)
        force = np.column_stack([lateral, fz])
        labels = {**{k: v for k, v in motion.labels.items() if k in ('task', 'trial', 'bag')},
                  'skill': 'generated', 'timeline': 'expert', 'translator': 'expert_hand'}
        return Motion(t, position, force, labels)

    def _write(self, kind: str, path_in: np.ndarray):
        """One segment of the input written as the nearest expert segment of its kind: along
        the steadied input path, with that segment's progress over time, its duration moved to
        this length, its depth and its down-force. Returns (xy (n, 2), z (n,), fz (n,))."""
        path = self._steady(path_in) if len(path_in) >= 4 else np.asarray(path_in, float)
        key = stroke_features(path) if kind == 'stroke' else _move_key(path)
        nearest = self._nearest(kind, key)
        skill = nearest[0]
        if kind == 'stroke' and self.tail_fraction > 0 and skill.key[0] > 1e-6:
            path = self._retail(path, skill.length / skill.key[0] / self.typical_ratio)
        s_path = _arc(path)
        length = s_path[-1]
        duration = max(float(np.mean([s.duration + self.slopes[kind] * (length - s.length)
                                      for s in nearest])), 3 / self.rate_hz)
        n = max(int(round(duration * self.rate_hz)), 2)
        u = np.linspace(0, 1, n)
        grid = np.linspace(0, 1, TEMPLATE_POINTS)
        # the templates: the mean of the nearest template_neighbours (one trial's pressure noise
        # and pace surges average out; the nearest alone decides the stroke's tail)
        chosen = nearest[:max(1, self.template_neighbours)]
        progress = np.interp(u, grid, np.mean([s.progress for s in chosen], axis=0))
        if length > 1e-9:
            xy = np.column_stack([np.interp(progress * length, s_path, path[:, k])
                                  for k in range(2)])
        else:
            xy = np.repeat(path[:1], n, axis=0)
        return (xy, np.interp(u, grid, np.mean([s.z for s in chosen], axis=0)),
                np.interp(u, grid, np.mean([s.fz for s in chosen], axis=0)))

    def _retail(self, path: np.ndarray, ratio: float) -> np.ndarray:
        """The stroke's last tail_fraction of arc length stretched by ratio about where it begins
        (a sweep or hook drawn as long as the expert draws the strokes like it)."""
        s = _arc(path)
        if s[-1] < 1e-6 or len(path) < 4:
            return path
        ratio = float(np.clip(ratio, 0.5, 2.0))
        k = int(np.searchsorted(s, (1 - self.tail_fraction) * s[-1]))
        out = path.copy()
        out[k:] = path[k] + (path[k:] - path[k]) * ratio
        return out

    def _steady(self, xy: np.ndarray) -> np.ndarray:
        """The path smoothed along its arc length (sigma path_smoothing_m) piece by piece
        between its corners, each piece's ends held where they are (_smooth_between): the
        tremor and a hesitation's wobble go; the corners, the strokes' placement and length
        stay."""
        s = _arc(xy)
        if s[-1] < 1e-6 or len(xy) < 4 or self.path_smoothing_m <= 0:
            return xy.copy()
        step = 0.0002
        grid = np.arange(0, s[-1] + step / 2, step)
        even = np.column_stack([np.interp(grid, s, xy[:, k]) for k in range(2)])
        return _smooth_between(even, self.path_smoothing_m / step,
                               _corners(even, int(round(self.corner_reach_m / step)),
                                        self.corner_deg))

    def _lateral_force(self, position: np.ndarray, fz: np.ndarray) -> np.ndarray:
        terms = _regressors(position[:, :2], fz, 1.0 / self.rate_hz,
                            self.force_smoothing_s * self.rate_hz)
        return (terms * self.dynamics).sum(-1)

    # ------------------------------------------------------------------------------------------
    def save(self, path) -> Path:
        path = Path(path)
        data = {'format': FORMAT, 'rate_hz': self.rate_hz, 'paper_z_m': self.paper_z_m,
                'path_smoothing_m': self.path_smoothing_m,
                'force_smoothing_s': self.force_smoothing_s, 'tail_fraction': self.tail_fraction,
                'typical_ratio': self.typical_ratio, 'neighbours': self.neighbours,
                'template_neighbours': self.template_neighbours,
                'corner_reach_m': self.corner_reach_m, 'corner_deg': self.corner_deg,
                'max_acceleration': self.max_acceleration,
                'max_lateral_force': self.max_lateral_force,
                'shape_map': self.shape_map.tolist(),
                'dynamics': self.dynamics.tolist(), 'slopes': self.slopes,
                'feature_scale': {k: v.tolist() for k, v in self.feature_scale.items()},
                'library': {k: [s.as_dict() for s in lib] for k, lib in self.library.items()}}
        path.write_text(json.dumps(data))
        return path

    @classmethod
    def load(cls, path) -> 'ExpertHand':
        """The model saved at path (JSON, read as data). ValueError naming the file if it is
        not one (another format, torn, a field missing or of the wrong shape)."""
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ValueError(f'{path}: cannot read an expert-hand model: {error}') from None
        if not isinstance(data, dict) or data.get('format') != FORMAT:
            raise ValueError(f'{path}: not an expert-hand model (format '
                             f'{data.get("format") if isinstance(data, dict) else None!r}, '
                             f'expected {FORMAT!r}; ExpertHand.save writes one)')
        try:
            return cls(rate_hz=float(data['rate_hz']), paper_z_m=float(data['paper_z_m']),
                       library={k: [SegmentSkill.from_dict(s) for s in data['library'].get(k, [])]
                                for k in KINDS},
                       shape_map=np.asarray(data['shape_map'], float).reshape(2, 2),
                       dynamics=np.asarray(data['dynamics'], float).reshape(2, 4),
                       slopes={k: float(data['slopes'][k]) for k in KINDS},
                       feature_scale={k: np.asarray(data['feature_scale'][k], float)
                                      for k in KINDS},
                       path_smoothing_m=float(data['path_smoothing_m']),
                       force_smoothing_s=float(data['force_smoothing_s']),
                       tail_fraction=float(data['tail_fraction']),
                       typical_ratio=float(data['typical_ratio']),
                       neighbours=int(data['neighbours']),
                       # a model saved before these were: as it was written then
                       template_neighbours=int(data.get('template_neighbours', 1)),
                       corner_reach_m=float(data.get('corner_reach_m', 0.003)),
                       corner_deg=float(data.get('corner_deg', 180.0)),
                       max_acceleration=float(data.get('max_acceleration', 24.0)),
                       max_lateral_force=float(data.get('max_lateral_force', float('inf'))))
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            raise ValueError(f'{path}: a broken expert-hand model ({type(error).__name__}: '
                             f'{error})') from None
