"""The ink a writing leaves: render brush calligraphy from the follower's tip path and pressure.

The paper judges skill by the written character (its Figs. 7, 8 and 13), so the report shows the
ink, not only curves. The brush model is deliberately simple and physical in its trends:
  * ink only where the brush touches the paper: Fz above a contact threshold (the paper pushes up);
  * the brush spreads under load: footprint width = width_base + width_per_newton * Fz, capped;
  * more force squeezes more ink out: darker; a fast brush deposits less per length: lighter
    (the dry streaks, kasure, of a quick harai);
  * the footprint is a round body with the bristle tip trailing to the upper left, the way a
    brush held upright and slanted by a right-handed writer lands, so stroke starts look angled.
Overlapping footprints take the darker value (a wet stroke does not get darker by re-passing).
Output: a PNG on white paper, 1:1 aspect in metres, y up (the robot frame's y).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

INK_RGB = np.array([18.0, 16.0, 22.0])   # sumi: almost black, slightly warm-blue
PAPER_RGB = np.array([255.0, 255.0, 255.0])


def _as_motion(motion_or_plan):
    # A HandPlan renders as its ideal follower motion (kept duck-typed: no import cycle).
    return motion_or_plan.as_ideal_motion() if hasattr(motion_or_plan, 'as_ideal_motion') \
        else motion_or_plan


def default_extent(motion, area_m: float = 0.10, contact_threshold_n: float = 0.1,
                   origin=None):
    """(xmin, xmax, ymin, ymax): a square of side area_m around origin, else around the inked
    part of the motion, grown when the ink does not fit."""
    m = _as_motion(motion)
    contact = m.force[:, 2] > contact_threshold_n
    pts = m.position[contact, :2] if contact.any() else m.position[:, :2]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = np.asarray(origin, float) if origin is not None else 0.5 * (lo + hi)
    half = max(0.5 * area_m, float(np.max(np.maximum(hi - centre, centre - lo))) + 0.01)
    return (centre[0] - half, centre[0] + half, centre[1] - half, centre[1] + half)


def render_calligraphy(motion, path_png, *, contact_threshold_n: float = 0.1,
                       width_base_m: float = 0.0012, width_per_newton_m: float = 0.0015,
                       width_max_m: float = 0.009, ink_saturation_n: float = 2.5,
                       dry_speed_mps: float = 0.25, extent=None, origin=None,
                       area_m: float = 0.10, pixels_per_m: float = 6000.0,
                       seed: int = 0) -> Path:
    """Render the ink of `motion` (a Motion, or a HandPlan as its ideal follower) into path_png.

    Width [m] = min(width_base_m + width_per_newton_m * Fz, width_max_m) wherever
    Fz > contact_threshold_n. Ink density rises from 0.55 to 1 as Fz goes to ink_saturation_n and
    falls with brush speed (down to 60 % at dry_speed_mps). `extent` (xmin, xmax, ymin, ymax) [m]
    fixes the view (default: default_extent()); pixels_per_m sets the resolution. The paper grain
    texture is seeded: the same motion always gives the same image. Returns the path written.
    """
    m = _as_motion(motion)
    xmin, xmax, ymin, ymax = extent or default_extent(m, area_m, contact_threshold_n, origin)
    width_px = max(8, int(round((xmax - xmin) * pixels_per_m)))
    height_px = max(8, int(round((ymax - ymin) * pixels_per_m)))
    density = np.zeros((height_px, width_px))

    fz = m.force[:, 2]
    xy = m.position[:, :2]
    t = m.t
    contact = fz > contact_threshold_n
    # per-sample brush speed (for the dry-brush lightening)
    speed = (np.linalg.norm(np.gradient(xy, t, axis=0), axis=1) if len(t) > 1
             else np.zeros(len(t)))

    # Stamps: every contact sample, plus interpolated ones where samples lie further apart than a
    # fraction of the narrowest footprint (low-rate motions such as the GAN's 100 Hz output).
    step_m = 0.2 * width_base_m
    stamps = []
    idx = np.flatnonzero(contact)
    for k in idx:
        stamps.append((xy[k], fz[k], speed[k]))
        if k + 1 < len(t) and contact[k + 1]:
            gap = float(np.linalg.norm(xy[k + 1] - xy[k]))
            n_sub = int(gap // step_m)
            for j in range(1, n_sub + 1):
                a = j / (n_sub + 1)
                stamps.append(((1 - a) * xy[k] + a * xy[k + 1], (1 - a) * fz[k] + a * fz[k + 1],
                               (1 - a) * speed[k] + a * speed[k + 1]))

    tip_dir = np.array([-np.sqrt(0.5), np.sqrt(0.5)])   # bristle tip trails to the upper left
    for p, f, v in stamps:
        width = min(width_base_m + width_per_newton_m * max(f, 0.0), width_max_m)
        radius_px = 0.5 * width * pixels_per_m
        ink = 0.55 + 0.45 * min(max(f, 0.0) / ink_saturation_n, 1.0)
        ink *= 1.0 - 0.4 * min(v / dry_speed_mps, 1.0)
        col = (p[0] - xmin) * pixels_per_m
        row = (ymax - p[1]) * pixels_per_m            # y up: rows count down from the top
        tip = (col + tip_dir[0] * 0.5 * radius_px, row - tip_dir[1] * 0.5 * radius_px)
        for (c0, r0), rad in (((col, row), radius_px), (tip, 0.65 * radius_px)):
            _stamp_disc(density, c0, r0, rad, ink)

    # Paper grain: the ink soaks a little unevenly into the fibres.
    grain = np.random.default_rng(seed).random((height_px, width_px))
    density *= 1.0 - 0.12 * grain * (density > 0)
    rgb = PAPER_RGB + density[..., None] * (INK_RGB - PAPER_RGB)
    path_png = Path(path_png)
    path_png.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.clip(rgb, 0, 255).astype(np.uint8), 'RGB').save(path_png)
    return path_png


def _stamp_disc(density: np.ndarray, col: float, row: float, radius: float, ink: float):
    """density = max(density, ink x disc), with a one-pixel soft (anti-aliased) rim."""
    h, w = density.shape
    r = radius + 1.0
    c_lo, c_hi = max(int(col - r), 0), min(int(col + r) + 2, w)
    r_lo, r_hi = max(int(row - r), 0), min(int(row + r) + 2, h)
    if c_lo >= c_hi or r_lo >= r_hi:
        return
    cc, rr = np.meshgrid(np.arange(c_lo, c_hi) + 0.5, np.arange(r_lo, r_hi) + 0.5)
    dist = np.hypot(cc - col, rr - row)
    cover = np.clip(radius - dist + 0.5, 0.0, 1.0) * ink
    window = density[r_lo:r_hi, c_lo:c_hi]
    np.maximum(window, cover, out=window)


def ink_stats(path_png, darkness_threshold: float = 0.25) -> dict:
    """Measures of a rendered image: coverage (fraction of pixels darker than darkness_threshold,
    darkness 0 = paper, 1 = ink), mean_darkness of the inked pixels, and bbox_px (col0, row0,
    col1, row1) of the ink (None when blank)."""
    gray = np.asarray(Image.open(path_png).convert('L'), dtype=float)
    darkness = (255.0 - gray) / (255.0 - INK_RGB.mean())
    inked = darkness > darkness_threshold
    if not inked.any():
        return {'coverage': 0.0, 'mean_darkness': 0.0, 'bbox_px': None}
    rows, cols = np.nonzero(inked)
    return {'coverage': float(inked.mean()), 'mean_darkness': float(darkness[inked].mean()),
            'bbox_px': (int(cols.min()), int(rows.min()), int(cols.max()), int(rows.max()))}


def ink_coverage(path_png, darkness_threshold: float = 0.25) -> float:
    """Fraction of the image covered by ink (0 for a blank sheet)."""
    return ink_stats(path_png, darkness_threshold)['coverage']
