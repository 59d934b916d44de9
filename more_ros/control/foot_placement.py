"""Raibert-style foot placement and stance-foot motion, in the heading frame.

The heading frame H has its origin at the base, z up (gravity aligned) and x
along the body's heading (yaw only). For a commanded planar body velocity
v = (vx, vy) and yaw rate wz, a point p fixed on the ground moves in H at

    dp/dt = -(v + wz x p) = -(vx - wz p_y, vy + wz p_x).

Touchdown (Raibert's heuristic with velocity feedback, FACTS §7):

    p_td = p_nominal + (v + wz x p_nominal) T_stance / 2 + k (v_measured - v_commanded)

so that a stance foot sweeps symmetrically about its nominal position, and a
body moving faster than commanded steps further out to brake.
"""
from __future__ import annotations

import numpy as np


def foot_velocity_h(p: np.ndarray, v_xy: np.ndarray, wz: float) -> np.ndarray:
    """Velocity (4, 2) in H of ground points at ``p`` (4, >=2) for body twist (v_xy, wz)."""
    out = np.empty((p.shape[0], 2))
    out[:, 0] = -(v_xy[0] - wz * p[:, 1])
    out[:, 1] = -(v_xy[1] + wz * p[:, 0])
    return out


def touchdown_targets(nominal_xy: np.ndarray, v_xy: np.ndarray, wz: float, velocity_error_xy: np.ndarray,
                      stance_duration_s: float, feedback_gain_s: float) -> np.ndarray:
    """Raibert touchdown points (4, 2) in H.

    ``v_xy``, ``wz``: the twist the stance feet will sweep at; ``velocity_error_xy``:
    measured minus commanded body velocity (the feedback term).
    """
    # ground points move at -(v + wz x p); the body's own stride is the opposite
    stride_velocity = -foot_velocity_h(nominal_xy, v_xy, wz)
    return nominal_xy + stride_velocity * (0.5 * stance_duration_s) \
        + feedback_gain_s * np.asarray(velocity_error_xy)[None, :]


def advance_stance_feet(p: np.ndarray, v_xy: np.ndarray, wz: float, dt_s: float,
                        mask: np.ndarray | None = None) -> None:
    """Move planted feet (4, 3) in H by one tick of the body twist, in place (rows in ``mask``)."""
    vel = foot_velocity_h(p, v_xy, wz)
    if mask is None:
        p[:, :2] += vel * dt_s
    else:
        p[:, :2] += vel * (dt_s * mask)[:, None]
