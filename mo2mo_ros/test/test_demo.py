"""The main job end to end, reduced (2 + 2 trials of 十, a thin GAN, 2 epochs), through the same
entry point as `bash scripts/demo.sh`: separate node processes, services and actions."""
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from mo2mo_ros.bags import read_labels, read_motion
from mo2mo_ros.core.calligraphy import ink_stats
from mo2mo_ros.tools.scoring import EXPERT_HAND, GENERATED

from test_bag_io import read_with_rosbags, typestore  # noqa: F401 (fixture)

ROOT = Path(__file__).resolve().parents[1]
SMALL_GAN = dict(window=128, train_window_step=16, translate_window_step=32, ngf=8, ndf=8,
                 unet_levels=4, n_layers_d=2, batch_size=8, epochs=2, epochs_decay=0,
                 device='cpu')


def run_demo(out: Path, gan_config: Path) -> subprocess.CompletedProcess:
    command = [sys.executable, '-m', 'mo2mo_ros.tools.demo', '--output-dir', str(out),
               '--character', 'ju', '--expert-trials', '2', '--non-expert-trials', '2',
               '--gan-config', str(gan_config)]
    return subprocess.run(command, capture_output=True, text=True, timeout=1500)


@pytest.mark.hang_guard(1800)   # the demo's every step, twice (its subprocess's limit: 1,500 s)
def test_reduced_demo_produces_every_artefact_and_resumes(tmp_path, typestore):  # noqa: F811
    gan_config = tmp_path / 'gan_small.yaml'
    values = yaml.safe_load((ROOT / 'config' / 'gan.yaml').read_text())
    values.update(SMALL_GAN)
    gan_config.write_text(yaml.safe_dump(values))
    out = tmp_path / 'demo'

    first = run_demo(out, gan_config)
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    assert 'graph stopped cleanly' in first.stdout, first.stdout[-2000:]

    bags = {p.name: p for p in (out / 'bags').iterdir()}
    assert set(bags) == {'expert_ju_1', 'expert_ju_2', 'non-expert_ju_1', 'non-expert_ju_2',
                         'replay_generated_ju',
                         # the unseen character (心, from KanjiVG): one trial each, replayed,
                         # and the two counterparts of its non-expert trial
                         'expert_u5fc3_1', 'non-expert_u5fc3_1', 'replay_expert_hand_u5fc3',
                         'counterpart_non-expert_u5fc3_1_1', 'counterpart_non-expert_u5fc3_1_2'}
    assert read_labels(bags['counterpart_non-expert_u5fc3_1_2'])['counterpart_of'] == \
        'non-expert_u5fc3_1'
    assert read_labels(bags['non-expert_u5fc3_1'])['task'] == 'u5fc3'
    for name in ('expert_ju_2', 'non-expert_ju_1'):
        counts, got = read_with_rosbags(typestore, bags[name])   # an independent reader
        assert counts['/motion/leader'] > 3000 and counts['/follower/state'] > 3000
        # what Foxglove's 3D panel needs from the bag alone: both URDFs, where each robot
        # stands (world -> <robot>/base_link) and the joints moving
        assert counts['/leader/robot_description'] == counts['/follower/robot_description'] == 1
        placed = {t.child_frame_id: t.header.frame_id
                  for _, m in got['/tf_static'] for t in m.transforms}
        assert placed.get('leader/base_link') == placed.get('follower/base_link') == 'world', placed
        assert counts['/tf'] > 100, counts
        skill, trial = name.rsplit('_', 2)[0], int(name[-1])
        assert read_labels(bags[name])['skill'] == skill and read_labels(bags[name])['trial'] == trial
    generated = read_motion(out / 'translations' / 'generated_ju')
    source = read_motion(bags['non-expert_ju_2'])
    assert len(generated) == len(source) and generated.is_finite()
    assert read_labels(out / 'translations' / 'generated_ju')['source_bag'].endswith('non-expert_ju_2')
    replay = read_motion(bags['replay_generated_ju'], '/follower/state')
    assert replay.duration > source.duration and replay.force[:, 2].max() > 0.3

    table = json.loads((out / 'dtw_table.json').read_text())
    for name in ('non-expert', GENERATED, 'replay (follower)'):
        values = list(table['distances'][name].values())
        assert len(values) == 6 and np.all(np.isfinite(values)) and min(values) > 0
    for png in ('calligraphy_expert.png', 'calligraphy_non_expert.png', 'calligraphy_robot.png'):
        stats = ink_stats(out / 'figures' / png)
        assert 0.005 < stats['coverage'] < 0.5, (png, stats)
    for png in ('waveforms.png', 'xy_trajectories.png'):
        assert (out / 'figures' / png).stat().st_size > 20_000
    for png in ('unseen_u5fc3_non_expert.png', 'unseen_u5fc3_expert.png', 'unseen_u5fc3_robot.png'):
        stats = ink_stats(out / 'figures' / png)
        assert 0.005 < stats['coverage'] < 0.5, (png, stats)
    unseen = json.loads((out / 'dtw_table_u5fc3.json').read_text())
    assert np.all(np.isfinite(list(unseen['ratios'][GENERATED].values())))
    paired = json.loads((out / 'dtw_table_paired_u5fc3.json').read_text())
    assert paired['counterpart'] == 'counterpart_non-expert_u5fc3_1_1'
    for name in (GENERATED, 'second counterpart', 'second counterpart, as written'):
        assert np.all(np.isfinite(list(paired['ratios'][name].values()))), name
    report = (out / 'report.md').read_text()
    assert 'Table II' in report and 'calligraphy_robot.png' in report
    assert 'never saw' in report and 'unseen_u5fc3_robot.png' in report
    assert '**gap closed, generated**' in report
    # and its skill card: the three labels measured, the teacher's figure drawn
    assert '### Skill card of 心' in report and '(figures/skill_card_u5fc3.png)' in report
    assert (out / 'figures' / 'skill_card_u5fc3.png').stat().st_size > 10_000
    card = report.split('### Skill card of 心')[1]
    assert all(f'| {label} |' in card for label in ('non-expert', GENERATED, 'counterpart'))
    # beside the GAN, the expert hand fitted on the same split translates the unseen character
    # (and the follower writes its translation: --unseen-translator expert_hand, the default)
    assert (out / 'expert_hand' / 'expert_hand.json').is_file(), first.stdout[-3000:]
    hand = read_motion(out / 'translations' / 'expert_hand_u5fc3')
    assert hand.is_finite() and read_labels(out / 'translations' / 'expert_hand_u5fc3')[
        'translator'] == 'expert_hand'
    assert '**gap closed, expert hand**' in report and f'| {EXPERT_HAND} |' in card
    assert np.all(np.isfinite(list(paired['ratios'][EXPERT_HAND].values())))
    assert (out / 'gan' / 'loss_curves.png').is_file()
    # the model is trained on the protocol's bags, named one by one: not on the folder, which
    # also holds the unseen character's (a retrained model would have seen it)
    recipe = json.loads((out / 'gan' / 'started.json').read_text())['command']
    named = recipe[recipe.index('--bags') + 1:recipe.index('--output-dir')]
    assert sorted(Path(b).name for b in named) == ['expert_ju_1', 'expert_ju_2', 'non-expert_ju_1',
                                                   'non-expert_ju_2']

    # resumable: a second run keeps every finished step
    second = run_demo(out, gan_config)
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    assert second.stdout.count('kept') >= 6, second.stdout
