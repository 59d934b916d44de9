"""vla_node: camera image + instruction -> MoRE 12-D command on /more/command (and /cmd_vel).

    ros2 run more_ros vla_node --ros-args -p checkpoint:=/path/to/ckpt.safetensors
    ros2 topic pub --once /instruction std_msgs/String "data: 'go to the red ball'"

Images: sensor_msgs/Image on ``image_topic`` (rgb8, bgr8, rgba8, bgra8), or with
``image_transport:=compressed`` sensor_msgs/CompressedImage (JPEG or PNG) on ``image_topic`` +
"/compressed", as image_transport's compressed plugin publishes them.

When it acts: on the arrival of an image, once an instruction is in force, at most ``rate_hz``
times a second by the images' own stamps: an image is due from ``DUE_TOLERANCE`` of a period
before the next due time, and the next due time is one period after the last, so the long-run
rate is ``rate_hz`` whatever the camera's rate. Acting on arrival rather than on a timer keeps a
command's age to transport plus inference, where a timer out of phase with the camera adds up to
a whole period.

Each command's age (its image's header stamp to the command's publish) goes out on
/more/command_age_ms (std_msgs/Float32): the node clock at the image's arrival minus the stamp,
plus the steady-clock time from arrival to publish. (Under use_sim_time the node clock is
/clock, which this node's executor cannot read while inference runs, hence the two parts.) The
second part alone, the node's own time on the command (inference, mostly), goes out on
/more/decision_ms: the age minus it is the image's way from the camera to this node.
"""
from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import Twist
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Float32, Float32MultiArray, String

from more_ros import msgs, topics
from more_ros.faults import FaultLog
from more_ros.model.vla_session import TERMINAL_CONFIRMATIONS, VlaSession
from more_ros.node_main import spin

PARAMETERS = {
    "checkpoint": "",  # empty: the shipped default checkpoint
    "rate_hz": 5.0,
    "image_topic": topics.CAMERA_IMAGE,
    "image_transport": "raw",  # IMAGE_TRANSPORTS
    "instruction_topic": topics.INSTRUCTION,
    "command_topic": topics.COMMAND,
    "cmd_vel_topic": topics.CMD_VEL,
    "command_age_topic": topics.COMMAND_AGE,
    "decision_time_topic": topics.DECISION_TIME,
    "num_threads": 1,  # config/vla.yaml says why
    "inference_engine": "onnx",  # "onnx" | "torch" (more_ros.model.policy.ENGINES): the same bins
    "terminal_confirmations": TERMINAL_CONFIRMATIONS,  # consecutive T = 1 steps that end an episode
    "normalise_instructions": True,  # said again in the training templates' words (more_ros.model.normalise)
}
# An image is due when its stamp is this share of a period or less before the next due time:
# camera stamps that jitter around the action period are all acted on.
DUE_TOLERANCE = 0.25
WARM_UP_INSTRUCTION = "go to the box with the letter a"
# image_transport -> (message type, topic suffix, reader): image_transport's "compressed" plugin
# publishes sensor_msgs/CompressedImage on the raw topic's name + "/compressed".
IMAGE_TRANSPORTS = {"raw": (Image, "", msgs.image_to_array),
                    "compressed": (CompressedImage, "/compressed", msgs.compressed_image_to_array)}
# Sensor-data QoS, but only the newest image waits: one that arrives while inference runs
# replaces the one before it instead of queueing behind it (stale frames would age every command).
LATEST_IMAGE = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)


def load_policy(checkpoint: str, num_threads: int, engine: str = "onnx"):
    # torch and the model: only a node that loads its own policy needs them (an in-process graph passes one)
    import torch

    from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy

    torch.set_num_threads(max(1, num_threads))
    policy = MorePolicy.from_checkpoint(checkpoint or DEFAULT_CHECKPOINT, engine=engine)
    # The first calls build the kernels of every shape (about 0.7 s measured): before the node is
    # ready, not in the first command of the first episode. The instruction names a letter, so
    # the glyph features' kernels are built too.
    size = policy.model.cfg.image_size
    for _ in range(2):
        policy.act(np.zeros((size, size, 3), dtype=np.uint8), WARM_UP_INSTRUCTION)
    return policy


