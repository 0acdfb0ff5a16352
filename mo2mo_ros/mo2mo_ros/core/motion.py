"""Motion: the time series of one robot's position and force, the unit every part exchanges.

A motion is what the motion-copying system saves for a robot each control period (the paper's
"position and force data"): the tool position x [m] and the external force f [N] on 3 axes.
Recorded bags, GAN windows, translated trajectories and evaluation all use this one type.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: [s] the control period's default, and so a recorded motion's sample period: one period for the
#: whole loop (robots, law, loop owner), set by the one parameter `control_period`
#: (config/control_period.yaml, read by every node of the loop; paper: 100 us). Here, in the
#: ground room, because robots/ and control/ both need it and control/ stands on robots/.
CONTROL_PERIOD = 1e-3


@dataclass
class Motion:
    t: np.ndarray          # (N,) [s], strictly increasing
    position: np.ndarray   # (N, 3) [m]
    force: np.ndarray      # (N, 3) [N], external force on the robot
    labels: dict = field(default_factory=dict)  # skill, task, trial, source ...

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float).reshape(-1)
        self.position = np.asarray(self.position, dtype=float).reshape(-1, 3)
        self.force = np.asarray(self.force, dtype=float).reshape(-1, 3)
        n = len(self.t)
        if self.position.shape[0] != n or self.force.shape[0] != n:
            raise ValueError(
                f'motion arrays disagree in length: t {n}, position {self.position.shape[0]}, '
                f'force {self.force.shape[0]}')
        if n > 1 and not np.all(np.diff(self.t) > 0):
            raise ValueError('motion time stamps must be strictly increasing')

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self) else 0.0

    def channels(self) -> np.ndarray:
        """(N, 6) array in core.names.AXES order."""
        return np.concatenate([self.position, self.force], axis=1)

    @classmethod
    def from_channels(cls, t, channels, labels=None) -> 'Motion':
        channels = np.asarray(channels, dtype=float)
        return cls(t, channels[:, :3], channels[:, 3:6], dict(labels or {}))

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.t).all() and np.isfinite(self.channels()).all())

    def resampled(self, rate_hz: float) -> 'Motion':
        """Linear interpolation onto a uniform grid at rate_hz starting at t[0]."""
        if len(self) < 2:
            raise ValueError('cannot resample a motion of fewer than 2 samples')
        n = int(np.floor(self.duration * rate_hz + 1e-9)) + 1
        return self.at_times(self.t[0] + np.arange(n) / rate_hz)

    def at_times(self, t) -> 'Motion':
        """Linear interpolation onto the time stamps t (held constant beyond either end)."""
        t = np.asarray(t, dtype=float)
        ch = np.stack([np.interp(t, self.t, c) for c in self.channels().T], axis=1)
        return Motion.from_channels(t, ch, self.labels)
