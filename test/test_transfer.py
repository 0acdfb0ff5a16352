"""The transfer evaluation: its scoring on real motions, its config checks, and the `transfer`
command end to end, reduced (a thin GAN trained on 十, scored on 一 it never saw), through the
node graph as `demo` records."""
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from mo2mo_ros.core.gan.config import load_config
from mo2mo_ros.core.operator_model import plan_writing
from mo2mo_ros.tools.transfer import (ANOTHER_EXPERT, COPIED, GENERATED, NearestExpertCopy,
                                      epochs_for, format_report, load_evaluation_config,
                                      score_character, summarise)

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
    assert len(config['held_out_characters']) >= 10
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
    command = [sys.executable, '-m', 'mo2mo_ros.tools.transfer', '--output-dir', str(out),
               '--evaluation-config', str(evaluation), '--gan-config', str(gan_config)]
    run = subprocess.run(command, capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert 'graph stopped cleanly' in run.stdout, run.stdout[-2000:]
    bags = sorted(p.name for p in (out / 'bags').iterdir())
    assert bags == ['expert_ju_1', 'expert_ju_1001', 'expert_ju_2', 'expert_u4e00_1001',
                    'non-expert_ju_1', 'non-expert_ju_1001', 'non-expert_ju_2',
                    'non-expert_u4e00_1001']
    result = json.loads((out / 'transfer.json').read_text())
    assert result['held_out'] == ['u4e00']
    for name in (GENERATED, COPIED):   # (one expert trial each: no ANOTHER_EXPERT here)
        ratios = result['characters']['u4e00'][name]['mean']
        assert len(ratios) == 6 and np.all(np.isfinite(list(ratios.values())))
    # 十's expert copied onto 一 writes the wrong character: farther than the non-expert in x-y
    assert max(result['characters']['u4e00'][COPIED]['mean'][a] for a in ('x', 'y')) > 1.0
    assert '## generated' in (out / 'transfer_report.md').read_text(encoding='utf-8')
