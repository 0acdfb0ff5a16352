"""Scoring motions against the expert: the paper's Table II (DTW distance per axis to the
nearest expert trial, ratios to the non-expert's) and the paired reference (against the
counterpart of each trial, its floor and the share of the gap closed).

The library of `evaluate`, `transfer` and `demo` (each a command on it); ROS-free. The metric and
its targets are described in `evaluate` and `transfer`'s headers and docs/.
"""
from __future__ import annotations

from pathlib import Path
import warnings

import numpy as np
import yaml

from ..core.motion import Motion
from ..core.names import AXES, AXIS_LABELS, GENERATED, NON_EXPERT, SKILLS, profile_key
from ..evaluation import dtw
from ..translators import MotionTranslator
from ..translators.nearest_expert import NearestExpertCopy


#: Paper Table II (Tanaka & Katsura): DTW distance to the expert, calligraphy robot.
PAPER_TABLE_II = {
    'non-expert': {'x': 2.82, 'y': 1.60, 'z': 0.683, 'fx': 7.07, 'fy': 8.60, 'fz': 31.7},
    GENERATED: {'x': 2.02, 'y': 1.35, 'z': 0.589, 'fx': 9.95, 'fy': 9.45, 'fz': 35.0},
}
PAPER_RATIOS = {axis: PAPER_TABLE_II[GENERATED][axis] / PAPER_TABLE_II['non-expert'][axis]
                for axis in AXES}
TARGET_RATIO = 0.70
BASELINE = NON_EXPERT


def dtw_table(expert: Motion, candidates: dict, rate_hz: float | None = 100.0,
              window: int | None = None, baseline: str = BASELINE) -> dict:
    """Per-axis DTW distance of each candidate Motion to the expert, and ratios to `baseline`.

    Motions are resampled to rate_hz first (None: used as they are), because the distance sums
    over samples and so depends on the rate. Returns a JSON-ready dict:
    {'definition', 'rate_hz', 'axes', 'distances': {name: {axis: d}},
     'ratios': {name: {axis: d / d_baseline}} (when baseline is a candidate), 'paper': ...}.
    """
    def prepared(motion):
        return motion.resampled(rate_hz) if rate_hz else motion
    reference = prepared(expert)
    distances = {name: dtw.per_axis_distance(reference, prepared(m), AXES, window)
                 for name, m in candidates.items()}
    ratios = {}
    if baseline in distances:
        base = distances[baseline]
        ratios = {name: {axis: (d[axis] / base[axis] if base[axis] > 0 else float('inf'))
                         for axis in AXES}
                  for name, d in distances.items() if name != baseline}
    return {'definition': dtw.DEFINITION, 'rate_hz': rate_hz, 'axes': list(AXES),
            'distances': distances, 'ratios': ratios,
            'paper': {'distances': PAPER_TABLE_II, 'ratio_generated': PAPER_RATIOS},
            'target_ratio': TARGET_RATIO}


def mean_table(tables: list[dict]) -> dict:
    """Mean distance per candidate and axis over trials; ratios of the means."""
    names = list(tables[0]['distances'])
    distances = {name: {axis: float(np.mean([t['distances'][name][axis] for t in tables]))
                        for axis in AXES} for name in names}
    ratios = {}
    if BASELINE in distances:
        ratios = {name: {axis: d[axis] / distances[BASELINE][axis]
                         if distances[BASELINE][axis] > 0 else float('inf') for axis in AXES}
                  for name, d in distances.items() if name != BASELINE}
    return {**tables[0], 'distances': distances, 'ratios': ratios, 'trials': len(tables)}


