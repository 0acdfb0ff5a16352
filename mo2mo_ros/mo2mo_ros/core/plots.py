"""Report figures (matplotlib, Agg): waveforms (paper Fig. 9) and x-y paths with contact (Figs. 10-12).

Every function writes one image file and returns its path; nothing is shown on screen, so they run
headless in tests and in the pipeline. Motions are Motion objects (a HandPlan is drawn as its ideal
follower motion). Titles and names: keep them Latin (e.g. 'ei'); matplotlib's default font has no
CJK glyphs here.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from mo2mo_ros.core.names import AXES, FIGURE_UNITS, axis_label  # noqa: E402

#: Channel labels of the waveform figure, in Motion.channels() order, with the display scale.
_CHANNELS = tuple((axis_label(axis), FIGURE_UNITS[axis][1]) for axis in AXES)


def _as_motion(m):
    return m.as_ideal_motion() if hasattr(m, 'as_ideal_motion') else m


def _named(motions):
    """Accept {name: motion} or [(name, motion)] (or a bare list, named by index)."""
    if isinstance(motions, dict):
        items = list(motions.items())
    else:
        items = [(m if isinstance(m, tuple) else (f'motion {i}', m)) for i, m in enumerate(motions)]
    return [(str(name), _as_motion(m)) for name, m in items]


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return path


def plot_waveforms(motions, path, title: str | None = None, normalise_time: bool = True) -> Path:
    """x, y, z, Fx, Fy, Fz of several named motions on one figure, one axis per channel (paper
    Fig. 9). With normalise_time the time axis is t / duration in [0, 1], so a slow non-expert and
    a quick expert writing the same character line up stroke by stroke."""
    items = _named(motions)
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for name, m in items:
        t = m.t - m.t[0]
        if normalise_time and m.duration > 0:
            t = t / m.duration
        ch = m.channels()
        for k, (label, scale) in enumerate(_CHANNELS):
            ax = axes[k % 3, k // 3]
            ax.plot(t, ch[:, k] * scale, lw=1.0, label=name)
            ax.set_ylabel(label)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('normalised time t / T' if normalise_time else 'time [s]')
    axes[0, 0].legend(loc='best', fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _draw_xy(ax, m, contact_threshold_n: float, title: str | None):
    xy = m.position[:, :2] * 1e3
    contact = m.force[:, 2] > contact_threshold_n
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    # a segment is red when either end is in contact, so short contacts stay visible
    on = contact[:-1] | contact[1:]
    colours = np.where(on[:, None], np.array([[0.85, 0.1, 0.1, 1.0]]),
                       np.array([[0.15, 0.3, 0.85, 0.8]]))
    ax.add_collection(LineCollection(segments, colors=colours, linewidths=1.4))
    ax.set_aspect('equal', adjustable='box')
    ax.set_xlabel(axis_label('x'))
    ax.set_ylabel(axis_label('y'))
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    ax.plot([], [], color=(0.85, 0.1, 0.1), label=f'Fz > {contact_threshold_n:g} N')
    ax.plot([], [], color=(0.15, 0.3, 0.85), label='Fz below')
    ax.legend(loc='upper right', fontsize=7)


def _square_limits(axes, motions, margin_mm: float = 3.0):
    """One square view [mm] holding every motion's path, so shapes compare at the same scale."""
    xy = np.vstack([m.position[:, :2] for m in motions]) * 1e3
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + margin_mm
    for ax in axes:
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)


def plot_xy_trajectory(motion, path, title: str | None = None,
                       contact_threshold_n: float = 0.1) -> Path:
    """The brush path in the x-y plane, red where Fz > contact_threshold_n (writing) and blue
    elsewhere (pen-up travel and the round trip from rest), as the paper's Figs. 10-12."""
    m = _as_motion(motion)
    fig, ax = plt.subplots(figsize=(5, 5))
    _draw_xy(ax, m, contact_threshold_n, title)
    _square_limits([ax], [m])
    return _save(fig, path)


