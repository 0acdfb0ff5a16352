"""Runs of a boolean series: the one home of the (start, end) ranges where a mask holds. ROS-free."""
from __future__ import annotations

import numpy as np


def mask_runs(mask: np.ndarray):
    """[(start, end_exclusive)] of the True runs of mask."""
    d = np.diff(np.concatenate([[0], np.asarray(mask).astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))
