"""Conversions between ROS messages and numpy, the one home for each.

The readers take any object with the message's fields, so they serve rclpy
messages and rosbags-deserialized messages alike; only the builders import the
rclpy message packages, and only when called. A reader refuses what it cannot
use with a :class:`MessageError` whose ``kind`` the nodes count in a
``more_ros.faults.FaultLog``.
"""
from __future__ import annotations

import io
import json
import math
import unicodedata
import warnings

import numpy as np
from PIL import Image as PILImage

from more_ros import command as cmd
from more_ros.faults import clip

COMMAND_LABEL = "command"
MAX_INSTRUCTION_CHARS = 1000  # the model reads 24 words; the suites' instructions are under 100 characters
MAX_SEED = 2 ** 63 - 1  # a scene seed is an int64 (the sim_node parameter's type)


class MessageError(ValueError):
    """A message whose contents cannot be used (wrong encoding, size, length).

    ``kind`` names the fault in a few fixed words ("image encoding"): nodes count and throttle by it.
    """

    def __init__(self, message: str, kind: str = "malformed message"):
        super().__init__(message)
        self.kind = kind


class CommandMessageError(MessageError, cmd.CommandError):
    """A /more/command message that is no 12-D command (catchable as either parent)."""


# Colour encodings of sensor_msgs/Image the policy reads: bytes per pixel, and whether red comes
# last (an alpha channel, as simulators and some drivers publish, is dropped). Not mono8: the
# tasks need colour.
IMAGE_ENCODINGS = {"rgb8": (3, False), "bgr8": (3, True), "rgba8": (4, False), "bgra8": (4, True)}


def image_to_array(msg) -> np.ndarray:
    """sensor_msgs/Image (rgb8, bgr8, rgba8 or bgra8) -> uint8 (H, W, 3) RGB array (a copy)."""
    if msg.encoding not in IMAGE_ENCODINGS:
        raise MessageError(f"image encoding {clip(repr(msg.encoding))} is not one of {', '.join(IMAGE_ENCODINGS)}",
                           "image encoding")
    channels, reversed_order = IMAGE_ENCODINGS[msg.encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0 or step < channels * width:
        raise MessageError(f"image size {width}x{height} with step {step} is invalid", "image size")
    data = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data, dtype=np.uint8)
    if data.size != step * height:
        raise MessageError(f"image data has {data.size} bytes, expected {step * height} ({width}x{height})",
                           "image data length")
    pixels = data.reshape(height, step)[:, : channels * width].reshape(height, width, channels)
    return np.ascontiguousarray(pixels[..., 2::-1] if reversed_order else pixels[..., :3])


# Compressed images: the formats image_transport's "compressed" plugin publishes, and the most
# pixels decoded (a small file can claim a huge image: refused before it is decoded).
COMPRESSED_FORMATS = ("JPEG", "PNG")
MAX_COMPRESSED_PIXELS = 4096 * 4096


def compressed_image_to_array(msg) -> np.ndarray:
    """sensor_msgs/CompressedImage (JPEG or PNG of a colour image) -> uint8 (H, W, 3) RGB array.

    The ``format`` string ("bgr8; jpeg compressed bgr8") is not needed: the file says what it
    holds, and a JPEG or PNG stores its pixels in RGB order whatever order they were encoded from.
    """
    data = bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data.tobytes()
    if not data:
        raise MessageError("compressed image has no data", "compressed image empty")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", PILImage.DecompressionBombWarning)
            with PILImage.open(io.BytesIO(data), formats=COMPRESSED_FORMATS) as image:
                if image.width * image.height > MAX_COMPRESSED_PIXELS:
                    raise MessageError(f"compressed image of {image.width}x{image.height} pixels, at most "
                                       f"{MAX_COMPRESSED_PIXELS}", "compressed image size")
                if image.mode not in ("RGB", "RGBA", "P", "CMYK", "YCbCr"):
                    raise MessageError(f"compressed image in mode {image.mode} has no colour", "compressed image mode")
                return np.asarray(image.convert("RGB"), dtype=np.uint8).copy()
    except MessageError:
        raise
    except Exception as exc:  # PIL raises many kinds on broken files: each is a refused message
        raise MessageError(f"compressed image could not be decoded ({type(exc).__name__}: {clip(str(exc))})",
                           "compressed image undecodable") from None


