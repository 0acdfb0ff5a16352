"""Synthetic operator: plans are reproducible, stay in the workspace, and the two skill profiles
differ in the measured features the way operator_profiles.yaml documents, and a non-expert
trial's counterpart is the expert writing its task (ROS-free, fast)."""
import copy

import numpy as np
import yaml
import pytest

from mo2mo_ros.core.motion import Motion
from mo2mo_ros.operator.features import measure_features, stroke_endpoints
from mo2mo_ros.operator.hand import HandImpedance
from mo2mo_ros.operator.plan import HandPlan
from mo2mo_ros.operator.planner import (SHAPE_DEFAULTS, plan_counterpart, plan_writing,
                                        systematic_shape, trial_task)
from mo2mo_ros.characters import load_characters
from mo2mo_ros.operator.profiles import load_profiles

SEEDS = (0, 1, 2)


@pytest.fixture(scope='module')
def ei_features():
    """Features of three trials of 永 per profile (the paper's protocol has 3 expert trials)."""
    return {prof: [measure_features(plan_writing('ei', prof, seed)) for seed in SEEDS]
            for prof in ('expert', 'non_expert')}


def mean(features, key):
    return float(np.mean([f[key] for f in features]))


def test_configs_load_with_ei_and_a_held_out_character():
    characters = load_characters()
    assert 'ei' in characters and len(characters) >= 2
    ei = characters['ei']
    assert [s.ending for s in ei.strokes] == ['tome', 'hane', 'harai', 'harai', 'harai']
    # the eight principles of 永 are all represented
    assert len({t for s in ei.strokes for t in s.techniques}) == 8
    assert set(load_profiles()) >= {'expert', 'non_expert'}


def test_the_ideal_expert_is_the_expert_with_every_random_term_off(tmp_path):
    """operator.profiles: the ceiling's writer, derived from the file's expert (one home: the
    bench and the operator node both read it from load_profiles)."""
    from mo2mo_ros.core.paths import config_dir
    from mo2mo_ros.operator.profiles import IDEAL_PROFILE, RANDOM_SKILL, ideal_profile
    profiles = load_profiles()
    ideal, expert = profiles[IDEAL_PROFILE], profiles['expert']
    assert IDEAL_PROFILE == 'ideal_expert' and ideal == ideal_profile(expert)
    for section, values in RANDOM_SKILL.items():
        assert all(getattr(ideal, section)[k] == 0.0 != getattr(expert, section)[k]
                   for k in values if k in getattr(expert, section)), section
    assert ideal.impedance == expert.impedance and ideal.endings == expert.endings
    assert ideal.shape['width_factor'] == expert.shape['width_factor']
    # the same task (a counterpart's) planned with two jitter seeds: one trial
    task = trial_task('ju', profiles['non_expert'], 9101)
    one, other = (plan_writing('ju', ideal, seed, task=task) for seed in (1, 2))
    np.testing.assert_array_equal(one.position, other.position)
    # a file that names its own ideal_expert keeps it
    data = yaml.safe_load((config_dir() / 'operator_profiles.yaml').read_text())
    data['profiles']['ideal_expert'] = {**data['profiles']['expert'], 'description': 'mine'}
    (tmp_path / 'profiles.yaml').write_text(yaml.safe_dump(data, allow_unicode=True))
    assert load_profiles(tmp_path / 'profiles.yaml')['ideal_expert'].description == 'mine'


