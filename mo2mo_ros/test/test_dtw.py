"""DTW: the C kernel against the written-out recurrence, and recovery of a known time warp."""
import numpy as np
import pytest

from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.names import AXES
from mo2mo_ros.evaluation import dtw


def _stroke(n, rng):
    """A non-periodic smooth 2-D curve, so that every sample has one best partner."""
    s = np.linspace(0.0, 1.0, n)
    x = 0.05 * np.sin(2 * np.pi * 1.3 * s) + 0.03 * s ** 2 + 0.01 * np.sin(2 * np.pi * 4.1 * s)
    y = 0.04 * np.cos(2 * np.pi * 0.7 * s) - 0.02 * s + 0.008 * np.sin(2 * np.pi * 5.3 * s + 1)
    return np.stack([x, y], axis=1) + 1e-4 * rng.standard_normal((n, 2))


@pytest.mark.parametrize('window', [None, 3, 12])
def test_c_kernel_distance_equals_reference(window):
    rng = np.random.default_rng(1)
    for n, m in [(1, 1), (1, 7), (23, 23), (40, 31), (17, 52)]:
        a, b = rng.standard_normal(n), rng.standard_normal(m)
        assert dtw.axis_distance(a, b, window) == pytest.approx(
            dtw.reference_distance(a, b, window), rel=1e-12, abs=1e-12)


def test_window_changes_the_distance_like_the_reference():
    # Equal lengths and a large shift: a narrow band must cost more than the free warp, in both.
    t = np.linspace(0, 1, 60)
    a, b = np.exp(-((t - 0.3) / 0.05) ** 2), np.exp(-((t - 0.6) / 0.05) ** 2)
    free, banded = dtw.axis_distance(a, b), dtw.axis_distance(a, b, window=4)
    assert banded > free + 0.5
    assert banded == pytest.approx(dtw.reference_distance(a, b, window=4), rel=1e-12)


def test_c_kernel_path_is_optimal_like_reference():
    rng = np.random.default_rng(2)
    a, b = rng.standard_normal((45, 2)), rng.standard_normal((38, 2))
    idx_a, idx_b = dtw.path(a, b)
    ref_a, ref_b = dtw.reference_path(a, b)
    # Ties may be broken differently; both paths must achieve the optimal (reference) distance.
    optimum = dtw.reference_distance(a, b)
    assert dtw.path_cost(a, b, idx_a, idx_b) == pytest.approx(optimum, rel=1e-12)
    assert dtw.path_cost(a, b, ref_a, ref_b) == pytest.approx(optimum, rel=1e-12)
    for ia, ib in [(idx_a, idx_b), (ref_a, ref_b)]:
        assert (ia[0], ib[0]) == (0, 0) and (ia[-1], ib[-1]) == (44, 37)
        steps = np.stack([np.diff(ia), np.diff(ib)], axis=1)
        assert set(map(tuple, steps)) <= {(1, 1), (1, 0), (0, 1)}


def test_xy_path_recovers_a_known_time_warp():
    rng = np.random.default_rng(3)
    n_expert = 400
    expert_xy = _stroke(n_expert, rng)
    # Non-expert: the same curve traversed slowly and unevenly (monotone warp), 1.4x longer.
    n_slow = 560
    u = np.linspace(0.0, 1.0, n_slow)
    warp = u + 0.12 * np.sin(np.pi * u) * np.sin(2 * np.pi * u)  # monotone, fixed end points
    assert np.all(np.diff(warp) > 0)
    true_expert_index = warp * (n_expert - 1)
    grid = np.arange(n_expert)
    slow_xy = np.stack([np.interp(true_expert_index, grid, expert_xy[:, k]) for k in range(2)], 1)

    def motion(xy):
        zeros = np.zeros((len(xy), 3))
        return Motion(np.arange(len(xy)) / 100.0, np.column_stack([xy, zeros[:, 0]]), zeros)

    idx_slow, idx_expert = dtw.xy_path(motion(slow_xy), motion(expert_xy))
    # For every non-expert sample, the mean matched expert index is the true warped index.
    matched = np.array([idx_expert[idx_slow == i].mean() for i in range(n_slow)])
    error = np.abs(matched - true_expert_index)
    assert np.median(error) < 1.0
    assert error.max() < 4.0


def test_per_axis_distance_names_every_axis_and_is_zero_for_itself():
    rng = np.random.default_rng(4)
    m = Motion(np.arange(50) / 100.0, rng.standard_normal((50, 3)), rng.standard_normal((50, 3)))
    other = Motion(m.t, m.position + 0.1, m.force)
    assert dtw.per_axis_distance(m, m) == {axis: 0.0 for axis in AXES}
    d = dtw.per_axis_distance(m, other)
    assert d['x'] > 0 and d['fz'] == 0.0
    assert dtw.pairing_distance(m, other) == pytest.approx(d['x'] + d['y'])


def test_rejects_nan_and_empty():
    with pytest.raises(ValueError):
        dtw.axis_distance([0.0, np.nan], [0.0, 1.0])
    with pytest.raises(ValueError):
        dtw.axis_distance([], [0.0])
