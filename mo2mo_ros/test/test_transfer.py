"""The transfer evaluation: its scoring on real motions, its config checks, and the `transfer`
command end to end, reduced (a thin GAN trained on 十, scored on 一 it never saw), through the
node graph as `demo` records."""
import json
from pathlib import Path
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from mo2mo_ros.translators.gan.config import load_config
from mo2mo_ros.operator.planner import plan_counterpart, plan_writing
from mo2mo_ros.bags import read_labels, read_motion
from mo2mo_ros.core.names import AXES, LEADER_MOTION
from mo2mo_ros.tools.evaluate import BASELINE
from mo2mo_ros.tools.scoring import IDEAL_EXPERT, gap_interval
from mo2mo_ros.tools.transfer import (ANOTHER_EXPERT, COPIED, EXPERT_HAND, FLOOR, FLOOR_AS_WRITTEN,
                                      GENERATED, NearestExpertCopy, epochs_for,
                                      format_paired_report, format_report, gap_closed,
                                      load_evaluation_config, score_character, score_trials,
                                      summarise, summarise_paired)
from mo2mo_ros.translators.expert_hand import ExpertHand

ROOT = Path(__file__).resolve().parents[1]
SMALL_GAN = dict(window=128, train_window_step=16, translate_window_step=32, ngf=8, ndf=8,
                 unet_levels=4, n_layers_d=2, batch_size=8, epochs=2, epochs_decay=0,
                 device='cpu')


def motions(character, profile, seeds):
    out = []
    for seed in seeds:
        motion = plan_writing(character, profile, seed=seed).as_ideal_motion(0.3).resampled(100.0)
        motion.labels['bag'] = f'{character}/{profile}#{seed}'
        out.append(motion)
    return out


class Identity:
    def translate(self, motion):
        return motion


def test_scores_each_character_against_its_own_experts_beside_the_copied_expert():
    config = load_config()
    training_experts = motions('ei', 'expert', [1, 2])
    per_character = {}
    for character in ('ei', 'ju'):
        per_character[character] = score_character(
            {GENERATED: Identity(), COPIED: NearestExpertCopy(training_experts, config)},
            motions(character, 'expert', [11, 12]), motions(character, 'non_expert', [21, 22]),
            100.0, config)
    ju = per_character['ju']
    assert len(ju) == 2 and all(t['expert'].startswith('ju/') for t in ju)
    # the identity is the non-expert itself; copying 永 onto 十 is far worse than the non-expert
    np.testing.assert_allclose(list(ju[0]['ratios'][GENERATED].values()), 1.0)
    assert min(ju[0]['ratios'][COPIED][a] for a in ('x', 'y')) > 1.0
    # the other expert trial of 十 is closer to the expert than the non-expert is
    assert max(ju[0]['ratios'][ANOTHER_EXPERT][a] for a in ('x', 'y')) < 1.0
    summary = summarise(per_character, held_out=['ju'])
    assert summary['held_out'] == ['ju']
    assert summary['held_out_mean'][GENERATED]['x'] == pytest.approx(1.0)
    assert not summary['verdict']['mean_ok'] and not summary['verdict']['each_ok']
    report = format_report(summary, ['ei'])
    assert '| ei (training character, fresh seeds) |' in report and '**mean over 1 held out**' in report


def test_evaluation_config_shares_no_seed_between_training_and_evaluation(tmp_path):
    config = load_evaluation_config()
    assert len(config['held_out_characters']) >= 30   # issue 28: >= 30 by default
    bad = dict(config, evaluation_seeds={'expert': [1], 'non_expert': [9101]})
    path = tmp_path / 'evaluation.yaml'
    path.write_text(yaml.safe_dump(bad, allow_unicode=True), encoding='utf-8')
    with pytest.raises(ValueError, match='disjoint'):
        load_evaluation_config(path)


@pytest.mark.parametrize('training, shared', [(['ei', '心'], '心'), (['方'], '亠'), (['口'], '口')])
def test_held_out_characters_share_no_glyph_or_component_with_training(tmp_path, training, shared):
    config = load_evaluation_config()
    path = tmp_path / 'evaluation.yaml'
    path.write_text(yaml.safe_dump(dict(config, training_characters=training),
                                   allow_unicode=True), encoding='utf-8')
    # 方 and 文 are both drawn from 亠; 右 from 丆 and 口
    with pytest.raises(ValueError, match=f'shares {shared}'):
        load_evaluation_config(path)


