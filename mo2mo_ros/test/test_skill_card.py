"""The skill card (mo2mo_ros.evaluation) on real parts: planned trials (operator.plan_writing)
as a leader records them (its force convention, the hand's push on the moving masses, the
sensors' noise), with faults injected one at a time so that each metric is seen to count them,
and one trial recorded through the real bilateral loop (MuJoCo leader and follower, the
controller, the hand), no ROS."""
from dataclasses import replace

import numpy as np
import pytest

from mo2mo_ros.characters import find_character
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.evaluation import (METRICS, analyse, format_card, metric, pressing_force,
                                  skill_card, writing_metrics)
from mo2mo_ros.evaluation.plot import plot_card
from mo2mo_ros.evaluation.strokes import _runs
from mo2mo_ros.operator import load_profiles, plan_writing
from mo2mo_ros.tools.skill_card import main as skill_card_main

#: Moving mass the hand accelerates in z under bilateral control, leader + follower
#: (config/bilateral_controller.yaml's nominal 0.3 kg each): its m a is the +-1.7 N force spike
#: of a recorded leader at every touchdown and lift, with the brush in the air.
PAIR_MASS_KG = np.array([2.4, 1.4, 0.6])
FORCE_NOISE_N = 0.02         # config/sim_leader.yaml force_noise, rms per axis
ENCODER_STEP_M = 1e-6        # encoder resolution
ENCODER_NOISE_M = 2e-7       # config/sim_leader.yaml encoder_noise


def as_leader(motion: Motion, seed: int = 0) -> Motion:
    """An ideal follower motion (HandPlan.as_ideal_motion) as the leader's record of it: the
    hand's force, -F_paper + m a (Fz < 0 when pressing, spikes while the brush accelerates in the
    air), white force noise and the encoder's quantisation and noise."""
    rng = np.random.default_rng(seed)
    acc = np.gradient(np.gradient(motion.position, motion.t, axis=0), motion.t, axis=0)
    force = -motion.force + PAIR_MASS_KG * acc + FORCE_NOISE_N * rng.standard_normal(
        motion.force.shape)
    position = np.round((motion.position + ENCODER_NOISE_M * rng.standard_normal(
        motion.position.shape)) / ENCODER_STEP_M) * ENCODER_STEP_M
    return Motion(motion.t, position, force, dict(motion.labels))


def recorded(character='ei', profile='expert', seed=1, **faults) -> Motion:
    return as_leader(inject(plan_writing(character, profile, seed=seed).as_ideal_motion(),
                            plan_writing(character, profile, seed=seed), **faults), seed)


def inject(motion: Motion, plan, stop_s: float = 0.0, stop_stroke: int = 2,
           lift=None, blot_n: float = 0.0, blot_stroke: int = 2) -> Motion:
    """Faults written into an ideal motion at the middle of a stroke (by the plan's StrokeSpan):
    stop_s: the brush halts there for stop_s, pressing (a hesitation);
    lift: (height_m, duration_s): the brush leaves the paper there (no force, z raised);
    blot_n: a 40 ms down-force bump of blot_n newtons."""
    t, pos, force = motion.t.copy(), motion.position.copy(), motion.force.copy()
    span = plan.strokes[stop_stroke]
    k = (span.start_index + span.ending_index) // 2
    if stop_s:
        n = int(round(stop_s * plan.rate_hz))
        pos = np.concatenate([pos[:k], np.repeat(pos[k:k + 1], n, axis=0), pos[k:]])
        force = np.concatenate([force[:k], np.repeat(force[k:k + 1], n, axis=0), force[k:]])
        t = np.arange(len(pos)) / plan.rate_hz
    if lift is not None:
        height, duration = lift
        n = int(round(duration * plan.rate_hz))
        ramp = np.sin(np.linspace(0, np.pi, n)) ** 2
        pos[k:k + n, 2] += height * ramp
        force[k:k + n, 2] *= np.clip(1 - 3 * ramp, 0, 1)
    if blot_n:
        span = plan.strokes[blot_stroke]
        k = (span.start_index + span.ending_index) // 2
        force[:, 2] += blot_n * np.exp(-0.5 * ((t - t[k]) / 0.015) ** 2) * (force[:, 2] > 0)
    return Motion(t, pos, force, dict(motion.labels))


