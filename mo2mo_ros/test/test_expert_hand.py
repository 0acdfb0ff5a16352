"""The expert-hand translator (translators/expert_hand.py, issue 28): fitted on the five training
characters' recorded-like trials (bench_gan.recorded_like: the hand impedance driving the robots'
mass against the paper, the brush pressing below z = 0), it writes a character it never saw as
the expert writes the same task (its counterpart), keeps the input's strokes, and its model is
data that round-trips."""
import json
from pathlib import Path
import sys

import numpy as np
import pytest

from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.replay import acceleration
from mo2mo_ros.translators import MotionTranslator
from mo2mo_ros.evaluation import dtw
from mo2mo_ros.operator.planner import plan_counterpart, plan_writing
from mo2mo_ros.translators.expert_hand import FORMAT, ExpertHand, segments

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'bench'))
from bench_gan import recorded_like  # noqa: E402

RATE = 100.0
TRAINING = ('ei', 'u6c34', 'dai', 'u65e5', 'u571f')      # 永 水 大 日 土: evaluation.yaml's


def motion(plan, **labels):
    m = recorded_like(plan, rate_hz=RATE)
    m.labels.update(labels)
    return m


def trials(character, profile, seeds):
    return [motion(plan_writing(character, profile, seed=s), task=character, trial=s,
                   skill=profile) for s in seeds]


@pytest.fixture(scope='module')
def model():
    experts = [m for c in TRAINING for m in trials(c, 'expert', (1, 2, 3))]
    non_experts = [m for c in TRAINING for m in trials(c, 'non_expert', (21, 22, 23))]
    return ExpertHand.fit(experts, non_experts, RATE)


def strokes(m):
    return [s for s in segments(m) if s.contact]


def test_an_unseen_character_is_written_as_the_expert_writes_its_task(model):
    assert isinstance(model, MotionTranslator)
    character, seed = 'ju', 31                     # 十: never in the training
    non_expert = trials(character, 'non_expert', (seed,))[0]
    counterpart = motion(plan_counterpart(character, 'non_expert', seed, 1))
    out = model.translate(non_expert)
    assert out.labels['timeline'] == 'expert' and out.labels['task'] == character
    assert np.all(np.isfinite(out.position)) and np.all(np.isfinite(out.force))
    assert np.all(np.diff(out.t) > 0) and out.t[0] == non_expert.t[0]
    # the controller replays it: its acceleration (the replay's own measure) under the limit
    assert np.abs(acceleration(out)).max() <= model.max_acceleration + 1e-9
    unlimited = ExpertHand(**{**vars(model), 'max_acceleration': 0.0}).translate(non_expert)
    assert np.abs(acceleration(unlimited)).max() > model.max_acceleration   # the check can fail
    # the task is the input's: as many strokes, each where the input drew it
    assert len(strokes(out)) == len(strokes(non_expert)) == len(strokes(counterpart))
    for a, b in zip(strokes(out), strokes(non_expert)):
        centre_out = out.position[a.start:a.end, :2].mean(0)
        centre_in = non_expert.position[b.start:b.end, :2].mean(0)
        assert np.linalg.norm(centre_out - centre_in) < 0.01
    # the skill is the expert's: closer to the counterpart than the input on depth and
    # down-force (the axes the expert's hand sets outright), the pace the expert's
    def distance(m, axis):
        return dtw.per_axis_distance(counterpart, m, (axis,))[axis]
    for axis in ('z', 'fz'):
        assert distance(out, axis) < 0.7 * distance(non_expert, axis), axis
    duration = {'out': np.ptp(out.t), 'in': np.ptp(non_expert.t), 'cp': np.ptp(counterpart.t)}
    assert abs(duration['out'] - duration['cp']) < abs(duration['in'] - duration['cp']), duration


def test_the_model_is_data_that_round_trips_and_a_bad_file_is_refused(model, tmp_path):
    non_expert = trials('ju', 'non_expert', (32,))[0]
    path = model.save(tmp_path / 'expert_hand.json')
    again = ExpertHand.load(path)
    np.testing.assert_array_equal(again.translate(non_expert).position,
                                  model.translate(non_expert).position)
    np.testing.assert_array_equal(again.translate(non_expert).force,
                                  model.translate(non_expert).force)
    data = json.loads(path.read_text())
    for bad in ({**data, 'format': 'mo2mo_ros.gan/1'}, [1, 2], 'x'):
        (tmp_path / 'bad.json').write_text(json.dumps(bad))
        with pytest.raises(ValueError, match='not an expert-hand model'):
            ExpertHand.load(tmp_path / 'bad.json')
    (tmp_path / 'torn.json').write_text(path.read_text()[:100])
    with pytest.raises(ValueError, match='torn.json'):
        ExpertHand.load(tmp_path / 'torn.json')
    assert path.read_text() == json.dumps(data)          # the original is left as it was
    assert data['format'] == FORMAT


def test_it_refuses_what_it_cannot_fit_or_write(model):
    experts = trials('ei', 'expert', (1,))
    no_task = [Motion(m.t, m.position, m.force, {}) for m in trials('dai', 'non_expert', (21,))]
    with pytest.raises(ValueError, match='no training pair'):
        ExpertHand.fit(experts, no_task, RATE)
    hovering = trials('ju', 'non_expert', (33,))[0]
    hovering.position[:, 2] = 0.01                           # never touches the paper
    with pytest.raises(ValueError, match='never touches the paper'):
        model.translate(hovering)
