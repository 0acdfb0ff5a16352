"""Synthetic calligraphy demonstrations for GAN tests and the benchmark (no recorded data needed).

One "character" is a phase s in [0, 1] mapped to a path in xy with three pen-down strokes.
A brush pressed d metres into the paper (surface z = 0) feels Fz = STIFFNESS * d upwards and a
friction force opposing its xy velocity. The two skills differ the way the paper describes:

* expert: brisk, even pace; pressure that swells and releases within each stroke (tome, harai);
* non-expert: slower and unevenly paced (a monotone time warp), a hand tremor in xy, and a
  flatter, weaker pressure.

Each trial draws small variations from its own seed, so trials of one skill differ a little.
"""
from __future__ import annotations

import numpy as np

from mo2mo_ros.core.motion import Motion

STIFFNESS = 1000.0   # N/m of paper + brush
FRICTION = 0.3       # Coulomb coefficient paper / brush
LIFT = 0.01          # m above the paper between strokes
STROKES = ((0.05, 0.30), (0.40, 0.62), (0.72, 0.95))   # pen-down phase intervals


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _pen_down(s, edge=0.03):
    down = np.zeros_like(s)
    for start, end in STROKES:
        down = np.maximum(down, _smoothstep((s - start) / edge) * _smoothstep((end - s) / edge))
    return down


def _stroke_phase(s):
    """Position 0..1 inside the current stroke (0 outside strokes)."""
    phase = np.zeros_like(s)
    for start, end in STROKES:
        inside = (s >= start) & (s <= end)
        phase[inside] = (s[inside] - start) / (end - start)
    return phase


def calligraphy_motion(skill: str, trial: int, duration_s: float, rate_hz: float = 100.0,
                       seed: int = 0) -> Motion:
    rng = np.random.default_rng([seed, trial, 0 if skill == 'expert' else 1])
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    u = np.linspace(0.0, 1.0, n)
    if skill == 'expert':
        s = u + rng.uniform(-0.02, 0.02) * np.sin(np.pi * u)
    else:
        # uneven pace: hesitations and rushes, still monotone with fixed ends
        a, b = rng.uniform(0.05, 0.09), rng.uniform(0.02, 0.04)
        s = u + a * np.sin(np.pi * u) * np.sin(2 * np.pi * u) + b * np.sin(3 * np.pi * u) / 3
    scale = 1.0 + rng.uniform(-0.03, 0.03)
    x = scale * (0.06 * s + 0.015 * np.sin(2 * np.pi * 1.5 * s))
    y = scale * (0.04 * np.sin(2 * np.pi * s) + 0.01 * np.cos(2 * np.pi * 3 * s))
    if skill != 'expert':
        tremor = 0.0005 * np.sin(2 * np.pi * rng.uniform(6, 9) * t + rng.uniform(0, 6.28))
        x, y = x + tremor, y + 0.7 * tremor

    down, phase = _pen_down(s), _stroke_phase(s)
    if skill == 'expert':
        # heavy entry (tome), light middle, pressed-then-released exit (harai)
        depth = 0.003 * (0.55 + 0.45 * np.cos(2 * np.pi * phase) ** 2) * (1 - 0.5 * phase ** 4)
        depth *= 1.0 + rng.uniform(-0.05, 0.05)
    else:
        depth = np.full(n, 0.0016) * (1.0 + rng.uniform(-0.1, 0.1))
        depth += 0.0002 * rng.standard_normal(n).cumsum() / np.sqrt(n)
    depth = np.clip(depth, 0.0, None) * down
    z = -depth + LIFT * (1 - down)
    fz = STIFFNESS * depth
    vx, vy = np.gradient(x, t), np.gradient(y, t)
    speed = np.hypot(vx, vy) + 1e-6
    fx, fy = -FRICTION * fz * vx / speed, -FRICTION * fz * vy / speed
    noise = 0.02 * rng.standard_normal((n, 3))   # force sensor noise [N]
    return Motion(t, np.column_stack([x, y, z]), np.column_stack([fx, fy, fz]) + noise,
                  {'skill': skill, 'task': 'synthetic-character', 'trial': str(trial)})


def demonstrations(n_expert: int, n_non_expert: int, expert_s: float, seed: int = 0,
                   slowdown: float = 1.3, rate_hz: float = 100.0):
    """(experts, non_experts): non-expert trials last `slowdown` times longer."""
    experts = [calligraphy_motion('expert', k, expert_s, rate_hz, seed) for k in range(n_expert)]
    non_experts = [calligraphy_motion('non-expert', k, expert_s * slowdown, rate_hz, seed)
               for k in range(n_non_expert)]
    return experts, non_experts
