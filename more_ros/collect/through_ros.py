"""``more-ros collect --through-ros``: the real node graph records the episodes.

sim_node (lockstep) + gait_controller_node + expert_node + recorder_node run
in one in-process graph (more_ros.nodes.graph). For
each planned episode the collector tells the expert node which policy to use,
publishes a reset request on ``topics.RESET`` and spins until ``/task/status``
decides that episode; the recorder then flushes, so each finished episode is
on disk. The bag has the in-process path's schema (same topics and types);
its stamps are the recorder's sim-time clock.
"""
from __future__ import annotations

import json
from pathlib import Path

from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from more_ros import topics
from more_ros.collect.plan import POLICY_STREAM
from more_ros.data.episodes import POLICIES_KEY
from more_ros.episode import EpisodeResult
from more_ros.experts.suboptimal import make_policy
from more_ros.nodes.expert_node import ExpertNode
from more_ros.nodes.gait_controller_node import GaitControllerNode
from more_ros.nodes.graph import InProcessGraph, params
from more_ros.nodes.recorder_node import RecorderNode
from sim_bridge.sim_node import SimNode

EPISODE_WALL_TIMEOUT_S = 300.0


def collect_through_ros(plan: list[dict], bag_path: Path, suite_path: str, image_size: int, report=None,
                        compress: bool = True) -> list:
    with InProcessGraph.start() as graph:
        context = graph.context
        sim = graph.add(SimNode(context=context, parameter_overrides=params(
            mode="lockstep", suite=str(suite_path), image_width=image_size, image_height=image_size)))
        graph.add(GaitControllerNode(context=context, parameter_overrides=params(use_sim_time=True)))
        expert = graph.add(ExpertNode(privileged_source=sim.sim.privileged, context=context))
        recorder = graph.add(RecorderNode(context=context, parameter_overrides=params(
            use_sim_time=True, bag_path=str(bag_path), flush_period_s=3600.0, compress=bool(compress))))
        control = graph.node("collect_control")
        statuses: list[dict] = []
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        reset_pub = control.create_publisher(String, topics.RESET, reliable)
        control.create_subscription(String, topics.TASK_STATUS, lambda m: statuses.append(json.loads(m.data)),
                                    reliable)
        graph.wait_linked([(reset_pub, 1), (sim.pub_joints, 2), (sim.pub_image, 2), (sim.pub_status, 2),
                           (sim.pub_odom, 2), (expert.pub, 2)])
        labels, results = {}, []
        for item in plan:
            task, seed = item["task"], int(item["seed"])
            policy = make_policy(item["policy"], task)
            expert.session.plan(task, seed, item["policy"], rng_seed=[POLICY_STREAM, item["index"], 1])
            statuses.clear()
            reset_pub.publish(String(data=json.dumps({"task": task, "seed": seed})))
            final = _spin_until_decided(graph, statuses, task, seed)
            graph.spin_for(0.05)  # let the recorder take the last messages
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


def _spin_until_decided(graph: InProcessGraph, statuses: list[dict], task: str, seed: int) -> dict:
    """The status message that decides episode (task, seed)."""
    decided: list[dict] = []

    def this_episode_decided() -> bool:
        while statuses:
            status = statuses.pop(0)
            if status.get("task") == task and int(status.get("seed", -1)) == seed and status["phase"] != "running":
                decided.append(status)
        return bool(decided)

    if not graph.spin_until(this_episode_decided, EPISODE_WALL_TIMEOUT_S):
        raise RuntimeError(f"episode {task} seed {seed} undecided after {EPISODE_WALL_TIMEOUT_S:g} s wall")
    return decided[0]