def test_a_model_of_several_characters_gets_their_share_of_the_epochs():
    config = load_config().replace(epochs=40, epochs_decay=20)
    assert epochs_for(config, 1) == (40, 20)
    assert epochs_for(config, 5) == (8, 4)
    assert epochs_for(config, 100) == (1, 0)     # never no training at all


def test_transfer_command_reduced_end_to_end(tmp_path):
    gan_config = tmp_path / 'gan_small.yaml'
    values = yaml.safe_load((ROOT / 'config' / 'gan.yaml').read_text())
    values.update(SMALL_GAN)
    gan_config.write_text(yaml.safe_dump(values))
    evaluation = tmp_path / 'evaluation.yaml'
    evaluation.write_text(yaml.safe_dump({
        'training_characters': ['ju'], 'held_out_characters': ['一'],
        'training_seeds': {'expert': [1, 2], 'non_expert': [101, 102]},
        'evaluation_seeds': {'expert': [9001], 'non_expert': [9101]}}, allow_unicode=True),
        encoding='utf-8')
    out = tmp_path / 'transfer'
    # through the node graph (--record-with graph): the headless default has its own tests
    # (test_headless.py), this one keeps the graph's recording path tested end to end
    command = [sys.executable, '-m', 'mo2mo_ros.tools.transfer', '--output-dir', str(out),
               '--evaluation-config', str(evaluation), '--gan-config', str(gan_config),
               '--record-with', 'graph']
    run = subprocess.run(command, capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert 'graph stopped cleanly' in run.stdout, run.stdout[-2000:]
    bags = sorted(p.name for p in (out / 'bags').iterdir())
    # each evaluation non-expert trial: its two counterparts and its ideal expert (the ceiling)
    assert bags == ['counterpart_non-expert_ju_1001_1', 'counterpart_non-expert_ju_1001_2',
                    'counterpart_non-expert_ju_1001_ideal_expert_1',
                    'counterpart_non-expert_u4e00_1001_1', 'counterpart_non-expert_u4e00_1001_2',
                    'counterpart_non-expert_u4e00_1001_ideal_expert_1',
                    'expert_ju_1', 'expert_ju_1001', 'expert_ju_2', 'expert_u4e00_1001',
                    'non-expert_ju_1', 'non-expert_ju_1001', 'non-expert_ju_2',
                    'non-expert_u4e00_1001']
    check_recorded_counterparts(out / 'bags', 'u4e00', 'non-expert_u4e00_1001', 9101)
    result = json.loads((out / 'transfer.json').read_text())
    assert result['held_out'] == ['u4e00']
    for name in (GENERATED, COPIED, EXPERT_HAND):   # (one expert trial each: no ANOTHER_EXPERT)
        ratios = result['characters']['u4e00'][name]['mean']
        assert len(ratios) == 6 and np.all(np.isfinite(list(ratios.values())))
    # 十's expert copied onto 一 writes the wrong character: farther than the non-expert in x-y
    assert max(result['characters']['u4e00'][COPIED]['mean'][a] for a in ('x', 'y')) > 1.0
    # the paired reference: against the counterpart, the floor the second one (as a
    # candidate aligned onto the input and as written), the gap closed
    paired = result['paired']
    assert paired['held_out'] == ['u4e00'] and len(paired['trials']['u4e00']) == 1
    trial, = paired['trials']['u4e00']
    assert trial['counterpart'] == 'counterpart_non-expert_u4e00_1001_1'
    for name in (GENERATED, COPIED, EXPERT_HAND, FLOOR, FLOOR_AS_WRITTEN, IDEAL_EXPERT):
        assert np.all(np.isfinite(list(trial['ratios'][name].values()))), name
    # the ceiling: the ideal expert of this task, recorded, labelled as written by its profile
    ideal = read_labels(out / 'bags' / 'counterpart_non-expert_u4e00_1001_ideal_expert_1')
    assert ideal['profile'] == 'ideal-expert' and ideal['counterpart_of'] == 'non-expert_u4e00_1001'
    assert set(paired['held_out_ceiling_share'][GENERATED]) == {'x', 'y', 'z', 'fx', 'fy', 'fz'}
    # the expert hand, fitted on the recorded training bags, is saved as data and loads again
    assert ExpertHand.load(out / 'expert_hand.json').translate(
        read_motion(out / 'bags' / 'non-expert_u4e00_1001', LEADER_MOTION)).labels[
            'timeline'] == 'expert'
    # an expert of this task is closer than the non-expert along 一's one horizontal stroke and in
    # pressure; across it (y) both differ by jitter alone (y 1.17 and 1.24 in two runs, < 1 in others)
    assert max(trial['ratios'][FLOOR][a] for a in ('x', 'z', 'fz')) < 1.0, trial['ratios'][FLOOR]
    assert set(paired['held_out_gap'][GENERATED]) == {'x', 'y', 'z', 'fx', 'fy', 'fz'}
    # judged by default: the project's default translator (the expert hand), each row against
    # its own timeline's floor, the GAN's row beside it with its interval
    assert result['translator'] == 'expert_hand' and paired['judged'] == EXPERT_HAND
    assert paired['verdict']['name'] == EXPERT_HAND
    assert paired['floors'][EXPERT_HAND] == FLOOR_AS_WRITTEN and paired['floors'][GENERATED] == FLOOR
    assert paired['floors'][COPIED] == FLOOR and paired['floors'][IDEAL_EXPERT] == FLOOR_AS_WRITTEN
    assert paired['held_out_gap'][EXPERT_HAND]['x'] == pytest.approx(gap_closed(
        trial['ratios'][EXPERT_HAND]['x'], trial['ratios'][FLOOR_AS_WRITTEN]['x']))
    report = (out / 'transfer_report.md').read_text(encoding='utf-8')
    assert '## Paired reference' in report
    assert '**gap closed, expert hand** (against second counterpart, as written)' in report
    assert '| gap closed, generated (against second counterpart) |' in report
    assert '**share of the ceiling, expert hand**' in report
    assert '## Paper metric' in report and '### generated' in report
    # the skill card of the held-out character (the judged translator's), measured from the
    # motions, and its figure
    assert '## Skill card of the held-out characters' in report and f'| {EXPERT_HAND} |' in report
    card = json.loads((out / 'transfer.json').read_text())['skill_cards']
    assert set(card) == {'u4e00', 'mean'} and 'ending_right' in card['mean']['counterpart']
    assert EXPERT_HAND in card['mean']
    assert (out / 'skill_card_u4e00.png').stat().st_size > 10_000
    # evaluate, given the held-out bags with their counterparts, scores the same pairs
    from mo2mo_ros.tools import evaluate
    held = ['expert_u4e00_1001', 'non-expert_u4e00_1001', 'counterpart_non-expert_u4e00_1001_1',
            'counterpart_non-expert_u4e00_1001_2']
    assert evaluate.main(['--model', result['model'], '--output', str(tmp_path / 'ev.json'),
                          '--bags', *(str(out / 'bags' / b) for b in held)]) == 0
    evaluated = json.loads((tmp_path / 'ev.json').read_text())
    again, = evaluated['paired']['trials']
    assert again['counterpart'] == trial['counterpart'] and again['non_expert'] == held[1]
    for name in (BASELINE, GENERATED, FLOOR, FLOOR_AS_WRITTEN):
        for axis, value in trial['distances'][name].items():
            assert again['distances'][name][axis] == pytest.approx(value, rel=1e-6), (name, axis)
    # every bag recorded: a rerun scores without starting the graph
    rerun = subprocess.run(command + ['--model', result['model']], capture_output=True, text=True,
                           timeout=1200)
    assert rerun.returncode == 0, rerun.stdout[-3000:] + rerun.stderr[-3000:]
    assert 'the graph is not started' in rerun.stdout and 'graph up' not in rerun.stdout
    assert '**gap closed, expert hand**' in rerun.stdout
    # a bad --set is refused before anything is recorded or trained
    typo = subprocess.run(command + ['--set', 'timeline=expret'], capture_output=True, text=True,
                          timeout=600)
    assert typo.returncode == 2 and 'timeline must be one of' in typo.stdout + typo.stderr
    assert 'graph' not in typo.stdout and 'train on' not in typo.stdout


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def test_transfer_interrupted_stops_its_graph_and_resumes_without_one(tmp_path):
    """Ctrl-C (SIGINT) while a trial is being written: exit 130, every node process it started
    stopped (rclpy's own signal handlers used to swallow it and leave them running), and the
    trial's bag labelled cut short, which a resumed run records again (issue 29 item 3: it
    used to keep 1.19 s of an 8 s trial as "recorded already")."""
    import queue
    import signal
    import threading
    evaluation = tmp_path / 'evaluation.yaml'
    evaluation.write_text(yaml.safe_dump({
        'training_characters': ['ju'], 'held_out_characters': ['一'],
        'training_seeds': {'expert': [1], 'non_expert': [101]},
        'evaluation_seeds': {'expert': [9001], 'non_expert': [9101]}}, allow_unicode=True),
        encoding='utf-8')
    out = tmp_path / 'transfer'
    command = [sys.executable, '-m', 'mo2mo_ros.tools.transfer', '--output-dir', str(out),
               '--evaluation-config', str(evaluation), '--record-with', 'graph']
    # a --model that is not there is refused before anything starts
    missing = subprocess.run(command + ['--model', str(tmp_path / 'none')], capture_output=True,
                             text=True, timeout=600)
    assert missing.returncode == 2 and 'none' in missing.stdout and 'graph' not in missing.stdout
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in run.stdout], daemon=True).start()
    seen, waited = [], 0
    try:
        while not any('graph ready' in line for line in seen):
            try:
                seen.append(lines.get(timeout=1))
            except queue.Empty:   # bring-up on a busy machine: 600 s is a hang guard
                assert run.poll() is None, 'transfer ended before its graph was ready:\n' + \
                    ''.join(seen)
                waited += 1
                assert waited < 600, ''.join(seen)
        children = _children(run.pid)
        assert len(children) == 3, seen                   # motion_copy_system, recorder, translator
        first = out / 'bags' / 'expert_ju_1'               # the first trial's, being written
        deadline = time.monotonic() + 600
        while not (first / 'metadata.yaml').exists():
            assert run.poll() is None and time.monotonic() < deadline, ''.join(seen)
            time.sleep(0.05)
        time.sleep(0.5)                                    # well inside its seconds of writing
        run.send_signal(signal.SIGINT)
        code = run.wait(timeout=300)
    finally:
        if run.poll() is None:
            run.kill()
    run.wait()
    time.sleep(0.5)
    while not lines.empty():
        seen.append(lines.get())
    text = ''.join(seen)
    assert code == 130 and 'interrupted' in text and 'graph stopped' in text, text
    from mo2mo_ros.client.console import Trial, trials_to_record
    from mo2mo_ros.bags import bag_cut_short, bag_is_complete
    assert not bag_is_complete(first) and bag_cut_short(first), text
    trial = Trial('expert', 1, 'ju', seed=1)
    assert trials_to_record([trial], out / 'bags', redo=False) == [trial]
    assert not [pid for pid in children if Path(f'/proc/{pid}').exists()
                and 'Z' not in Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1][:3]], text