def endings_right(writing):
    return [s.ending == writing.character.strokes[s.spec_index].ending for s in writing.strokes]


# ----------------------------------------------------------------------------------------------

def test_pressing_force_is_positive_in_either_convention():
    ideal = plan_writing('ei', 'expert', seed=1).as_ideal_motion()     # follower: Fz > 0
    leader = as_leader(ideal)                                          # leader: Fz < 0
    assert pressing_force(ideal).max() > 1.0
    np.testing.assert_allclose(pressing_force(leader), -leader.force[:, 2])
    writing = ideal.force[:, 2] > 0.5
    assert np.median(pressing_force(leader)[writing]) > 0.5


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_an_expert_as_recorded_writes_one_contact_per_stroke_and_every_ending(seed):
    motion = recorded(seed=seed)
    # the noise and the leader's inertial spikes are real: a plain threshold splits the strokes
    raw = _runs(pressing_force(motion) > 0.1)
    assert len(raw) > 5
    writing = analyse(motion, 'ei')
    assert [len(s.contacts) for s in writing.strokes] == [1] * 5
    assert [s.ending for s in writing.strokes] == ['tome', 'hane', 'harai', 'harai', 'harai']
    metrics = writing_metrics(writing)
    assert metrics['hesitations'] == [0.0] * 5
    assert metrics['blots'] == [0.0] * 5


def test_the_non_experts_weak_endings_hesitations_and_tremor_show():
    expert = [analyse(recorded('ei', 'expert', s), 'ei') for s in (1, 2)]
    non_expert = [analyse(recorded('ei', 'non_expert', s), 'ei') for s in (101, 102)]
    for seed, w in zip((101, 102), non_expert):
        assert len(w.strokes) == 5
        # its tome is a stop (right); its harai and its stub of a hane stop too (wrong)
        assert [s.ending for s in w.strokes] == ['tome'] * 5
        planned = len(plan_writing('ei', 'non_expert', seed=seed).hesitations)
        found = sum(writing_metrics(w)['hesitations'])
        assert planned >= 2 and found >= planned - 1
    tremor = {name: np.mean([writing_metrics(w)['tremor_mm'] for w in ws])
              for name, ws in (('expert', expert), ('non-expert', non_expert))}
    assert tremor['non-expert'] > 2 * tremor['expert']


def test_an_injected_hesitation_is_counted_on_its_stroke():
    clean = writing_metrics(analyse(recorded(), 'ei'))['hesitations']
    halted = writing_metrics(analyse(recorded(stop_s=0.3, stop_stroke=2), 'ei'))
    assert clean == [0.0] * 5
    assert halted['hesitations'] == [0.0, 0.0, 1.0, 0.0, 0.0]
    short = writing_metrics(analyse(recorded(stop_s=0.08, stop_stroke=2), 'ei'))
    assert short['hesitations'] == [0.0] * 5       # a pause for a gather is no hesitation


def test_a_harai_cut_to_a_tome_and_a_missing_hane_are_recognised_wrong():
    profile = load_profiles()['expert']
    non_expert = load_profiles()['non_expert']
    blunt = replace(profile, name='expert', endings={**profile.endings,
                                                     'harai': non_expert.endings['harai'],
                                                     'hane': non_expert.endings['hane']})
    plan = plan_writing('ei', blunt, seed=1)
    writing = analyse(as_leader(plan.as_ideal_motion()), 'ei')
    assert [s.ending for s in writing.strokes] == ['tome'] * 5
    assert endings_right(writing) == [True, False, False, False, False]
    assert writing_metrics(writing)['ending_right'] == [1.0, 0.0, 0.0, 0.0, 0.0]


