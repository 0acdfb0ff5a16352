"""The live view's scene, ROS-free: brush tips, the follower's ink trail, force arrows, plot samples.

LiveScene takes robot states one by one (add_state: cheap, once per state at 1 kHz) and hands out
what a viewer needs to redraw (update: at the view's rate). The ink trail is the follower's tip
path wherever the paper pushes up (Fz above the contact threshold), one point every
trail_spacing_m, with the brush width of the report's ink (calligraphy.render_calligraphy's
model: width_base + width_per_newton * Fz, capped). A line primitive has one thickness, so the
trail is drawn as runs of equal (quantised) width, and it is cut into chunks of chunk_points
points: a full chunk is sent once (and again to a new subscriber: update(full=True)), only the
open one every update, so an update costs the same after minutes of writing. Beyond
max_trail_points the oldest chunk goes (a deletion); a follower stamp going back (a sim reset, a
new run) clears the trail.

to_scene_update() makes the foxglove.SceneUpdate of a frame; render_live_view() draws the same
frame with matplotlib (the docs' picture, docs/images/live_view.png):

    python -m mo2mo_ros.core.live_scene BAG docs/images/live_view.png [--until SECONDS]
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import inspect
import math
from pathlib import Path
from typing import Mapping, Sequence

from mo2mo_ros.core.calligraphy import INK_RGB, render_calligraphy
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.names import (AXES, FIGURE_UNITS, FOLLOWER, FORCE_AXES, LEADER, POSITION_AXES, STATE,
                                   ROBOT_FRAMES, VIRTUAL_LEADER, axis_label, motion_topic, robot_topic)

ROBOTS = ROBOT_FRAMES
#: RobotState topic of each robot (names relative: a namespace moves a whole pair)
STATE_TOPICS = {LEADER: robot_topic(LEADER, STATE), FOLLOWER: robot_topic(FOLLOWER, STATE),
                VIRTUAL_LEADER: motion_topic(VIRTUAL_LEADER)}
#: RGBA of each robot's tip and force arrow
COLORS = {'leader': (0.15, 0.40, 0.95, 0.85), 'follower': (0.95, 0.35, 0.10, 1.0),
          'virtual_leader': (0.15, 0.70, 0.30, 0.6)}
INK = (*(float(c) / 255.0 for c in INK_RGB), 1.0)
PAPER = (0.95, 0.93, 0.85, 1.0)        # brush_robot.xml's paper, a plane at z = 0
PAPER_AREA = (0.0, 0.2, 0.0, 0.2)      # (xmin, xmax, ymin, ymax) [m] drawn as paper
#: one JSON message per robot and update on <prefix>/<robot>: Plot panel paths such as
#: /live_view/follower.fz
PLOT_SCHEMA = {
    'type': 'object', 'title': 'mo2mo_ros live_view sample',
    'properties': {'t': {'type': 'number', 'description': 'state stamp [s]'},
                   **{k: {'type': 'number', 'description': f'{k} [m]'} for k in POSITION_AXES},
                   **{k: {'type': 'number', 'description': f'{k} [N], external force'}
                      for k in FORCE_AXES}}}

_BRUSH = inspect.signature(render_calligraphy).parameters   # one home for the ink's width model


@dataclass(frozen=True)
class InkModel:
    """The report's brush: ink where Fz > contact_threshold_n, this wide [m]."""
    contact_threshold_n: float = _BRUSH['contact_threshold_n'].default
    width_base_m: float = _BRUSH['width_base_m'].default
    width_per_newton_m: float = _BRUSH['width_per_newton_m'].default
    width_max_m: float = _BRUSH['width_max_m'].default

    def width(self, fz: float) -> float:
        return min(self.width_base_m + self.width_per_newton_m * fz, self.width_max_m)


@dataclass(frozen=True)
class Tip:
    """A robot's latest state: stamp [ns], tip position [m], external force [N]."""
    robot: str
    stamp_ns: int
    position: tuple[float, float, float]
    force: tuple[float, float, float]

    def plot_sample(self) -> dict:
        (x, y, z), (fx, fy, fz) = self.position, self.force
        return dict(t=self.stamp_ns * 1e-9, x=x, y=y, z=z, fx=fx, fy=fy, fz=fz)


@dataclass(frozen=True)
class TrailRun:
    """Connected ink of one width [m]."""
    width: float
    points: tuple[tuple[float, float, float], ...]


