"""Published Unitree Go2 parameters (as in MuJoCo Menagerie's go2.xml): the one home of the joint order.

Both the MuJoCo model (``sim_bridge``) and the gait controller read these, so
the simulated robot and the controller's kinematics cannot drift apart. A real
Go2 driver would read the same table.
"""
from __future__ import annotations

import numpy as np

LEGS: tuple[str, ...] = ("FL", "FR", "RL", "RR")
JOINTS_PER_LEG: tuple[str, ...] = ("hip", "thigh", "calf")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{j}_joint" for leg in LEGS for j in JOINTS_PER_LEG)
NUM_JOINTS = len(JOINT_NAMES)

# Leg geometry (metres). Hip joint positions relative to the base centre; +x forward, +y left.
HIP_OFFSET_X_M = 0.1934
HIP_OFFSET_Y_M = 0.0465
THIGH_OFFSET_Y_M = 0.0955  # hip axis to thigh axis, sideways
THIGH_LENGTH_M = 0.213
CALF_LENGTH_M = 0.213
FOOT_RADIUS_M = 0.022

# Per-leg signs: front legs +x, left legs +y.
LEG_SIGN_X = {"FL": 1.0, "FR": 1.0, "RL": -1.0, "RR": -1.0}
LEG_SIGN_Y = {"FL": 1.0, "FR": -1.0, "RL": 1.0, "RR": -1.0}


def hip_position(leg: str) -> np.ndarray:
    return np.array([LEG_SIGN_X[leg] * HIP_OFFSET_X_M, LEG_SIGN_Y[leg] * HIP_OFFSET_Y_M, 0.0])


# Joint ranges (rad) and motor torque limits (N m), in JOINT_NAMES order.
HIP_RANGE = (-1.0472, 1.0472)
FRONT_THIGH_RANGE = (-1.5708, 3.4907)
REAR_THIGH_RANGE = (-0.5236, 4.5379)
CALF_RANGE = (-2.7227, -0.83776)
HIP_THIGH_TORQUE_LIMIT_NM = 23.7
CALF_TORQUE_LIMIT_NM = 45.43


def _per_joint(hip, thigh_front, thigh_rear, calf):
    out = []
    for leg in LEGS:
        out += [hip, thigh_front if leg[0] == "F" else thigh_rear, calf]
    return out


JOINT_RANGES = np.array(_per_joint(HIP_RANGE, FRONT_THIGH_RANGE, REAR_THIGH_RANGE, CALF_RANGE))
TORQUE_LIMITS_NM = np.array(
    _per_joint(HIP_THIGH_TORQUE_LIMIT_NM, HIP_THIGH_TORQUE_LIMIT_NM, HIP_THIGH_TORQUE_LIMIT_NM,
               CALF_TORQUE_LIMIT_NM))

# Home (standing) pose, JOINT_NAMES order.
HOME_POSE = np.array(_per_joint(0.0, 0.9, 0.9, -1.8))

# Masses (kg) and base inertia (kg m^2).
BASE_MASS_KG = 6.921
BASE_INERTIA_DIAG = (0.107, 0.098, 0.0245)
HIP_MASS_KG = 0.678
THIGH_MASS_KG = 1.152
CALF_MASS_KG = 0.154
FOOT_MASS_KG = 0.04
TOTAL_MASS_KG = BASE_MASS_KG + 4 * (HIP_MASS_KG + THIGH_MASS_KG + CALF_MASS_KG + FOOT_MASS_KG)

# Joint dynamics of the Menagerie model.
JOINT_DAMPING = 2.0
JOINT_ARMATURE = 0.01
JOINT_FRICTIONLOSS = 0.2
FOOT_FRICTION = 0.8

CONTROL_DT_S = 0.002  # 500 Hz: physics and joint control share the tick