def test_sensor_chatter_is_bridged_but_a_lift_mid_stroke_is_not():
    chatter = analyse(recorded(lift=(0.0, 0.02)), 'ei')     # force lost for 20 ms, tip down
    assert [len(s.contacts) for s in chatter.strokes] == [1] * 5
    lifted = analyse(recorded(lift=(0.002, 0.15)), 'ei')    # 2 mm up for 150 ms
    assert [len(s.contacts) for s in lifted.strokes] == [1, 1, 2, 1, 1]
    metrics = writing_metrics(lifted)
    assert metrics['one_contact'] == [1.0, 1.0, 0.0, 1.0, 1.0]
    assert metrics['stroke_count_right'] == 100.0
    # lifted to hover height it is two strokes: the count is wrong, and the character's five
    # strokes are still found among the six by their start and end points
    high = analyse(recorded(lift=(0.008, 0.3)), 'ei')
    assert len(high.strokes) == 6
    assert writing_metrics(high)['stroke_count_right'] == 0.0
    assert sorted(s.spec_index for s in high.strokes if s.spec_index is not None) == \
        [0, 1, 2, 3, 4]


def test_a_pressure_spike_mid_stroke_is_a_blot():
    clean = writing_metrics(analyse(recorded(), 'ei'))['blots']
    spiked = writing_metrics(analyse(recorded(blot_n=1.0, blot_stroke=4), 'ei'))['blots']
    assert clean == [0.0] * 5
    assert spiked == [0.0, 0.0, 0.0, 0.0, 1.0]
    # the same spike at a corner is the corner's re-press, skill (stroke 3 turns at its middle)
    cornered = writing_metrics(analyse(recorded(blot_n=1.0, blot_stroke=2), 'ei'))
    assert cornered['blots'] == [0.0] * 5


def test_card_table_ratios_and_figure(tmp_path):
    motions = {'expert': [recorded('ei', 'expert', s) for s in (1, 2)],
               'non-expert': [recorded('ei', 'non_expert', s) for s in (101, 102)]}
    card = skill_card(motions, 'ei', reference_label='expert')
    expert, non_expert = card.labels['expert'], card.labels['non-expert']
    assert expert.summary['ending_right'] == 100.0 and non_expert.summary['ending_right'] == 20.0
    assert expert.summary['one_contact'] == 100.0
    assert expert.summary['pressure_r'] > 0.9 > non_expert.summary['pressure_r']
    assert non_expert.versus['duration_s'] > 1.15 and expert.versus['duration_s'] == 1.0
    text = format_card(card)
    assert '| non-expert | 2 | 20 | 100 |' in text
    assert 'writing duration / expert' in text and 'blots / trial - expert' in text
    png = plot_card(card, tmp_path / 'card.png')
    assert png.stat().st_size > 10_000
    data = card.as_dict()
    assert data['labels']['non-expert']['per_stroke'][2]['endings']['tome'] == 2


def test_a_metric_is_one_registered_function():
    @metric('test_strokes_found', 'strokes found', '', 'writing', 'mean')
    def _strokes_found(writing, context):
        """Strokes found in the trial."""
        return float(len(writing.strokes))
    try:
        card = skill_card({'expert': [recorded()]}, 'ei')
        assert card.labels['expert'].summary['test_strokes_found'] == 5.0
        assert 'strokes found' in format_card(card)
    finally:
        del METRICS['test_strokes_found']


def test_command_line_reads_bags_by_label(tmp_path):
    from mo2mo_ros.bags import write_motion
    for skill, profile, seed in (('expert', 'expert', 1), ('non-expert', 'non_expert', 101)):
        write_motion(tmp_path / 'bags' / f'{skill}_ei_1', recorded('ei', profile, seed)
                     .resampled(1000.0), custom_data={'skill': skill, 'task': 'ei', 'trial': 1})
    out = tmp_path / 'card'
    assert skill_card_main([str(tmp_path / 'bags'), '--character', '永',
                            '--reference-label', 'expert', '--out', str(out)]) == 0
    text = (out / 'skill_card.md').read_text()
    assert '| expert | 1 | 100 | 100 |' in text and '| non-expert | 1 | 20 |' in text
    assert (out / 'skill_card_ei.png').exists() and (out / 'skill_card.json').exists()


