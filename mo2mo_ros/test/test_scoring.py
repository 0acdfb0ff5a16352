"""The paired scoring mended (issue 28, "What to build" 5): a character with no gap to close fails
the each-character target instead of dropping out of it; the headline share's definition is said
in the report, with the mean of the per-character shares beside it and the interval the
headline's; the bench's shape oracle keeps every task term of the trial (operator_model
.TrialTask); a share of 1 is said to be one random expert trial's, with the ideal expert as the
ceiling. ROS-free: synthetic ratio tables, and the planner's task draws."""
import math
from pathlib import Path
import sys

import numpy as np
import pytest

from mo2mo_ros.core.names import AXES
from mo2mo_ros.operator.planner import plan_writing, trial_task
from mo2mo_ros.operator.profiles import load_profiles
from mo2mo_ros.tools.scoring import (BASELINE, COPIED, EXPERT_HAND, FLOOR, FLOOR_AS_WRITTEN,
                                     GENERATED, IDEAL_EXPERT, UPPER, candidate_floors,
                                     format_paired_report, gap_closed, gap_interval,
                                     summarise_paired)

BENCH = Path(__file__).resolve().parents[2] / 'bench'


def table(ratios: dict, non_expert: str = 'n') -> dict:
    """A paired table of one trial: {candidate: a ratio on every axis, or {axis: ratio}}, the
    non-expert at distance 1 (so the mean table's ratios are these values)."""
    per_axis = {name: (dict(value) if isinstance(value, dict) else dict.fromkeys(AXES, value))
                for name, value in ratios.items()}
    return {'distances': {BASELINE: dict.fromkeys(AXES, 1.0), **per_axis},
            'ratios': per_axis, 'non_expert': non_expert}


def characters(count: int, **ratios) -> dict:
    return {f'c{k}': [table(ratios, f'c{k}#1')] for k in range(count)}


def test_a_character_whose_floor_is_not_below_one_fails_instead_of_dropping_out():
    """Defect 1: the floor >= 1 on x gives that character a NaN share; the worst-character
    verdict treated NaN as +inf, so "no character below 0.3" was met with it in the set."""
    per_character = characters(4, **{FLOOR: 0.5, GENERATED: 0.6})        # each closes 0.8
    per_character['bad'] = [table({FLOOR: {**dict.fromkeys(AXES, 0.5), 'x': 1.2},
                                   GENERATED: 0.6}, 'bad#1')]
    summary = summarise_paired(per_character, held_out=list(per_character))
    assert math.isnan(summary['gap_closed']['bad'][GENERATED]['x'])      # undefined, as before
    verdict = summary['verdict']
    assert not verdict['each_ok']
    assert verdict['failing']['x'] == ['bad'] and verdict['failing']['y'] == []
    worst = verdict['worst']['x']
    assert worst['character'] == 'bad' and worst['why'] == 'floor >= 1'
    assert math.isnan(worst['gap_closed'])
    assert verdict['worst']['y']['gap_closed'] == pytest.approx(0.8)
    report = format_paired_report(summary)
    assert 'no held-out character below 0.3: not met' in report
    assert 'x bad (floor >= 1)' in report and '| floor >= 1 bad |' in report
    # the per-character table keeps it, with 'no gap' where its share is undefined
    assert '| bad | 0.60 |' in report and '| no gap | 0.80 |' in report
    # a held-out character with no paired trial at all fails too, and keeps its row
    missing = summarise_paired(characters(3, **{FLOOR: 0.5, GENERATED: 0.6}),
                               held_out=['c0', 'c1', 'c2', 'gone'])
    assert missing['held_out_unscored'] == ['gone'] and not missing['verdict']['each_ok']
    assert all(missing['verdict']['failing'][a] == ['gone'] for a in AXES)
    assert '| gone (held out, no paired trial scored) | - |' in format_paired_report(missing)
    # and with every floor below 1 and every share >= 0.3, the target is met
    good = summarise_paired(characters(3, **{FLOOR: 0.5, GENERATED: 0.6}), ['c0', 'c1', 'c2'])
    assert good['verdict']['each_ok'] and good['verdict']['mean_ok']


