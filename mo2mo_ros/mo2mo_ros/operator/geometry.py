"""The shapes a plan is made of: stroke paths (centripetal Catmull-Rom splines, uniform in arc
length), the minimum-jerk and smoothstep profiles, and smooth random fields along a path."""
from __future__ import annotations

import numpy as np

# Arc-length step of the dense stroke paths: fine against the narrowest stroke detail (1 mm).
PATH_STEP_M = 5e-5


def min_jerk(n: int) -> np.ndarray:
    """n samples of the minimum-jerk profile from 0 (exclusive) to 1 (inclusive)."""
    tau = np.arange(1, n + 1) / n
    return 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5


def smoothstep(x) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def catmull_rom(points: np.ndarray, samples_per_segment: int = 60) -> np.ndarray:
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


def stroke_path(points_m: np.ndarray, corners: tuple):
    """Dense path of a stroke, uniform in arc length: (xy (M, 2), s (M,), corner arc lengths)."""
    pieces, start = [], 0
    for c in list(corners) + [len(points_m) - 1]:
        piece = catmull_rom(points_m[start:c + 1])
        pieces.append(piece if not pieces else piece[1:])
        start = c
    raw = np.vstack(pieces)
    seg = np.linalg.norm(np.diff(raw, axis=0), axis=1)
    s_raw = np.concatenate([[0.0], np.cumsum(seg)])
    length = s_raw[-1]
    s = np.linspace(0.0, length, max(2, int(np.ceil(length / PATH_STEP_M)) + 1))
    xy = np.stack([np.interp(s, s_raw, raw[:, 0]), np.interp(s, s_raw, raw[:, 1])], axis=1)
    # the corner's arc length: nearest raw sample to the corner point
    corner_s = [float(s_raw[np.argmin(np.linalg.norm(raw - points_m[c], axis=1))]) for c in corners]
    return xy, s, corner_s


def smooth_noise(rng, s: np.ndarray, wavelength: float, components: int = 4) -> np.ndarray:
    """Zero-mean, unit-variance smooth random field over s with features of about `wavelength`."""
    waves = wavelength * rng.uniform(0.6, 1.6, components)
    phases = rng.uniform(0, 2 * np.pi, components)
    amp = np.sqrt(2.0 / components)
    return amp * np.sum(np.sin(2 * np.pi * s[:, None] / waves + phases), axis=1)