@pytest.mark.parametrize('character', sorted(load_characters()))
@pytest.mark.parametrize('profile', ['expert', 'non_expert'])
def test_every_character_plans_inside_the_workspace(character, profile):
    origin = (0.01, -0.02)
    plan = plan_writing(character, profile, seed=3, origin=origin)
    assert isinstance(plan, HandPlan)
    n = len(plan.t)
    assert plan.position.shape == (n, 3) and plan.velocity.shape == (n, 3)
    assert plan.press_force.shape == (n,) and plan.pen_down.shape == (n,)
    assert np.isfinite(plan.position).all() and np.isfinite(plan.press_force).all()
    np.testing.assert_allclose(np.diff(plan.t), 1e-3, atol=1e-9)
    # writing area 0.10 m x 0.10 m around the origin, tip from the paper to the rest height
    assert np.all(np.abs(plan.position[:, :2] - origin) <= 0.05 + 1e-9)
    assert plan.position[:, 2].min() >= 0.0 and plan.position[:, 2].max() <= 0.02 + 1e-9
    assert plan.press_force.min() >= 0.0 and plan.press_force.max() <= 3.5
    # down-force only pushes while the brush is down (or fading out during a lift)
    lifted_high = plan.position[:, 2] > 0.003
    assert np.all(plan.press_force[lifted_high] < 1e-6)
    # starts and ends still, at rest above the paper, bottom right
    rest = plan.position[0]
    np.testing.assert_allclose(plan.position[-1], rest, atol=1e-6)
    assert rest[2] == pytest.approx(0.02) and rest[0] > origin[0] and rest[1] < origin[1]
    np.testing.assert_allclose(plan.velocity[[0, -1]], 0.0, atol=1e-3)
    # one span per stroke, in order, each pen-down throughout
    specs = load_characters()[character].strokes
    assert [s.ending for s in plan.strokes] == [s.ending for s in specs]
    for a, b in zip(plan.strokes, plan.strokes[1:]):
        assert a.start_index < a.ending_index < a.end_index < b.start_index
    for s in plan.strokes:
        assert plan.pen_down[s.start_index:s.end_index].all()
    assert measure_features(plan)['stroke_count'] == len(specs)


def test_plans_are_deterministic_by_seed():
    a, b = plan_writing('ei', 'non_expert', 7), plan_writing('ei', 'non_expert', 7)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.press_force, b.press_force)
    assert a.hesitations == b.hesitations
    c = plan_writing('ei', 'non_expert', 8)
    assert len(c.t) != len(a.t) or not np.allclose(c.position, a.position)
    # trials vary a little, not wildly: same character, similar duration
    assert abs(c.duration - a.duration) < 0.25 * a.duration


def test_durations_match_the_paper_scale(ei_features):
    expert = [f['total_duration_s'] for f in ei_features['expert']]
    non_expert = [f['total_duration_s'] for f in ei_features['non_expert']]
    assert all(6.0 <= d <= 8.5 for d in expert), expert      # paper: 800 samples at 100 Hz = 8 s
    assert all(10.0 <= d <= 14.0 for d in non_expert), non_expert
    assert min(non_expert) > 1.3 * max(expert)


def test_expert_is_faster_and_smoother(ei_features):
    e, n = ei_features['expert'], ei_features['non_expert']
    assert mean(e, 'mean_stroke_speed_mps') > 1.3 * mean(n, 'mean_stroke_speed_mps')
    assert mean(e, 'pace_unevenness_cv') < 0.5 * mean(n, 'pace_unevenness_cv')


def test_expert_presses_and_varies_pressure_non_expert_flat_about_1n(ei_features):
    e, n = ei_features['expert'], ei_features['non_expert']
    assert 0.7 <= mean(n, 'pressure_mean_n') <= 1.3
    assert mean(e, 'pressure_mean_n') > mean(n, 'pressure_mean_n')
    assert mean(e, 'pressure_within_stroke_std_n') > 1.8 * mean(n, 'pressure_within_stroke_std_n')
    assert 1.8 <= mean(e, 'pressure_max_n') <= 3.0


def test_tremor_and_hesitations_belong_to_the_non_expert(ei_features):
    e, n = ei_features['expert'], ei_features['non_expert']
    # (the band measure has a floor from quick expert strokes themselves, ~0.1 mm on 永)
    assert mean(e, 'tremor_rms_mm') < 0.65 * mean(n, 'tremor_rms_mm')
    assert measure_features(plan_writing('dai', 'expert', 0))['tremor_rms_mm'] < 0.5 * \
        measure_features(plan_writing('dai', 'non_expert', 0))['tremor_rms_mm']
    assert all(f['hesitation_count'] == 0 for f in e)
    assert all(f['hesitation_count'] >= 1 for f in n)
    # the measured count finds the planned hesitations
    for seed, f in zip(SEEDS, n):
        assert f['hesitation_count'] == len(plan_writing('ei', 'non_expert', seed).hesitations)


def test_stroke_endings_differ(ei_features):
    e, n = ei_features['expert'], ei_features['non_expert']
    # harai: the expert's force tapers while the brush sweeps on; the non-expert's stays
    assert mean(e, 'harai_taper_slope_n_per_s') < -5.0
    assert mean(e, 'harai_taper_slope_n_per_s') < 3 * mean(n, 'harai_taper_slope_n_per_s')
    assert mean(e, 'harai_end_force_ratio') < 0.5 < mean(n, 'harai_end_force_ratio')
    # hane: a quick lift out of the flick
    assert mean(e, 'hane_lift_speed_mps') > 1.4 * mean(n, 'hane_lift_speed_mps')
    # tome: stop and press
    assert mean(e, 'tome_end_press_ratio') > 1.35 > mean(n, 'tome_end_press_ratio')