def test_the_headline_share_is_defined_in_the_report_and_its_interval_is_the_same_quotient():
    """Defect 2: the headline is (1 - mean r) / (1 - mean floor) over the characters; the
    report says so, prints the mean of the per-character shares beside it, and the bootstrap
    interval is of the headline's quotient, not of that mean."""
    per_character = characters(9, **{FLOOR: 0.5, GENERATED: 0.75})       # each closes 0.5
    per_character['near'] = [table({FLOOR: 0.95, GENERATED: 0.5}, 'near#1')]   # closes 10
    summary = summarise_paired(per_character, held_out=list(per_character))
    headline = summary['held_out_gap'][GENERATED]['x']
    assert headline == pytest.approx((1 - 0.725) / (1 - 0.545))         # 0.60
    shares = summary['held_out_gap_of_shares'][GENERATED]['x']
    assert shares == pytest.approx((9 * 0.5 + 10) / 10)                  # 1.45
    low, high = summary['held_out_gap_interval'][GENERATED]['x']
    assert low <= headline <= high and high < shares
    assert summary['gap_definition'].startswith('gap closed (the held-out headline) = '
                                                '(1 - mean r) / (1 - mean floor)')
    report = format_paired_report(summary)
    assert '(1 - mean r) / (1 - mean floor)' in report
    assert 'not the mean of the per-character shares' in report
    assert '| generated: mean of the per-character shares (not the headline) | 1.45 |' in report
    assert '| **gap closed, generated** (against second counterpart) | 0.60 |' in report
    # the interval is computed from the same table by gap_interval (the headline's quotient)
    assert gap_interval({c: summary['characters'][c] for c in per_character}, [GENERATED],
                        FLOOR)[GENERATED]['x'] == (low, high)


#: transfer's floors: the GAN on the input's timeline, the expert hand on the expert's
OWN_FLOORS = {GENERATED: FLOOR, EXPERT_HAND: FLOOR_AS_WRITTEN}


def test_the_verdict_bold_rows_and_training_comparison_follow_the_judged_translator():
    """Issue 28: the targets were the GAN's ('generated') whatever transfer ran; now they are the
    judged candidate's, and the other translator keeps its rows (and interval) beside it."""
    # held out: the GAN closes 0.2 of the gap on each character, the expert hand 0.8
    per_character = characters(3, **{FLOOR: 0.5, FLOOR_AS_WRITTEN: 0.5, GENERATED: 0.9,
                                      EXPERT_HAND: 0.6})
    # a training character (fresh seeds): the hand beats the copied expert, the GAN does not
    per_character['t'] = [table({FLOOR: 0.5, FLOOR_AS_WRITTEN: 0.5, GENERATED: 0.9,
                                 EXPERT_HAND: 0.4, COPIED: 0.7}, 't#1')]
    held = ['c0', 'c1', 'c2']
    hand = summarise_paired(per_character, held, floors=OWN_FLOORS, judged=EXPERT_HAND)
    gan = summarise_paired(per_character, held, floors=OWN_FLOORS)   # the default: the GAN
    assert hand['judged'] == EXPERT_HAND and gan['judged'] == GENERATED
    assert hand['verdict']['name'] == EXPERT_HAND and hand['verdict']['floor'] == FLOOR_AS_WRITTEN
    assert hand['verdict']['mean_ok'] and hand['verdict']['each_ok']
    assert not gan['verdict']['mean_ok'] and not gan['verdict']['each_ok']
    assert gan['verdict']['failing']['x'] == held
    assert hand['verdict']['worst']['x']['gap_closed'] == pytest.approx(0.8)
    assert gan['verdict']['worst']['x']['ratio'] == pytest.approx(0.9)
    assert hand['training_closer_than_copy'] == {'name': EXPERT_HAND, 'closer': 6, 'of': 6,
                                                 'needed': 6, 'ok': True}
    assert gan['training_closer_than_copy']['closer'] == 0
    report = format_paired_report(hand)
    assert ('| **gap closed, expert hand** (against second counterpart, as written) | 0.80 |'
            in report)
    assert '| gap closed, generated (against second counterpart) | 0.20 |' in report
    assert '**gap closed, generated**' not in report
    # an interval for every translator's row, not only the judged one's
    assert '| gap closed, expert hand: 95% interval over the characters (bootstrap) |' in report
    assert '| gap closed, generated: 95% interval over the characters (bootstrap) |' in report
    assert '| expert hand: mean of the per-character shares (not the headline) | 0.80 |' in report
    assert '### Expert hand, per character: r | gap closed (against second counterpart, as ' \
        'written)' in report
    assert '| worst held-out character (gap closed, expert hand) |' in report
    assert 'Targets (expert hand, paired, against second counterpart, as written)' in report
    assert ('Training characters, fresh seeds: expert hand closer to the counterpart than the '
            'copied training expert on 6 of 6 character-axes (target: >= 6 of 6: met).') in report
    assert 'of 6 character-axes (target: >= 6 of 6: not met)' in format_paired_report(gan)
    # the target: 27 of the 30 character-axes of five training characters
    five = {**per_character, **{f't{k}': per_character['t'] for k in range(4)}}
    assert summarise_paired(five, held, floors=OWN_FLOORS, judged=EXPERT_HAND)[
        'training_closer_than_copy']['needed'] == 27


