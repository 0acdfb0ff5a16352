"""Motion-copy replay plan (ROS-free): a saved leader motion as a per-period virtual leader.

The plan eases in from the follower's pose to the trajectory start (minimum-jerk, no force),
plays the saved leader position/velocity/force one sample per control period, then eases out:
it lifts the brush and ends at rest with zero force, so a replay never stops pressed on paper.

check_trajectory() is the gate before a replay starts: a trajectory that leaves the controller's
workspace (which also bounds how far below the paper, z = 0, the brush may press), whose force
exceeds a plausible writing force, or whose speed or acceleration is implausible is refused with a
ValueError naming the first offending sample, the axis and the limit, before anything moves.

While a replay runs, ReplayPlan.limited_sample() and the controller's envelope
(control.BilateralController.motion_copy) hold the same limits: the reference never moves faster
than max_speed, and the follower is never pushed harder than max_force nor sped up beyond
max_speed, whatever the plan (limits set lower while it runs, a follower pushed off its path).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.names import POSITION_AXES

#: peak speed of a minimum-jerk move over its mean speed (distance / duration)
MINIMUM_JERK_PEAK_SPEED = 1.875
#: [s] acceleration is the change of the mean velocity over this, between consecutive windows:
#: the GAN's 100 Hz sample period. Per 1 ms sample it would measure the encoder's 1 um counts
#: (1 um / (1 ms)^2 = 1 m/s^2 per count) rather than the motion.
ACCELERATION_WINDOW = 0.01


@dataclass(frozen=True)
class TrajectoryLimits:
    """The envelope a replayed trajectory must stay in (per axis)."""
    workspace_min: np.ndarray   # (3,) [m]
    workspace_max: np.ndarray   # (3,) [m]
    max_force: float = 10.0     # [N] |force| per axis: writing is 1-3 N
    max_speed: float = 1.0      # [m/s] |velocity| per axis
    max_acceleration: float = 30.0  # [m/s^2] per axis, over ACCELERATION_WINDOW

    def __post_init__(self):
        for name in ('workspace_min', 'workspace_max'):
            object.__setattr__(self, name, np.broadcast_to(
                np.asarray(getattr(self, name), dtype=float), (3,)).copy())
        if not (np.isfinite(self.workspace_min).all() and np.isfinite(self.workspace_max).all()
                and np.all(self.workspace_min < self.workspace_max)):
            raise ValueError(f'workspace_min {self.workspace_min.tolist()} must be below '
                             f'workspace_max {self.workspace_max.tolist()} on every axis')
        for name in ('max_force', 'max_speed', 'max_acceleration'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a positive number, not {value}')


def acceleration(motion: Motion, window: float = ACCELERATION_WINDOW) -> np.ndarray:
    """(N >= 1, 3) [m/s^2]: at each sample, the change of the mean velocity between the two windows
    before it, (p(t) - 2 p(t - w) + p(t - 2 w)) / w^2 on the linearly interpolated motion. The
    motion is at rest before its first sample and after its last, as the replay's ease-in and
    ease-out are: the last sample also carries the stop after it."""
    t, p = motion.t, motion.position
    n = len(t)
    times = np.concatenate([t, t[-1] + window * np.arange(1, 3)])

    def at(when):
        return np.stack([np.interp(when, t, p[:, a]) for a in range(3)], axis=1)
    with np.errstate(invalid='ignore', over='ignore'):
        a = (at(times) - 2 * at(times - window) + at(times - 2 * window)) / window**2
    last = a[n - 1:]   # the last sample's own value, then the stop after it: the worst is kept
    out = a[:n].copy()
    out[-1] = last[np.argmax(np.where(np.isnan(last), -1.0, np.abs(last)), axis=0), range(3)]
    return out


def check_trajectory(motion: Motion, limits: TrajectoryLimits) -> None:
    """Refuse a trajectory outside the envelope: ValueError naming the first offending sample.

    Checked per sample and axis: finite values, position within [workspace_min, workspace_max]
    (workspace_min z bounds the press into the paper at z = 0), |force| <= max_force, |speed|
    <= max_speed from the previous sample and |acceleration| <= max_acceleration (acceleration()).
    The earliest offending sample is named (at one sample, in that order), with the axis, its
    value and the limit."""
    if len(motion) < 2:
        raise ValueError('trajectory needs at least 2 samples')
    t, p, f = motion.t, motion.position, motion.force
    n = len(t)
    v = np.zeros_like(p)
    with np.errstate(invalid='ignore', over='ignore'):
        v[1:] = np.diff(p, axis=0) / np.diff(t)[:, None]
    acc = acceleration(motion)
    window_ms = 2 * ACCELERATION_WINDOW * 1e3

    def acc_message(i, a):
        where = (', starting from rest' if t[i] - t[0] < 2 * ACCELERATION_WINDOW
                 else ', coming to rest after the last sample' if i == n - 1 else '')
        return (f'acceleration {POSITION_AXES[a]} = {acc[i, a]:.4g} m/s^2 (over the {window_ms:g} '
                f'ms up to it{where}) exceeds the replay acceleration limit '
                f'{limits.max_acceleration:g} m/s^2')
    lo, hi = limits.workspace_min, limits.workspace_max
    # (violations (N, 3), message for sample i on axis a)
    checks = (
        (~np.isfinite(p) | ~np.isfinite(t)[:, None],
         lambda i, a: f'{POSITION_AXES[a]} = {p[i, a]} m is not finite'),
        (~np.isfinite(f),
         lambda i, a: f'force {POSITION_AXES[a]} = {f[i, a]} N is not finite'),
        (p < lo,
         lambda i, a: (f'{POSITION_AXES[a]} = {p[i, a]:.4g} m is below the workspace minimum '
                       f'{lo[a]:.4g} m' + (' (pressed into the paper deeper than a brush '
                                           'compresses)' if a == 2 else ''))),
        (p > hi,
         lambda i, a: f'{POSITION_AXES[a]} = {p[i, a]:.4g} m is above the workspace maximum '
                      f'{hi[a]:.4g} m'),
        (np.abs(f) > limits.max_force,
         lambda i, a: f'force {POSITION_AXES[a]} = {f[i, a]:.4g} N exceeds the replay force limit '
                      f'{limits.max_force:g} N'),
        (np.abs(v) > limits.max_speed,
         lambda i, a: f'speed {POSITION_AXES[a]} = {v[i, a]:.4g} m/s (from sample {i - 1}) exceeds '
                      f'the replay speed limit {limits.max_speed:g} m/s'),
        (np.abs(acc) > limits.max_acceleration, acc_message),
    )
    first = None
    for bad, message in checks:
        rows = np.flatnonzero(bad.any(axis=1))
        if len(rows) and (first is None or rows[0] < first[0]):
            i = int(rows[0])
            first = (i, message(i, int(np.flatnonzero(bad[i])[0])))
    if first is not None:
        i, message = first
        when = f't = {t[i] - t[0]:.4f} s into it' if np.isfinite(t[i] - t[0]) else 't not finite'
        raise ValueError(f'trajectory refused at sample {i} of {n} ({when}): {message}')


def check_ease_in(start_position, trajectory_start, duration: float, limits: TrajectoryLimits,
                  period: float = 0.0) -> None:
    """The minimum-jerk ease-in of `duration` to the trajectory start (sampled every period, as
    build_replay_plan does) must respect the speed limit too."""
    moving = (max(int(round(duration / period)), 2) - 1) * period if period > 0 else duration
    distance = np.abs(np.asarray(trajectory_start, float) - np.asarray(start_position, float))
    peak = MINIMUM_JERK_PEAK_SPEED * distance / max(moving, 1e-12)
    if np.any(peak > limits.max_speed):
        a = int(np.argmax(peak))
        raise ValueError(
            f'ease-in of {duration:g} s to the trajectory start needs a speed {POSITION_AXES[a]} of '
            f'{peak[a]:.4g} m/s ({distance[a]:.4g} m away), above the replay speed limit '
            f'{limits.max_speed:g} m/s: give a longer ease_in_duration (at least '
            f'{MINIMUM_JERK_PEAK_SPEED * distance[a] / limits.max_speed + period:.3g} s)')


def minimum_jerk(start, goal, n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, max(n, 2))[:, None]
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    return np.asarray(start)[None, :] + blend * (np.asarray(goal) - np.asarray(start))[None, :]


@dataclass
class ReplayPlan:
    position: np.ndarray        # (N, 3) virtual leader position per control period
    velocity: np.ndarray        # (N, 3)
    force: np.ndarray           # (N, 3) virtual leader external force
    trajectory_start: int       # first index of the saved trajectory
    trajectory_end: int         # one past its last index
    index: int = 0
    # the latest error only ([] before the first, for feedback): a list per period would hold
    # ~0.35 kB a sample, 1.2 GB over an hour's replay; rms_errors() uses the sums below
    position_error: list = field(default_factory=list)
    force_error: list = field(default_factory=list)
    errors_recorded: int = 0              # trajectory samples record_error() summed
    squared_position_error: np.ndarray = field(default_factory=lambda: np.zeros(3))
    squared_force_error: np.ndarray = field(default_factory=lambda: np.zeros(3))
    reference: np.ndarray | None = None   # the position limited_sample() last gave
    limited_periods: int = 0              # periods limited_sample() slowed the reference in
    enveloped_periods: int = 0            # periods the controller's envelope limited the force in

    def __len__(self) -> int:
        return len(self.position)

    @property
    def done(self) -> bool:
        return self.index >= len(self)

    @property
    def progress(self) -> float:
        span = self.trajectory_end - self.trajectory_start
        return float(np.clip((self.index - self.trajectory_start) / span, 0.0, 1.0))

    @property
    def in_trajectory(self) -> bool:
        return self.trajectory_start <= self.index < self.trajectory_end

    def sample(self):
        i = min(self.index, len(self) - 1)
        return self.position[i], self.velocity[i], self.force[i]

    def limited_sample(self, max_speed: float, period: float):
        """sample() as the follower is given it: the reference position moves at most
        max_speed * period per axis from the last one given (it falls behind the plan and
        catches up at max_speed), and its velocity is at most max_speed. Exactly sample() while
        the plan keeps to that, as a validated plan does unless the limit was lowered since."""
        p, v, f = self.sample()
        previous = p if self.reference is None else self.reference
        step = max_speed * period
        delta = p - previous
        slowed = np.abs(delta) > step * (1 + 1e-9)   # a validated plan sits at the limit at most
        if not (slowed.any() or (np.abs(v) > max_speed * (1 + 1e-9)).any()):
            self.reference = p
            return p, v, f
        self.limited_periods += 1
        p = np.where(slowed, previous + np.clip(delta, -step, step), p)
        v = np.where(slowed, np.sign(delta) * max_speed, np.clip(v, -max_speed, max_speed))
        self.reference = p
        return p, v, f

    def advance(self) -> None:
        """On to the next control period's sample."""
        self.index += 1

    def interrupt(self) -> None:
        """Stop now (e-stop, watchdog): no more samples, the trajectory ends here."""
        self.trajectory_end = min(self.trajectory_end, self.index)
        self.index = len(self)

    def record_error(self, follower_position, follower_force) -> None:
        """Sum the squared error of this trajectory sample (constant memory, however long the
        replay) and keep it as the latest."""
        if self.in_trajectory:
            p, _, f = self.sample()
            position = np.asarray(follower_position, dtype=float) - p
            force = np.asarray(follower_force, dtype=float) + f
            self.position_error[:] = [position]
            self.force_error[:] = [force]
            self.squared_position_error += position * position
            self.squared_force_error += force * force
            self.errors_recorded += 1

    def rms_errors(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.errors_recorded:
            return np.zeros(3), np.zeros(3)
        return (np.sqrt(self.squared_position_error / self.errors_recorded),
                np.sqrt(self.squared_force_error / self.errors_recorded))

    def abort_from(self, position, period: float, lift: float, settle: float,
                   limits: TrajectoryLimits | None = None) -> None:
        """Cancel: replace what is left by an ease-out from `position`. With limits it is held
        to them as every move the controller makes itself is (check_generated): it starts from
        `position` brought inside the workspace, lifts at most to the workspace top, and if it
        still breaks the envelope (limits lowered live) the reference holds where it is."""
        if limits is not None:
            position = np.clip(np.asarray(position, float), limits.workspace_min,
                               limits.workspace_max)
            lift = float(np.clip(lift, 0.0, limits.workspace_max[2] - position[2]))
        tail = _ease_out(position, period, lift, settle)
        if limits is not None:
            try:
                check_generated(tail[0], period, limits, 'the cancel ease-out')
            except ValueError:
                tail = _ease_out(position, period, 0.0, settle)
        keep = self.index
        self.position = np.concatenate([self.position[:keep], tail[0]])
        self.velocity = np.concatenate([self.velocity[:keep], tail[1]])
        self.force = np.concatenate([self.force[:keep], tail[2]])
        self.trajectory_end = min(self.trajectory_end, keep)


def _ease_out(position, period, lift, settle):
    position = np.asarray(position, float)
    lifted = position + np.array([0.0, 0.0, lift])
    n_lift = int(round(settle / period))
    pos = np.concatenate([minimum_jerk(position, lifted, n_lift),
                          np.repeat(lifted[None, :], n_lift, axis=0)])
    vel = np.gradient(pos, period, axis=0)
    return pos, vel, np.zeros_like(pos)


def check_generated(position, period: float, limits: TrajectoryLimits, what: str) -> None:
    """A move the controller makes itself (ease-in, ease-out, cancel lift), sampled every period,
    is held to the envelope a replayed trajectory is: workspace, speed and acceleration
    (check_trajectory; it applies no force). ValueError naming `what` and the first offending
    sample."""
    position = np.asarray(position, float)
    t = np.arange(len(position)) * period
    try:
        check_trajectory(Motion(t, position, np.zeros_like(position)), limits)
    except ValueError as error:
        raise ValueError(f'{what}: {error}') from None


def prepare_trajectory(motion: Motion, period: float,
                       limits: TrajectoryLimits | None = None) -> Motion:
    """The saved trajectory as a replay plays it: checked against limits (check_trajectory),
    resampled to one sample per control period. The costly part of a plan (it is linear in the
    trajectory's length): the controller runs it off its executor."""
    if limits is not None:
        check_trajectory(motion, limits)
    if len(motion) < 2 or not motion.is_finite():
        raise ValueError('trajectory needs at least 2 finite samples')
    return motion.resampled(1.0 / period)


def build_replay_plan(motion: Motion, start_position, period: float, ease_in: float = 1.0,
                      lift: float = 0.01, settle: float = 0.3,
                      limits: TrajectoryLimits | None = None, *,
                      prepared: bool = False) -> ReplayPlan:
    """The plan of a replay; with limits, the trajectory is checked first (check_trajectory),
    the ease-out lift stops at the workspace top, and the ease-in and ease-out the plan adds are
    held to the same envelope (check_ease_in, check_generated; the ease-in may start outside the
    workspace, where the follower is, and only moves inwards). prepared: `motion` is
    prepare_trajectory()'s result already."""
    saved = motion if prepared else prepare_trajectory(motion, period, limits)
    n_in = max(int(round(ease_in / period)), 2)
    ease_pos = minimum_jerk(start_position, saved.position[0], n_in)
    if limits is not None:
        check_ease_in(start_position, saved.position[0], ease_in, limits, period)
        start = np.asarray(start_position, float)
        check_generated(ease_pos, period, replace(
            limits, workspace_min=np.minimum(limits.workspace_min, start),
            workspace_max=np.maximum(limits.workspace_max, start)), 'the ease-in')
        lift = float(np.clip(lift, 0.0, max(limits.workspace_max[2] - saved.position[-1, 2], 0.0)))
    ease_vel = np.gradient(ease_pos, period, axis=0)
    traj_vel = np.gradient(saved.position, period, axis=0)
    out_pos, out_vel, out_force = _ease_out(saved.position[-1], period, lift, settle)
    if limits is not None:
        check_generated(out_pos, period, limits, 'the ease-out')
    return ReplayPlan(
        position=np.concatenate([ease_pos, saved.position, out_pos]),
        velocity=np.concatenate([ease_vel, traj_vel, out_vel]),
        force=np.concatenate([np.zeros_like(ease_pos), saved.force, out_force]),
        trajectory_start=n_in, trajectory_end=n_in + len(saved))
