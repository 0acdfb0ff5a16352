"""Dynamic time warping: the one distance used to pair demonstrations and to score translations.

Definition (the one in every table this project prints)
--------------------------------------------------------
The DTW distance between two 1-D series a (length N) and b (length M) is dtaidistance's::

    D(a, b) = sqrt( min over warping paths P of  sum_{(i, j) in P} (a[i] - b[j])**2 )

with the classic step pattern (diagonal, vertical, horizontal; no penalty), the path running from
(0, 0) to (N-1, M-1), and *no* normalisation by path length. It is computed in the units of the
channel (m for position, N for force), so distances of different axes are not comparable with
each other, only across candidates on the same axis.

An optional Sakoe-Chiba band (``window`` samples, dtaidistance's meaning: |i - j| is allowed to
exceed the window by the length difference of the two series) limits how far the warp may go.

The same ``axis_distance`` scores the pairing (x and y, paper section 4.1) and the evaluation
(all six axes, paper Table II), so a pairing and a table can never disagree about what "close"
means. Alignment of paired demonstrations uses the multi-dimensional path on (x, y) jointly
(squared Euclidean distance of the 2-D samples), because one time axis must serve both.

The production functions run dtaidistance's C kernel. ``reference_distance`` and
``reference_path`` are a direct, slow transcription of the recurrence, kept only so tests and the
benchmark can check the kernel against something readable.
"""
from __future__ import annotations

import math

import numpy as np
from dtaidistance import dtw as _dtw

from ..core.motion import Motion
from ..core.names import AXES

#: Human-readable statement of the distance, printed beside every table and saved in every JSON.
DEFINITION = ('DTW distance = sqrt(sum of squared sample differences along the optimal warping '
              'path), per axis, dtaidistance 2.5 definition, no path-length normalisation')

#: Channels whose joint warping path aligns paired demonstrations (they fix the character shape).
ALIGNMENT_AXES = ('x', 'y')


def _as_series(values) -> np.ndarray:
    # The C kernel reads raw double buffers: it needs contiguous float64.
    series = np.ascontiguousarray(values, dtype=np.float64)
    if series.ndim not in (1, 2):
        raise ValueError(f'expected a 1-D series or an (N, dims) array, got shape {series.shape}')
    if len(series) == 0:
        raise ValueError('DTW of an empty series is undefined')
    if not np.isfinite(series).all():
        raise ValueError('DTW input contains NaN or inf')
    return series


def _window_kwargs(window) -> dict:
    if window is None:
        return {}
    window = int(window)
    if window < 1:
        raise ValueError(f'Sakoe-Chiba window must be >= 1 sample, got {window}')
    return {'window': window}


def axis_distance(a, b, window: int | None = None) -> float:
    """DTW distance (module definition) between two 1-D series, by dtaidistance's C kernel."""
    # use_pruning=False: the pruning bound is exact but only helps equal lengths; off keeps the
    # kernel's work identical to the reference recurrence.
    return float(_dtw.distance_fast(_as_series(a), _as_series(b), use_pruning=False,
                                    **_window_kwargs(window)))


def per_axis_distance(motion_a: Motion, motion_b: Motion, axes=AXES,
                      window: int | None = None) -> dict:
    """{axis: axis_distance} for each named channel of two motions (sampled at the same rate)."""
    ca, cb = motion_a.channels(), motion_b.channels()
    return {axis: axis_distance(ca[:, AXES.index(axis)], cb[:, AXES.index(axis)], window)
            for axis in axes}


def pairing_distance(motion_a: Motion, motion_b: Motion, window: int | None = None) -> float:
    """Score used to pick an expert partner: sum of the per-axis distances on x and y."""
    return float(sum(per_axis_distance(motion_a, motion_b, ALIGNMENT_AXES, window).values()))


def path(a, b, window: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Optimal warping path between two series, 1-D (N,) or multi-dimensional (N, dims).

    Multi-dimensional series use the squared Euclidean distance of the samples (dtaidistance's
    ndim kernel). Returns (idx_a, idx_b), integer arrays of equal length, both non-decreasing,
    starting at (0, 0) and ending at (len(a) - 1, len(b) - 1).
    """
    pairs = _dtw.warping_path_fast(_as_series(a), _as_series(b), **_window_kwargs(window))
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return pairs[:, 0], pairs[:, 1]


def xy_path(motion_a: Motion, motion_b: Motion,
            window: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Joint (x, y) warping path between two motions: (idx_a, idx_b)."""
    return path(motion_a.position[:, :2], motion_b.position[:, :2], window)


# ---------------------------------------------------------------------------------------------
# Reference implementation: the recurrence written out, for tests and the benchmark only.
# ---------------------------------------------------------------------------------------------

def _band(i: int, n: int, m: int, window: int | None) -> tuple[int, int]:
    """Columns [j_start, j_end) allowed in row i: dtaidistance's Sakoe-Chiba band."""
    if window is None:
        return 0, m
    return max(0, i - max(0, n - m) - window + 1), min(m, i + max(0, m - n) + window)


def _reference_cost_matrix(a, b, window: int | None) -> np.ndarray:
    a, b = _as_series(a), _as_series(b)
    if a.ndim == 1:
        a, b = a[:, None], b[:, None]
    n, m = len(a), len(b)
    cost = np.full((n + 1, m + 1), math.inf)
    cost[0, 0] = 0.0
    for i in range(n):
        j_start, j_end = _band(i, n, m, window)
        for j in range(j_start, j_end):
            step = float(np.sum((a[i] - b[j]) ** 2))
            cost[i + 1, j + 1] = step + min(cost[i, j], cost[i, j + 1], cost[i + 1, j])
    return cost


def reference_distance(a, b, window: int | None = None) -> float:
    """Plain-Python DTW distance with the module definition (slow; O(N*M) interpreted steps)."""
    return math.sqrt(_reference_cost_matrix(a, b, window)[-1, -1])


def reference_path(a, b, window: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Plain-Python optimal path by backtracking the cost matrix (ties prefer the diagonal)."""
    cost = _reference_cost_matrix(a, b, window)
    i, j = cost.shape[0] - 1, cost.shape[1] - 1
    pairs = [(i - 1, j - 1)]
    while (i, j) != (1, 1):
        moves = [(cost[i - 1, j - 1], i - 1, j - 1), (cost[i - 1, j], i - 1, j),
                 (cost[i, j - 1], i, j - 1)]
        _, i, j = min(moves, key=lambda move: move[0])  # stable: diagonal wins a tie
        pairs.append((i - 1, j - 1))
    pairs = np.asarray(pairs[::-1], dtype=np.int64)
    return pairs[:, 0], pairs[:, 1]


def path_cost(a, b, idx_a, idx_b) -> float:
    """sqrt of the summed squared differences along a given path (the distance it achieves)."""
    a, b = _as_series(a), _as_series(b)
    diff = a[np.asarray(idx_a)] - b[np.asarray(idx_b)]
    return math.sqrt(float(np.sum(diff ** 2)))
