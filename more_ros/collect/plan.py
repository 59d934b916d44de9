"""The plan of a collection: which episode gets which task, seed and policy, and which bag.

Fixed by the arguments alone, so shards and workers never repeat an episode (see
``more_ros.collect.cli``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from more_ros.experts.suboptimal import SUBOPTIMAL

POLICY_STREAM = 7919  # keeps policy draws apart from the task's own seeded stream
# After a success, record on for up to this long until the expert stands: go_to / go_avoid experts
# stop inside the success radius, past the point where the sim decides (experts/scripted.py).
FINISH_S = 3.0


DAGGER = "dagger"  # plan policy name: the learner drives, the task's expert labels


def plan_episodes(task_names, base_seed: int, episodes: int, suboptimal_fraction: float,
                  shard_index: int = 0, num_shards: int = 1, policies=None, dagger: bool = False) -> list[dict]:
    """This shard's episodes: dicts of index, task, seed, policy (``dagger``: "dagger" for "expert")."""
    if not 0 <= shard_index < num_shards:
        raise ValueError(f"shard index {shard_index} outside [0, {num_shards})")
    if not 0.0 <= suboptimal_fraction <= 1.0:
        raise ValueError(f"suboptimal fraction {suboptimal_fraction} outside [0, 1]")
    names = list(policies or SUBOPTIMAL)
    tasks = list(task_names)
    plan = []
    for i in range(episodes):
        if i % num_shards != shard_index:
            continue
        rng = np.random.default_rng([POLICY_STREAM, i])
        policy = "expert" if rng.random() >= suboptimal_fraction else names[int(rng.integers(len(names)))]
        if dagger and policy == "expert":
            policy = DAGGER
        plan.append({"index": i, "task": tasks[i % len(tasks)], "seed": base_seed + i // len(tasks),
                     "policy": policy})
    return plan


def worker_jobs(plan: list[dict], out: Path, shard_index: int, workers: int, episodes_per_bag: int) -> list:
    """Per worker, its episodes cut into bags ``OUT/part-SSS-WW-BBB`` of at most ``episodes_per_bag``."""
    jobs = []
    for k in range(workers):
        mine = plan[k::workers]
        jobs.append([(mine[b:b + episodes_per_bag],
                      str(out / f"part-{shard_index:03d}-{k:02d}-{b // episodes_per_bag:03d}"))
                     for b in range(0, len(mine), episodes_per_bag)])
    return jobs


def summarise(results: list[dict]) -> dict:
    table: dict[str, dict] = {}
    for r in results:
        for key in (f"task/{r['task']}", f"policy/{r['policy']}", f"{r['quality']}/{r['task']}"):
            row = table.setdefault(key, {"episodes": 0, "successes": 0, "sim_s": 0.0})
            row["episodes"] += 1
            row["successes"] += int(r["success"])
            row["sim_s"] += r["duration_s"]
    for row in table.values():
        row["success_rate"] = round(row["successes"] / row["episodes"], 3)
        row["mean_duration_s"] = round(row.pop("sim_s") / row["episodes"], 2)
    return dict(sorted(table.items()))