def test_features_measure_a_recorded_motion_at_the_papers_100hz():
    plan = plan_writing('ei', 'expert', 0)
    motion = plan.as_ideal_motion().resampled(100.0)
    assert isinstance(motion, Motion) and motion.labels['task'] == 'ei'
    at_100 = measure_features(motion)
    at_1k = measure_features(plan)
    assert at_100['stroke_count'] == 5
    assert at_100['total_duration_s'] == pytest.approx(at_1k['total_duration_s'], abs=0.02)
    assert at_100['pressure_mean_n'] == pytest.approx(at_1k['pressure_mean_n'], rel=0.05)
    assert at_100['harai_end_force_ratio'] < 0.5


def test_features_of_a_motion_without_contact():
    t = np.arange(100) * 0.01
    f = measure_features(Motion(t, np.zeros((100, 3)), np.zeros((100, 3))))
    assert f['stroke_count'] == 0 and f['hesitation_count'] == 0
    assert np.isnan(f['pressure_mean_n'])


def test_hand_impedance_force_law_and_saturation():
    hand = HandImpedance(stiffness=[500, 500, 400], damping=[25, 25, 20], max_force_n=15)
    f = hand.force([0.01, 0, 0], [0, 0.02, 0], 1.5, [0, 0, 0], [0, 0, 0.01])
    np.testing.assert_allclose(f, [5.0, 0.5, -0.2 - 1.5])
    big = hand.force([1, 1, 0], [0, 0, 0], 0, [0, 0, 0], [0, 0, 0])
    assert np.linalg.norm(big) == pytest.approx(15.0)
    expert = HandImpedance.from_profile('expert')
    assert expert.stiffness.shape == (3,) and np.all(expert.stiffness > 0)


def test_plan_sample_interpolates_and_holds_at_the_ends():
    plan = plan_writing('ju', 'expert', 0)
    k = len(plan.t) // 2
    p, v, f = plan.sample(0.5 * (plan.t[k] + plan.t[k + 1]))
    np.testing.assert_allclose(p, 0.5 * (plan.position[k] + plan.position[k + 1]))
    p0, v0, _ = plan.sample(-1.0)
    np.testing.assert_array_equal(p0, plan.position[0])
    assert not v0.any()
    assert plan.sample(plan.duration + 5)[2] == plan.press_force[-1]


def test_systematic_shape_transform():
    points = np.array([[0.5, 0.5], [0.5, 1.0], [1.0, 0.5]])
    np.testing.assert_allclose(systematic_shape(points, SHAPE_DEFAULTS), points)
    np.testing.assert_allclose(systematic_shape(points, {}), points)
    out = systematic_shape(points, {'width_factor': 1.1, 'height_factor': 0.9, 'slant': 0.1})
    np.testing.assert_allclose(out, [[0.5, 0.5], [0.5 + 0.1 * 0.45, 0.95], [1.05, 0.5]])
    expert = load_profiles()['expert'].shape
    assert all(expert[k] == v for k, v in SHAPE_DEFAULTS.items())