@dataclass
class SceneFrame:
    """What a viewer redraws: the tips, the trail chunks that changed (id -> runs), deletions."""
    tips: dict[str, Tip] = field(default_factory=dict)
    chunks: dict[str, list[TrailRun]] = field(default_factory=dict)
    deleted: list[str] = field(default_factory=list)


class LiveScene:

    def __init__(self, ink: InkModel = InkModel(), trail_spacing_m: float = 0.0005,
                 max_trail_points: int = 20000, chunk_points: int = 200,
                 width_step_m: float = 0.00025):
        if not (trail_spacing_m >= 0 and chunk_points >= 2 and max_trail_points >= chunk_points
                and width_step_m > 0):
            raise ValueError('LiveScene: need trail_spacing_m >= 0, chunk_points >= 2, '
                             'max_trail_points >= chunk_points, width_step_m > 0')
        self.ink, self.spacing, self.width_step = ink, trail_spacing_m, width_step_m
        self.max_points, self.chunk_points = max_trail_points, chunk_points
        self.tips: dict[str, Tip] = {}
        self._points: list[tuple] = []   # (x, y, z, width, starts_stroke), oldest first
        self._offset = 0                 # trail index of _points[0] (a multiple of chunk_points)
        self._pending = None             # the last contact sample not (yet) a trail point
        self._in_contact = False
        self._sent_closed = 0            # closed chunks below this index have been sent
        self._open_dirty = False
        self._deleted: list[str] = []
        self._tips_dirty: set[str] = set()

    # -- input, once per state -------------------------------------------------------------------
    def add_state(self, robot: str, stamp_ns: int, position: Sequence[float],
                  force: Sequence[float]) -> None:
        if robot not in ROBOTS:
            raise ValueError(f'unknown robot {robot!r} (one of {ROBOTS})')
        x, y, z = (float(v) for v in position)
        fx, fy, fz = (float(f) for f in force)
        if not all(map(math.isfinite, (x, y, z, fx, fy, fz))):
            return                                    # nothing a view could draw
        last = self.tips.get(robot)
        tip = Tip(robot, int(stamp_ns), (x, y, z), (fx, fy, fz))
        self.tips[robot] = tip
        self._tips_dirty.add(robot)
        if robot != 'follower':
            return
        if last is not None and stamp_ns < last.stamp_ns:
            self.clear_trail()
        if not fz > self.ink.contact_threshold_n:
            if self._in_contact and self._pending is not None:
                self._append(*self._pending, False)   # the stroke ends where the brush lifted
            self._in_contact, self._pending = False, None
            return
        width = round(self.ink.width(fz) / self.width_step) * self.width_step
        if not self._in_contact:
            self._in_contact, self._pending = True, None
            self._append(x, y, z, width, True)
            return
        px, py, pz, pwidth = self._points[-1][:4] if self._points else (x, y, z, width)
        if width != pwidth or (x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2 >= self.spacing ** 2:
            self._append(x, y, z, width, False)
            self._pending = None
        else:
            self._pending = (x, y, z, width)

    def _append(self, x, y, z, width, starts_stroke) -> None:
        self._points.append((x, y, z, width, starts_stroke))
        self._open_dirty = True
        if len(self._points) > self.max_points:      # drop the oldest chunk
            del self._points[:self.chunk_points]
            self._deleted.append(self._chunk_id(self._offset // self.chunk_points))
            self._offset += self.chunk_points

    def clear_trail(self) -> None:
        first, end = self._offset // self.chunk_points, self._chunk_count()
        self._deleted += [self._chunk_id(k) for k in range(first, end)]
        self._offset = self._sent_closed = end            # new ink gets new chunk ids
        self._offset *= self.chunk_points
        self._points, self._pending, self._in_contact = [], None, False

    # -- output, at the view's rate ----------------------------------------------------------------
    def update(self, full: bool = False) -> SceneFrame:
        """What changed since the last update (everything with full, for a new subscriber)."""
        first, count = self._offset // self.chunk_points, self._chunk_count()
        closed = self._end() // self.chunk_points            # chunks below are full
        start = first if full else max(first, self._sent_closed)
        ids = list(range(start, closed))
        if count > closed and (full or self._open_dirty):
            ids.append(closed)                                # the open chunk
        frame = SceneFrame(tips=dict(self.tips) if full else
                           {r: self.tips[r] for r in self._tips_dirty},
                           chunks={self._chunk_id(k): self._runs(k) for k in ids},
                           deleted=list(self._deleted))
        self._sent_closed, self._open_dirty = closed, False
        self._deleted, self._tips_dirty = [], set()
        return frame

    def snapshot(self) -> SceneFrame:
        """The whole scene now, without changing what update() sends next."""
        first = self._offset // self.chunk_points
        return SceneFrame(dict(self.tips), {self._chunk_id(k): self._runs(k)
                                            for k in range(first, self._chunk_count())})

    def trail_points(self) -> list[tuple]:
        """(x, y, z, width, starts_stroke) of the trail kept, oldest first."""
        return list(self._points)

    def _end(self) -> int:
        return self._offset + len(self._points)

    def _chunk_count(self) -> int:
        return -(-self._end() // self.chunk_points)

    @staticmethod
    def _chunk_id(k: int) -> str:
        return f'ink/{k}'

    def _runs(self, k: int) -> list[TrailRun]:
        """Chunk k as runs of one width; it starts at the previous chunk's last point (kept) when
        the stroke goes on, so chunks join without a gap. A run's segment into a point has that
        point's width."""
        lo = k * self.chunk_points - self._offset
        points = self._points[max(lo - 1, 0):lo + self.chunk_points]
        if lo > 0 and points[1][4]:
            points = points[1:]                       # a new stroke: nothing to join
        runs, current, width = [], [], None
        for x, y, z, w, starts in points:
            if starts or not current:
                if len(current) > 1:
                    runs.append(TrailRun(width, tuple(current)))
                current, width = [(x, y, z)], w
                continue
            if w != width:
                if len(current) > 1:
                    runs.append(TrailRun(width, tuple(current)))
                current, width = [current[-1]], w
            current.append((x, y, z))
        if len(current) > 1:
            runs.append(TrailRun(width, tuple(current)))
        return runs


# -- foxglove ------------------------------------------------------------------------------------
def arrow_orientation(direction: Sequence[float]) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation taking +x to direction (an arrow's identity is +x)."""
    dx, dy, dz = direction
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    if norm == 0.0:
        return (0.0, 0.0, 0.0, 1.0)
    dx, dy, dz = dx / norm, dy / norm, dz / norm
    if dx < -1.0 + 1e-12:
        return (0.0, 0.0, 1.0, 0.0)                   # half a turn about z
    qx, qy, qz, qw = 0.0, -dz, dy, 1.0 + dx           # half-way quaternion: (x cross d, 1 + x.d)
    n = math.sqrt(qy * qy + qz * qz + qw * qw)
    return (qx, qy / n, qz / n, qw / n)


def to_scene_update(frame: SceneFrame, stamp_ns: int, frame_id: str = 'world',
                    tip_diameter_m: float = 0.006, arrow_scale_m_per_n: float = 0.01,
                    paper: bool = False):
    """The foxglove.messages.SceneUpdate of frame: entity tip/<robot> (a sphere and the force
    arrow), ink/<k> (line strips), paper (a thin box whose top is z = 0) with paper."""
    from foxglove.messages import (ArrowPrimitive, Color, CubePrimitive, LinePrimitive,
                                   LinePrimitiveLineType, Point3, Pose, Quaternion, SceneEntity,
                                   SceneEntityDeletion, SceneEntityDeletionType, SceneUpdate,
                                   SpherePrimitive, Timestamp, Vector3)
    stamp = Timestamp(sec=stamp_ns // 1_000_000_000, nsec=stamp_ns % 1_000_000_000)
    identity = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)

    def color(rgba):
        return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])

    def entity(entity_id, **primitives):
        return SceneEntity(timestamp=stamp, frame_id=frame_id, id=entity_id, **primitives)

    entities = []
    for robot, tip in frame.tips.items():
        centre = Vector3(x=tip.position[0], y=tip.position[1], z=tip.position[2])
        size = Vector3(x=tip_diameter_m, y=tip_diameter_m, z=tip_diameter_m)
        spheres = [SpherePrimitive(pose=Pose(position=centre, orientation=identity), size=size,
                                   color=color(COLORS[robot]))]
        arrows = []
        length = math.sqrt(sum(f * f for f in tip.force)) * arrow_scale_m_per_n
        if length > 1e-4:
            qx, qy, qz, qw = arrow_orientation(tip.force)
            head = min(0.3 * length, 0.01)
            arrows.append(ArrowPrimitive(
                pose=Pose(position=centre, orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)),
                shaft_length=length - head, shaft_diameter=0.2 * tip_diameter_m,
                head_length=head, head_diameter=0.5 * tip_diameter_m, color=color(COLORS[robot])))
        entities.append(entity(f'tip/{robot}', spheres=spheres, arrows=arrows))
    for chunk_id, runs in frame.chunks.items():
        entities.append(entity(chunk_id, lines=[LinePrimitive(
            type=LinePrimitiveLineType.LineStrip, pose=Pose(position=Vector3(x=0.0, y=0.0, z=0.0),
                                                            orientation=identity),
            thickness=run.width, scale_invariant=False, color=color(INK),
            points=[Point3(x=p[0], y=p[1], z=p[2]) for p in run.points]) for run in runs]))
    if paper:
        xmin, xmax, ymin, ymax = PAPER_AREA
        entities.append(entity('paper', cubes=[CubePrimitive(
            pose=Pose(position=Vector3(x=0.5 * (xmin + xmax), y=0.5 * (ymin + ymax), z=-0.0005),
                      orientation=identity),
            size=Vector3(x=xmax - xmin, y=ymax - ymin, z=0.001), color=color(PAPER))]))
    deletions = [SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletionType.MatchingId,
                                     id=entity_id) for entity_id in frame.deleted]
    return SceneUpdate(deletions=deletions, entities=entities)


# -- the docs' picture -----------------------------------------------------------------------------
def view_extent(frame: SceneFrame, area_m: float = 0.08) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax): a square of at least area_m around the tips and the ink."""
    points = [tip.position[:2] for tip in frame.tips.values()]
    points += [p[:2] for runs in frame.chunks.values() for run in runs for p in run.points]
    if not points:
        return PAPER_AREA
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    cx, cy = 0.5 * (min(xs) + max(xs)), 0.5 * (min(ys) + max(ys))
    half = max(0.5 * area_m, 0.5 * (max(xs) - min(xs)) + 0.01, 0.5 * (max(ys) - min(ys)) + 0.01)
    return (cx - half, cx + half, cy - half, cy + half)


def render_live_view(frame: SceneFrame, path, plots: Mapping | None = None,
                     arrow_scale_m_per_n: float = 0.01, title: str = 'mo2mo_ros live view') -> Path:
    """Draw frame as the live view shows it: a 3D panel (paper, ink runs with their widths, tips,
    force arrows) and, with plots ({robot: Motion}), x, y, z, Fz plot panels. Writes path (PNG)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    background = (0.13, 0.14, 0.17)
    fig = plt.figure(figsize=(13, 6.5) if plots else (7, 6.5), facecolor=background)
    if plots:
        grid = fig.add_gridspec(4, 2, width_ratios=(1.25, 1), left=0.0, right=0.97, top=0.93,
                                bottom=0.08, wspace=0.16, hspace=0.3)
        ax = fig.add_subplot(grid[:, 0], projection='3d', facecolor=background)
    else:
        ax = fig.add_subplot(projection='3d', facecolor=background)
    ax.computed_zorder = False                     # paper, then ink, then tips and arrows
    xmin, xmax, ymin, ymax = view_extent(frame)
    ax.add_collection3d(Poly3DCollection(
        [[(xmin, ymin, 0), (xmax, ymin, 0), (xmax, ymax, 0), (xmin, ymax, 0)]],
        facecolor=PAPER, edgecolor='none', zorder=1))
    # linewidth [pt] of a width [m] at about this axes' scale (a 3D view has no single scale)
    points_per_m = 0.5 * fig.get_size_inches()[0] * 72.0 * 0.6 / (xmax - xmin)
    segments, widths = [], []
    for runs in frame.chunks.values():
        for run in runs:
            for a, b in zip(run.points[:-1], run.points[1:]):
                segments.append((a, b))
                widths.append(max(run.width * points_per_m, 0.3))
    if segments:
        ax.add_collection3d(Line3DCollection(segments, linewidths=widths, colors=[INK],
                                             capstyle='round', zorder=2))
    for robot in sorted(frame.tips, key=ROBOTS.index):    # the leader under the follower
        tip = frame.tips[robot]
        force = [f * arrow_scale_m_per_n for f in tip.force]
        if math.sqrt(sum(f * f for f in force)) > 1e-4:
            ax.quiver(*tip.position, *force, color=COLORS[robot], linewidth=2,
                      arrow_length_ratio=0.25, zorder=3)
        ax.scatter(*([c] for c in tip.position), s={'leader': 150}.get(robot, 60),
                   color=COLORS[robot], depthshade=False, label=robot.replace('_', ' '), zorder=4)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_zlim(-0.005, 0.035)
    ax.set_box_aspect((1, 1, 0.4))
    ax.view_init(elev=35, azim=-60)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.label.set_color('0.85')
        axis.set_tick_params(colors='0.7', labelsize=7)
        axis.set_pane_color((0.18, 0.19, 0.23, 1.0))
    ax.set_xlabel(axis_label('x', 'm'), labelpad=8)
    ax.set_ylabel(axis_label('y', 'm'), labelpad=8)
    ax.set_zlabel(axis_label('z', 'm'), labelpad=6)
    if frame.tips:
        ax.legend(loc='upper left', fontsize=8, facecolor=(0.2, 0.21, 0.25), labelcolor='0.9')
    ax.set_title(f'{title}: 3D panel, {frame_topic("scene")}', color='0.9', fontsize=10)
    if plots:
        rows = [(axis_label(axis), AXES.index(axis), FIGURE_UNITS[axis][1])
                for axis in (*POSITION_AXES, 'fz')]
        for row, (label, column, scale) in enumerate(rows):
            panel = fig.add_subplot(grid[row, 1], facecolor=(0.17, 0.18, 0.21))
            for robot, motion in plots.items():
                panel.plot(motion.t, motion.channels()[:, column] * scale, lw=1.0,
                           color=COLORS[robot][:3], label=robot.replace('_', ' '))
            panel.set_ylabel(label, color='0.85', fontsize=8)
            panel.tick_params(colors='0.7', labelsize=7)
            panel.grid(alpha=0.2)
            if row == 0:
                panel.set_title(f'Plot panels: {frame_topic("<robot>")}.x .y .z .fz', color='0.9',
                                fontsize=10)
            if row == len(rows) - 1:
                panel.set_xlabel('t [s]', color='0.85', fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, facecolor=fig.get_facecolor())
    plt.close(fig)
    return path


