"""Normalisation, fixed-size windows and the cross-fade merge of paper Eq. (6).

The generator sees fixed windows of n samples with values in [0, 1] (its output is a sigmoid).
This module turns a full motion into such windows and the generated windows back into a full
motion:

* ``MinMax``: per-channel min/max scaling. Following paper section 3.1, a generated window is
  rescaled with the min/max of the *input* (the non-expert motion being translated): the task's
  extent comes from the input, the skill from the model.
* ``window_starts`` / ``cut_windows``: windows of n samples every d samples; when the length is
  not a multiple of d the last window is aligned to the end, so every sample is covered and no
  padding is invented.
* ``merge_windows``: paper Eq. (6). Each new window overlaps the series built so far; over the
  overlap the two are cross-faded linearly (weight of the old part falling from 1 to 0), then the
  rest of the window is appended. Weights sum to one, so windows that agree rebuild the series
  exactly, and windows that disagree meet without a step (no peak at the seam).

In Eq. (6) the overlap length is written "nd"; with windows of n samples every d samples it is
n - d samples (more for the end-aligned last window). ``merge_windows`` takes the actual overlap
from the window start indices, so both cases follow from one rule.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Floor on a channel's span so that a constant channel (e.g. zero force in free air) does not
#: divide by zero; such a channel normalises to 0 and rescales back to its constant.
MIN_SPAN = 1e-9


@dataclass
class MinMax:
    """Per-channel affine map between physical units and [0, 1]."""
    low: np.ndarray   # (C,)
    high: np.ndarray  # (C,)

    def __post_init__(self):
        self.low = np.asarray(self.low, dtype=float).reshape(-1)
        self.high = np.asarray(self.high, dtype=float).reshape(-1)
        if self.low.shape != self.high.shape:
            raise ValueError('MinMax low and high differ in length')
        if not (np.isfinite(self.low).all() and np.isfinite(self.high).all()):
            raise ValueError('MinMax bounds must be finite')
        if np.any(self.high < self.low):
            raise ValueError('MinMax high must be >= low on every channel')

    @classmethod
    def of(cls, channels: np.ndarray) -> 'MinMax':
        """Min/max of an (N, C) array, per channel."""
        channels = np.asarray(channels, dtype=float)
        return cls(channels.min(axis=0), channels.max(axis=0))

    @property
    def span(self) -> np.ndarray:
        return np.maximum(self.high - self.low, MIN_SPAN)

    def normalise(self, channels: np.ndarray) -> np.ndarray:
        """(..., C) physical -> [0, 1] (values outside the bounds map outside [0, 1])."""
        return (np.asarray(channels, dtype=float) - self.low) / self.span

    def rescale(self, unit: np.ndarray) -> np.ndarray:
        """(..., C) in [0, 1] -> physical units (inverse of normalise)."""
        return np.asarray(unit, dtype=float) * self.span + self.low

    def to_dict(self) -> dict:
        return {'low': self.low.tolist(), 'high': self.high.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> 'MinMax':
        return cls(data['low'], data['high'])


def window_starts(length: int, n: int, d: int) -> list[int]:
    """Start indices of windows of n samples every d samples covering [0, length).

    The last window is aligned to the end when (length - n) is not a multiple of d.
    """
    if n < 1 or d < 1:
        raise ValueError(f'window size and step must be >= 1 (got n={n}, d={d})')
    if d > n:
        raise ValueError(f'window step d={d} larger than the window n={n} would skip samples')
    if length < n:
        raise ValueError(f'series of {length} samples is shorter than one window of {n}')
    starts = list(range(0, length - n + 1, d))
    if starts[-1] != length - n:
        starts.append(length - n)
    return starts


def cut_windows(channels: np.ndarray, n: int, d: int) -> tuple[np.ndarray, list[int]]:
    """(N, C) -> (W, n, C) windows and their start indices (see window_starts)."""
    channels = np.asarray(channels)
    starts = window_starts(len(channels), n, d)
    return np.stack([channels[s:s + n] for s in starts]), starts


#: Channels of a motion (Motion.channels() order) that position_frame 'window' makes relative.
PLANAR_CHANNELS = (0, 1)


def window_anchors(windows: np.ndarray, frame: str) -> np.ndarray:
    """(W, 1, C) offsets to subtract from (W, n, C) normalised windows (and to add back to what
    is generated from them). frame 'window': each window's mean x and y move to 0.5, the middle
    of the unit range, so the windows show the local shape of the path wherever it lies;
    'absolute': zeros (the paper)."""
    anchors = np.zeros((len(windows), 1, windows.shape[2]))
    if frame == 'window':
        planar = list(PLANAR_CHANNELS)
        anchors[:, 0, planar] = windows[:, :, planar].mean(axis=1) - 0.5
    elif frame != 'absolute':
        raise ValueError(f'unknown position frame {frame!r}')
    return anchors


def merge_windows(windows: np.ndarray, starts, length: int) -> np.ndarray:
    """Rebuild an (length, C) series from (W, n, C) overlapping windows, paper Eq. (6).

    Windows must be given in increasing start order, cover [0, length) and each must overlap or
    touch the part built so far.
    """
    windows = np.asarray(windows, dtype=float)
    starts = [int(s) for s in starts]
    if windows.ndim != 3 or len(windows) != len(starts) or not starts:
        raise ValueError('merge_windows needs (W, n, C) windows and W start indices')
    n = windows.shape[1]
    if starts[0] != 0 or starts[-1] + n != length:
        raise ValueError('windows must start at 0 and end at the series length')
    if any(b <= a for a, b in zip(starts, starts[1:])):
        raise ValueError('window starts must be strictly increasing')

    merged = np.empty((length, windows.shape[2]))
    merged[:n] = windows[0]
    built = n  # |F|: samples of the series built so far
    for window, start in zip(windows[1:], starts[1:]):
        overlap = built - start  # Eq. (6)'s "nd"
        if overlap < 0:
            raise ValueError(f'gap between windows at sample {built}')
        if overlap > 0:
            # i runs over [|F| - overlap, |F|); weight of the old series (|F| - i) / overlap
            # falls from 1 to 1/overlap, the new window takes the rest.
            i = np.arange(start, built)
            old_weight = ((built - i) / overlap)[:, None]
            merged[start:built] = old_weight * merged[start:built] \
                + (1.0 - old_weight) * window[:overlap]
        merged[built:start + n] = window[overlap:]
        built = start + n
    return merged


def gaussian_smoothed(x: np.ndarray, sigma: float) -> np.ndarray:
    """(N,) or (N, C) averaged along its first axis over a Gaussian of `sigma` samples (the edge
    values repeated beyond either end); as is for sigma <= 0.5."""
    x = np.asarray(x, dtype=float)
    if sigma <= 0.5:
        return x
    half = int(np.ceil(3 * sigma))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    columns = x.reshape(len(x), -1)
    padded = np.pad(columns, ((half, half), (0, 0)), mode='edge')
    out = np.stack([np.convolve(padded[:, k], kernel, mode='valid')
                    for k in range(columns.shape[1])], 1)
    return out.reshape(x.shape)