class VlaNode(Node):
    def __init__(self, policy=None, **kwargs):
        super().__init__("vla_node", **kwargs)
        p = {name: self.declare_parameter(name, default).value for name, default in PARAMETERS.items()}
        if not float(p["rate_hz"]) > 0:
            raise ValueError(f"parameter rate_hz must be positive, got {p['rate_hz']}")
        if p["image_transport"] not in IMAGE_TRANSPORTS:
            raise ValueError(f"parameter image_transport must be one of {', '.join(IMAGE_TRANSPORTS)}, "
                             f"got {p['image_transport']!r}")
        image_type, suffix, self.image_array = IMAGE_TRANSPORTS[p["image_transport"]]
        policy = policy or load_policy(p["checkpoint"], int(p["num_threads"]), str(p["inference_engine"]))
        self.session = VlaSession(policy, int(p["terminal_confirmations"]), bool(p["normalise_instructions"]))
        self.faults = FaultLog(self.get_logger())  # refused messages, per kind
        self.latest_image = None
        self.latest_image_ns = None  # its header stamp
        self.next_due_ns = None  # stamp from which an image is due (None: the episode's first step)
        self.period_ns = int(1e9 / float(p["rate_hz"]))
        self.command_pub = self.create_publisher(Float32MultiArray, p["command_topic"], 10)
        self.cmd_vel_pub = self.create_publisher(Twist, p["cmd_vel_topic"], 10)
        self.age_pub = self.create_publisher(Float32, p["command_age_topic"], 10)
        self.decision_pub = self.create_publisher(Float32, p["decision_time_topic"], 10)
        self.create_subscription(image_type, p["image_topic"] + suffix, self.on_image, LATEST_IMAGE)
        self.create_subscription(String, p["instruction_topic"], self.on_instruction, 10)
        self.faults.guard_subscriptions(self.subscriptions)
        self.get_logger().info(f"vla_node ready: acting at up to {p['rate_hz']} Hz once an instruction arrives")

    def on_instruction(self, msg: String) -> None:
        try:
            text = msgs.instruction_text(msg)
        except msgs.MessageError as exc:  # the episode in progress (if any) goes on
            self.faults.refused(exc, "instruction")
            return
        self.session.set_instruction(text)
        reading = self.session.reading
        said = "" if reading.normalised and reading.text == text else \
            f"; read as {reading.text!r}" if reading.normalised else f"; read as typed ({reading.note})"
        self.get_logger().info(f"instruction: {text!r}{said}{self._reading(reading.text)}")
        self.next_due_ns = None
        # The first step acts on the current view if that is younger than one period, else on the next image.
        now_ns = self.get_clock().now().nanoseconds
        if self.latest_image_ns is not None and 0 <= now_ns - self.latest_image_ns < self.period_ns:
            self.act(self.latest_image, self.latest_image_ns, now_ns, time.monotonic_ns())

    def _reading(self, text: str) -> str:
        """How the policy reads ``text``, for the log: where it differs from the text, and its unknown words."""
        reading = getattr(self.session.policy, "reading", None)  # MorePolicy has it; a stand-in may not
        if reading is None:
            return ""
        read_as, unknown = reading(text)
        note = f"; too long for the model, read as {read_as!r}" if read_as is not None else ""
        return note + (f"; words it does not know: {', '.join(unknown)}" if unknown else "")

    def on_image(self, msg: Image | CompressedImage) -> None:
        arrived_ns, arrived_steady_ns = self.get_clock().now().nanoseconds, time.monotonic_ns()
        try:
            image, stamp_ns = self.image_array(msg), msgs.stamp_to_ns(msg.header.stamp)
        except msgs.MessageError as exc:
            self.faults.refused(exc, "camera image")
            return
        if stamp_ns == 0:  # an unstamped image (a driver that leaves the header empty): stamped on arrival
            stamp_ns = arrived_ns
        if self.latest_image_ns is not None and stamp_ns < self.latest_image_ns:
            self.next_due_ns = None  # time went back (a sim reset): due again at once
        self.latest_image, self.latest_image_ns = image, stamp_ns
        if self.session.active and \
                (self.next_due_ns is None or stamp_ns >= self.next_due_ns - DUE_TOLERANCE * self.period_ns):
            self.act(image, stamp_ns, arrived_ns, arrived_steady_ns)

    def act(self, image, stamp_ns: int, arrived_ns: int, arrived_steady_ns: int) -> None:
        """One step on ``image`` (stamped ``stamp_ns``, arrived at node time ``arrived_ns``)."""
        if not self.session.active:
            return
        due = stamp_ns if self.next_due_ns is None else self.next_due_ns
        # one period on from the last due time, but never behind this image: no burst to catch up
        self.next_due_ns = max(due + self.period_ns, stamp_ns + self.period_ns // 2)
        try:
            command = self.session.step(image)
        except Exception as exc:  # an inference failure must never take the node down
            self.faults.add("inference failure", f"inference failed, no command this step: {exc!r}", error=True)
            return
        if command is None:
            return
        self.command_pub.publish(msgs.command_to_multiarray(command))
        self.cmd_vel_pub.publish(msgs.command_to_twist(command))
        decision_ns = time.monotonic_ns() - arrived_steady_ns
        self.age_pub.publish(Float32(data=(arrived_ns - stamp_ns + decision_ns) / 1e6))
        self.decision_pub.publish(Float32(data=decision_ns / 1e6))
        if self.session.ended:
            self.get_logger().info(f"episode ended by the policy (T = 1) after {self.session.steps} steps")


def main(args=None) -> None:
    spin(VlaNode, args)