def check_recorded_counterparts(bags, character, trial_bag, trial_seed):
    """Recorded through the graph, each counterpart is labelled as the counterpart of its trial
    and written where its plan puts it (the trial's placement and size): the follower's
    strokes lie along its plan's, not along an ordinary expert trial's of that seed."""
    from mo2mo_ros.bags import read_labels, read_motion
    operator = yaml.safe_load((ROOT / 'config' / 'operator.yaml').read_text())
    operator = next(iter(operator.values()))['ros__parameters']
    where = {k: operator[k] for k in ('origin', 'size', 'rest')}

    def apart(written, plan):   # mean distance [m] of the written strokes to the planned ones
        planned = plan.position[plan.pen_down, :2][::5]
        return float(np.mean([np.linalg.norm(planned - p, axis=1).min() for p in written]))
    ordinary = plan_writing(character, 'expert', 1, **where)
    for k in (1, 2):
        bag = bags / f'counterpart_{trial_bag}_{k}'
        assert read_labels(bag) == {
            'skill': 'counterpart', 'task': character, 'trial': k, 'profile': 'expert',
            'counterpart_of': trial_bag, 'task_skill': 'non-expert',
            'task_seed': str(trial_seed), 'seed': str(k)}
        follower = read_motion(bag, '/follower/state')
        on_paper = follower.position[:, 2] < 0.0
        written = follower.position[on_paper, :2][::5]
        plan = plan_counterpart(character, 'non_expert', trial_seed, k, **where)
        # written at the counterpart's pace: from the first touchdown to the last lift as long
        # as its plan (in sim time; the bag's own length adds the hold before and after, which
        # grows with the wall time the goal and the stop take on a busy machine)
        span = np.ptp(follower.t[on_paper])
        assert span == pytest.approx(np.ptp(plan.t[plan.pen_down]), abs=0.3), span
        own, other = apart(written, plan), apart(written, ordinary)
        assert own < 0.001 and own < 0.5 * other, (own, other)