def test_non_expert_shape_errors_are_systematic_not_only_random():
    """The skill gap in x-y must be learnable: the non-expert's stroke ends are displaced from
    the expert's the same way in every trial (short harai, stub hane, slanted, squat and wide),
    by more than the non-expert's own trial-to-trial spread; the expert is consistent. Each
    trial's endpoints are taken about the mean of its stroke starts (where a short ending does
    not move them): both writers place every trial a little differently (trial_offset_m), which
    is not shape."""
    seeds = range(12)

    def centred(points):
        return points - points[:, 0].mean(axis=0)
    expert = np.array([centred(stroke_endpoints(plan_writing('ei', 'expert', s))) for s in seeds])
    non_expert = np.array([centred(stroke_endpoints(plan_writing('ei', 'non_expert', s)))
                       for s in seeds])
    assert expert.shape == non_expert.shape == (12, 5, 2, 2)
    offset = np.linalg.norm(non_expert.mean(0) - expert.mean(0), axis=-1)    # (5 strokes, start/end)
    spread = np.linalg.norm(non_expert.std(0), axis=-1)
    ends = [s.ending for s in load_characters()['ei'].strokes]
    for k, ending in enumerate(ends):
        if ending == 'harai':   # cut short: the sweep ends millimetres early
            # (1.5x: the trial-to-trial layout variation, trial_*, widens the spread)
            assert offset[k, 1] > 0.003 and offset[k, 1] > 1.5 * spread[k, 1], (k, offset, spread)
    assert np.median(offset) > np.median(spread)
    # the expert varies from trial to trial as people do (operator_profiles.yaml, trial_*), by
    # millimetres: copying one expert trial is no longer a near-perfect answer
    expert_spread = np.linalg.norm(expert.std(0), axis=-1)
    assert 0.001 < expert_spread.max() < 0.008

    def hook_length(plan):   # x-y path of the hane from its ending to the top of its lift
        span = next(s for s in plan.strokes if s.ending == 'hane')
        hover = load_profiles()[plan.profile].lift['hover_height_m']
        z = plan.position[span.end_index:, 2]
        top = span.end_index + int(np.argmax(z >= 0.9 * hover))
        return np.linalg.norm(np.diff(plan.position[span.ending_index:top, :2], axis=0),
                              axis=1).sum()
    expert_hooks = [hook_length(plan_writing('ei', 'expert', s)) for s in seeds]
    non_expert_hooks = [hook_length(plan_writing('ei', 'non_expert', s)) for s in seeds]
    # (the non-expert's path length includes its tremor)
    assert np.mean(non_expert_hooks) < 0.7 * np.mean(expert_hooks), (non_expert_hooks, expert_hooks)


def test_a_trial_that_begins_off_rest_first_returns_there_and_ends_at_rest():
    rest = np.array([0.045, -0.045, 0.02])
    start = rest + [0.002, 0.003, -0.004]     # where the last trial left the leader
    plan = plan_writing('ju', 'expert', seed=1, rest=rest, start=start)
    np.testing.assert_allclose(plan.position[0], start, atol=1e-12)
    np.testing.assert_allclose(plan.position[-1], rest, atol=1e-6)
    reached = int(np.argmax(np.linalg.norm(plan.position - rest, axis=1) < 1e-4))  # (tremor)
    assert 0 < reached < 400 and not plan.pen_down[:reached].any()
    # then the trial planned from rest: the same strokes, as long
    same = plan_writing('ju', 'expert', seed=1, rest=rest)
    assert [s.end_index - s.start_index for s in plan.strokes] == \
        [s.end_index - s.start_index for s in same.strokes]
    assert 0 < len(plan) - len(same) < 400       # the move to rest: under 0.4 s


# ----------------------------------------------------------------------------------------------
# The counterpart: the expert writing a non-expert trial's task
# ----------------------------------------------------------------------------------------------

#: Ordinary trials as planned before counterparts existed (computed on commit b8381dd): samples,
#: sum of x [m] and of the down-force [N]. Any change of an ordinary trial's random streams
#: changes these; recorded results depend on them.
ORDINARY_TRIALS = {
    ('ei', 'non_expert', 9101): (12859, -29.18795048215425, 6975.013528642576),
    ('ei', 'expert', 9001): (7266, 34.84330063439522, 5519.365395039203),
    ('ju', 'expert', 3): (4977, 26.735037588166243, 4351.015345693917),
    ('dai', 'non_expert', 7): (9537, 24.05898045417907, 5525.675499238036),
}


@pytest.mark.parametrize('trial', sorted(ORDINARY_TRIALS))
def test_ordinary_trials_are_what_they_were_before_counterparts(trial):
    samples, x_sum, press_sum = ORDINARY_TRIALS[trial]
    plan = plan_writing(*trial)
    assert len(plan) == samples and plan.counterpart_of is None
    assert float(plan.position[:, 0].sum()) == pytest.approx(x_sum, rel=1e-12, abs=0)
    assert float(plan.press_force.sum()) == pytest.approx(press_sum, rel=1e-12, abs=0)


def test_trial_task_is_the_trials_own_scale_and_placement():
    """trial_task gives the draws plan_writing used: planning the trial with its own task as a
    counterpart's task changes neither the strokes' place nor their size (but the jitter: it is
    the counterpart's stream then)."""
    task = trial_task('ei', 'non_expert', 9101)
    shape = load_profiles()['non_expert'].shape
    assert task.character == 'ei' and task.profile == 'non_expert' and task.seed == 9101
    assert abs(task.scale_m / 0.08 - 1) < 4 * shape['scale_cv'] and task.scale_m != 0.08
    assert 0 < np.linalg.norm(task.placement_m) < 4 * np.sqrt(2) * shape['trial_offset_m']
    assert trial_task('ei', 'non_expert', 9102) != task          # every trial its own draws
    assert trial_task('ei', 'non_expert', 9101, size=0.04).scale_m == pytest.approx(
        task.scale_m / 2, rel=1e-12)