def format_table(table: dict, title: str = '') -> str:
    names = list(table['distances'])
    ratio_names = list(table['ratios'])
    header = ['axis'] + names + [f'{n}/{BASELINE}' for n in ratio_names] \
        + ['paper NE', 'paper gen', 'paper ratio']
    rows = []
    for axis in AXES:
        row = [AXIS_LABELS[axis]]
        row += [f"{table['distances'][n][axis]:.4g}" for n in names]
        row += [f"{table['ratios'][n][axis]:.2f}" for n in ratio_names]
        row += [f"{PAPER_TABLE_II['non-expert'][axis]:.3g}",
                f"{PAPER_TABLE_II[GENERATED][axis]:.3g}", f'{PAPER_RATIOS[axis]:.2f}']
        rows.append(row)
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    lines = [title] if title else []
    lines.append('  '.join(h.rjust(w) for h, w in zip(header, widths)))
    lines.append('  '.join('-' * w for w in widths))
    lines += ['  '.join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    lines.append(f"({table['definition']}; motions at {table['rate_hz']} Hz; paper units differ, "
                 f"compare ratios)")
    if GENERATED in table['ratios']:
        worst = max(table['ratios'][GENERATED].values())
        verdict = 'met' if worst <= TARGET_RATIO else 'not met'
        lines.append(f'target generated/{BASELINE} <= {TARGET_RATIO} on every axis: {verdict} '
                     f'(worst {worst:.2f})')
    return '\n'.join(lines)


def mean_over_characters(means: dict) -> dict:
    """{candidate: {axis: mean ratio}} over {character: mean_table}, each character counting once
    (a candidate over the characters that have it)."""
    names = list(dict.fromkeys(n for table in means.values() for n in table['ratios']))
    return {name: {axis: float(np.mean([t['ratios'][name][axis] for t in means.values()
                                        if name in t['ratios']])) for axis in AXES}
            for name in names}


#: The former target of the paper metric (mean over the held-out set, and every character);
#: withdrawn by issue 18 (most of that distance is the trial's own task), still reported.
TARGET_MEAN, TARGET_EACH = 0.70, 0.85
#: Targets of the paired reference (issue 18): share of the gap closed, held-out mean / every
#: held-out character, on every axis.
TARGET_GAP_MEAN, TARGET_GAP_EACH = 0.6, 0.3
#: Training characters with fresh seeds: the judged translator closer to the counterpart than the
#: copied training expert on at least this share of the character-axes (issue 28: 27 of 30)
TARGET_CLOSER_THAN_COPY = 0.9
COPIED, UPPER = 'copied expert', 'trained on it'
#: The floor of the metric: another expert trial of the same character, aligned onto the input.
ANOTHER_EXPERT = 'another expert trial'
#: The floor of the paired metric: the second counterpart (another jitter seed) aligned onto the
#: input's timeline as the translations are (a translation that keeps the input's timeline
#: and wrote what an expert writes of this task could reach it), and as it was written. It is
#: ONE random expert trial of the task, not the best one: a share of the gap of 1 means "as close
#: as another expert trial", and an expert's ideal trial of the task (IDEAL_EXPERT) goes past it.
FLOOR = 'second counterpart'
FLOOR_AS_WRITTEN = 'second counterpart, as written'
#: The ceiling reference (a construction, not a translator): the counterpart's task planned with
#: the expert's systematic skill and every random skill term at zero (bench_transfer's
#: ideal_expert_profile). Its gap closed is above 1 where the floor is an ordinary expert trial.
IDEAL_EXPERT = 'ideal expert (ceiling)'
#: translators.expert_hand.ExpertHand's row: each stroke written again with the expert's hand
EXPERT_HAND = 'expert hand'
#: What a gap share means, said where it is defined and printed (gap_closed, the paired report).
FLOOR_MEANING = ('the floor is one random second counterpart (another expert trial of this task, '
                 'another jitter seed), so a share of 1 means "as close as another expert trial", '
                 'not the best an expert can do: an ideal expert trial of the task closes more '
                 'than 1')
#: The headline share (held_out_gap) and its interval (gap_interval) are this one quotient.
GAP_DEFINITION = ('gap closed (the held-out headline) = (1 - mean r) / (1 - mean floor), r and the '
                  'floor each the mean over the held-out characters of the per-character ratio: '
                  'the share of the mean gap, not the mean of the per-character shares (one '
                  'character whose floor is near 1 would swing that mean without bound)')


def load_evaluation_config(path: str | Path | None = None) -> dict:
    """config/evaluation.yaml: training / held-out characters and their seeds."""
    if path is None:
        from ..core.paths import config_dir
        path = config_dir() / 'evaluation.yaml'
    data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    for key in ('training_characters', 'held_out_characters', 'training_seeds',
                'evaluation_seeds'):
        if key not in data:
            raise ValueError(f'{path}: missing {key!r}')
    for key in ('training_seeds', 'evaluation_seeds'):
        if set(data[key]) != {profile_key(s) for s in SKILLS}:
            raise ValueError(f'{path}: {key} needs {" and ".join(map(profile_key, SKILLS))} seed lists')
    from ..characters import elements, find_character
    parts = {name: elements(find_character(name).glyph)
             for name in data['training_characters'] + data['held_out_characters']}
    for name in data['held_out_characters']:
        shared = {p for c in data['training_characters'] for p in parts[c] & parts[name]}
        if shared:
            raise ValueError(f'{path}: held-out {name} shares {"".join(sorted(shared))} with the '
                             'training characters')
    def seeds_of(key: str) -> set:
        return {seed for skill in SKILLS for seed in data[key][profile_key(skill)]}
    if seeds_of('training_seeds') & seeds_of('evaluation_seeds'):
        raise ValueError(f'{path}: evaluation seeds must be disjoint from training seeds')
    seeds = data.setdefault('counterpart_seeds', [1, 2])
    if len(seeds) < 1 or len(set(seeds)) != len(seeds):
        raise ValueError(f'{path}: counterpart_seeds needs distinct jitter seeds (the first the '
                         'reference, the second the floor)')
    # the characters tuned on (bench/bench_transfer.py) are never judged: no glyph of them in
    # the training or held-out set, no component shared with the held-out set
    tuning = data.setdefault('tuning_characters', [])
    glyphs = {name: find_character(name).glyph for name in
              data['training_characters'] + data['held_out_characters'] + tuning}
    for name in tuning:
        for role in ('training_characters', 'held_out_characters'):
            if glyphs[name] in {glyphs[c] for c in data[role]}:
                raise ValueError(f'{path}: tuning character {name} is one of the {role}')
        shared = {p for c in data['held_out_characters']
                  for p in elements(glyphs[name]) & parts[c]}
        if shared:
            raise ValueError(f'{path}: tuning character {name} shares {"".join(sorted(shared))} '
                             'with the held-out characters')
    return data


def epochs_for(config, characters: int) -> tuple[int, int]:
    """(epochs, epochs_decay) for a model trained on `characters` characters: config's divided
    by their number, so it takes about as many optimisation steps (and as long) as one trained
    on a single character with config's schedule."""
    return (max(1, round(config.epochs / characters)),
            max(0, round(config.epochs_decay / characters)))


def score_character(translators: dict, experts: list[Motion], non_experts: list[Motion],
                    rate_hz: float, config=None, extra: dict | None = None) -> list[dict]:
    """Table II of each non-expert trial against the nearest expert trial of the same character
    (of its own, with trials of several: pairing stays within a task), with every translator's
    output as a candidate ({name: object with .translate}) and the Motions of `extra`; with a
    GAN config and more than one expert trial, also ANOTHER_EXPERT: the next expert trial of the
    character aligned onto the input, the best any translation can expect while experts vary."""
    return score_trials(translators, experts, non_experts, rate_hz, config, extra)['paper']


def score_trials(translators: dict[str, MotionTranslator], experts: list[Motion],
                 non_experts: list[Motion],
                 rate_hz: float, config=None, extra: dict | None = None,
                 counterparts: dict | None = None, ideals: dict | None = None) -> dict:
    """{'paper': score_character's tables, 'paired': tables}: each non-expert trial translated
    once and scored both ways. `counterparts` {non-expert bag label: [counterpart Motions,
    the reference first]}: a paired table per non-expert trial that has one, every candidate
    against the first counterpart (dtw_table: ratio to the non-expert's distance), with FLOOR
    (given a GAN config) and FLOOR_AS_WRITTEN from the second. `experts` may be empty: then
    only the paired tables. `ideals` {non-expert bag label: Motion}: the ideal expert of that
    trial's task as recorded (IDEAL_EXPERT, the ceiling), a row of its paired table as written."""
    from ..translators.gan.dataset import pair_with_experts
    at_rate = [m.resampled(rate_hz) for m in experts]
    non_experts_at_rate = [m.resampled(rate_hz) for m in non_experts]
    pairs = ([(pair.non_expert_index, pair.expert_index)
              for pair in pair_with_experts(non_experts_at_rate, at_rate)] if experts else
             [(k, None) for k in range(len(non_experts))])
    paper, paired = [], []
    for non_expert_index, expert_index in pairs:
        non_expert = non_experts[non_expert_index]
        bag = str(non_expert.labels.get('bag', non_expert_index))
        candidates = {BASELINE: non_expert}
        candidates.update({name: t.translate(non_expert) for name, t in translators.items()})
        candidates.update(extra or {})
        if experts:
            others = [m for k, m in enumerate(experts) if k != expert_index]
            floor = {}
            if others and config is not None:
                # how close a real expert comes: the floor the expert's own variation sets
                floor[ANOTHER_EXPERT] = NearestExpertCopy(others, config).translate(non_expert)
            table = dtw_table(experts[expert_index], {**candidates, **floor}, rate_hz)
            table['expert'] = str(experts[expert_index].labels.get('bag', expert_index))
            table['non_expert'] = bag
            table['task'] = str(non_expert.labels.get('task', ''))
            paper.append(table)
        own = (counterparts or {}).get(bag) or []
        if own:
            floor = {}
            if len(own) > 1:
                if config is not None:
                    floor[FLOOR] = NearestExpertCopy([own[1]], config).translate(non_expert)
                floor[FLOOR_AS_WRITTEN] = own[1]
            if (ideals or {}).get(bag) is not None:
                floor[IDEAL_EXPERT] = ideals[bag]
            table = dtw_table(own[0], {**candidates, **floor}, rate_hz)
            table['counterpart'] = str(own[0].labels.get('bag', 0))
            table['non_expert'] = bag
            table['task'] = str(non_expert.labels.get('task', ''))
            paired.append(table)
    return {'paper': paper, 'paired': paired}


def floor_for(config) -> str:
    """The paired floor a model is judged against: the second counterpart on the input's
    timeline (FLOOR) or, for a model on the expert's timeline (GanConfig.timeline), as written."""
    return FLOOR_AS_WRITTEN if getattr(config, 'timeline', 'input') == 'expert' else FLOOR


def candidate_floors(config) -> dict:
    """{candidate: the floor it is judged against} for transfer's rows, each the floor of the
    timeline it is written on (summarise_paired's `floors`): the GAN and a GAN trained on the
    character itself (UPPER) by their config (floor_for); the expert hand writes on the expert's
    timeline (its output's labels['timeline'] 'expert'), as the ideal expert (a recorded trial
    scored as written) does: FLOOR_AS_WRITTEN; the copied expert is the nearest training expert
    aligned onto the input's time axis (NearestExpertCopy), as FLOOR is the second counterpart
    aligned: FLOOR."""
    return {GENERATED: floor_for(config), UPPER: floor_for(config),
            EXPERT_HAND: FLOOR_AS_WRITTEN, IDEAL_EXPERT: FLOOR_AS_WRITTEN, COPIED: FLOOR}


def gap_closed(ratio: float, floor: float) -> float:
    """Share of the gap between the non-expert (ratio 1) and the floor that a ratio closes,
    (1 - ratio) / (1 - floor): 1 at the floor, 0 at the non-expert, < 0 farther than it; NaN
    where the floor is not below 1 (no gap to close: summarise_paired counts such a character as
    failing the each-character target, never drops it).

    The floor is one random second counterpart (another expert trial of the same task), not the
    best trial an expert could write: a share of 1 means "as close as another expert trial", and
    more than 1 is reachable (an ideal expert of the task, IDEAL_EXPERT, closes more)."""
    return (1 - ratio) / (1 - floor) if floor < 1 else float('nan')


#: gap_interval: resamples of the characters, their seed, and the interval's coverage
INTERVAL_DRAWS, INTERVAL_SEED, INTERVAL_LEVEL = 2000, 0, 0.95


def gap_interval(characters: dict, names, floor: str, minus: str | None = None,
                 level: float = INTERVAL_LEVEL, floors: dict | None = None) -> dict:
    """{name: {axis: (low, high)}}: the central `level` interval of each candidate's mean gap
    closed over bootstrap resamples of the characters (summarise's {character: {candidate:
    {'mean': ratios}}}; INTERVAL_DRAWS resamples with replacement, seeded by INTERVAL_SEED, the
    same resamples for every candidate). Each resample's gap is held_out_gap's (GAP_DEFINITION):
    (1 - mean r) / (1 - mean floor) over the resampled characters, never a mean of per-character
    shares, so the interval is the headline's. `minus`: the interval of each name's gap minus that candidate's, on the
    same resamples (paired: what the characters share cancels), so two translations scored on the
    same trials are told apart. With one trial on each of ten characters a difference smaller than
    this is not told from the characters drawn. `floors` {name: floor}: a candidate's own floor
    (summarise_paired's), `floor` for the others. Only the characters holding every floor in use
    (that any character holds) count, and a candidate missing from any of them, or whose floor
    none holds, gets no interval; one character gives a point."""
    def floor_of(name):
        return (floors or {}).get(name, floor)
    used = {f for f in {floor_of(n) for n in [*names, *([minus] if minus is not None else [])]}
            if any(f in result for result in characters.values())}
    chars = [c for c in characters if used and all(f in characters[c] for f in used)]
    rng = np.random.default_rng(INTERVAL_SEED)
    draws = rng.integers(0, max(len(chars), 1), (INTERVAL_DRAWS, len(chars)))

    def resampled(name):
        if (not chars or floor_of(name) not in used
                or any(name not in characters[c] for c in chars)):
            return None
        ratio = np.array([[characters[c][name]['mean'][a] for a in AXES] for c in chars])
        low = np.array([[characters[c][floor_of(name)]['mean'][a] for a in AXES]
                        for c in chars])
        r, f = ratio[draws].mean(axis=1), low[draws].mean(axis=1)
        with np.errstate(divide='ignore', invalid='ignore'):
            return np.where(f < 1, (1 - r) / (1 - f), np.nan)
    base = resampled(minus) if minus is not None else 0.0
    tail = 50 * (1 - level)
    out = {}
    for name in names:
        gaps = resampled(name)
        if gaps is None or base is None:
            continue
        with warnings.catch_warnings():   # an axis with no gap to close in any resample: NaN
            warnings.simplefilter('ignore', RuntimeWarning)
            low, high = np.nanpercentile(gaps - base, [tail, 100 - tail], axis=0)
        out[name] = {a: (float(low[k]), float(high[k])) for k, a in enumerate(AXES)}
    return out


def summarise_paired(per_character: dict, held_out: list[str], floor: str = FLOOR,
                     floors: dict | None = None, judged: str = GENERATED) -> dict:
    """summarise() of the paired tables, with 'gap_closed': {character: {candidate: {axis:
    share}}} from each character's mean ratios and its floor's (NaN where the floor is not below
    1), 'held_out_gap' the headline share of each candidate (GAP_DEFINITION: (1 - mean r) / (1 -
    mean floor) over the held-out characters), 'held_out_gap_of_shares' the mean of the finite
    per-character shares beside it (for comparison, not the headline; 'held_out_no_gap' names
    the characters left out of it), 'held_out_gap_interval' each candidate's headline bootstrap
    interval (gap_interval, the same quotient on each resample), 'held_out_ceiling_share' with an
    IDEAL_EXPERT candidate: (1 - mean r) / (1 - mean r of the ideal expert), the share of the
    ceiling reached. A share of 1 is the floor's: one random expert trial of the task, not the
    best (FLOOR_MEANING).

    Each candidate is judged against the floor of the timeline it is written on: `floors`
    {candidate: FLOOR or FLOOR_AS_WRITTEN} (transfer's: candidate_floors), `floor` for a candidate
    not named there: FLOOR for translations on the input's timeline, FLOOR_AS_WRITTEN for those on
    the expert's (GanConfig.timeline, the expert hand), whose length is the expert's: DTW distance
    sums along the path, so a floor of the input's length would flatter them. 'floors' says which
    floor each candidate got.

    `judged`: the candidate the targets are about ('judged'; the GAN's row by default). Verdict
    against TARGET_GAP_MEAN / TARGET_GAP_EACH with its worst character and trial per axis and
    'failing' {axis: [held-out characters]}: below TARGET_GAP_EACH, or with no gap to close
    (floor >= 1: counted as failing, never dropped), or held out but with no paired trial scored
    ('held_out_unscored'); 'training_closer_than_copy': on the training characters (fresh seeds),
    on how many character-axes its r is below the copied expert's, against
    TARGET_CLOSER_THAN_COPY."""
    summary = summarise({c: t for c, t in per_character.items() if t}, held_out)
    summary.pop('verdict')
    summary['targets'] = {'gap_mean': TARGET_GAP_MEAN, 'gap_each': TARGET_GAP_EACH,
                          'closer_than_copy': TARGET_CLOSER_THAN_COPY}
    summary['floor'] = floor
    summary['judged'] = judged
    summary['gap_definition'] = GAP_DEFINITION
    summary['floor_meaning'] = FLOOR_MEANING
    floor_names = {FLOOR, FLOOR_AS_WRITTEN, floor, *(floors or {}).values()}

    def floor_of(name: str) -> str:
        return (floors or {}).get(name, floor)
    candidates = [n for n in dict.fromkeys(n for r in summary['characters'].values() for n in r)
                  if n != 'distances' and n not in floor_names]
    summary['floors'] = {name: floor_of(name) for name in candidates}

    def gaps(ratios: dict) -> dict:
        return {name: {a: gap_closed(r[a], ratios[floor_of(name)][a]) for a in AXES}
                for name, r in ratios.items()
                if name not in floor_names and floor_of(name) in ratios}
    summary['gap_closed'] = {c: gaps({n: v['mean'] for n, v in r.items() if n != 'distances'})
                             for c, r in summary['characters'].items()}
    held = summary['held_out']
    unscored = summary['held_out_unscored'] = [c for c in dict.fromkeys(held_out)
                                               if c not in held]
    # each candidate's headline gap (GAP_DEFINITION): its mean ratio and its floor's over the
    # characters it has, and beside it the mean of its finite per-character shares
    summary['held_out_gap'], summary['held_out_gap_of_shares'] = {}, {}
    summary['held_out_no_gap'] = {}
    mean_r = {}
    for name in summary['held_out_mean']:
        own = floor_of(name)
        having = [c for c in held if name in summary['characters'][c]
                  and own in summary['characters'][c]]
        if name in floor_names or not having:
            continue
        mean_r[name] = {a: float(np.mean([summary['characters'][c][name]['mean'][a]
                                          for c in having])) for a in AXES}
        summary['held_out_gap'][name] = {a: gap_closed(
            mean_r[name][a],
            np.mean([summary['characters'][c][own]['mean'][a] for c in having])) for a in AXES}
        shares = {a: [summary['gap_closed'][c][name][a] for c in having] for a in AXES}
        summary['held_out_gap_of_shares'][name] = {
            a: float(np.mean([v for v in shares[a] if not np.isnan(v)]))
            if any(not np.isnan(v) for v in shares[a]) else float('nan') for a in AXES}
        summary['held_out_no_gap'][name] = {a: [c for c, v in zip(having, shares[a])
                                                if np.isnan(v)] for a in AXES}
    if IDEAL_EXPERT in mean_r:
        ceiling = mean_r[IDEAL_EXPERT]
        summary['held_out_ceiling_share'] = {
            name: {a: (1 - r[a]) / (1 - ceiling[a]) if ceiling[a] < 1 else float('nan')
                   for a in AXES} for name, r in mean_r.items() if name != IDEAL_EXPERT}
    summary['held_out_gap_interval'] = gap_interval(
        {c: summary['characters'][c] for c in held}, summary['held_out_gap'], floor,
        floors=summary['floors'])
    training = [c for c in summary['characters'] if c not in held]
    if training and all(n in summary['characters'][c] for c in training
                        for n in (judged, COPIED)):
        closer = sum(summary['characters'][c][judged]['mean'][a]
                     < summary['characters'][c][COPIED]['mean'][a] for c in training for a in AXES)
        of = len(training) * len(AXES)
        needed = int(np.ceil(TARGET_CLOSER_THAN_COPY * of - 1e-9))
        summary['training_closer_than_copy'] = {'name': judged, 'closer': int(closer), 'of': of,
                                                'needed': needed, 'ok': bool(closer >= needed)}
    verdict = {}
    if judged in summary['held_out_gap'] and held:
        every = held + unscored

        def share(c, a):
            """The character's share, -inf where it has none (floor >= 1, no floor or no
            judged candidate, not scored): such a character fails the target, never dropped."""
            value = summary['gap_closed'].get(c, {}).get(judged, {}).get(a, float('nan'))
            return float('-inf') if np.isnan(value) else value
        worst, failing = {}, {}
        for a in AXES:
            character = min(every, key=lambda c: share(c, a))
            scored = [t for c in held for t in per_character[c] if judged in t['ratios']]
            trial = max(scored, key=lambda t: t['ratios'][judged][a])
            value = share(character, a)
            worst[a] = {'character': character,
                        'gap_closed': value if np.isfinite(value) else float('nan'),
                        'why': _why_failing(summary, character, a),
                        'trial': trial['non_expert'], 'ratio': trial['ratios'][judged][a]}
            failing[a] = [c for c in every if share(c, a) < TARGET_GAP_EACH]
        mean = summary['held_out_gap'][judged]
        verdict = {'name': judged, 'floor': floor_of(judged),
                   'mean_ok': all(v >= TARGET_GAP_MEAN for v in mean.values()),
                   'each_ok': not any(failing.values()),
                   'worst': worst, 'failing': failing, 'judged': len(every)}
    summary['verdict'] = verdict
    return summary


def summarise(per_character: dict, held_out: list[str]) -> dict:
    """{'characters': {c: {candidate: {'mean': ratios, 'worst': ratios}}}, 'held_out_mean':
    {candidate: ratios (mean over held-out characters of their ratio)}, 'verdict': ...}."""
    characters, means = {}, {}
    for character, tables in per_character.items():
        mean = means[character] = mean_table(tables)
        characters[character] = {
            name: {'mean': mean['ratios'][name],
                   'worst': {a: max(t['ratios'][name][a] for t in tables) for a in AXES},
                   'trials': len(tables)}
            for name in mean['ratios']}
        characters[character]['distances'] = mean['distances']
    held = [c for c in held_out if c in characters]
    held_mean = mean_over_characters({c: means[c] for c in held})
    verdict = {}
    if GENERATED in held_mean:
        worst_char = {a: max(characters[c][GENERATED]['mean'][a] for c in held) for a in AXES}
        verdict = {'mean_ok': all(v <= TARGET_MEAN for v in held_mean[GENERATED].values()),
                   'each_ok': all(v <= TARGET_EACH for v in worst_char.values()),
                   'worst_character': worst_char}
    return {'characters': characters, 'held_out': held, 'held_out_mean': held_mean,
            'verdict': verdict, 'targets': {'mean': TARGET_MEAN, 'each': TARGET_EACH}}


def format_report(summary: dict, training: list[str], title: str = 'Transfer') -> str:
    def row(label, ratios):
        return f'| {label} | ' + ' | '.join(f'{ratios[a]:.2f}' for a in AXES) + ' |'
    header = '| | ' + ' | '.join(AXIS_LABELS[a] for a in AXES) + ' |\n|---|' + '---|' * len(AXES)
    lines = [f'# {title}', '',
             f'Ratio of the mean DTW distance to the expert (same character) over the '
             f'non-expert\'s: < 1 is closer to the expert. Trained on {", ".join(training)}; '
             f'held out: {" ".join(summary["held_out"])}.', '']
    for name in summary['held_out_mean']:
        lines += [f'## {name}', '', header]
        for character, result in summary['characters'].items():
            if name in result:
                mark = '' if character in summary['held_out'] else ' (training character, fresh seeds)'
                lines.append(row(f'{character}{mark}', result[name]['mean']))
        count = sum(name in summary['characters'][c] for c in summary['held_out'])
        lines.append(row(f'**mean over {count} held out**', summary['held_out_mean'][name]))
        worst = {a: max(summary['characters'][c][name]['worst'][a] for c in summary['held_out']
                        if name in summary['characters'][c]) for a in AXES}
        lines += [row('worst single held-out trial', worst), '']
    verdict = summary['verdict']
    if verdict:
        lines.append(f"Targets (generated): mean <= {TARGET_MEAN} on every axis: "
                     f"{'met' if verdict['mean_ok'] else 'not met'}; no character above "
                     f"{TARGET_EACH}: {'met' if verdict['each_ok'] else 'not met'} (worst "
                     + ', '.join(f'{AXIS_LABELS[a]} {v:.2f}'
                                 for a, v in verdict['worst_character'].items()) + ').')
    return '\n'.join(lines) + '\n'


def format_paired_report(summary: dict) -> str:
    """The paired section of the report (summarise_paired's summary). It says how the headline
    share is defined (GAP_DEFINITION) and what a share of 1 means (FLOOR_MEANING); every
    candidate's gap row names the floor it is judged against (its timeline's, summary['floors'])
    and has its interval beneath it; the judged candidate (summary['judged']) gets the bold rows,
    the targets and the per-character table, which keeps every character: one with no gap to
    close on an axis shows 'no gap' there, a held-out one with no paired trial a row of '-'."""
    def cell(value):
        return '-' if value is None or np.isnan(value) else f'{value:.2f}'

    def row(label, values):
        return f'| {label} | ' + ' | '.join(cell(values[a]) for a in AXES) + ' |'
    axes = ' | '.join(AXIS_LABELS[a] for a in AXES)
    held, characters = summary['held_out'], summary['characters']
    unscored = summary.get('held_out_unscored', [])
    floor = summary.get('floor', FLOOR)
    floors = summary.get('floors', {})
    judged = summary.get('judged', GENERATED)

    def floor_of(name):
        return floors.get(name, floor)

    def bold(label, name):
        return f'**{label}**' if name == judged else label
    judged_by = {}   # floor: the candidates whose gap is judged against it
    for name in summary['held_out_gap']:
        judged_by.setdefault(floor_of(name), []).append(name)
    count = len(held)
    ceiling = summary.get('held_out_ceiling_share', {})
    where = {FLOOR: 'aligned onto the input\'s timeline, for a candidate that keeps it',
             FLOOR_AS_WRITTEN: 'for one written on the expert\'s timeline'}
    lines = ['## Paired reference: every candidate against the counterpart', '',
             'The counterpart is the expert writing this very trial\'s task (its placement and '
             'size, operator.TrialTask) with its own skill and jitter. r = d(candidate, '
             'counterpart) / d(non-expert, counterpart) per axis (ratio of the mean distances '
             'per character, then the mean over characters); the floor is the second '
             'counterpart (another jitter seed), each candidate\'s that of the timeline it is '
             'written on: ' + ' or '.join(f'{f} ({where[f]})' for f in (FLOOR, FLOOR_AS_WRITTEN)
                                          if f in judged_by or f == floor)
             + '; per character, gap closed = (1 - r) / (1 - its floor). Floors here: '
             + '; '.join(f'{f} for {", ".join(names)}' for f, names in judged_by.items())
             + f'. The targets are judged on {judged}.', '',
             f'How to read it: {GAP_DEFINITION}; its {INTERVAL_LEVEL:.0%} interval resamples '
             'the characters (bootstrap) and takes the same quotient on each resample '
             '(scoring.gap_interval). The mean of the per-character shares is printed beside it '
             f'for comparison only. Note: {FLOOR_MEANING}.'
             + (f' The {IDEAL_EXPERT} row is that ideal trial (the counterpart\'s task, the '
                'expert\'s systematic skill, every random skill term at zero); share of the '
                'ceiling = (1 - mean r) / (1 - mean r of the ideal expert).' if ceiling else '')
             + f' A held-out character with no gap to close on an axis (floor >= 1), or with no '
             f'paired trial, counts as failing the each-character target (below '
             f'{TARGET_GAP_EACH}), never dropped.', '',
             f'### Mean over {count} held-out characters'
             + (f' ({len(unscored)} more held out with no paired trial: {" ".join(unscored)})'
                if unscored else ''), '', f'| | {axes} |',
             '|---|' + '---|' * len(AXES)]
    for name, ratios in summary['held_out_mean'].items():
        having = sum(name in characters[c] for c in held)
        label = (f'r, {name}' + (f' (floor of {", ".join(judged_by[name])})'
                                 if name in judged_by else '')
                 + (f' ({having} of {count})' if having != count else ''))
        lines.append(row(label, ratios))
    intervals = summary.get('held_out_gap_interval', {})
    for name, gaps in summary['held_out_gap'].items():
        lines.append(row(bold(f'gap closed, {name}', name) + f' (against {floor_of(name)})',
                         gaps))
        interval = intervals.get(name)
        if interval and count > 1:
            lines.append(f'| gap closed, {name}: {INTERVAL_LEVEL:.0%} interval over the characters '
                         '(bootstrap) | ' + ' | '.join(
                             f'{cell(interval[a][0])} to {cell(interval[a][1])}'
                             for a in AXES) + ' |')
    shares = summary.get('held_out_gap_of_shares', {}).get(judged)
    if shares and count > 1:
        left_out = summary.get('held_out_no_gap', {}).get(judged, {})
        note = ', '.join(f'{AXIS_LABELS[a]} {len(left_out[a])}' for a in AXES if left_out.get(a))
        lines.append(row(f'{judged}: mean of the per-character shares (not the headline'
                         + (f'; without the characters with no gap: {note}' if note else '')
                         + ')', shares))
    for name, values in ceiling.items():
        lines.append(row(bold(f'share of the ceiling, {name}', name), values))
    verdict = summary.get('verdict') or {}
    if verdict:
        worst = verdict['worst']
        lines.append(f'| worst held-out character (gap closed, {judged}) | ' + ' | '.join(
            f"{cell(worst[a]['gap_closed']) if worst[a].get('why') is None else worst[a]['why']}"
            f" {worst[a]['character']}" for a in AXES) + ' |')
        lines.append(f'| worst held-out trial (r, {judged}) | ' + ' | '.join(
            f"{cell(worst[a]['ratio'])} `{worst[a]['trial']}`" for a in AXES) + ' |')
    translated = any(judged in result for result in characters.values())
    if translated:   # (a run with no model, bench_transfer --no-model, has no such table)
        lines += ['', f'### {judged[:1].upper() + judged[1:]}, per character: r | gap closed '
                  f'(against {floor_of(judged)})', '',
                  f'| character | {axes} | gap: {axes} |', '|---|' + '---|' * (2 * len(AXES))]
    blank, no_gap = dict.fromkeys(AXES), False
    for character in (list(characters) + unscored if translated else []):
        result = characters.get(character, {})
        mark = '' if character in held + unscored else ' (training character, fresh seeds)'
        if character in unscored:
            mark += ' (held out, no paired trial scored)'
        elif judged not in result:
            mark += f' (no {judged} candidate)'
        gap = summary['gap_closed'].get(character, {}).get(judged) or blank
        gap_cells = ['no gap' if gap[a] is not None and np.isnan(gap[a]) else cell(gap[a])
                     for a in AXES]
        no_gap = no_gap or 'no gap' in gap_cells
        lines.append(row(f'{character}{mark}', result.get(judged, {}).get('mean') or blank)
                     + ' ' + ' | '.join(gap_cells) + ' |')
    lines.append('')
    if no_gap:
        lines += ['no gap: on that axis the floor is no closer to the counterpart than the '
                  'non-expert (floor >= 1), so the share is undefined; a held-out character '
                  'counts as failing there.', '']
    if verdict:
        failing = verdict.get('failing', {})
        detail = ''
        if failing:
            detail = (f" (failing, of {verdict.get('judged', count)}: "
                      + ', '.join(f'{AXIS_LABELS[a]} {len(failing[a])}' for a in AXES))
            named = [f"{AXIS_LABELS[a]} {c} ({why})" for a in AXES for c in failing[a]
                     if c not in unscored for why in [_why_failing(summary, c, a)] if why]
            named += [f'{c} (not scored, every axis)' for c in unscored]
            detail += ('; counted as failing without a share: ' + ', '.join(named)
                       if named else '') + ')'
        lines.append(f"Targets ({judged}, paired, against {floor_of(judged)}): gap closed >= "
                     f"{TARGET_GAP_MEAN} on every axis of the held-out mean: "
                     f"{'met' if verdict['mean_ok'] else 'not met'}; "
                     f"no held-out character below {TARGET_GAP_EACH}: "
                     f"{'met' if verdict['each_ok'] else 'not met'}{detail}.")
    closer = summary.get('training_closer_than_copy')
    if closer:
        needed = closer.get('needed', closer['of'])
        lines.append(f"Training characters, fresh seeds: {closer.get('name', judged)} closer to "
                     f"the counterpart than the copied training expert on {closer['closer']} of "
                     f"{closer['of']} character-axes (target: >= {needed} of {closer['of']}: "
                     f"{'met' if closer['closer'] >= needed else 'not met'}).")
    return '\n'.join(lines) + '\n'


def _why_failing(summary: dict, character: str, axis: str) -> str | None:
    """Why a held-out character has no share of the gap on `axis` for the judged candidate, so
    counts as failing (None: it has one): not scored, no floor (its own), not translated, or its
    floor >= 1 (no gap to close)."""
    if character in summary.get('held_out_unscored', []):
        return 'not scored'
    judged = summary.get('judged', GENERATED)
    result = summary['characters'][character]
    if summary.get('floors', {}).get(judged, summary.get('floor', FLOOR)) not in result:
        return 'no floor'
    if judged not in result:
        return 'not translated'
    value = summary['gap_closed'][character][judged][axis]
    return 'floor >= 1' if np.isnan(value) else None
