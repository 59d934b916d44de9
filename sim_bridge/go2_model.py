"""The Unitree Go2 as an MJCF string, written from the published parameters (:mod:`more_ros.go2`).

Everything numeric comes from :mod:`more_ros.go2` (joint names and order,
ranges, torque limits, masses, leg geometry, joint dynamics); this module only
adds what the table leaves open: the shapes of the primitive geoms, the link
centres of mass and inertias of those shapes, the IMU site and the front camera.

Collision filtering (``contype`` / ``conaffinity`` bits):

* robot geoms ``1 / 2`` -- touch the world, never each other;
* world geoms (floor, scene objects) ``2 / 1`` -- touch the robot, never each other;
* loose objects (the unload ball) ``3 / 3`` -- touch everything.

Rendering stays cheap on a CPU: primitive geoms only, no shadows, no
reflections, no skybox (a flat background colour).
"""
from __future__ import annotations

import math

import numpy as np

from more_ros import go2

# Trunk box half sizes (m); its top sits BODY_HALF_HEIGHT_M above the base origin.
BODY_HALF_SIZE_M = (0.1881, 0.04675, 0.057)
BODY_HALF_HEIGHT_M = BODY_HALF_SIZE_M[2]
HEAD_HALF_SIZE_M = (0.035, 0.045, 0.04)
HEAD_POS_M = (0.2181, 0.0, 0.01)

# Front RGB camera (like the paper's RealSense D435, about 87 x 58 deg colour field of view): at the
# nose, looking forward, pitched down.
CAMERA_NAME = "front_camera"
CAMERA_POS_M = (0.26, 0.0, 0.035)
CAMERA_PITCH_DOWN_RAD = 0.20
CAMERA_FOVY_DEG = 58.0

IMU_SITE = "imu"
BASE_BODY = "base"
FOOT_GEOMS = tuple(f"{leg}_foot" for leg in go2.LEGS)

# Tray on the back for the unload task: inner half sizes, wall height above the tray floor.
TRAY_HALF_SIZE_M = (0.13, 0.09)
TRAY_WALL_HEIGHT_M = 0.03
TRAY_FLOOR_THICKNESS_M = 0.006
TRAY_WALL_THICKNESS_M = 0.008

# contype / conaffinity pairs (see module docstring).
ROBOT_COLLISION = 'contype="1" conaffinity="2"'
WORLD_COLLISION = 'contype="2" conaffinity="1"'
LOOSE_COLLISION = 'contype="3" conaffinity="3"'
NO_COLLISION = 'contype="0" conaffinity="0"'

THIGH_RADIUS_M = 0.024
CALF_RADIUS_M = 0.013


def xml_numbers(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _box_inertia(mass: float, half: tuple[float, float, float]) -> tuple[float, float, float]:
    a, b, c = (2 * h for h in half)
    return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)


def _rod_inertia(mass: float, length: float, radius: float) -> tuple[float, float, float]:
    """Solid cylinder along z."""
    side = mass * (3 * radius * radius + length * length) / 12
    return (side, side, mass * radius * radius / 2)


def home_base_height_m() -> float:
    """Base height at which the home pose's feet just touch the floor (flat-ground kinematics)."""
    thigh, calf = go2.HOME_POSE[1], go2.HOME_POSE[2]
    drop = go2.THIGH_LENGTH_M * math.cos(thigh) + go2.CALF_LENGTH_M * math.cos(thigh + calf)
    return drop + go2.FOOT_RADIUS_M


def home_qpos() -> np.ndarray:
    """Free-joint pose (x, y, z, qw, qx, qy, qz) plus the 12 home joint angles."""
    return np.concatenate([[0.0, 0.0, home_base_height_m() + 0.002, 1.0, 0.0, 0.0, 0.0], go2.HOME_POSE])


def _joint(name: str, axis: str, index: int) -> str:
    lo, hi = go2.JOINT_RANGES[index]
    return (f'<joint name="{name}" axis="{axis}" range="{lo:.6g} {hi:.6g}" limited="true" '
            f'damping="{go2.JOINT_DAMPING}" armature="{go2.JOINT_ARMATURE}" '
            f'frictionloss="{go2.JOINT_FRICTIONLOSS}"/>')