def plot_xy_trajectories(motions, path, title: str | None = None,
                         contact_threshold_n: float = 0.1) -> Path:
    """plot_xy_trajectory for several named motions side by side, on shared axes limits."""
    items = _named(motions)
    fig, axes = plt.subplots(1, len(items), figsize=(4.5 * len(items), 4.8),
                             sharex=True, sharey=True, squeeze=False)
    for ax, (name, m) in zip(axes[0], items):
        _draw_xy(ax, m, contact_threshold_n, name)
    _square_limits(axes[0], [m for _, m in items])
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


_ENDING_COLOURS = {'tome': (0.15, 0.3, 0.85), 'hane': (0.1, 0.6, 0.2), 'harai': (0.85, 0.1, 0.1)}


def plot_character_preview(character, plan, path, title: str | None = None) -> Path:
    """The planned strokes of a character: left, its control points and the spline through them
    (box units, y up), coloured by ending, numbered in stroke order, corners marked; right, one
    planned trial (a HandPlan) as the brush's pressure along the path (line width ~ down-force)."""
    fig, (ax, ax_plan) = plt.subplots(1, 2, figsize=(10, 5))
    from ..operator.geometry import stroke_path   # the operator's own spline, not a copy
    for number, spec in enumerate(character.strokes, 1):
        colour = _ENDING_COLOURS[spec.ending]
        xy, _, _ = stroke_path(spec.points, spec.corners)
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=2.5, solid_capstyle='round')
        ax.plot(*spec.points.T, '.', color='0.4', ms=4)
        if spec.corners:
            ax.plot(*spec.points[list(spec.corners)].T, 'kx', ms=6)
        ax.annotate(str(number), spec.points[0], xytext=(-9, 3), textcoords='offset points',
                    fontsize=9)
        ax.annotate('', xy[-1], xytext=xy[max(0, len(xy) - 40)],
                    arrowprops={'arrowstyle': '->', 'color': colour, 'lw': 1.5})
    for ending, colour in _ENDING_COLOURS.items():
        ax.plot([], [], color=colour, lw=2.5, label=ending)
    ax.plot([], [], 'kx', label='corner')
    ax.legend(loc='lower left', fontsize=8)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect('equal')
    ax.set_title('strokes in order, by ending')
    ax.grid(alpha=0.3)

    down = plan.pen_down & (plan.press_force > 0.05)
    xy = plan.position[:, :2] * 1e3
    segments = np.stack([xy[:-1], xy[1:]], axis=1)[down[:-1] & down[1:]]
    width = (0.5 * (plan.press_force[:-1] + plan.press_force[1:]))[down[:-1] & down[1:]]
    ax_plan.add_collection(LineCollection(segments, colors='k', linewidths=1.0 + 2.5 * width))
    ax_plan.plot(*xy[~plan.pen_down].T, ',', color=(0.15, 0.3, 0.85, 0.5))
    ax_plan.set_aspect('equal', adjustable='datalim')
    ax_plan.autoscale()
    ax_plan.set_xlabel(axis_label('x'))
    ax_plan.set_ylabel(axis_label('y'))
    ax_plan.set_title(f'one {plan.profile} trial (seed {plan.seed}): width ~ pressure')
    ax_plan.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_trials_overlaid(plans, path, title: str | None = None) -> Path:
    """Several planned trials of one profile (HandPlans) on one x-y axis, the brush path drawn
    where it is down, one colour per trial: how much a writer varies from trial to trial."""
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    for k, plan in enumerate(plans):
        xy = plan.position[:, :2] * 1e3
        masked = np.where(plan.pen_down[:, None], xy, np.nan)
        ax.plot(*masked.T, lw=1.2, color=plt.cm.tab10(k % 10), label=f'seed {plan.seed}')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel(axis_label('x'))
    ax.set_ylabel(axis_label('y'))
    ax.grid(alpha=0.3)
    ax.legend(loc='lower left', fontsize=7)
    if title:
        ax.set_title(title)
    return _save(fig, path)
