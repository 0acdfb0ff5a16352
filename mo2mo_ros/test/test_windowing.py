"""Windows, the Eq. (6) merge and the min/max rescale."""
import numpy as np
import pytest

from mo2mo_ros.core.windowing import MinMax, cut_windows, merge_windows, window_starts


def _signal(length, channels=6, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4 * np.pi, length)[:, None]
    return np.sin(t * rng.uniform(0.5, 2.0, channels)) + rng.uniform(-1, 1, channels)


@pytest.mark.parametrize('length, n, d', [(100, 20, 5), (103, 20, 5), (64, 64, 8),
                                          (97, 30, 30), (250, 40, 13)])
def test_merge_reproduces_the_signal_exactly(length, n, d):
    signal = _signal(length)
    windows, starts = cut_windows(signal, n, d)
    np.testing.assert_allclose(merge_windows(windows, starts, length), signal, rtol=0, atol=1e-12)


def test_last_window_is_aligned_to_the_end():
    assert window_starts(103, 20, 5) == [0, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 55, 60, 65,
                                         70, 75, 80, 83]
    assert window_starts(100, 20, 5)[-1] == 80
    assert window_starts(20, 20, 7) == [0]
    with pytest.raises(ValueError, match='shorter than one window'):
        window_starts(19, 20, 5)
    with pytest.raises(ValueError):
        window_starts(100, 20, 21)


def test_disagreeing_windows_meet_without_seam_peaks():
    # Windows of a smooth ramp, each shifted by its own offset (as independent generator outputs
    # would be). Concatenation jumps by the offset difference; the cross-fade spreads it over
    # the overlap: a step is at most the slope plus (offset spread / overlap), with a factor 2
    # because the overlap of n - d = 2d samples also holds the tail of the previous cross-fade.
    length, n, d = 300, 60, 20
    ramp = np.linspace(0.0, 1.0, length)[:, None]
    windows, starts = cut_windows(ramp, n, d)
    rng = np.random.default_rng(5)
    offsets = rng.uniform(-0.2, 0.2, len(starts))
    offsets[1::2] = np.sign(offsets[1::2]) * 0.2
    shifted = windows + offsets[:, None, None]
    merged = merge_windows(shifted, starts, length)[:, 0]

    step = np.abs(np.diff(merged))
    slope = 1.0 / (length - 1)
    offset_spread = offsets.max() - offsets.min()
    assert step.max() <= slope + 2 * offset_spread / (n - d) + 1e-12
    naive = np.concatenate([w[:d, 0] for w in shifted[:-1]] + [shifted[-1][:, 0]])[:length]
    assert np.abs(np.diff(naive)).max() > 5 * step.max()
    # Each merged sample stays between the values its covering windows proposed.
    assert merged.min() >= (ramp[:, 0] + offsets.min()).min() - 1e-12


def test_merge_rejects_gaps_and_bad_order():
    windows = np.zeros((2, 10, 1))
    with pytest.raises(ValueError):
        merge_windows(windows, [0, 11], 21)   # gap
    with pytest.raises(ValueError):
        merge_windows(windows, [0, 5], 20)    # does not end at the length
    with pytest.raises(ValueError):
        merge_windows(windows, [5, 0], 15)


def test_rescale_with_the_input_min_max():
    source = _signal(200, seed=1) * [0.05, 0.04, 0.01, 2.0, 2.0, 5.0]
    stats = MinMax.of(source)
    unit = stats.normalise(source)
    assert unit.min(axis=0) == pytest.approx(np.zeros(6)) and unit.max(axis=0) == pytest.approx(
        np.ones(6))
    np.testing.assert_allclose(stats.rescale(unit), source, atol=1e-12)
    # A generated window in [0, 1] takes the input's physical extent.
    generated = np.linspace(0, 1, 50)[:, None].repeat(6, axis=1)
    out = stats.rescale(generated)
    np.testing.assert_allclose(out[0], source.min(axis=0))
    np.testing.assert_allclose(out[-1], source.max(axis=0))
    assert MinMax.from_dict(stats.to_dict()).to_dict() == stats.to_dict()


def test_constant_channel_survives_normalisation():
    source = np.column_stack([np.linspace(0, 1, 10), np.full(10, 3.0)])
    stats = MinMax.of(source)
    unit = stats.normalise(source)
    assert np.isfinite(unit).all() and np.all(unit[:, 1] == 0)
    np.testing.assert_allclose(stats.rescale(unit), source)