# ----------------------------------------------------------------------------------------------
# The paired reference: every candidate against the counterpart of its trial
# ----------------------------------------------------------------------------------------------

def counterpart_motions(character, trial_seed, jitter_seeds, bag):
    out = []
    for k, seed in enumerate(jitter_seeds, 1):
        motion = plan_counterpart(character, 'non_expert', trial_seed, seed).as_ideal_motion(
            0.3).resampled(100.0)
        motion.labels['bag'] = f'counterpart_{bag}_{k}'
        out.append(motion)
    return out


class CopyOf:
    """Translates every trial into the given motion of its bag, aligned onto the input (as the
    floor is): what a translation that wrote exactly that would score."""

    def __init__(self, motions: dict, config):
        self.copies = {bag: NearestExpertCopy([m], config) for bag, m in motions.items()}

    def translate(self, motion):
        return self.copies[motion.labels['bag']].translate(motion)


def test_paired_scores_against_the_counterpart_with_the_second_as_floor():
    config = load_config()
    per_character, floors = {}, {}
    for character in ('ei', 'ju'):
        non_experts = motions(character, 'non_expert', [9101, 9102])
        counterparts = {m.labels['bag']: counterpart_motions(character, int(m.labels['trial']),
                                                            [1, 2], m.labels['bag'])
                        for m in non_experts}
        floors.update({bag: c[1] for bag, c in counterparts.items()})
        scored = score_trials(
            {GENERATED: Identity(), 'the floor copied': CopyOf(floors, config),
             COPIED: NearestExpertCopy(motions('ei', 'expert', [1, 2]), config)},
            motions(character, 'expert', [11, 12]), non_experts, 100.0, config,
            counterparts=counterparts)
        assert len(scored['paper']) == len(scored['paired']) == 2
        # the paper's rows are score_character's, against the nearest expert trial
        paper = score_character({GENERATED: Identity()}, motions(character, 'expert', [11, 12]),
                                non_experts, 100.0, config)
        assert [t['expert'] for t in paper] == [t['expert'] for t in scored['paper']]
        per_character[character] = scored['paired']
    ju = per_character['ju']
    assert {t['counterpart'] for t in ju} == {'counterpart_ju/non_expert#9101_1',
                                              'counterpart_ju/non_expert#9102_1'}
    for table in ju:
        np.testing.assert_allclose(list(table['ratios'][GENERATED].values()), 1.0)
        # the floor: another jitter of the same task is much closer than the non-expert in x-y
        assert max(table['ratios'][FLOOR][a] for a in ('x', 'y')) < 0.8, table['ratios'][FLOOR]
        assert table['distances'][FLOOR_AS_WRITTEN]['x'] > 0
        np.testing.assert_allclose(list(table['ratios']['the floor copied'].values()),
                                   list(table['ratios'][FLOOR].values()))
    summary = summarise_paired(per_character, held_out=['ju'])
    # the non-expert closes none of the gap, a copy of the floor all of it
    np.testing.assert_allclose(list(summary['held_out_gap'][GENERATED].values()), 0.0, atol=1e-12)
    np.testing.assert_allclose(list(summary['held_out_gap']['the floor copied'].values()), 1.0)
    assert not summary['verdict']['mean_ok'] and not summary['verdict']['each_ok']
    worst = summary['verdict']['worst']['x']
    assert worst['character'] == 'ju' and worst['trial'].startswith('ju/non_expert#')
    assert summary['training_closer_than_copy']['of'] == 6     # 永 as the training character
    report = format_paired_report(summary)
    assert '**gap closed, generated** (against second counterpart) | 0.00 |' in report
    assert 'r, second counterpart (floor of generated, the floor copied, copied expert)' in report
    assert 'no held-out character below 0.3: not met' in report