def test_each_candidate_is_judged_against_its_own_timelines_floor():
    """The expert hand writes on the expert's timeline, so its gap is against the second
    counterpart as written; the GAN (timeline input) against the second counterpart aligned onto
    the input. Before, one floor served every row (the hand's x read 0.42 against the wrong
    floor where 0.38 is right). Values by hand: two characters, the quotient of the means."""
    per_character = {
        'c0': [table({FLOOR: 0.5, FLOOR_AS_WRITTEN: 0.8, GENERATED: 0.75, EXPERT_HAND: 0.9,
                      COPIED: 1.5, IDEAL_EXPERT: 0.2}, 'c0#1')],
        'c1': [table({FLOOR: 0.3, FLOOR_AS_WRITTEN: 0.6, GENERATED: 0.65, EXPERT_HAND: 0.7,
                      COPIED: 1.1, IDEAL_EXPERT: 0.4}, 'c1#1')]}
    floors = {**OWN_FLOORS, COPIED: FLOOR, IDEAL_EXPERT: FLOOR_AS_WRITTEN}
    summary = summarise_paired(per_character, ['c0', 'c1'], floors=floors, judged=EXPERT_HAND)
    assert summary['floors'] == floors
    gap = summary['held_out_gap']
    assert gap[EXPERT_HAND]['x'] == pytest.approx((1 - 0.8) / (1 - 0.7))      # 0.67, as written
    assert gap[GENERATED]['x'] == pytest.approx((1 - 0.7) / (1 - 0.4))        # 0.50, input's
    assert gap[COPIED]['x'] == pytest.approx((1 - 1.3) / (1 - 0.4))           # -0.50
    assert gap[IDEAL_EXPERT]['x'] == pytest.approx((1 - 0.3) / (1 - 0.7))     # 2.33
    assert summary['gap_closed']['c0'][EXPERT_HAND]['x'] == pytest.approx(0.5)
    assert summary['gap_closed']['c1'][EXPERT_HAND]['x'] == pytest.approx(0.75)
    # against one floor for every row (the old way) the hand's share would be another number
    one = summarise_paired(per_character, ['c0', 'c1'])
    assert one['held_out_gap'][EXPERT_HAND]['x'] == pytest.approx((1 - 0.8) / (1 - 0.4))
    # each interval is of its own floor's quotient: between the two characters' shares
    low, high = summary['held_out_gap_interval'][EXPERT_HAND]['x']
    assert 0.5 - 1e-9 <= low < high <= 0.75 + 1e-9
    assert gap_interval(summary['characters'], [EXPERT_HAND, GENERATED], FLOOR, floors=floors) \
        == {n: summary['held_out_gap_interval'][n] for n in (EXPERT_HAND, GENERATED)}
    report = format_paired_report(summary)
    assert ('Floors here: second counterpart for generated, copied expert; second counterpart, '
            'as written for expert hand, ideal expert (ceiling).') in report
    assert ('| r, second counterpart, as written (floor of expert hand, ideal expert (ceiling)) |'
            in report)
    assert '| **gap closed, expert hand** (against second counterpart, as written) | 0.67 |' \
        in report
    # transfer's floors for its rows: by the timeline each is written on
    from types import SimpleNamespace
    assert candidate_floors(SimpleNamespace(timeline='input')) == {
        GENERATED: FLOOR, UPPER: FLOOR, EXPERT_HAND: FLOOR_AS_WRITTEN,
        IDEAL_EXPERT: FLOOR_AS_WRITTEN, COPIED: FLOOR}
    assert candidate_floors(SimpleNamespace(timeline='expert'))[GENERATED] == FLOOR_AS_WRITTEN