def frame_topic(name: str, prefix: str = '/live_view') -> str:
    """The live view's foxglove topic: /live_view/scene, /live_view/<robot> (plots)."""
    return f'{prefix}/{name}'


def scene_of_motions(motions: Mapping, **scene_options) -> LiveScene:
    """A LiveScene fed with whole motions ({robot: Motion}), in stamp order across robots."""
    scene = LiveScene(**scene_options)
    samples = sorted((float(t), ROBOTS.index(robot), robot, k) for robot, m in motions.items()
                     for k, t in enumerate(m.t))
    for t, _, robot, k in samples:
        m = motions[robot]
        scene.add_state(robot, int(round(t * 1e9)), m.position[k], m.force[k])
    return scene


def main(argv=None) -> None:
    """Render a recorded demonstration as the live view shows it (at --until s, else its end)."""
    from mo2mo_ros.bags import BagError, read_motion
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument('bag')
    parser.add_argument('output', help='PNG to write')
    parser.add_argument('--until', type=float, default=None, help='[s] from the first state')
    args = parser.parse_args(argv)
    motions = {}
    for robot, topic in STATE_TOPICS.items():
        try:
            motions[robot] = read_motion(args.bag, '/' + topic)
        except BagError:
            continue                  # not recorded (a virtual leader only comes with a replay)
    if not motions:
        raise SystemExit(f'{args.bag}: no robot state topics ({sorted(STATE_TOPICS.values())})')
    start = min(m.labels['start_stamp_ns'] for m in motions.values())
    for robot, m in list(motions.items()):   # one time axis: the stamps, from the first state
        t = m.t + (m.labels['start_stamp_ns'] - start) * 1e-9
        keep = t <= args.until if args.until is not None else t == t
        if keep.any():
            motions[robot] = Motion(t[keep], m.position[keep], m.force[keep], m.labels)
        else:
            del motions[robot]
    scene = scene_of_motions(motions)
    print(render_live_view(scene.snapshot(), args.output, plots=motions))


if __name__ == '__main__':
    main()
