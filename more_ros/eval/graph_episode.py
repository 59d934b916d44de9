"""One episode through the real node graph: sim_node (lockstep) + gait_controller_node + vla_node.

All three nodes and a monitor run in one in-process graph (more_ros.nodes.graph) and
talk over DDS exactly as separate processes would. A fresh graph is built per
episode (sim time restarts at 0 on a reset, so a fresh graph avoids time
jumping backwards under the nodes' use_sim_time clocks).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import Float32MultiArray, String

from more_ros import msgs, topics
from more_ros.eval.ending import episode_ending
from more_ros.eval.media import FOLLOW_HZ
from more_ros.nodes.gait_controller_node import GaitControllerNode
from more_ros.nodes.graph import InProcessGraph, params
from more_ros.nodes.vla_node import VlaNode
from sim_bridge.sim_node import SimNode


@dataclass
class EpisodeOutcome:
    task: str
    seed: int
    instruction: str
    success: bool
    reason: str
    time_s: float
    wall_s: float
    frames: list = field(default_factory=list)  # camera images (uint8 HxWx3) when recording
    trajectory: list = field(default_factory=list)  # (t_s, x, y) of the base from /odom
    topdown: object = None  # uint8 top-down render at the end (when recording)
    extent: tuple = ()  # (x0, x1, y0, y1) metres that ``topdown`` covers
    commands: list = field(default_factory=list)  # the policy's 12-D commands, in order
    locomotion: dict = field(default_factory=dict)  # the instruction's speed and gait (scene facts)
    ending: dict = field(default_factory=dict)  # where the robot ended (eval.ending.episode_ending)
    # when recording: (index of the latest camera frame, the robot seen from beside it) at FOLLOW_HZ
    follow_frames: list = field(default_factory=list)


class EpisodeMonitor(Node):
    """Watches /task/status (and, when recording, the camera and odometry)."""

    def __init__(self, record: bool, follow=None, **kwargs):
        """``follow``: when recording, a callable rendering the robot from beside it, called on /odom
        at media.FOLLOW_HZ of sim time (the simulator in this process: the single-threaded executor
        never steps it meanwhile). The camera's 5 Hz is too slow to show a 3 Hz gait."""
        super().__init__("episode_monitor", **kwargs)
        self.status: dict | None = None
        self.record = record
        self.follow = follow
        self.frames: list[np.ndarray] = []
        self.follow_frames: list[tuple[int, np.ndarray]] = []
        self.next_follow_s = -1.0
        self.trajectory: list[tuple[float, float, float]] = []
        self.commands: list[np.ndarray] = []
        self.create_subscription(String, topics.TASK_STATUS, self.on_status, 10)
        self.create_subscription(Float32MultiArray, topics.COMMAND, self.on_command, 50)
        self.create_subscription(Odometry, topics.ODOM, self.on_odom, 10)
        if record:
            self.create_subscription(Image, topics.CAMERA_IMAGE, self.on_image, qos_profile_sensor_data)
        self.instruction_pub = self.create_publisher(String, topics.INSTRUCTION, 10)

    def on_status(self, msg: String) -> None:
        self.status = json.loads(msg.data)

    def on_command(self, msg: Float32MultiArray) -> None:
        self.commands.append(np.asarray(msg.data, dtype=np.float64))

    def on_odom(self, msg: Odometry) -> None:
        p = msg.pose.pose.position
        t = msgs.stamp_to_seconds(msg.header.stamp)
        self.trajectory.append((t, p.x, p.y))
        if self.follow is not None and self.frames and t >= self.next_follow_s:
            self.follow_frames.append((len(self.frames) - 1, self.follow()))
            self.next_follow_s = max(self.next_follow_s + 1.0 / FOLLOW_HZ, t)

    def on_image(self, msg: Image) -> None:
        self.frames.append(msgs.image_to_array(msg))

    @property
    def decided(self) -> bool:
        return self.status is not None and self.status.get("phase") not in (None, "running")


def locomotion(sim) -> dict:
    """The speed, gait and style the scene's instruction asks for (what compliance is measured against)."""
    priv = sim.privileged()
    return {"speed": priv["speed"], "gait": priv["gait"], "speed_scale": priv["speed_scale"],
            "gait_preset": priv["gait_preset"], "style": priv.get("style", ""),
            "style_values": dict(priv.get("style_values", {}))}


def run_graph_episode(context, policy, task: str, seed: int, *, suite: str = "", image_size: int = 120,
                      instruction: str | None = None, record: bool = False,
                      terminal_confirmations: int | None = None, normalise_instructions: bool | None = None,
                      wall_timeout_s: float = 300.0) -> EpisodeOutcome:
    """Run one episode of ``task``/``seed`` through the node graph; ``instruction`` overrides the task's.

    ``terminal_confirmations``, ``normalise_instructions``: the vla_node parameters (None: their defaults).
    """
    with InProcessGraph(context) as graph:
        sim = graph.add(SimNode(context=context, parameter_overrides=params(
            mode="lockstep", suite=suite, image_width=image_size, image_height=image_size,
            publish_instruction=instruction is None)))
        graph.add(GaitControllerNode(context=context, parameter_overrides=params(use_sim_time=True)))
        vla_params = {name: kind(value) for name, kind, value in (
            ("terminal_confirmations", int, terminal_confirmations),
            ("normalise_instructions", bool, normalise_instructions)) if value is not None}
        graph.add(VlaNode(policy=policy, context=context, parameter_overrides=params(use_sim_time=True, **vla_params)))
        monitor = graph.add(EpisodeMonitor(record, follow=sim.sim.render_follow if record else None, context=context))
        wall_start = time.monotonic()
        graph.wait_linked([(sim.pub_joints, 1), (sim.pub_image, 1), (monitor.instruction_pub, 1),
                           (sim.pub_status, 1)], timeout_s=20.0)
        sim.reset(task, seed)
        text = sim.sim.info.instruction if instruction is None else instruction
        if instruction is not None:
            monitor.instruction_pub.publish(String(data=instruction))
        graph.spin_until(lambda: monitor.decided, wall_timeout_s)
        status = monitor.status or {}
        outcome = EpisodeOutcome(task, seed, text, bool(status.get("success")),
                                 str(status.get("reason", "wall-clock timeout")), float(sim.sim.time_s),
                                 time.monotonic() - wall_start, monitor.frames, monitor.trajectory,
                                 commands=list(monitor.commands), locomotion=locomotion(sim.sim),
                                 ending=episode_ending(sim.sim.task, monitor.trajectory, monitor.commands),
                                 follow_frames=monitor.follow_frames)
        if record:
            outcome.topdown, outcome.extent = sim.sim.render_topdown_with_extent()
        return outcome
