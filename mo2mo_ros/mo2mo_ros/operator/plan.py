"""What a plan is: the hand's planned path, timing and down-force (HandPlan) with where its strokes
lie (StrokeSpan), and what a trial was asked to write apart from how (TrialTask)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.motion import Motion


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