def test_gap_interval_is_a_seeded_bootstrap_over_the_characters_and_pairs_two_candidates():
    """gap_interval: a candidate as close on every character has a point interval at its gap; one
    that is as close on average but varies has a wide one around it; the paired difference of two
    candidates cancels what the characters share; the report shows the generated one's."""
    def table(distances, non_expert='n'):
        return {'distances': {BASELINE: dict.fromkeys(AXES, 1.0),
                              **{k: dict.fromkeys(AXES, v) for k, v in distances.items()}},
                'ratios': {k: dict.fromkeys(AXES, v) for k, v in distances.items()},
                'non_expert': non_expert}
    per_character = {f'c{k}': [table({FLOOR: 0.5, 'steady': 0.75, 'better': 0.65,
                                      GENERATED: 0.5 if k % 2 else 1.0}, f'c{k}#1')]
                     for k in range(10)}
    summary = summarise_paired(per_character, held_out=list(per_character))
    interval = summary['held_out_gap_interval']
    assert interval['steady']['x'] == pytest.approx((0.5, 0.5))
    assert summary['held_out_gap'][GENERATED]['x'] == pytest.approx(0.5)
    low, high = interval[GENERATED]['x']
    assert low < 0.3 and high > 0.7, (low, high)
    characters = summary['characters']
    paired = gap_interval(characters, ['better', GENERATED], FLOOR, minus='steady')
    assert paired['better']['fz'] == pytest.approx((0.2, 0.2))   # the same 0.1 of r everywhere
    assert paired[GENERATED]['fz'][0] < 0 < paired[GENERATED]['fz'][1]
    assert gap_interval(characters, [GENERATED], FLOOR) == gap_interval(characters, [GENERATED],
                                                                        FLOOR)   # seeded
    assert 'steady' not in gap_interval({**characters, 'c99': {FLOOR: characters['c0'][FLOOR]}},
                                        ['steady'], FLOOR)   # missing on a character: none
    assert '| gap closed, generated: 95% interval over the characters (bootstrap) |' \
        in format_paired_report(summary)