def test_command_line_without_bags_says_so_in_one_line(tmp_path, capsys):
    """A folder with no bag in it (bags.find_bags, the one the train command uses too) and a
    path that is neither: one line on stderr naming it, exit 1, no card written."""
    (tmp_path / 'empty').mkdir()
    for path, says in ((tmp_path / 'empty', 'no bag (folder with metadata.yaml) under'),
                       (tmp_path / 'missing', 'is neither a bag nor a folder of bags')):
        assert skill_card_main([str(path), '--out', str(tmp_path / 'card')]) == 1
        error = capsys.readouterr().err
        assert error.startswith('skill_card: ') and says in error and error.count('\n') == 1
    assert not (tmp_path / 'card').exists()


# ----------------------------------------------------------------------------------------------

def bilateral_recording(plan) -> Motion:
    """The leader's record of a plan written through the real loop, as the graph's nodes run it
    but in one process: MuJoCo leader and follower (paper of config/sim_follower.yaml, the
    sensors' noise of config/sim_*.yaml), the bilateral controller at 1 kHz, the hand impedance
    following the plan; position as the leader's encoder reads it, force as the controller
    estimates it (RFOB)."""
    from mo2mo_ros.control.law import GRAVITY, BilateralController, ControllerConfig
    from mo2mo_ros.operator.hand import HandImpedance
    from mo2mo_ros.robots.robot_model import BrushRobot, PaperContact, SensorConfig
    config = ControllerConfig()
    leader = BrushRobot(False, sensors=SensorConfig(encoder_noise=ENCODER_NOISE_M,
                                                    force_noise=FORCE_NOISE_N, seed=1))
    follower = BrushRobot(True, PaperContact(stiffness=1000.0, damping=10.0, friction=0.3),
                          sensors=SensorConfig(encoder_noise=ENCODER_NOISE_M,
                                               force_noise=FORCE_NOISE_N, seed=2))
    leader.reset(plan.position[0])
    follower.reset(plan.position[0])
    law = BilateralController(config)
    hand = HandImpedance.from_profile(plan.profile)
    substeps = int(round(config.period / leader.timestep))
    tau_l = tau_f = np.array([0.0, 0.0, config.gravity_axis_mass * GRAVITY])
    n = int(plan.duration / config.period)
    position, force = np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        law.observe(leader.measured_position, tau_l, follower.measured_position, tau_f)
        tau_l, tau_f = law.bilateral()
        p, v, press = plan.sample(k * config.period)
        leader.step(tau_l, hand.force(p, v, press, leader.position, leader.velocity), substeps)
        follower.step(tau_f, None, substeps)
        position[k], force[k] = leader.measured_position, law.leader.external_force
    return Motion(np.arange(n) * config.period, position, force,
                  {'skill': plan.profile, 'task': plan.character})


def test_an_expert_recorded_through_the_bilateral_loop():
    motion = bilateral_recording(plan_writing('ei', 'expert', seed=1, origin=(0.10, 0.10),
                                              rest=(0.145, 0.055, 0.02)))
    assert len(_runs(pressing_force(motion) > 0.1)) > 5    # what a threshold finds
    writing = analyse(motion, find_character('ei'))
    assert [len(s.contacts) for s in writing.strokes] == [1] * 5
    assert [s.ending for s in writing.strokes] == ['tome', 'hane', 'harai', 'harai', 'harai']
    metrics = writing_metrics(writing)
    assert sum(metrics['hesitations']) == 0 and sum(metrics['blots']) == 0
    assert 5.0 < metrics['jerk_rms'] < 100.0
