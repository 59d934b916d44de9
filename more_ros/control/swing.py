"""Swing-foot trajectory: from lift-off to the touchdown target with apex ``hzf``.

Horizontal motion follows a smoothstep s -> 3 s^2 - 2 s^3 (zero velocity at
lift-off and touchdown); height is a raised cosine ``hzf * (1 - cos 2 pi s) / 2``,
which peaks at mid-swing and leaves and meets the ground with zero vertical
speed. Both act on whole (4,)-arrays of swing progress.
"""
from __future__ import annotations

import numpy as np


def horizontal_blend(progress: np.ndarray) -> np.ndarray:
    """Fraction of the lift-off -> touchdown distance covered at swing progress s in [0, 1]."""
    s = np.clip(progress, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def swing_height(progress: np.ndarray, apex_m: float) -> np.ndarray:
    """Foot height above the ground (m) at swing progress s; ``apex_m`` at s = 0.5."""
    s = np.clip(progress, 0.0, 1.0)
    return 0.5 * apex_m * (1.0 - np.cos(2.0 * np.pi * s))


def swing_position(liftoff: np.ndarray, touchdown: np.ndarray, progress: np.ndarray,
                   ground_z_m: float | np.ndarray, apex_m: float) -> np.ndarray:
    """Foot positions (4, 3) along the swing: xy blended, z = ground + raised cosine."""
    out = np.empty_like(liftoff)
    b = horizontal_blend(progress)[:, None]
    out[:, :2] = liftoff[:, :2] + b * (touchdown[:, :2] - liftoff[:, :2])
    out[:, 2] = ground_z_m + swing_height(progress, apex_m)
    return out
