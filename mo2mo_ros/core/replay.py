"""Motion-copy replay plan (ROS-free): a saved leader motion as a per-period virtual leader.

The plan eases in from the follower's pose to the trajectory start (minimum-jerk, no force),
plays the saved leader position/velocity/force one sample per control period, then eases out:
it lifts the brush and ends at rest with zero force, so a replay never stops pressed on paper.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mo2mo_ros.core.motion import Motion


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
    position_error: list = field(default_factory=list)  # per trajectory sample
    force_error: list = field(default_factory=list)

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

    def advance(self) -> None:
        """On to the next control period's sample."""
        self.index += 1

    def interrupt(self) -> None:
        """Stop now (e-stop, watchdog): no more samples, the trajectory ends here."""
        self.trajectory_end = min(self.trajectory_end, self.index)
        self.index = len(self)

    def record_error(self, follower_position, follower_force) -> None:
        if self.in_trajectory:
            p, _, f = self.sample()
            self.position_error.append(np.asarray(follower_position) - p)
            self.force_error.append(np.asarray(follower_force) + f)

    def rms_errors(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.position_error:
            return np.zeros(3), np.zeros(3)
        return (np.sqrt(np.mean(np.square(self.position_error), axis=0)),
                np.sqrt(np.mean(np.square(self.force_error), axis=0)))

    def abort_from(self, position, period: float, lift: float, settle: float) -> None:
        """Cancel: replace what is left by an ease-out from `position`."""
        tail = _ease_out(position, period, lift, settle)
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


def build_replay_plan(motion: Motion, start_position, period: float, ease_in: float = 1.0,
                      lift: float = 0.01, settle: float = 0.3) -> ReplayPlan:
    if len(motion) < 2 or not motion.is_finite():
        raise ValueError('trajectory needs at least 2 finite samples')
    saved = motion.resampled(1.0 / period)
    n_in = max(int(round(ease_in / period)), 2)
    ease_pos = minimum_jerk(start_position, saved.position[0], n_in)
    ease_vel = np.gradient(ease_pos, period, axis=0)
    traj_vel = np.gradient(saved.position, period, axis=0)
    out_pos, out_vel, out_force = _ease_out(saved.position[-1], period, lift, settle)
    return ReplayPlan(
        position=np.concatenate([ease_pos, saved.position, out_pos]),
        velocity=np.concatenate([ease_vel, traj_vel, out_vel]),
        force=np.concatenate([np.zeros_like(ease_pos), saved.force, out_force]),
        trajectory_start=n_in, trajectory_end=n_in + len(saved))