def test_skill_cards_label_every_characters_translation_with_the_judged_row(tmp_path):
    """skill_cards(label=): each character's card and the mean carry the judged translator's
    row (once a loop over the card's labels overwrote `label`: from the second character on, the
    translations were lost under the counterpart's and the mean was the first character's)."""
    from mo2mo_ros.tools.transfer import skill_cards
    recorded = {}
    for character in ('ju', 'ei'):
        non_experts = motions(character, 'non_expert', [9101])
        recorded[character] = {'non-expert': non_experts, 'counterparts': {
            m.labels['bag']: counterpart_motions(character, int(m.labels['trial']), [1],
                                                 m.labels['bag']) for m in non_experts}}
    markdown, data = skill_cards(recorded, Identity(), ['ju', 'ei'], tmp_path, EXPERT_HAND)
    for character in ('ju', 'ei'):
        assert list(data[character]['labels']) == ['non-expert', EXPERT_HAND, 'counterpart']
    assert markdown.count(f'| {EXPERT_HAND} | 1 |') == 2     # a row in each character's card
    mean = data['mean']   # the identity writes the non-expert: its means are the non-expert's
    assert mean[EXPERT_HAND]['duration_s'] == pytest.approx(mean['non-expert']['duration_s'])
    assert mean[EXPERT_HAND]['duration_s'] != pytest.approx(
        data['ju']['labels']['non-expert']['summary']['duration_s'])   # over both, not one