def _leg_xml(leg: str) -> str:
    i = go2.LEGS.index(leg) * 3
    sy = go2.LEG_SIGN_Y[leg]
    hip_name, thigh_name, calf_name = go2.JOINT_NAMES[i:i + 3]
    hip_pos = go2.hip_position(leg)
    thigh_len, calf_len = go2.THIGH_LENGTH_M, go2.CALF_LENGTH_M
    hip_inertia = _rod_inertia(go2.HIP_MASS_KG, 0.08, 0.046)
    thigh_inertia = _rod_inertia(go2.THIGH_MASS_KG, thigh_len, 0.03)
    calf_mass = go2.CALF_MASS_KG + go2.FOOT_MASS_KG
    calf_inertia = _rod_inertia(calf_mass, calf_len, 0.015)
    return f"""
    <body name="{leg}_hip" pos="{xml_numbers(hip_pos)}">
      <inertial pos="{xml_numbers((-0.005 * go2.LEG_SIGN_X[leg], 0.01 * sy, 0))}" mass="{go2.HIP_MASS_KG}"
                diaginertia="{xml_numbers((hip_inertia[2], hip_inertia[0], hip_inertia[1]))}"/>
      {_joint(hip_name, "1 0 0", i)}
      <geom name="{leg}_hip_geom" type="cylinder" size="0.046 0.02" euler="0 1.5708 0"
            pos="0 {0.01 * sy:.4g} 0" rgba="0.2 0.2 0.22 1" {NO_COLLISION}/>
      <body name="{leg}_thigh" pos="0 {go2.THIGH_OFFSET_Y_M * sy:.6g} 0">
        <inertial pos="0 {-0.02 * sy:.4g} -0.033" mass="{go2.THIGH_MASS_KG}"
                  diaginertia="{xml_numbers(thigh_inertia)}"/>
        {_joint(thigh_name, "0 1 0", i + 1)}
        <geom name="{leg}_thigh_geom" type="capsule" size="{THIGH_RADIUS_M}" fromto="0 0 0 0 0 {-thigh_len + 0.03:.6g}"
              rgba="0.75 0.75 0.78 1" {ROBOT_COLLISION}/>
        <body name="{leg}_calf" pos="0 0 {-thigh_len:.6g}">
          <inertial pos="0.005 0 {-calf_len * 0.55:.6g}" mass="{calf_mass:.6g}"
                    diaginertia="{xml_numbers(calf_inertia)}"/>
          {_joint(calf_name, "0 1 0", i + 2)}
          <geom name="{leg}_calf_geom" type="capsule" size="{CALF_RADIUS_M}" fromto="0 0 0 0 0 {-calf_len + 0.03:.6g}"
                rgba="0.2 0.2 0.22 1" {ROBOT_COLLISION}/>
          <geom name="{leg}_foot" type="sphere" size="{go2.FOOT_RADIUS_M}" pos="0 0 {-calf_len:.6g}"
                friction="{go2.FOOT_FRICTION} 0.02 0.01" rgba="0.1 0.1 0.1 1" condim="3" {ROBOT_COLLISION}/>
        </body>
      </body>
    </body>"""


def _tray_xml(tilt_rad: float) -> str:
    """A shallow tray on the back (unload): a floor plate with back and side walls, open at the front.

    The plate is tilted nose-up by ``tilt_rad`` about its back edge, so a ball rests against the
    back wall while the robot walks (it stays unless the body decelerates harder than
    g * tan(tilt)), and rolls off the front, over the head, once the body pitches nose-down by
    more than ``tilt_rad`` (command phi > tilt).
    """
    hx, hy = TRAY_HALF_SIZE_M
    t, w, h = TRAY_FLOOR_THICKNESS_M, TRAY_WALL_THICKNESS_M, TRAY_WALL_HEIGHT_M
    rgba = 'rgba="0.35 0.35 0.4 1"'
    walls = [
        ("back", (-w / 2, 0, t + h / 2), (w / 2, hy + w, h / 2)),
        ("left", (hx, hy + w / 2, t + h / 2), (hx, w / 2, h / 2)),
        ("right", (hx, -hy - w / 2, t + h / 2), (hx, w / 2, h / 2)),
    ]
    parts = [f'<geom name="tray_floor" type="box" size="{hx:.4g} {hy + w:.4g} {t / 2:.4g}" '
             f'pos="{hx:.4g} 0 {t / 2:.4g}" '
             f'{rgba} {ROBOT_COLLISION}/>']
    parts += [f'<geom name="tray_{n}" type="box" size="{xml_numbers(s)}" pos="{xml_numbers(p)}" '
              f'{rgba} {ROBOT_COLLISION}/>'
              for n, p, s in walls]
    parts.append(f'<site name="{TRAY_SITE}" pos="{hx:.4g} 0 {t:.4g}" size="0.005"/>')
    inner = "\n        ".join(parts)
    return (f'<frame pos="{-hx:.4g} 0 {BODY_HALF_HEIGHT_M:.4g}" euler="0 {-tilt_rad:.5f} 0">\n        '
            f'{inner}\n      </frame>')


TRAY_SITE = "tray_centre"
TRAY_TILT_RAD = 0.15


def robot_xml(with_tray: bool = False, tray_tilt_rad: float = TRAY_TILT_RAD) -> str:
    """The Go2 body tree (a free-floating base named ``base``)."""
    a = CAMERA_PITCH_DOWN_RAD
    legs = "".join(_leg_xml(leg) for leg in go2.LEGS)
    tray = _tray_xml(tray_tilt_rad) if with_tray else ""
    return f"""
  <body name="{BASE_BODY}" pos="{xml_numbers(home_qpos()[:3])}">
    <freejoint name="root"/>
    <inertial pos="0.021 0 -0.005" mass="{go2.BASE_MASS_KG}" diaginertia="{xml_numbers(go2.BASE_INERTIA_DIAG)}"/>
    <geom name="base_geom" type="box" size="{xml_numbers(BODY_HALF_SIZE_M)}" rgba="0.8 0.8 0.82 1" {ROBOT_COLLISION}/>
    <geom name="head_geom" type="box" size="{xml_numbers(HEAD_HALF_SIZE_M)}" pos="{xml_numbers(HEAD_POS_M)}"
          rgba="0.15 0.15 0.17 1"
          {ROBOT_COLLISION}/>
    <site name="{IMU_SITE}" pos="0 0 0" size="0.01"/>
    <camera name="{CAMERA_NAME}" pos="{xml_numbers(CAMERA_POS_M)}" fovy="{CAMERA_FOVY_DEG}"
            xyaxes="0 -1 0 {math.sin(a):.6f} 0 {math.cos(a):.6f}"/>
    {tray}{legs}
  </body>"""


