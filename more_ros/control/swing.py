"""Swing-foot trajectory: from lift-off to the touchdown target with apex ``hzf``.

Horizontal motion follows a smoothstep b -> 3 b^2 - 2 b^3 of the swing
progress rescaled to [LIFT_FRACTION, 1 - LIFT_FRACTION], so the foot first
rises, then travels, then sets down (no toe scuffing at a low apex); height is
a raised cosine ``hzf * (1 - cos 2 pi s) / 2``, which peaks at mid-swing and
leaves and meets the ground with zero vertical speed. Scalar functions of the
swing progress s in [0, 1] (the controller calls them per foot, per tick).
"""
from __future__ import annotations

import math

LIFT_FRACTION = 0.15


def horizontal_blend(progress: float) -> float:
    """Fraction of the lift-off -> touchdown distance covered at swing progress s."""
    b = min(max((progress - LIFT_FRACTION) / (1.0 - 2.0 * LIFT_FRACTION), 0.0), 1.0)
    return b * b * (3.0 - 2.0 * b)


def swing_height(progress: float, apex_m: float) -> float:
    """Foot height above the ground (m) at swing progress s; ``apex_m`` at s = 0.5."""
    s = min(max(progress, 0.0), 1.0)
    return 0.5 * apex_m * (1.0 - math.cos(2.0 * math.pi * s))


def swing_point(liftoff_xy: tuple[float, float], touchdown_xy: tuple[float, float], progress: float,
                ground_z_m: float, apex_m: float) -> tuple[float, float, float]:
    """Foot position (x, y, z) along the swing: xy blended, z = ground + raised cosine."""
    b = horizontal_blend(progress)
    return (liftoff_xy[0] + b * (touchdown_xy[0] - liftoff_xy[0]),
            liftoff_xy[1] + b * (touchdown_xy[1] - liftoff_xy[1]),
            ground_z_m + swing_height(progress, apex_m))
