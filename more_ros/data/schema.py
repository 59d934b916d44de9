"""The recorded-run schema: which topics a bag holds, and message <-> numpy.

One schema serves both recording paths: the in-process collector builds the
messages below with rosbags' typestore and serializes them to CDR; the
``recorder_node`` writes the CDR bytes it receives from DDS unchanged. Both
yield the topics and types of :data:`more_ros.topics.RECORDED_TOPICS`, with bag
timestamps in simulation time (ns), so one converter reads both.

``observation.state`` (37 values, :data:`STATE_NAMES`): the 12 joint positions
(rad) and 12 joint velocities (rad/s) in ``go2.JOINT_NAMES`` order, then the
base position in the world (m, from /odom), the base orientation quaternion
(w, x, y, z), and the base linear (m/s) and angular (rad/s) velocity in the
body frame (the /odom twist, child frame = base).
"""
from __future__ import annotations

import json
from functools import lru_cache

import numpy as np
from rosbags.typesys import Stores, get_typestore

from more_ros import command as cmd
from more_ros import go2, topics
from more_ros.msgs import COMMAND_LABEL, MessageError, image_to_array, multiarray_to_command

# bag custom_data: JSON {split file: sha256 of its bytes}, written by data.bagwriter, checked on read
SPLIT_SHA256_KEY = "more_ros.split_sha256"

RECORDED_TOPICS: dict[str, str] = dict(topics.RECORDED_TOPICS)
OPTIONAL_TOPICS: dict[str, str] = dict(topics.OPTIONAL_RECORDED_TOPICS)

STATE_NAMES: tuple[str, ...] = (
    tuple(f"{j}.pos" for j in go2.JOINT_NAMES)
    + tuple(f"{j}.vel" for j in go2.JOINT_NAMES)
    + ("base.x", "base.y", "base.z", "base.qw", "base.qx", "base.qy", "base.qz",
       "base.vx", "base.vy", "base.vz", "base.wx", "base.wy", "base.wz")
)
STATE_DIM = len(STATE_NAMES)

ODOM_FRAME_ID = "odom"
BASE_FRAME_ID = "base"
CAMERA_FRAME_ID = "camera"


@lru_cache(maxsize=1)
def typestore():
    """rosbags' ROS 2 Jazzy typestore (message classes, CDR (de)serialisers)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _header(stamp_ns: int, frame_id: str):
    t = typestore().types
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                    frame_id=frame_id)


def serialize(msg, msgtype: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, msgtype))


def deserialize(data: bytes, msgtype: str):
    return typestore().deserialize_cdr(data, msgtype)


# --- builders (core side -> message) -------------------------------------------------------

def image_message(rgb: np.ndarray, stamp_ns: int):
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise MessageError(f"image must be (H, W, 3) uint8, got shape {rgb.shape}")
    h, w = rgb.shape[:2]
    return typestore().types["sensor_msgs/msg/Image"](
        header=_header(stamp_ns, CAMERA_FRAME_ID), height=h, width=w, encoding="rgb8",
        is_bigendian=0, step=3 * w, data=rgb.reshape(-1))


def string_message(text: str):
    return typestore().types["std_msgs/msg/String"](data=str(text))


def status_message(status: dict):
    return string_message(json.dumps(status, sort_keys=True))


def command_message(command12):
    t = typestore().types
    values = cmd.validate(command12)
    layout = t["std_msgs/msg/MultiArrayLayout"](
        dim=[t["std_msgs/msg/MultiArrayDimension"](label=COMMAND_LABEL, size=cmd.NUM_DIMS,
                                                    stride=cmd.NUM_DIMS)],
        data_offset=0)
    return t["std_msgs/msg/Float32MultiArray"](layout=layout, data=values.astype(np.float32))


def joint_state_message(stamp_ns: int, positions, velocities, efforts=None):
    effort = np.zeros(go2.NUM_JOINTS) if efforts is None else np.asarray(efforts, dtype=np.float64)
    return typestore().types["sensor_msgs/msg/JointState"](
        header=_header(stamp_ns, BASE_FRAME_ID), name=list(go2.JOINT_NAMES),
        position=np.asarray(positions, dtype=np.float64), velocity=np.asarray(velocities, dtype=np.float64),
        effort=effort)


def odometry_message(stamp_ns: int, position, quat_wxyz, lin_vel_body, ang_vel_body):
    t = typestore().types
    p, q = np.asarray(position, dtype=float), np.asarray(quat_wxyz, dtype=float)
    v, w = np.asarray(lin_vel_body, dtype=float), np.asarray(ang_vel_body, dtype=float)
    vec3, point = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Point"]
    pose = t["geometry_msgs/msg/Pose"](
        position=point(x=p[0], y=p[1], z=p[2]),
        orientation=t["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0]))
    twist = t["geometry_msgs/msg/Twist"](linear=vec3(x=v[0], y=v[1], z=v[2]),
                                         angular=vec3(x=w[0], y=w[1], z=w[2]))
    return t["nav_msgs/msg/Odometry"](
        header=_header(stamp_ns, ODOM_FRAME_ID), child_frame_id=BASE_FRAME_ID,
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)))


# --- readers (deserialized message -> numpy) ----------------------------------------------

def image_array(msg) -> np.ndarray:
    return image_to_array(msg)


def command_array(msg) -> np.ndarray:
    return multiarray_to_command(msg)


def status_dict(msg) -> dict:
    try:
        status = json.loads(msg.data)
    except json.JSONDecodeError as exc:
        raise MessageError(f"task status is not JSON: {exc}") from exc
    if not isinstance(status, dict) or "phase" not in status or "task" not in status:
        raise MessageError("task status JSON lacks 'task' or 'phase'")
    return status


def joint_arrays(msg) -> tuple[np.ndarray, np.ndarray]:
    """JointState -> (positions, velocities) in go2.JOINT_NAMES order."""
    names = list(msg.name)
    try:
        order = [names.index(j) for j in go2.JOINT_NAMES]
    except ValueError as exc:
        raise MessageError(f"joint state lacks a Go2 joint: {exc}") from exc
    pos, vel = np.asarray(msg.position, dtype=np.float64), np.asarray(msg.velocity, dtype=np.float64)
    if pos.size != len(names) or vel.size != len(names):
        raise MessageError("joint state position/velocity lengths differ from its names")
    return pos[order], vel[order]


def odometry_array(msg) -> np.ndarray:
    """Odometry -> 13 values: position xyz, quaternion wxyz, body linear and angular velocity."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    return np.array([p.x, p.y, p.z, q.w, q.x, q.y, q.z, v.x, v.y, v.z, w.x, w.y, w.z], dtype=np.float64)


def state_vector(joint_msg, odom_msg) -> np.ndarray:
    """``observation.state`` (STATE_NAMES order) from a JointState and an Odometry."""
    pos, vel = joint_arrays(joint_msg)
    return np.concatenate([pos, vel, odometry_array(odom_msg)]).astype(np.float32)
