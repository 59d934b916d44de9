"""expert_node: a scripted expert (or sub-optimal policy) on /more/command, from privileged state.

One decision per camera image (the sim's 5 Hz image rate, in sim time): read
the privileged scene state, ask the episode's policy (more_ros.experts), and
publish the 12-D command; when /task/status decides the episode, one last
decision on the final state (T = 1 for an expert that reached its goal), so
the recording ends with it. The privileged state comes from the simulator in
the same process (``ExpertNode(privileged_source=sim.privileged)``, as
``more-ros collect --through-ros`` runs it) or, run standalone, from JSON on
``privileged_topic`` (std_msgs/String) if a simulator publishes it there.
Malformed status or privileged JSON is dropped (the last good state stays),
counted per kind in ``faults`` and logged at most once per kind per
faults.FAULT_LOG_PERIOD_S; so are policy failures (no command that step).
"""
from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import Float32MultiArray, String

from more_ros import msgs, topics
from more_ros.experts.expert_session import ExpertSession
from more_ros.faults import FaultLog
from more_ros.node_main import spin

PARAMETERS = {
    "policy": "expert",  # or a more_ros.experts.suboptimal name
    "image_topic": topics.CAMERA_IMAGE,
    "command_topic": topics.COMMAND,
    "status_topic": topics.TASK_STATUS,
    "privileged_topic": topics.PRIVILEGED,
}
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class ExpertNode(Node):
    def __init__(self, privileged_source=None, **kwargs):
        super().__init__("expert_node", **kwargs)
        p = {name: self.declare_parameter(name, default).value for name, default in PARAMETERS.items()}
        self.session = ExpertSession(p["policy"])
        self.privileged_source = privileged_source
        self.latest_privileged = None
        self.pub = self.create_publisher(Float32MultiArray, p["command_topic"], RELIABLE)
        self.create_subscription(Image, p["image_topic"], self.on_image, qos_profile_sensor_data)
        self.create_subscription(String, p["status_topic"], self.on_status, RELIABLE)
        self.decided = set()  # episodes whose final command went out
        self.faults = FaultLog(self.get_logger())  # refused messages, per kind
        if privileged_source is None:
            self.create_subscription(String, p["privileged_topic"], self.on_privileged, RELIABLE)
        self.faults.guard_subscriptions(self.subscriptions)

    def on_privileged(self, msg: String) -> None:
        try:
            privileged = msgs.json_object(msg, "privileged state")
            msgs.task_and_seed(privileged, "privileged state")
        except msgs.MessageError as exc:
            self.faults.refused(exc, "privileged state")
            return
        self.latest_privileged = privileged

    def on_status(self, msg: String) -> None:
        try:
            status = msgs.json_object(msg, "status")
            key = msgs.task_and_seed(status, "status")
        except msgs.MessageError as exc:
            self.faults.refused(exc, "task status")
            return
        if status.get("phase", "running") != "running" and key == self.session.episode and key not in self.decided:
            self.decided.add(key)
            self.on_image(None)

    def on_image(self, _msg) -> None:
        priv = self.privileged_source() if self.privileged_source is not None else self.latest_privileged
        if priv is None:
            self.faults.add("no privileged state", "no privileged state yet: no command")
            return
        try:
            command = self.session.step(priv)
        except Exception as exc:  # a policy failure must never take the node down
            self.faults.add("policy failure", f"policy failed, no command this step: {exc!r}", error=True)
            return
        if command is not None:
            self.pub.publish(msgs.command_to_multiarray(command))


def main(args=None) -> None:
    spin(ExpertNode, args)