def test_the_judged_translator_fails_where_its_own_floor_leaves_no_gap():
    """Defect 1's rule for the judged translator: a held-out character whose floor (the judged
    one's own) is >= 1 on an axis has a NaN share and fails, never drops out; one the judged
    translator has no row for fails as 'not translated'. The GAN's floor (below 1 there) decides
    nothing about the hand's verdict."""
    per_character = characters(3, **{FLOOR: 0.5, FLOOR_AS_WRITTEN: 0.5, GENERATED: 0.6,
                                      EXPERT_HAND: 0.6})
    per_character['bad'] = [table({FLOOR: 0.5,
                                   FLOOR_AS_WRITTEN: {**dict.fromkeys(AXES, 0.5), 'x': 1.1},
                                   GENERATED: 0.6, EXPERT_HAND: 0.6}, 'bad#1')]
    per_character['gan only'] = [table({FLOOR: 0.5, FLOOR_AS_WRITTEN: 0.5, GENERATED: 0.6},
                                       'gan#1')]
    held = list(per_character)
    hand = summarise_paired(per_character, held, floors=OWN_FLOORS, judged=EXPERT_HAND)
    assert math.isnan(hand['gap_closed']['bad'][EXPERT_HAND]['x'])
    verdict = hand['verdict']
    assert not verdict['each_ok']
    assert verdict['failing']['x'] == ['bad', 'gan only']
    assert all(verdict['failing'][a] == ['gan only'] for a in AXES if a != 'x')
    assert verdict['worst']['x']['why'] in ('floor >= 1', 'not translated')
    assert math.isnan(verdict['worst']['x']['gap_closed'])
    report = format_paired_report(hand)
    assert 'x bad (floor >= 1)' in report and 'x gan only (not translated)' in report
    assert '| bad | 0.60 |' in report and '| no gap | 0.80 |' in report
    assert '| gan only (no expert hand candidate) | - |' in report
    # the GAN, judged against its own floor (below 1 on 'bad'), passes on every character
    gan = summarise_paired(per_character, held, floors=OWN_FLOORS)
    assert gan['verdict']['each_ok'] and gan['verdict']['mean_ok']
    assert gan['gap_closed']['bad'][GENERATED]['x'] == pytest.approx(0.8)


@pytest.fixture(scope='module')
def bench_transfer():
    sys.path.insert(0, str(BENCH))
    try:
        import bench_transfer
    finally:
        sys.path.remove(str(BENCH))
    return bench_transfer


@pytest.mark.parametrize('character, seed', [('ei', 7101), ('u624b', 7102), ('ju', 9101)])
def test_the_shape_oracle_keeps_every_task_term_of_the_trial(bench_transfer, character, seed):
    """Defect 3: the both-oracle took the expert's scale_cv and trial_offset_m, which TrialTask
    defines as task: its scale and placement were not the trial's, so it wrote another task
    than the counterpart it is scored against. Now it keeps them, and refuses them as keys."""
    size = bench_transfer.DEMO_SIZE
    own = trial_task(character, 'non_expert', seed, size)
    non_expert = load_profiles()['non_expert'].shape
    for keys in (bench_transfer.SYSTEMATIC_SHAPE,
                 bench_transfer.SYSTEMATIC_SHAPE + bench_transfer.RANDOM_SHAPE):
        oracle = bench_transfer.ShapeOracle(keys)
        assert trial_task(character, oracle.profile, seed, size) == own, keys
        assert all(oracle.profile.shape[k] == non_expert[k] for k in ('scale_cv', 'trial_offset_m'))
    assert set(bench_transfer.TASK_SHAPE) == {'scale_cv', 'trial_offset_m'}
    both = bench_transfer.ShapeOracle(bench_transfer.SYSTEMATIC_SHAPE + bench_transfer.RANDOM_SHAPE)
    expert = load_profiles()['expert'].shape
    assert all(both.profile.shape[k] == expert[k] for k in bench_transfer.RANDOM_SHAPE)
    with pytest.raises(ValueError, match='scale_cv.*task'):
        bench_transfer.ShapeOracle(bench_transfer.SYSTEMATIC_SHAPE + ('scale_cv',))


