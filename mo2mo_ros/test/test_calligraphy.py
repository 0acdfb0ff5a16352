"""Ink rendering and report figures: non-blank, force-dependent, ink only on contact, y up."""
import numpy as np
import pytest
from PIL import Image

from mo2mo_ros.core.calligraphy import ink_coverage, ink_stats, render_calligraphy
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.operator.planner import plan_writing
from mo2mo_ros.core.plots import plot_waveforms, plot_xy_trajectories, plot_xy_trajectory

EXTENT = (-0.05, 0.05, -0.05, 0.05)


def line_motion(fz, y=0.0, n=400, x0=-0.03, x1=0.03):
    """A straight horizontal stroke at height y with constant paper force fz."""
    t = np.arange(n) * 1e-3
    pos = np.column_stack([np.linspace(x0, x1, n), np.full(n, y), np.full(n, -0.0005)])
    force = np.zeros((n, 3))
    force[:, 2] = fz
    return Motion(t, pos, force)


@pytest.fixture(scope='module')
def plans():
    return {p: plan_writing('ei', p, 0) for p in ('expert', 'non_expert')}


def test_render_of_a_plan_writes_a_nonblank_png(tmp_path, plans):
    out = render_calligraphy(plans['expert'], tmp_path / 'ink' / 'ei_expert.png', origin=(0, 0))
    assert out.exists()
    with Image.open(out) as im:
        assert im.mode == 'RGB' and im.size == (600, 600)      # 0.10 m at 6 px/mm, square
        corner = np.asarray(im)[:10, :10]
    assert (corner == 255).all()                                 # white paper
    stats = ink_stats(out)
    assert 0.02 < stats['coverage'] < 0.3
    # the character (80 mm) spans most of the 100 mm sheet, and nothing of the pen-up travel
    c0, r0, c1, r1 = stats['bbox_px']
    assert 300 < c1 - c0 < 560 and 300 < r1 - r0 < 560


def test_same_motion_same_image(tmp_path, plans):
    a = render_calligraphy(plans['non_expert'], tmp_path / 'a.png', extent=EXTENT)
    b = render_calligraphy(plans['non_expert'], tmp_path / 'b.png', extent=EXTENT)
    assert np.array_equal(np.asarray(Image.open(a)), np.asarray(Image.open(b)))


def test_more_force_gives_wider_and_darker_ink(tmp_path):
    light = ink_stats(render_calligraphy(line_motion(0.5), tmp_path / 'l.png', extent=EXTENT))
    heavy = ink_stats(render_calligraphy(line_motion(2.5), tmp_path / 'h.png', extent=EXTENT))
    assert heavy['coverage'] > 1.8 * light['coverage']
    assert heavy['mean_darkness'] > light['mean_darkness'] + 0.1
    # width: rows of ink across the line
    rows = lambda s: s['bbox_px'][3] - s['bbox_px'][1]  # noqa: E731
    assert rows(heavy) > 1.8 * rows(light)


def test_no_ink_without_contact_force(tmp_path):
    # the tip below z = 0 but the paper pushes with nothing: no ink
    assert ink_coverage(render_calligraphy(line_motion(0.0), tmp_path / 'z.png',
                                           extent=EXTENT)) == 0.0
    # contact only in the first half of the line: ink only on the left
    m = line_motion(1.0)
    m.force[200:, 2] = 0.0
    c0, _, c1, _ = ink_stats(render_calligraphy(m, tmp_path / 'half.png', extent=EXTENT))['bbox_px']
    assert c1 < 300 + 15      # x = 0 is column 300


def test_y_is_up(tmp_path):
    top = ink_stats(render_calligraphy(line_motion(1.0, y=0.03), tmp_path / 't.png',
                                       extent=EXTENT))['bbox_px']
    assert top[3] < 150       # y = +0.03 m lies in the top quarter of the image


def test_expert_and_non_expert_ink_differ(tmp_path, plans):
    e = ink_stats(render_calligraphy(plans['expert'], tmp_path / 'e.png', extent=EXTENT))
    n = ink_stats(render_calligraphy(plans['non_expert'], tmp_path / 'n.png', extent=EXTENT))
    assert e['mean_darkness'] > n['mean_darkness']     # the expert presses harder


def test_plots_write_files(tmp_path, plans):
    motions = {'non-expert': plans['non_expert'], 'expert': plans['expert'].as_ideal_motion()}
    outputs = [plot_waveforms(motions, tmp_path / 'fig9_waveforms.png', title='ei'),
               plot_xy_trajectory(motions['expert'], tmp_path / 'fig11_xy.png', title='expert'),
               plot_xy_trajectories(motions, tmp_path / 'fig10_12_xy.png')]
    for out in outputs:
        assert out.exists() and out.stat().st_size > 10_000
        with Image.open(out) as im:
            assert im.size[0] > 300
    # the x-y plot shows red (contact) and blue (travel) lines
    px = np.asarray(Image.open(outputs[1]).convert('RGB')).reshape(-1, 3).astype(int)
    red = (px[:, 0] > 180) & (px[:, 1] < 90) & (px[:, 2] < 90)
    blue = (px[:, 2] > 180) & (px[:, 0] < 120)
    assert red.sum() > 200 and blue.sum() > 200
