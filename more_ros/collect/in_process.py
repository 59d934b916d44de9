"""In-process collection: sim + GaitController + policy in a Python loop (the fast path)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from more_ros.collect.plan import DAGGER, FINISH_S, POLICY_STREAM
from more_ros.control.controller import GaitController
from more_ros.data import schema
from more_ros.data.bagwriter import RunWriter, SplitBagWriter
from more_ros.data.episodes import POLICIES_KEY
from more_ros.episode import run_episode
from more_ros.experts.suboptimal import make_policy
from sim_bridge.sim import Go2Sim
from sim_bridge.suite import Suite


def learner_driver(checkpoint: str):
    """A MoRE checkpoint as the VLA node runs it (a VlaSession), on one CPU thread, reading the
    instructions as typed: the DAgger rounds of `make checkpoint` were collected so before vla_node
    normalised them, and the recipe keeps making the weights it shipped (the training suites'
    instructions are the templates' words but for their phrasings, which DAgger is there to see)."""
    import torch  # only DAgger collections need torch and the model

    from more_ros.model.policy import MorePolicy
    from more_ros.model.vla_session import VlaSession

    torch.set_num_threads(1)  # one per worker process: the workers already fill the cores
    return VlaSession(MorePolicy.from_checkpoint(checkpoint), normalise_instructions=False)


def collect_in_process(plan: list[dict], bag_path: Path, suite_path: str, image_size: int, report=None,
                       compress: bool = True, dagger: str | None = None, finish_s: float = FINISH_S,
                       max_episode_s: float | None = None) -> list:
    """Run ``plan`` in this process, recording to ``bag_path``; returns the EpisodeResults.

    ``dagger``: the checkpoint that drives the plan's "dagger" episodes; ``finish_s``: how long
    a success is recorded on until the expert stands (more_ros.episode.run_episode);
    ``max_episode_s``: caps every task's time limit.
    """
    suite = Suite.load(suite_path)
    if max_episode_s is not None:
        suite = suite.with_time_limit(max_episode_s)
    sim = Go2Sim(image_width=image_size, image_height=image_size, suite=suite)
    controller = GaitController()
    driver = learner_driver(dagger) if any(item["policy"] == DAGGER for item in plan) else None
    # DAgger bags also hold the learner's executed commands beside the expert's labels
    bag = SplitBagWriter(bag_path, topics={**schema.RECORDED_TOPICS, **schema.OPTIONAL_TOPICS} if driver else None,
                         compress=compress)
    writer = RunWriter(bag)
    labels, results, t0 = {}, [], 0
    try:
        for item in plan:
            relabel = item["policy"] == DAGGER
            policy = make_policy("expert" if relabel else item["policy"], item["task"])
            rng = np.random.default_rng([POLICY_STREAM, item["index"], 1])
            result = run_episode(sim, controller, policy, item["task"], item["seed"], rng, writer, t0_ns=t0,
                                 driver=driver if relabel else None, finish_s=finish_s)
            if relabel:
                result.policy, result.quality = DAGGER, "relabelled"
            t0 = result.end_ns + 1_000_000_000
            labels[f"{item['task']}:{item['seed']}"] = {"policy": result.policy, "quality": result.quality}
            bag.custom_data[POLICIES_KEY] = json.dumps(labels, sort_keys=True)
            bag.flush()
            results.append(result)
            if report is not None:
                report(result)
    finally:
        bag.close()
        sim.close()
    return results