def test_a_share_of_one_is_said_to_be_another_expert_trial_and_the_ideal_expert_is_the_ceiling(
        bench_transfer):
    """Defect 5: the floor is one random second counterpart, so a share of 1 is "as close as
    another expert trial", not the best. Said in gap_closed and in the report; the bench's
    ideal expert (the counterpart's task, the expert's systematic skill, every random skill term
    off) is the ceiling row, with the share of the ceiling reached."""
    assert 'as close as another expert trial' in gap_closed.__doc__
    summary = summarise_paired(characters(3, **{FLOOR: 0.5, GENERATED: 0.75, IDEAL_EXPERT: 0.25}),
                               ['c0', 'c1', 'c2'])
    assert summary['held_out_gap'][IDEAL_EXPERT]['x'] == pytest.approx(1.5)   # past the floor
    assert summary['held_out_ceiling_share'][GENERATED]['x'] == pytest.approx(1 / 3)
    report = format_paired_report(summary)
    assert 'a share of 1 means "as close as another expert trial"' in report
    assert f'| gap closed, {IDEAL_EXPERT} (against second counterpart) | 1.50 |' in report
    assert '| **share of the ceiling, generated** | 0.33 |' in report

    # the construction: every random skill term off, the systematic skill and the task kept
    ideal = bench_transfer.ideal_expert_profile()
    expert = load_profiles()['expert']
    for section, values in bench_transfer.RANDOM_SKILL.items():
        assert all(getattr(ideal, section)[k] == 0.0 for k in values), section
    for key in bench_transfer.SYSTEMATIC_SHAPE:
        assert ideal.shape[key] == expert.shape[key]
    assert ideal.impedance == expert.impedance and ideal.endings == expert.endings
    reference = bench_transfer.IdealExpert(jitter_seed=1).plan('ju', 7101)
    other = bench_transfer.IdealExpert(jitter_seed=5).plan('ju', 7101)
    np.testing.assert_array_equal(reference.position, other.position)   # no random term left
    np.testing.assert_array_equal(reference.press_force, other.press_force)
    assert reference.counterpart_of == trial_task('ju', 'non_expert', 7101, bench_transfer.DEMO_SIZE)
    counterpart = plan_writing('ju', 'expert', 1, origin=bench_transfer.DEMO_ORIGIN,
                               size=bench_transfer.DEMO_SIZE, rest=bench_transfer.DEMO_REST,
                               task=reference.counterpart_of)
    assert not np.array_equal(counterpart.position, reference.position)  # jitter: the expert's


def test_a_recorded_ideal_expert_is_a_row_of_its_trials_paired_table_and_the_ceiling():
    """score_trials' `ideals`: the ideal expert of each trial's task (as transfer records it)
    scored as written against the counterpart, and summarise_paired's share of the ceiling."""
    from mo2mo_ros.translators.gan.config import load_config
    from mo2mo_ros.operator.planner import plan_counterpart
    from mo2mo_ros.tools.scoring import FLOOR_AS_WRITTEN, score_trials

    class Identity:
        def translate(self, motion):
            return motion

    profiles = load_profiles()
    per_character = {}
    for character in ('ju', 'u5c71'):
        non_experts, counterparts, ideals = [], {}, {}
        for seed in (9101, 9102):
            m = plan_writing(character, 'non_expert', seed).as_ideal_motion().resampled(100.0)
            bag = m.labels['bag'] = f'{character}#{seed}'
            non_experts.append(m)
            counterparts[bag] = [plan_counterpart(character, 'non_expert', seed, jitter)
                                 .as_ideal_motion().resampled(100.0) for jitter in (1, 2)]
            task = trial_task(character, profiles['non_expert'], seed)
            ideals[bag] = plan_writing(character, profiles['ideal_expert'], 1,
                                       task=task).as_ideal_motion().resampled(100.0)
        scored = score_trials({GENERATED: Identity()}, [], non_experts, 100.0, load_config(),
                              counterparts=counterparts, ideals=ideals)
        assert scored['paper'] == [] and len(scored['paired']) == 2
        for t in scored['paired']:
            assert set(t['ratios']) >= {GENERATED, FLOOR, FLOOR_AS_WRITTEN, IDEAL_EXPERT}
            # the task's own ideal writer is far closer to its counterpart than the non-expert
            assert max(t['ratios'][IDEAL_EXPERT][a] for a in ('x', 'y')) < 0.7, t['ratios']
        per_character[character] = scored['paired']
    summary = summarise_paired(per_character, ['ju', 'u5c71'], FLOOR_AS_WRITTEN)
    assert summary['held_out_gap'][IDEAL_EXPERT]['x'] > 0.5
    share = summary['held_out_ceiling_share'][GENERATED]   # the input reaches none of it
    np.testing.assert_allclose([share[a] for a in ('x', 'y', 'z')], 0.0, atol=1e-12)
    assert '| **share of the ceiling, generated** |' in format_paired_report(summary)
