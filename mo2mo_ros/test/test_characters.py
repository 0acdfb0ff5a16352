"""Characters from KanjiVG stroke data: parsed, typed, planned and previewed (ROS-free)."""
import numpy as np
import pytest

from mo2mo_ros.characters import kanjivg
from mo2mo_ros.operator.features import measure_features
from mo2mo_ros.operator.planner import plan_writing, trial_layout
from mo2mo_ros.characters import find_character, load_characters
from mo2mo_ros.tools import characters as characters_tool
from mo2mo_ros.tools.transfer import load_evaluation_config


def test_kanjivg_ei_has_the_endings_and_corners_of_the_hand_written_ei():
    drawn = find_character('ei')
    parsed = find_character('u6c38')      # KanjiVG's 永: the hand-written one overrides '永'
    assert parsed.name == 'u6c38' and find_character('永').name == drawn.name == 'ei'
    assert [s.ending for s in parsed.strokes] == [s.ending for s in drawn.strokes]
    # yoko -> tate -> hook, and the yoko-hidari-harai's one turn
    assert [len(s.corners) for s in parsed.strokes] == [0, 2, 1, 0, 0]
    points = np.vstack([s.points for s in parsed.strokes])
    assert points.min() >= 0.0 and points.max() <= 1.0
    assert parsed.strokes[0].points[:, 1].min() > 0.75   # y is up: the dot is at the top
    assert all(len(s.points) <= 12 for s in parsed.strokes)  # simplified to control points


def test_stroke_types_map_to_endings():
    assert kanjivg.stroke_ending('㇚')[1] == 'hane'
    assert kanjivg.stroke_ending('㇏')[1] == 'harai'
    assert kanjivg.stroke_ending('㇒')[1] == 'harai'
    assert kanjivg.stroke_ending('㇑a')[1] == 'tome'      # a variant letter keeps the base type
    assert kanjivg.stroke_ending('㇔/㇏') == kanjivg.stroke_ending('㇔')
    assert kanjivg.stroke_ending('') == ('stroke', 'tome')


def test_unknown_names_are_refused_with_what_was_looked_for():
    with pytest.raises(KeyError, match="unknown character 'zz'.*characters.yaml"):
        find_character('zz')
    with pytest.raises(KeyError, match='no KanjiVG character'):
        find_character('u0000')


@pytest.mark.parametrize('glyph', load_evaluation_config()['held_out_characters'])
def test_every_held_out_character_plans_and_measures_its_strokes(glyph):
    character = find_character(glyph)
    assert character.glyph == glyph and character.strokes
    for profile in ('expert', 'non_expert'):
        plan = plan_writing(character, profile, seed=7, origin=(0.1, 0.1), size=0.08)
        assert np.isfinite(plan.position).all()
        assert np.all(np.abs(plan.position[:, :2] - 0.1) <= 0.05 + 1e-9)
        features = measure_features(plan, character)
        assert features['stroke_count'] == len(character.strokes)


def test_held_out_set_shares_no_glyph_with_training():
    config = load_evaluation_config()
    training = {find_character(c).glyph for c in config['training_characters']}
    held = [find_character(c).glyph for c in config['held_out_characters']]
    assert len(set(held)) == len(held) >= 10 and not training & set(held)


def test_trial_layout_varies_placement_within_the_configured_spread():
    shape = {'trial_offset_m': 0.002, 'trial_aspect_cv': 0.05, 'trial_slant_sd': 0.04}
    layouts = [trial_layout(shape, seed, 'ei', 'expert') for seed in range(400)]
    offsets = np.array([offset for offset, _ in layouts])
    assert offsets.std(axis=0) == pytest.approx([0.002, 0.002], rel=0.15)
    slants = np.array([s['slant'] for _, s in layouts])
    assert slants.std() == pytest.approx(0.04, rel=0.15)
    areas = np.array([s['width_factor'] * s['height_factor'] for _, s in layouts])
    np.testing.assert_allclose(areas, 1.0)
    # neutral keys give the neutral layout: the plan is the same as without them
    offset, neutral = trial_layout({}, 3, 'ei', 'expert')
    assert np.all(offset == 0) and neutral == {'width_factor': 1.0, 'height_factor': 1.0,
                                               'slant': 0.0}


def test_characters_command_lists_and_previews(tmp_path, capsys):
    assert characters_tool.main([]) == 0
    listing = capsys.readouterr().out
    assert all(key in listing for key in load_characters())
    assert 'KanjiVG' in listing
    assert characters_tool.main(['心', '--preview', str(tmp_path), '--overlay', str(tmp_path),
                                 '--trials', '3']) == 0
    from PIL import Image
    for name in ('u5fc3.png', 'u5fc3_expert_trials.png'):
        with Image.open(tmp_path / name) as image:
            assert image.size[0] > 300 and image.getextrema() != ((255, 255),) * 3
    assert characters_tool.main(['zz']) == 1
