"""Planar geometry shared by the task scenes and the scripted experts (angles in rad, x forward)."""
from __future__ import annotations

import math

import numpy as np


def wrap_angle(angle_rad: float) -> float:
    """An angle wrapped into [-pi, pi)."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


def bearing(xy, origin_xy, yaw_rad: float) -> float:
    """The direction of ``xy`` seen from ``origin_xy`` heading ``yaw_rad``: positive to the left."""
    return wrap_angle(math.atan2(xy[1] - origin_xy[1], xy[0] - origin_xy[0]) - yaw_rad)


def unit(angle_rad: float) -> np.ndarray:
    """The planar unit vector at ``angle_rad``."""
    return np.array([math.cos(angle_rad), math.sin(angle_rad)])


def to_local(xy, origin_xy, yaw_rad: float) -> np.ndarray:
    """World xy -> (along, lateral) in a frame at ``origin_xy`` rotated by ``yaw_rad``."""
    d = np.asarray(xy, dtype=float)[:2] - np.asarray(origin_xy, dtype=float)[:2]
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