def _still_profile(name):
    """The profile with no trial-to-trial variation of the shape and no tremor: a stroke then
    touches down exactly where its task puts the character's control point."""
    profile = copy.deepcopy(load_profiles()[name])
    profile.shape.update(jitter=0.0, trial_aspect_cv=0.0, trial_slant_sd=0.0)
    profile.tremor.update(amplitude_m=0.0)
    return profile


def test_a_counterpart_writes_its_trials_placement_and_size():
    origin = np.array([0.01, -0.02])
    task = trial_task('ei', 'non_expert', 9101)
    plan = plan_writing('ei', _still_profile('expert'), 5, origin=origin, task=task)
    own = plan_writing('ei', _still_profile('expert'), 5, origin=origin)
    starts = np.array([plan.position[s.start_index, :2] for s in plan.strokes])
    points = np.array([systematic_shape(spec.points, SHAPE_DEFAULTS)[0]
                       for spec in load_characters()['ei'].strokes])
    expected = origin + np.asarray(task.placement_m) + (points - 0.5) * task.scale_m
    np.testing.assert_allclose(starts, expected, atol=1e-9)
    # an ordinary trial of the same profile and seed is placed and sized by its own draws
    own_task = trial_task('ei', 'expert', 5)
    own_starts = np.array([own.position[s.start_index, :2] for s in own.strokes])
    np.testing.assert_allclose(own_starts, origin + np.asarray(own_task.placement_m)
                               + (points - 0.5) * own_task.scale_m, atol=1e-9)
    assert np.abs(own_starts - starts).max() > 1e-3
    assert plan.counterpart_of == task and plan.profile == 'expert' and plan.seed == 5
    labels = plan.as_ideal_motion().labels
    assert labels['skill'] == 'counterpart' and labels['task_skill'] == 'non_expert'
    assert labels['task_seed'] == 9101 and labels['profile'] == 'expert'


def test_a_counterpart_has_the_experts_skill_and_a_jitter_of_its_own():
    trials = [9101, 9102, 9103]
    non_experts = [plan_writing('ei', 'non_expert', s) for s in trials]
    first = [plan_counterpart('ei', 'non_expert', s, 1) for s in trials]
    second = [plan_counterpart('ei', 'non_expert', s, 2) for s in trials]
    features = [measure_features(p) for p in first + second]
    assert all(f['hesitation_count'] == 0 and f['stroke_count'] == 5 for f in features)
    assert all(6.0 <= f['total_duration_s'] <= 8.5 for f in features)   # the expert's pace
    non_expert_features = [measure_features(p) for p in non_experts]
    assert mean(features, 'harai_end_force_ratio') < 0.5 < mean(non_expert_features,
                                                                'harai_end_force_ratio')
    assert mean(features, 'tome_end_press_ratio') > 1.35 > mean(non_expert_features,
                                                                'tome_end_press_ratio')
    # reproducible by (trial, jitter seed); another jitter seed, another trial of the expert
    again = plan_counterpart('ei', 'non_expert', 9101, 1)
    np.testing.assert_array_equal(again.position, first[0].position)
    for a, b in zip(first, second):
        assert len(a) != len(b) or np.abs(a.position - b.position).max() > 1e-4
    # a stream of its own: not the expert's ordinary trial of that seed, nor the counterpart of
    # another trial with the same jitter seed moved to this trial's place
    ordinary = plan_writing('ei', 'expert', 1)
    assert len(ordinary) != len(first[0]) or not np.allclose(ordinary.position, first[0].position)
    assert first[0].duration != first[1].duration
    # the expert's shape: stroke ends of two counterparts of a trial lie within the expert's
    # own spread (mm), those of the non-expert trial several mm away (its short harai)
    ends = [stroke_endpoints(p)[:, 1] for p in (non_experts[0], first[0], second[0])]
    floor = np.linalg.norm(ends[1] - ends[2], axis=1).max()
    assert floor < 0.006, floor
    assert np.linalg.norm(ends[0] - ends[1], axis=1).max() > 1.5 * floor


def test_a_counterpart_is_of_its_trials_character():
    with pytest.raises(ValueError, match="trial's character"):
        plan_writing('ju', 'expert', 1, task=trial_task('ei', 'non_expert', 9101))
