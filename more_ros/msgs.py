"""Conversions between ROS messages and numpy, the one home for each.

The readers take any object with the message's fields, so they serve rclpy
messages and rosbags-deserialized messages alike; only the builders import the
rclpy message packages, and only when called.
"""
from __future__ import annotations

import numpy as np

from more_ros import command as cmd

COMMAND_LABEL = "command"


class MessageError(ValueError):
    """A message whose contents cannot be used (wrong encoding, size, length)."""


def image_to_array(msg) -> np.ndarray:
    """sensor_msgs/Image (rgb8 or bgr8) -> uint8 (H, W, 3) RGB array (a copy)."""
    if msg.encoding not in ("rgb8", "bgr8"):
        raise MessageError(f"image encoding {msg.encoding!r} is not rgb8 or bgr8")
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0 or step < 3 * width:
        raise MessageError(f"image size {width}x{height} with step {step} is invalid")
    data = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data, dtype=np.uint8)
    if data.size != step * height:
        raise MessageError(f"image data has {data.size} bytes, expected {step * height} ({width}x{height})")
    rgb = data.reshape(height, step)[:, : 3 * width].reshape(height, width, 3)
    return np.ascontiguousarray(rgb[..., ::-1] if msg.encoding == "bgr8" else rgb)


def array_to_image(rgb: np.ndarray, stamp=None, frame_id: str = "camera"):
    from sensor_msgs.msg import Image  # ROS message packages: builders only (the readers work without ROS)

    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
    msg.encoding = "rgb8"
    msg.step = 3 * msg.width
    msg.data = rgb.tobytes()
    return msg


def multiarray_to_command(msg) -> np.ndarray:
    """std_msgs/Float32MultiArray -> validated 12-D command (raises CommandError)."""
    return cmd.validate(np.asarray(msg.data, dtype=np.float64))


def command_to_multiarray(command):
    from std_msgs.msg import Float32MultiArray, MultiArrayDimension  # ROS: builders only (see the docstring)

    values = cmd.validate(command)
    msg = Float32MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=COMMAND_LABEL, size=cmd.NUM_DIMS, stride=cmd.NUM_DIMS)]
    msg.data = [float(v) for v in values]
    return msg


def command_to_twist(command):
    """The vx, vy, wz mirror of a command as geometry_msgs/Twist."""
    from geometry_msgs.msg import Twist  # ROS: builders only (see the docstring)

    values = cmd.validate(command)
    twist = Twist()
    twist.linear.x = float(values[cmd.INDEX["vx"]])
    twist.linear.y = float(values[cmd.INDEX["vy"]])
    twist.angular.z = float(values[cmd.INDEX["wz"]])
    return twist


def stamp_to_seconds(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def stamp_to_ns(stamp) -> int:
    """A builtin_interfaces/Time as integer nanoseconds (exact, for comparing ticks)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
