"""Analytic 3-DOF leg kinematics of the Go2.

Geometry from :mod:`more_ros.go2` (Unitree's published Go2 parameters). Per leg, in the base frame
(+x forward, +y left, +z up), relative to the hip (abduction) joint:

* the hip joint rotates about x by q1;
* the thigh joint sits ``THIGH_OFFSET_Y_M`` sideways (outwards), rotates about y by q2;
* the thigh (L1) and calf (L2) hang along -z at zero angles; q3 is the knee.

In the hip-rotated frame the foot is at (x', l_y, z') with

    x' = -L1 sin q2 - L2 sin(q2 + q3),   z' = -L1 cos q2 - L2 cos(q2 + q3)

and the base-frame offset is R_x(q1) (x', l_y, z'). The inverse solves the
abduction from the yz-plane distance, then the planar two-link problem with
the knee bent backwards (q3 < 0).

The per-leg functions work on plain floats: the controller calls them every
500 Hz tick, and on (4,)-arrays numpy's per-call overhead dominates (a scalar
loop over the four legs measured about 4x faster than the vectorised form).
The array functions take (4, 3) arrays, one row per leg in
:data:`more_ros.go2.LEGS` order, columns (hip, thigh, calf) or (x, y, z).
"""
from __future__ import annotations

import math

import numpy as np

from more_ros import go2

L1 = go2.THIGH_LENGTH_M
L2 = go2.CALF_LENGTH_M
HIP_POSITIONS = np.array([go2.hip_position(leg) for leg in go2.LEGS])  # (4, 3), base frame
THIGH_OFFSETS_Y = np.array([go2.LEG_SIGN_Y[leg] * go2.THIGH_OFFSET_Y_M for leg in go2.LEGS])  # (4,)
_REACH_MIN = 0.05  # m: keep the knee out of the fully folded singularity
_REACH_MAX = L1 + L2 - 1e-3


def leg_forward(q1: float, q2: float, q3: float, ly: float) -> tuple[float, float, float]:
    """Foot centre relative to the hip joint (base frame) of one leg; ``ly`` its signed thigh offset."""
    xp = -L1 * math.sin(q2) - L2 * math.sin(q2 + q3)
    zp = -L1 * math.cos(q2) - L2 * math.cos(q2 + q3)
    c1, s1 = math.cos(q1), math.sin(q1)
    return xp, ly * c1 - zp * s1, ly * s1 + zp * c1


def leg_inverse(px: float, py: float, pz: float, ly: float) -> tuple[float, float, float]:
    """Joint angles of one leg for a foot target relative to its hip joint.

    Targets out of reach are pulled onto the reachable shell along the
    thigh-to-foot line (the leg stretches or folds as far as it can).
    """
    zp = -math.sqrt(max(py * py + pz * pz - ly * ly, 1e-8))
    q1 = math.atan2(pz, py) - math.atan2(zp, ly)
    # planar two-link: (-x', -z') = L1 e(q2) + L2 e(q2 + q3) with e(a) = (sin a, cos a)
    d = math.sqrt(px * px + zp * zp)
    scale = min(max(d, _REACH_MIN), _REACH_MAX) / max(d, 1e-9)
    w, u = -px * scale, -zp * scale
    cos3 = min(max((w * w + u * u - L1 * L1 - L2 * L2) / (2.0 * L1 * L2), -1.0), 1.0)
    q3 = -math.acos(cos3)
    q2 = math.atan2(w, u) - math.atan2(L2 * math.sin(q3), L1 + L2 * cos3)
    return math.atan2(math.sin(q1), math.cos(q1)), q2, q3


def leg_force_torque(q1: float, q2: float, q3: float, ly: float,
                     fx: float, fy: float, fz: float) -> tuple[float, float, float]:
    """tau = J^T F for one leg: the joint torques that make its foot push with F (base frame).

    With F' = R_x(q1)^T F the abduction torque is (p x F)_x and the sagittal
    ones dx'/dq F'_x + dz'/dq F'_z (see :func:`jacobian`).
    """
    s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
    s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
    zp = -L1 * c2 - L2 * c23
    fz_leg = c1 * fz - s1 * fy
    return ((-ly * s1 - zp * c1) * fy + (ly * c1 - zp * s1) * fz,
            zp * fx + (L1 * s2 + L2 * s23) * fz_leg,
            -L2 * c23 * fx + L2 * s23 * fz_leg)


def forward(q: np.ndarray) -> np.ndarray:
    """Joint angles (4, 3) -> foot centres (4, 3) relative to each hip joint, base frame."""
    return np.array([leg_forward(*q[i], THIGH_OFFSETS_Y[i]) for i in range(4)])


def forward_base(q: np.ndarray) -> np.ndarray:
    """Foot centres (4, 3) in the base frame."""
    return forward(q) + HIP_POSITIONS


def inverse(p: np.ndarray) -> np.ndarray:
    """Foot centres (4, 3) relative to the hips -> joint angles (4, 3)."""
    return np.array([leg_inverse(*p[i], THIGH_OFFSETS_Y[i]) for i in range(4)])


def jacobian(q: np.ndarray) -> np.ndarray:
    """d(foot position)/d(q) per leg, (4, 3, 3): row = x, y, z; column = hip, thigh, calf."""
    q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2]
    q23 = q2 + q3
    s2, c2, s23, c23 = np.sin(q2), np.cos(q2), np.sin(q23), np.cos(q23)
    c1, s1 = np.cos(q1), np.sin(q1)
    zp = -L1 * c2 - L2 * c23
    ly = THIGH_OFFSETS_Y
    dx2, dx3 = -L1 * c2 - L2 * c23, -L2 * c23
    dz2, dz3 = L1 * s2 + L2 * s23, L2 * s23
    jac = np.empty((q.shape[0], 3, 3))
    jac[:, 0, 0] = 0.0
    jac[:, 1, 0] = -ly * s1 - zp * c1
    jac[:, 2, 0] = ly * c1 - zp * s1
    jac[:, 0, 1] = dx2
    jac[:, 1, 1] = -s1 * dz2
    jac[:, 2, 1] = c1 * dz2
    jac[:, 0, 2] = dx3
    jac[:, 1, 2] = -s1 * dz3
    jac[:, 2, 2] = c1 * dz3
    return jac