class HandsForce:
    """The motion in the leader's convention (the hand's Fz, < 0 pressing) and pressing 2 N
    where the brush is in the air too, as a hand carrying it does."""
    def translate(self, motion):
        from mo2mo_ros.core.motion import Motion
        force = motion.force.copy()
        force[:, 2] = np.where(motion.position[:, 2] <= 0, -force[:, 2], -2.0)
        return Motion(motion.t, motion.position, force, motion.labels)


def test_calligraphy_inks_where_the_tip_is_on_the_paper_in_either_convention(tmp_path):
    """calligraphy(): the first `count` characters' non-expert, translation and counterpart
    rendered; a hand's force (leader convention, 2 N while carrying the brush in the air) inks
    exactly what the same motion in the follower's convention does."""
    from mo2mo_ros.core.calligraphy import ink_coverage
    from mo2mo_ros.tools.transfer import calligraphy
    recorded = {}
    for character in ('ju', 'ei', 'dai'):
        non_experts = motions(character, 'non_expert', [9101])
        recorded[character] = {'non-expert': non_experts, 'counterparts': {
            m.labels['bag']: counterpart_motions(character, int(m.labels['trial']), [1],
                                                 m.labels['bag']) for m in non_experts}}
    markdown = calligraphy(recorded, HandsForce(), ['ju', 'ei', 'dai'], tmp_path, EXPERT_HAND,
                           count=2)
    assert markdown.count('\n| ') == 2 and 'dai' not in markdown     # two rows, then stops
    for character in ('ju', 'ei'):
        paths = {name: tmp_path / f'calligraphy_{character}_{name}.png'
                 for name in ('non_expert', 'translation', 'counterpart')}
        coverage = {name: ink_coverage(path) for name, path in paths.items()}
        assert coverage['non_expert'] > 0.005 and coverage['counterpart'] > 0.005
        assert coverage['translation'] == pytest.approx(coverage['non_expert'], rel=0.02)
    assert not (tmp_path / 'calligraphy_dai_non_expert.png').exists()


def test_transfer_judges_the_projects_default_translator_unless_told():
    """--translator: the default is the one `mo2mo train` fits (translators.DEFAULT_TRANSLATOR,
    one constant for both), gan judges the paper's model; another kind is refused."""
    from mo2mo_ros.tools import train, transfer
    from mo2mo_ros.translators import DEFAULT_TRANSLATOR
    args = transfer.build_parser().parse_args([])
    assert args.translator == DEFAULT_TRANSLATOR == 'expert_hand'
    assert train.build_parser().parse_args(['--bags', 'b']).translator == DEFAULT_TRANSLATOR
    assert transfer.JUDGED_ROWS[args.translator] == EXPERT_HAND
    assert transfer.JUDGED_ROWS[transfer.build_parser().parse_args(
        ['--translator', 'gan']).translator] == GENERATED
    with pytest.raises(SystemExit):
        transfer.build_parser().parse_args(['--translator', 'pix2pix'])


def test_gap_closed():
    assert gap_closed(1.0, 0.5) == 0.0 and gap_closed(0.5, 0.5) == 1.0
    assert gap_closed(0.75, 0.5) == pytest.approx(0.5) and gap_closed(1.5, 0.5) == -1.0
    assert np.isnan(gap_closed(0.5, 1.0))     # the floor no closer than the non-expert: no gap


@pytest.mark.parametrize('tuning, complaint', [(['心'], 'is one of the held_out_characters'),
                                               (['ei'], 'is one of the training_characters'),
                                               (['品'], 'shares 口 with the held-out')])
def test_tuning_characters_are_kept_apart_from_the_judged_ones(tmp_path, tuning, complaint):
    config = load_evaluation_config()
    assert config['tuning_characters'] and config['counterpart_seeds'] == [1, 2]
    path = tmp_path / 'evaluation.yaml'
    path.write_text(yaml.safe_dump(dict(config, tuning_characters=tuning), allow_unicode=True),
                    encoding='utf-8')
    with pytest.raises(ValueError, match=complaint):
        load_evaluation_config(path)
