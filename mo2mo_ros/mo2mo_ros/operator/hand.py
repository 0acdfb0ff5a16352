"""The synthetic hand on the leader: a spring-damper to the planned path plus the feed-forward
down-force,

    hand_force = K_h (p_plan - x) + D_h (v_plan - v) + [0, 0, -press_force_plan],

with x, v the leader's position and velocity. Under bilateral control the follower copies the
leader onto the paper, so at steady contact the paper pushes back with about press_force_plan."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .profiles import as_profile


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
        imp = as_profile(profile).impedance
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
