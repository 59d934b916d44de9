"""``more-ros collect --through-ros``: the real node graph records the episodes.

sim_node (lockstep) + gait_controller_node + expert_node + recorder_node run
in one SingleThreadedExecutor (the fast executor for lockstep, FACTS §7). For
each planned episode the collector tells the expert node which policy to use,
publishes a reset request on ``topics.RESET`` and spins until ``/task/status``
decides that episode; the recorder then flushes, so each finished episode is
on disk. The bag has the in-process path's schema (same topics and types);
its stamps are the recorder's sim-time clock.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from more_ros import topics
from more_ros.data.episodes import POLICIES_KEY
from more_ros.data.rollout import EpisodeResult

EPISODE_WALL_TIMEOUT_S = 300.0
DISCOVERY_TIMEOUT_S = 30.0


def collect_through_ros(plan: list[dict], bag_path: Path, suite_path: str, image_size: int, report=None,
                        compress: bool = True) -> list:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from more_ros.data.collect import POLICY_STREAM
    from more_ros.experts.suboptimal import make_policy
    from more_ros.nodes.expert_node import ExpertNode
    from more_ros.nodes.gait_controller_node import GaitControllerNode
    from more_ros.nodes.recorder_node import RecorderNode
    from sim_bridge.sim_node import SimNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=private_domain_id())
    sim_time = Parameter("use_sim_time", value=True)
    nodes = []
    try:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter("mode", value="lockstep"), Parameter("suite", value=str(suite_path)),
            Parameter("image_width", value=image_size), Parameter("image_height", value=image_size)])
        gait = GaitControllerNode(context=context, parameter_overrides=[sim_time])
        expert = ExpertNode(privileged_source=sim.sim.privileged, context=context)
        recorder = RecorderNode(context=context, parameter_overrides=[
            sim_time, Parameter("bag_path", value=str(bag_path)), Parameter("flush_period_s", value=3600.0),
            Parameter("compress", value=bool(compress))])
        control = Node("collect_control", context=context)
        nodes = [sim, gait, expert, recorder, control]
        statuses: list[dict] = []
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        reset_pub = control.create_publisher(String, topics.RESET, reliable)
        control.create_subscription(String, topics.TASK_STATUS, lambda m: statuses.append(json.loads(m.data)),
                                    reliable)
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        _wait_for_graph(executor, [(reset_pub, 1), (sim.pub_joints, 2), (sim.pub_image, 2), (sim.pub_status, 2),
                                   (sim.pub_odom, 2), (expert.pub, 2)])
        labels, results = {}, []
        for item in plan:
            task, seed = item["task"], int(item["seed"])
            policy = make_policy(item["policy"], task)
            expert.session.plan(task, seed, item["policy"], rng_seed=[POLICY_STREAM, item["index"], 1])
            statuses.clear()
            reset_pub.publish(String(data=json.dumps({"task": task, "seed": seed})))
            final = _spin_until_decided(executor, statuses, task, seed)
            end = time.monotonic() + 0.05
            while time.monotonic() < end:  # let the recorder take the last messages
                executor.spin_once(timeout_sec=0.005)
            labels[f"{task}:{seed}"] = {"policy": policy.name, "quality": policy.quality}
            recorder.recorder.bag.custom_data[POLICIES_KEY] = json.dumps(labels, sort_keys=True)
            recorder.recorder.flush()
            result = EpisodeResult(task, seed, final.get("instruction", ""), policy.name, policy.quality,
                                   bool(final.get("success")), str(final.get("reason", "")),
                                   float(final.get("time_s", 0.0)), expert.session.steps, 0)
            results.append(result)
            if report is not None:
                report(result)
        return results
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        context.try_shutdown()


def private_domain_id() -> int:
    """The DDS domain of this collection graph: $ROS_DOMAIN_ID if set, else one drawn from the pid.

    The graph lives in one process; a domain of its own keeps other ROS processes on this
    machine (and the other collection workers) from cross-talking into the recording.
    """
    import os

    env = os.environ.get("ROS_DOMAIN_ID")
    return int(env) if env else 101 + os.getpid() % 100


def _wait_for_graph(executor, endpoints) -> None:
    deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
    while time.monotonic() < deadline:
        if all(pub.get_subscription_count() >= n for pub, n in endpoints):
            return
        executor.spin_once(timeout_sec=0.05)
    missing = [pub.topic_name for pub, n in endpoints if pub.get_subscription_count() < n]
    raise RuntimeError(f"node graph incomplete after {DISCOVERY_TIMEOUT_S:g} s: no subscribers on {missing}")


def _spin_until_decided(executor, statuses: list[dict], task: str, seed: int) -> dict:
    deadline = time.monotonic() + EPISODE_WALL_TIMEOUT_S
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
        while statuses:
            status = statuses.pop(0)
            if status.get("task") == task and int(status.get("seed", -1)) == seed and status["phase"] != "running":
                return status
    raise RuntimeError(f"episode {task} seed {seed} undecided after {EPISODE_WALL_TIMEOUT_S:g} s wall")