def array_to_compressed_image(rgb: np.ndarray, stamp=None, frame_id: str = "camera", fmt: str = "jpeg"):
    from sensor_msgs.msg import CompressedImage  # ROS message packages: builders only (the readers work without ROS)

    if fmt not in ("jpeg", "png"):
        raise ValueError(f"fmt {fmt!r} is not jpeg or png")
    out = io.BytesIO()
    image = PILImage.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8))
    image.save(out, format=fmt.upper(), **({"quality": 95} if fmt == "jpeg" else {}))
    msg = CompressedImage()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.format = f"rgb8; {fmt} compressed rgb8"
    msg.data = out.getvalue()
    return msg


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
    """std_msgs/Float32MultiArray -> validated 12-D command (raises CommandMessageError, a CommandError).

    A layout, if the message has one, must describe the 12 values from offset 0 (no layout: flat 12).
    """
    layout = getattr(msg, "layout", None)
    if layout is not None and (layout.dim or layout.data_offset):
        sizes = [int(d.size) for d in layout.dim]
        if math.prod(sizes) != cmd.NUM_DIMS or layout.data_offset:
            raise CommandMessageError(f"command layout {sizes} from offset {layout.data_offset} is not "
                                      f"[{cmd.NUM_DIMS}] from 0", "command layout")
    values = np.asarray(msg.data, dtype=np.float64)
    if values.shape != (cmd.NUM_DIMS,):
        raise CommandMessageError(f"command has {values.size} values, expected {cmd.NUM_DIMS}", "command length")
    try:
        return cmd.validate(values)
    except cmd.CommandError as exc:
        raise CommandMessageError(str(exc), "command non-finite") from exc


def command_to_multiarray(command):
    from std_msgs.msg import (  # ROS: builders only (see the docstring)
        Float32MultiArray,
        MultiArrayDimension,
    )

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


# --- std_msgs/String readers: instructions and JSON requests --------------------------------

def instruction_text(msg) -> str:
    """/instruction std_msgs/String -> the instruction, stripped (raises MessageError).

    Refused: empty, longer than MAX_INSTRUCTION_CHARS, control characters other than tab,
    newline and carriage return, and text that was not UTF-8 on the wire (lone surrogates, or
    the U+FFFD that decoding puts in their place).
    """
    text = str(msg.data).strip()
    if not text:
        raise MessageError("empty instruction", "instruction empty")
    if len(text) > MAX_INSTRUCTION_CHARS:
        raise MessageError(f"instruction of {len(text)} characters, at most {MAX_INSTRUCTION_CHARS}",
                           "instruction too long")
    for c in text:
        category = unicodedata.category(c)
        if category == "Cs" or c == "\ufffd":
            raise MessageError(f"instruction has undecodable bytes: {clip(repr(text))}", "instruction not UTF-8")
        if category == "Cc" and c not in "\t\n\r":
            raise MessageError(f"instruction has control character {c!r}", "instruction control character")
    return text


def json_object(msg, what: str) -> dict:
    """The JSON object a std_msgs/String carries (raises MessageError "<what> not JSON" / "... not an object")."""
    try:
        value = json.loads(msg.data)
    except (ValueError, RecursionError) as exc:  # RecursionError: deeply nested arrays
        raise MessageError(f"{what} is not JSON: {clip(str(exc))}", f"{what} not JSON") from None
    if not isinstance(value, dict):
        raise MessageError(f"{what} JSON is a {type(value).__name__}, not an object", f"{what} not an object")
    return value


def task_and_seed(request: dict, what: str) -> tuple[str | None, int]:
    """(task or None, seed) of a reset request, task status or privileged state (raises MessageError).

    The task is a string (empty or null: the flat arena); the seed a JSON integer in [0, MAX_SEED]
    (default 0): no strings, floats or booleans.
    """
    task = request.get("task")
    if task is not None and not isinstance(task, str):
        raise MessageError(f"{what} task {clip(repr(task))} is not a string", f"{what} task")
    seed = request.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise MessageError(f"{what} seed {clip(repr(seed))} is not an integer in [0, 2^63)", f"{what} seed")
    return task or None, seed


def reset_request(msg) -> tuple[str | None, int]:
    """/sim/reset std_msgs/String JSON {"task": ..., "seed": ...} -> (task or None, seed)."""
    return task_and_seed(json_object(msg, "reset"), "reset")
