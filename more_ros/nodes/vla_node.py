"""vla_node: camera image + instruction -> MoRE 12-D command on /more/command (and /cmd_vel).

    ros2 run more_ros vla_node --ros-args -p checkpoint:=/path/to/ckpt.safetensors
    ros2 topic pub --once /instruction std_msgs/String "data: 'go to the red ball'"
"""
from __future__ import annotations

from geometry_msgs.msg import Twist
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import Float32MultiArray, String

from more_ros import msgs, topics
from more_ros.faults import FaultLog
from more_ros.model.vla_session import TERMINAL_CONFIRMATIONS, VlaSession
from more_ros.node_main import spin

PARAMETERS = {
    "checkpoint": "",  # empty: the shipped default checkpoint
    "rate_hz": 5.0,
    "image_topic": topics.CAMERA_IMAGE,
    "instruction_topic": topics.INSTRUCTION,
    "command_topic": topics.COMMAND,
    "cmd_vel_topic": topics.CMD_VEL,
    "num_threads": 2,
    "terminal_confirmations": TERMINAL_CONFIRMATIONS,  # consecutive T = 1 steps that end an episode
}


def load_policy(checkpoint: str, num_threads: int):
    # torch and the model: only a node that loads its own policy needs them (an in-process graph passes one)
    import torch

    from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy

    torch.set_num_threads(max(1, num_threads))
    return MorePolicy.from_checkpoint(checkpoint or DEFAULT_CHECKPOINT)


class VlaNode(Node):
    def __init__(self, policy=None, **kwargs):
        super().__init__("vla_node", **kwargs)
        p = {name: self.declare_parameter(name, default).value for name, default in PARAMETERS.items()}
        policy = policy or load_policy(p["checkpoint"], int(p["num_threads"]))
        self.session = VlaSession(policy, int(p["terminal_confirmations"]))
        self.faults = FaultLog(self.get_logger())  # refused messages, per kind
        self.latest_image = None
        self.latest_image_ns = None  # its header stamp
        self.image_is_new = False
        self.period_ns = int(1e9 / float(p["rate_hz"]))
        self.command_pub = self.create_publisher(Float32MultiArray, p["command_topic"], 10)
        self.cmd_vel_pub = self.create_publisher(Twist, p["cmd_vel_topic"], 10)
        self.create_subscription(Image, p["image_topic"], self.on_image, qos_profile_sensor_data)
        self.create_subscription(String, p["instruction_topic"], self.on_instruction, 10)
        self.create_timer(1.0 / float(p["rate_hz"]), self.act)
        self.faults.guard_subscriptions(self.subscriptions)
        self.get_logger().info(f"vla_node ready: acting at {p['rate_hz']} Hz once an instruction arrives")

    def on_instruction(self, msg: String) -> None:
        try:
            text = msgs.instruction_text(msg)
        except msgs.MessageError as exc:  # the episode in progress (if any) goes on
            self.faults.refused(exc, "instruction")
            return
        self.get_logger().info(f"instruction: {text!r}")
        self.session.set_instruction(text)
        # An episode's first step does not wait for the timer: it acts on the current view if that
        # is younger than one period, else on the next image (on_image).
        if self.latest_image_ns is not None and \
                0 <= self.get_clock().now().nanoseconds - self.latest_image_ns < self.period_ns:
            self.image_is_new = True
            self.act()

    def on_image(self, msg: Image) -> None:
        try:
            self.latest_image = msgs.image_to_array(msg)
            self.latest_image_ns = msgs.stamp_to_ns(msg.header.stamp)
            self.image_is_new = True
        except msgs.MessageError as exc:
            self.faults.refused(exc, "camera image")
            return
        if self.session.active and self.session.steps == 0:
            self.act()

    def act(self) -> None:
        """One step on the latest image, if it is new and an episode is active (the timer's callback)."""
        if self.latest_image is None or not self.session.active or not self.image_is_new:
            return
        self.image_is_new = False
        try:
            command = self.session.step(self.latest_image)
        except Exception as exc:  # an inference failure must never take the node down
            self.faults.add("inference failure", f"inference failed, no command this step: {exc!r}", error=True)
            return
        if command is None:
            return
        self.command_pub.publish(msgs.command_to_multiarray(command))
        self.cmd_vel_pub.publish(msgs.command_to_twist(command))
        if self.session.ended:
            self.get_logger().info(f"episode ended by the policy (T = 1) after {self.session.steps} steps")


def main(args=None) -> None:
    spin(VlaNode, args)
