"""What a character is: its strokes (StrokeSpec: control points, corners, ending, pressure shape)
in the normalised writing box, y up. ROS-free."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The three ways a brush stroke ends: a stop, a hook, a sweep.
ENDINGS = ('tome', 'hane', 'harai')


@dataclass
class StrokeSpec:
    name: str
    points: np.ndarray                  # (K, 2) control points, normalised box, y up
    corners: tuple = ()                 # indices into points of sharp turns
    ending: str = 'tome'
    pressure: np.ndarray = None         # (M, 2) [u, relative pressure]
    techniques: tuple = ()

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=float).reshape(-1, 2)
        if len(self.points) < 2:
            raise ValueError(f'stroke {self.name!r} needs at least 2 points')
        if self.ending not in ENDINGS:
            raise ValueError(f'stroke {self.name!r}: ending {self.ending!r} not in {ENDINGS}')
        self.corners = tuple(int(c) for c in self.corners)
        if any(not 0 < c < len(self.points) - 1 for c in self.corners):
            raise ValueError(f'stroke {self.name!r}: corners must be interior point indices')
        if self.ending == 'hane' and not self.corners:
            raise ValueError(f'stroke {self.name!r}: a hane needs a corner before its hook')
        if self.pressure is None:
            self.pressure = [[0.0, 1.0], [1.0, 1.0]]
        self.pressure = np.asarray(self.pressure, dtype=float).reshape(-1, 2)


@dataclass
class Character:
    name: str
    glyph: str
    strokes: list
    description: str = ''
