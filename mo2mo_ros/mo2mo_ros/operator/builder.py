"""The plan's timeline, built block by block at the plan rate: holds, moves in the air, moves
along a stroke path and lifts (PlanBuilder)."""
from __future__ import annotations

import numpy as np

from .geometry import min_jerk, smoothstep


class PlanBuilder:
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
    def last_xyz(self) -> np.ndarray:
        return np.array([*self.last_xy, self.last_z])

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
        self.add(self.last_xy, self.last_z, p0 + (p1 - p0) * smoothstep(np.arange(1, n + 1) / n))

    def move_to(self, xyz, duration: float):
        """Minimum-jerk move in the air (no down-force)."""
        n = self.samples(duration)
        a = min_jerk(n)[:, None]
        start = self.last_xyz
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
        rise = min_jerk(n_lift)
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
