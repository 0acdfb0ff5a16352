"""The lateral force of a motion from its own dynamics (config.lateral_force 'dynamics').

Writing with a brush, the hand's lateral force is mostly what moves the masses and what the
paper's friction takes:

    F_xy = m a_xy + b v_xy + mu |Fz| v_xy / |v_xy|

with m [kg] the moving mass, b [N s/m] a viscous term and mu the friction coefficient, fitted by
least squares on the training experts. On a translation replayed on the expert's timeline
(config.timeline 'expert') a and v are an expert's, so its lateral force follows from them
instead of being generated.
"""
from __future__ import annotations

import numpy as np

from ...core.windowing import gaussian_smoothed

#: The positions are smoothed by a Gaussian of this standard deviation [s] before they are
#: differentiated twice: sensor noise would otherwise be the acceleration.
SMOOTHING_S = 0.02
#: Below this speed [m/s] the friction's direction is faded out (v / max(|v|, this)).
SPEED_EPS_MPS = 0.005


def features(channels: np.ndarray, rate_hz: float) -> np.ndarray:
    """(N, 2, 3): per sample and lateral axis the regressors a, v, |Fz| v / |v| of (N, 6)
    channels (x, y, z, fx, fy, fz) sampled at rate_hz."""
    xy = gaussian_smoothed(np.asarray(channels, float)[:, :2], SMOOTHING_S * rate_hz)
    v = np.gradient(xy, axis=0) * rate_hz
    a = np.gradient(v, axis=0) * rate_hz
    direction = v / np.maximum(np.hypot(v[:, :1], v[:, 1:]), SPEED_EPS_MPS)
    pressing = np.abs(np.asarray(channels, float)[:, 5:6])
    return np.stack([a, v, pressing * direction], axis=2)


class LateralForce:
    """F_xy = m a + b v + mu |Fz| v / |v| (module docstring); coefficients (m, b, mu)."""

    def __init__(self, coefficients, r2: float = float('nan')):
        self.coefficients = np.asarray(coefficients, float).reshape(3)
        self.r2 = float(r2)   # share of the training experts' lateral force it explains

    @classmethod
    def fit(cls, motions_channels, rate_hz: float) -> 'LateralForce':
        """From (N, 6) channel arrays (the training experts at the model rate)."""
        rows = np.concatenate([features(c, rate_hz).reshape(-1, 3) for c in motions_channels])
        force = np.concatenate([np.asarray(c, float)[:, 3:5].reshape(-1)
                                for c in motions_channels])
        solution, *_ = np.linalg.lstsq(rows, force, rcond=None)
        residual = force - rows @ solution
        r2 = 1.0 - residual.var() / force.var() if force.var() > 0 else float('nan')
        return cls(solution, r2)

    def predict(self, channels: np.ndarray, rate_hz: float) -> np.ndarray:
        """(N, 2) Fx, Fy of (N, 6) channels from their motion and Fz."""
        return features(channels, rate_hz) @ self.coefficients

    def apply(self, channels: np.ndarray, rate_hz: float) -> np.ndarray:
        """(N, 6) channels with Fx, Fy replaced by predict's."""
        out = np.array(channels, dtype=float)
        out[:, 3:5] = self.predict(out, rate_hz)
        return out

    def to_dict(self) -> dict:
        return {'coefficients': self.coefficients.tolist(), 'r2': self.r2}

    @classmethod
    def from_dict(cls, data: dict) -> 'LateralForce':
        coefficients = np.asarray(data['coefficients'], float)
        if coefficients.shape != (3,) or not np.isfinite(coefficients).all():
            raise ValueError(f'lateral force coefficients must be 3 finite numbers, not '
                             f'{data["coefficients"]!r}')
        return cls(coefficients, data.get('r2', float('nan')))
