"""Raibert-style foot placement and stance-foot motion, in the heading frame.

The heading frame H has its origin at the base, z up (gravity aligned) and x
along the body's heading (yaw only). For a commanded planar body velocity
v = (vx, vy) and yaw rate wz, a point p fixed on the ground moves in H at

    dp/dt = -(v + wz x p) = -(vx - wz p_y, vy + wz p_x).

Touchdown (Raibert's heuristic with velocity feedback):

    p_td = p_nominal + (v + wz x p_nominal) T_stance / 2 + k (v_measured - v_commanded)

so that a stance foot sweeps symmetrically about its nominal position, and a
body moving faster than commanded steps further out to brake. Per-foot scalar
functions (called per foot, per tick).
"""
from __future__ import annotations


def touchdown_point(nominal_x: float, nominal_y: float, vx: float, vy: float, wz: float,
                    error_x: float, error_y: float, stance_duration_s: float,
                    feedback_gain_s: float) -> tuple[float, float]:
    """Raibert touchdown point (x, y) in H of one foot.

    ``vx, vy, wz``: the twist the stance feet will sweep at; ``error_x, error_y``:
    measured minus commanded body velocity (the feedback term).
    """
    half = 0.5 * stance_duration_s
    return (nominal_x + (vx - wz * nominal_y) * half + feedback_gain_s * error_x,
            nominal_y + (vy + wz * nominal_x) * half + feedback_gain_s * error_y)


def planted_foot_step(x: float, y: float, vx: float, vy: float, wz: float, dt_s: float) -> tuple[float, float]:
    """Where a foot fixed on the ground is in H one tick later, for body twist (vx, vy, wz)."""
    return x + (wz * y - vx) * dt_s, y - (wz * x + vy) * dt_s