def _actuators_xml() -> str:
    rows = [f'<motor name="{n}_motor" joint="{n}" gear="1" ctrllimited="true" ctrlrange="{-lim:.6g} {lim:.6g}"/>'
            for n, lim in zip(go2.JOINT_NAMES, go2.TORQUE_LIMITS_NM)]
    return "\n    ".join(rows)


def touch_sensor_xml(name: str, geom: str) -> str:
    """A contact sensor counting contacts between ``geom`` and any geom of the robot."""
    return f'<contact name="{name}" geom1="{geom}" subtree2="{BASE_BODY}" num="1" data="found"/>'


def _sensors_xml() -> str:
    return (f'<gyro name="gyro" site="{IMU_SITE}"/>\n    '
            f'<accelerometer name="accelerometer" site="{IMU_SITE}"/>\n    '
            f'<framequat name="orientation" objtype="site" objname="{IMU_SITE}"/>')


ARENA_HALF_SIZE_M = 12.0


def _backdrop_xml() -> str:
    """Four tall visual-only walls round the arena: a cheap 'sky' instead of a skybox."""
    h, t, z = ARENA_HALF_SIZE_M, 0.1, 4.0
    walls = [((h, 0, z), (t, h, z)), ((-h, 0, z), (t, h, z)), ((0, h, z), (h, t, z)), ((0, -h, z), (h, t, z))]
    return "\n    ".join(f'<geom name="backdrop_{i}" type="box" pos="{xml_numbers(p)}" size="{xml_numbers(s)}" '
                          f'rgba="0.72 0.8 0.88 1" {NO_COLLISION} group="2"/>' for i, (p, s) in enumerate(walls))


def scene_xml(assets: str = "", world: str = "", with_tray: bool = False, loose_bodies: str = "",
              loose_qpos: tuple[float, ...] = (), tray_tilt_rad: float = TRAY_TILT_RAD,
              floor_rgba: tuple[float, float, float] = (0.55, 0.55, 0.5), image_size_px: int = 640,
              sensors: str = "") -> str:
    """A full model: options, the arena floor, the Go2, optional scene XML.

    ``assets`` goes into ``<asset>``; ``world`` (static scene geoms, bodies)
    and ``loose_bodies`` (free bodies after the robot) into ``<worldbody>``;
    ``sensors`` (e.g. :func:`touch_sensor_xml`) into ``<sensor>``.
    The ``home`` keyframe holds the robot at the home pose on the floor; free
    bodies take ``loose_qpos`` (7 numbers per free body, in XML order).
    """
    r, g, b = floor_rgba
    key_qpos = xml_numbers(np.concatenate([home_qpos(), np.asarray(loose_qpos, dtype=float)]))
    return f"""<mujoco model="go2_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{go2.CONTROL_DT_S}" cone="elliptic" impratio="100"/>
  <visual>
    <global offwidth="{image_size_px}" offheight="{image_size_px}"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6" specular="0 0 0"/>
    <rgba haze="0.6 0.7 0.8 1"/>
    <map znear="0.01" zfar="60"/>
  </visual>
  <statistic center="0 0 0.3" extent="3"/>
  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" width="64" height="64"
             rgb1="{r:.3g} {g:.3g} {b:.3g}" rgb2="{r * 0.85:.3g} {g * 0.85:.3g} {b * 0.85:.3g}"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="20 20" reflectance="0"/>
    {assets}
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="false" pos="0 0 5" dir="0.2 0.3 -1" diffuse="0.5 0.5 0.5"/>
    <geom name="floor" type="plane" size="15 15 0.05" material="floor_mat" friction="1 0.02 0.01"
          {WORLD_COLLISION}/>
    {_backdrop_xml()}
    {robot_xml(with_tray, tray_tilt_rad)}
    {world}
    {loose_bodies}
  </worldbody>
  <actuator>
    {_actuators_xml()}
  </actuator>
  <sensor>
    {_sensors_xml()}
    {sensors}
  </sensor>
  <keyframe>
    <key name="home" qpos="{key_qpos}"/>
  </keyframe>
</mujoco>"""


def build_model(**kwargs):
    """Compile :func:`scene_xml` (kwargs passed through) into an ``mujoco.MjModel``."""
    import mujoco  # heavy: the MJCF text and the camera constants (read by the probe) need no MuJoCo

    return mujoco.MjModel.from_xml_string(scene_xml(**kwargs))
