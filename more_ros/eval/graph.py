"""One episode through the real node graph: sim_node (lockstep) + gait_controller_node + vla_node.

All three nodes and a monitor run in one in-process SingleThreadedExecutor and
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
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import String

from more_ros import msgs, topics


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


class EpisodeMonitor(Node):
    """Watches /task/status (and, when recording, the camera and odometry)."""

    def __init__(self, record: bool, **kwargs):
        super().__init__("episode_monitor", **kwargs)
        self.status: dict | None = None
        self.record = record
        self.frames: list[np.ndarray] = []
        self.trajectory: list[tuple[float, float, float]] = []
        self.create_subscription(String, topics.TASK_STATUS, self.on_status, 10)
        self.create_subscription(Odometry, topics.ODOM, self.on_odom, 10)
        if record:
            self.create_subscription(Image, topics.CAMERA_IMAGE, self.on_image, qos_profile_sensor_data)
        self.instruction_pub = self.create_publisher(String, topics.INSTRUCTION, 10)

    def on_status(self, msg: String) -> None:
        self.status = json.loads(msg.data)

    def on_odom(self, msg: Odometry) -> None:
        p = msg.pose.pose.position
        self.trajectory.append((msgs.stamp_to_seconds(msg.header.stamp), p.x, p.y))

    def on_image(self, msg: Image) -> None:
        self.frames.append(msgs.image_to_array(msg))

    @property
    def decided(self) -> bool:
        return self.status is not None and self.status.get("phase") not in (None, "running")


def _wait_until(executor, predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def run_graph_episode(context, policy, task: str, seed: int, *, suite: str = "", image_size: int = 120,
                      instruction: str | None = None, record: bool = False,
                      terminal_confirmations: int | None = None, wall_timeout_s: float = 300.0) -> EpisodeOutcome:
    """Run one episode of ``task``/``seed`` through the node graph; ``instruction`` overrides the task's.

    ``terminal_confirmations``: the vla_node parameter (None: its default).
    """
    from more_ros.nodes.gait_controller_node import GaitControllerNode
    from more_ros.nodes.vla_node import VlaNode
    from sim_bridge.sim_node import SimNode

    sim_time = [Parameter("use_sim_time", value=True)]
    sim = SimNode(context=context, parameter_overrides=[
        Parameter("mode", value="lockstep"), Parameter("suite", value=suite),
        Parameter("image_width", value=image_size), Parameter("image_height", value=image_size),
        Parameter("publish_instruction", value=instruction is None)])
    gait = GaitControllerNode(context=context, parameter_overrides=sim_time)
    vla_params = sim_time if terminal_confirmations is None else \
        sim_time + [Parameter("terminal_confirmations", value=int(terminal_confirmations))]
    vla = VlaNode(policy=policy, context=context, parameter_overrides=vla_params)
    monitor = EpisodeMonitor(record, context=context)
    nodes = [sim, gait, vla, monitor]
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    wall_start = time.monotonic()
    try:
        # Reset only once every link of the loop is matched, so no tick's message is lost to discovery.
        linked = _wait_until(executor, lambda: sim.pub_joints.get_subscription_count() > 0
                             and sim.pub_image.get_subscription_count() > 0
                             and monitor.instruction_pub.get_subscription_count() > 0
                             and sim.pub_status.get_subscription_count() > 0, 20.0)
        if not linked:
            raise RuntimeError("node graph did not connect within 20 s (DDS discovery)")
        sim.reset(task, seed)
        text = sim.sim.info.instruction if instruction is None else instruction
        if instruction is not None:
            monitor.instruction_pub.publish(String(data=instruction))
        _wait_until(executor, lambda: monitor.decided, wall_timeout_s)
        status = monitor.status or {}
        outcome = EpisodeOutcome(task, seed, text, bool(status.get("success")),
                                 str(status.get("reason", "wall-clock timeout")), float(sim.sim.time_s),
                                 time.monotonic() - wall_start, monitor.frames, monitor.trajectory)
        if record:
            outcome.topdown, outcome.extent = sim.sim.render_topdown_with_extent()
        return outcome
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
