"""The skill card: every trial of each label analysed and measured by every metric, summarised
per label and per character stroke against a reference label (skill_card), and written as
markdown (format_card). Its figure is plot.py's. ROS-free."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..characters import ENDINGS, Character, find_character
from .analysis import analyse
from .endings import EndingParams
from .metrics import METRICS, Metric, pressure_profile, writing_metrics
from .strokes import SegmentationParams


def _summarise(metric_: Metric, per_trial: list) -> float:
    if metric_.per == 'writing':
        values = np.array(per_trial, float)
    elif metric_.summary == 'per_trial':
        values = np.array([np.nansum(v) for v in per_trial], float)
    else:
        values = np.array([x for v in per_trial for x in v], float)
        if metric_.summary == 'rate':
            values = 100.0 * values
    values = values[np.isfinite(values)]
    return float(values.mean()) if len(values) else float('nan')


@dataclass
class LabelCard:
    """The card of one label: its trials analysed, per-trial metrics and their summary."""
    label: str
    writings: list                      # [Writing]
    trials: list                        # [writing_metrics dict] per trial
    summary: dict                       # {metric key: value} (see Metric.summary)
    versus: dict                        # {metric key: ratio or difference to the reference}
    per_stroke: list                    # per character stroke: {metric key: value, 'endings': {}}


@dataclass
class SkillCard:
    character: Character
    reference_label: str | None
    labels: dict                        # {label: LabelCard} in the order given

    def as_dict(self) -> dict:
        """Plain data for JSON: per label the summary, the versus columns and the per-stroke
        rows, plus per trial the strokes found with their recognised endings."""
        return {
            'character': self.character.name, 'glyph': self.character.glyph,
            'reference_label': self.reference_label,
            'strokes': [{'name': s.name, 'ending': s.ending} for s in self.character.strokes],
            'labels': {label: {
                'summary': card.summary, 'versus': card.versus, 'per_stroke': card.per_stroke,
                'trials': [{'bag': str(w.motion.labels.get('bag', '')),
                            'strokes': [{'ending': s.ending, 'spec_index': s.spec_index,
                                         'contacts': len(s.contacts),
                                         **{k: float(v) for k, v in s.ending_features.items()}}
                                        for s in w.strokes]}
                           for w in card.writings]}
                for label, card in self.labels.items()}}


def skill_card(motions: dict, character, reference_label: str | None = None,
               params: SegmentationParams | None = None,
               ending_params: EndingParams | None = None) -> SkillCard:
    """The skill card of one character: motions {label: [Motion]} (e.g. 'non-expert',
    'generated', 'counterpart'), each trial analysed (analyse) and measured by every metric
    (METRICS), summarised per label and per character stroke; reference_label (default: none)
    gives the pressure-shape reference and the 'versus' columns (ratio or difference, as each
    metric says), the issue's relative targets: duration within 15 %, jerk within 1.5x, blots
    no more than the reference's."""
    character = character if isinstance(character, Character) else find_character(character)
    if reference_label is not None and reference_label not in motions:
        raise KeyError(f'reference label {reference_label!r} not among {list(motions)}')
    analysed = {label: [analyse(m, character, params, ending_params) for m in ms]
                for label, ms in motions.items()}
    context = {}
    if reference_label is not None:
        profiles = {}   # spec index -> [(writing id, profile)]
        for w in analysed[reference_label]:
            for k, s in w.matched().items():
                profiles.setdefault(k, []).append((id(w), pressure_profile(w, s)))

        def reference_for(k):
            def mean_without(own_id):
                rest = [p for i, p in profiles[k] if i != own_id and np.isfinite(p).all()]
                return np.mean(rest, axis=0) if rest else None
            return mean_without
        context['reference_profiles'] = {k: reference_for(k) for k in profiles}
    cards = {}
    for label, writings in analysed.items():
        trials = [writing_metrics(w, context) for w in writings]
        summary = {key: _summarise(m, [t[key] for t in trials]) for key, m in METRICS.items()}
        per_stroke = []
        for k, spec in enumerate(character.strokes):
            row = {'name': spec.name, 'ending': spec.ending,
                   'endings': {e: 0 for e in ENDINGS + ('missing',)}}
            for w in writings:
                s = w.matched().get(k)
                row['endings'][s.ending if s else 'missing'] += 1
            for key, m in METRICS.items():
                if m.per == 'stroke':
                    values = np.array([t[key][k] for t in trials], float)
                    values = values[np.isfinite(values)]
                    scale = 100.0 if m.summary == 'rate' else 1.0
                    row[key] = float(values.mean() * scale) if len(values) else float('nan')
            per_stroke.append(row)
        cards[label] = LabelCard(label, writings, trials, summary, {}, per_stroke)
    if reference_label is not None:
        ref = cards[reference_label].summary
        for card in cards.values():
            for key, m in METRICS.items():
                if m.versus == 'ratio':
                    card.versus[key] = (card.summary[key] / ref[key] if ref[key] else float('nan'))
                elif m.versus == 'difference':
                    card.versus[key] = card.summary[key] - ref[key]
    return SkillCard(character, reference_label, cards)


# ----------------------------------------------------------------------------------------------
# 6. Table and figure
# ----------------------------------------------------------------------------------------------

def _fmt(m: Metric, value: float) -> str:
    return '-' if value is None or not np.isfinite(value) else m.fmt.format(value)


def format_card(card: SkillCard) -> str:
    """The card as markdown: one row per label (its rates and means), the 'versus' columns
    against the reference label, then one row per character stroke and label."""
    ref = card.reference_label
    keys = [k for k in METRICS if k != 'stroke_duration_s']
    head = ['label', 'trials'] + [f'{METRICS[k].title}' + (f' [{METRICS[k].unit}]'
                                                           if METRICS[k].unit else '')
                                  for k in keys]
    versus = [k for k in METRICS if METRICS[k].versus] if ref else []
    head += [f'{METRICS[k].title} {"/" if METRICS[k].versus == "ratio" else "-"} {ref}'
             for k in versus]
    lines = [f'Skill card of `{card.character.name}` ({len(card.character.strokes)} strokes: '
             + ', '.join(s.ending for s in card.character.strokes) + ')'
             + (f'; reference: {ref}' if ref else ''), '',
             '| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for label, c in card.labels.items():
        cells = [label, str(len(c.writings))] + [_fmt(METRICS[k], c.summary[k]) for k in keys]
        cells += [('-' if not np.isfinite(c.versus.get(k, np.nan)) else
                   f'{c.versus[k]:.2f}' if METRICS[k].versus == 'ratio' else
                   f'{c.versus[k]:+.2f}') for k in versus]
        lines.append('| ' + ' | '.join(cells) + ' |')
    stroke_keys = [k for k, m in METRICS.items() if m.per == 'stroke']
    lines += ['', '| stroke | ending | label | recognised | '
              + ' | '.join(METRICS[k].title for k in stroke_keys) + ' |',
              '|' + '---|' * (4 + len(stroke_keys))]
    for k, spec in enumerate(card.character.strokes):
        for label, c in card.labels.items():
            row = c.per_stroke[k]
            seen = ', '.join(f'{e} {n}' for e, n in row['endings'].items() if n)
            lines.append(f'| {k + 1} {spec.name} | {spec.ending} | {label} | {seen} | '
                         + ' | '.join(_fmt(METRICS[key], row[key]) for key in stroke_keys) + ' |')
    return '\n'.join(lines) + '\n'
