"""The skill card's figure (plot_card): the strokes of each label side by side, coloured by the
ending recognised. The one module of the room that imports matplotlib."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .card import SkillCard


#: Colours of the recognised endings in plot_card (as plots.plot_character_preview's).
ENDING_COLOURS = {'tome': (0.15, 0.3, 0.85), 'hane': (0.1, 0.6, 0.2), 'harai': (0.85, 0.1, 0.1)}


def plot_card(card: SkillCard, path, trials: int = 2, title: str | None = None) -> Path:
    """The figure a teacher reads: the x-y strokes of each label side by side (one column per
    label, up to `trials` rows), each stroke drawn where the brush is on the paper with its width
    following the down-force and its colour the ending recognised; at each lift a tick (right)
    or a cross (wrong) against the character's ending for that stroke, a stroke found but
    matched to none drawn dashed, and the stroke number at its start. Titles give the label's
    ending-right and one-contact rates."""
    from ..core.plots import plt, _save
    from matplotlib.collections import LineCollection
    labels = list(card.labels)
    rows = max(1, min(trials, max(len(c.writings) for c in card.labels.values())))
    fig, axes = plt.subplots(rows, len(labels), figsize=(4.2 * len(labels), 4.2 * rows + 0.6),
                             squeeze=False)
    spans = []
    for c in card.labels.values():
        for w in c.writings[:rows]:
            if w.contact.any():
                xy = w.motion.position[w.contact, :2] * 1e3
                spans.append(xy.max(axis=0) - xy.min(axis=0))
    half = 0.5 * float(np.max(spans)) + 4.0 if spans else 50.0
    for col, label in enumerate(labels):
        c = card.labels[label]
        for row in range(rows):
            ax = axes[row, col]
            ax.set_aspect('equal')
            ax.set_xticks([])
            ax.set_yticks([])
            if row >= len(c.writings):
                ax.axis('off')
                continue
            w = c.writings[row]
            xy = w.motion.position[:, :2] * 1e3
            if w.contact.any():
                centre = 0.5 * (xy[w.contact].max(axis=0) + xy[w.contact].min(axis=0))
            else:
                centre = xy.mean(axis=0)
            for n, s in enumerate(w.strokes):
                colour = ENDING_COLOURS[s.ending]
                for a, b in s.contacts:
                    seg = np.stack([xy[a:b - 1], xy[a + 1:b]], axis=1)
                    widths = 0.8 + 2.2 * np.clip(w.pressure[a:b - 1], 0, 3)
                    ax.add_collection(LineCollection(
                        seg, colors=[colour], linewidths=widths, capstyle='round',
                        linestyles='solid' if s.spec_index is not None else 'dashed'))
                if len(s.contacts) > 1:   # a lift mid-stroke: mark where it happened
                    for a, _ in s.contacts[1:]:
                        ax.plot(*xy[a], 'o', mfc='none', mec='k', ms=6)
                end = xy[s.end - 1]
                if s.spec_index is not None:
                    right = s.ending == card.character.strokes[s.spec_index].ending
                    ax.plot(*end, marker='$\\checkmark$' if right else 'X', ms=11,
                            color='k' if right else (0.85, 0.0, 0.0))
                ax.annotate(str((s.spec_index if s.spec_index is not None else n) + 1),
                            xy[s.start], xytext=(-8, 4), textcoords='offset points', fontsize=8)
            ax.set_xlim(centre[0] - half, centre[0] + half)
            ax.set_ylim(centre[1] - half, centre[1] + half)
            right = [s.spec_index is not None and
                     s.ending == card.character.strokes[s.spec_index].ending for s in w.strokes]
            trial = w.motion.labels.get('bag') or w.motion.labels.get('trial', row)
            ax.set_title(f'{label}: {trial}\nendings {sum(right)}/{len(card.character.strokes)} '
                         f'right, {len(w.strokes)} strokes found', fontsize=9)
    for ending, colour in ENDING_COLOURS.items():
        axes[0, 0].plot([], [], color=colour, lw=3, label=f'recognised {ending}')
    axes[0, 0].plot([], [], marker='$\\checkmark$', ls='', color='k', label='right ending')
    axes[0, 0].plot([], [], 'X', color=(0.85, 0, 0), label='wrong ending')
    axes[0, 0].plot([], [], 'o', mfc='none', mec='k', label='lift mid-stroke')
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc='lower center',
               ncol=8, fontsize=8, frameon=False)
    expected = ', '.join(f'{k + 1} {s.ending}' for k, s in enumerate(card.character.strokes))
    fig.suptitle(title or f'{card.character.name}: strokes by the ending recognised '
                 f'(character: {expected})', fontsize=10)
    fig.tight_layout(rect=(0, 0.04, 1, 1 - 0.35 / (4.2 * rows + 0.6)))
    return _save(fig, path)
