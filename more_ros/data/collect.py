"""``more-ros collect``: run experts and sub-optimal policies on a suite, record rosbag2 (MCAP).

    more-ros collect --suite config/suite_train.yaml --episodes 600 --out bags/train \\
        --suboptimal-fraction 0.5 --workers 2 [--shard-index 0 --num-shards 4] [--through-ros]
    more-ros collect ... --dagger runs/train/NAME/model.safetensors   (learner drives, expert labels)

Episode ``i`` of a collection is task ``tasks[i % len(tasks)]`` with seed
``seeds.base + i // len(tasks)``; its policy is drawn from ``i`` (expert, or
with probability ``--suboptimal-fraction`` one of the sub-optimal policies),
so the plan is fixed by the arguments alone. Shard ``s`` of ``S`` takes the
episodes ``i % S == s``: machines running different shards of one plan never
repeat an episode, and their bags merge in ``bag2dataset``. Within a shard,
``--workers`` processes take turns; each writes its own bags
``OUT/part-SSS-WW-BBB`` of at most ``--episodes-per-bag`` episodes (flushed
after every episode, so an interrupted collection keeps its finished
episodes; bounded bags keep ``bag2dataset``'s memory bounded, as it holds one
bag's raw messages at a time). Both paths write the same schema:
in-process (sim + GaitController + policy in a Python loop, the fast path)
and ``--through-ros`` (sim_node, gait_controller_node, expert_node and
recorder_node in one executor, lockstep). In-process, a success is recorded on
until the expert stands (``--finish-s``, more_ros.data.rollout); through ROS an
episode ends at the sim's decision.

``--dagger CKPT`` (DAgger, Ross et al. 2011, in-process only): in the episodes
the plan gives the expert, the MoRE checkpoint drives from the camera image and
the expert labels every frame (policy "dagger", quality "relabelled").
Imitation on such frames teaches the learner to recover from the states its
own mistakes lead to, which expert-driven episodes never show it.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

POLICY_STREAM = 7919  # keeps policy draws apart from the task's own seeded stream
# After a success, record on for up to this long until the expert stands: go_to / go_avoid experts
# stop inside the success radius, past the point where the sim decides (experts/scripted.py).
FINISH_S = 3.0


DAGGER = "dagger"  # plan policy name: the learner drives, the task's expert labels


def plan_episodes(task_names, base_seed: int, episodes: int, suboptimal_fraction: float,
                  shard_index: int = 0, num_shards: int = 1, policies=None, dagger: bool = False) -> list[dict]:
    """This shard's episodes: dicts of index, task, seed, policy (``dagger``: "dagger" for "expert")."""
    from more_ros.experts.suboptimal import SUBOPTIMAL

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


def learner_driver(checkpoint: str):
    """A MoRE checkpoint as the VLA node runs it (a VlaSession), on one CPU thread."""
    import torch

    from more_ros.model.policy import MorePolicy
    from more_ros.vla_session import VlaSession

    torch.set_num_threads(1)  # one per worker process: the workers already fill the cores
    return VlaSession(MorePolicy.from_checkpoint(checkpoint))


def collect_in_process(plan: list[dict], bag_path: Path, suite_path: str, image_size: int, report=None,
                       compress: bool = True, dagger: str | None = None, finish_s: float = FINISH_S) -> list:
    """Run ``plan`` in this process, recording to ``bag_path``; returns the EpisodeResults.

    ``dagger``: the checkpoint that drives the plan's "dagger" episodes; ``finish_s``: how long
    a success is recorded on until the expert stands (more_ros.data.rollout.run_episode).
    """
    from more_ros.control.controller import GaitController
    from more_ros.data.bagwriter import RunWriter, SplitBagWriter
    from more_ros.data.episodes import POLICIES_KEY
    from more_ros.data.rollout import run_episode
    from more_ros.experts.suboptimal import make_policy
    from sim_bridge.sim import Go2Sim
    from sim_bridge.suite import Suite

    suite = Suite.load(suite_path)
    sim = Go2Sim(image_width=image_size, image_height=image_size, suite=suite)
    controller = GaitController()
    bag = SplitBagWriter(bag_path, compress=compress)
    writer = RunWriter(bag)
    driver = learner_driver(dagger) if any(item["policy"] == DAGGER for item in plan) else None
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


def _worker(jobs, suite_path, image_size, through_ros, compress, queue, dagger=None, finish_s=FINISH_S):
    """One worker process: each job is (plan chunk, bag path)."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        from functools import partial

        if through_ros:
            from more_ros.data.collect_ros import collect_through_ros as run
        else:
            run = partial(collect_in_process, dagger=dagger, finish_s=finish_s)
        for plan, bag_path in jobs:
            run(plan, Path(bag_path), suite_path, image_size,
                report=lambda r: queue.put(("episode", r.__dict__)), compress=compress)
        queue.put(("done", None))
    except BaseException as exc:  # report, never hang the parent
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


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


CONFIG_FILE = "collect.yaml"
CONFIG_SECTION = "collect"


def config_defaults() -> dict:
    """The ``collect`` section of config/collect.yaml (empty if the file is absent)."""
    from more_ros.config import ConfigError, config_path, load_params

    try:
        return load_params(config_path(CONFIG_FILE), CONFIG_SECTION)
    except ConfigError:
        return {}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = config_defaults()
    policies = d.get("policies")
    parser.add_argument("--suite", default=d.get("suite", "config/suite_train.yaml"),
                        help="task suite (ROS 2 parameter file)")
    parser.add_argument("--episodes", type=int, required=True, help="episodes in the whole plan (all shards)")
    parser.add_argument("--out", required=True, help="folder for the bags (one per worker)")
    parser.add_argument("--suboptimal-fraction", type=float, default=float(d.get("suboptimal_fraction", 0.0)),
                        help="share of sub-optimal episodes (config/collect.yaml)")
    parser.add_argument("--policies", default=",".join(policies) if policies else None,
                        help="comma list of sub-optimal policies to draw from (default: all)")
    parser.add_argument("--workers", type=int, default=int(d.get("workers", 1)), help="processes")
    parser.add_argument("--shard-index", type=int, default=0)
    parser.add_argument("--num-shards", type=int, default=1)
    parser.add_argument("--tasks", help="comma list of task families (default: the suite's)")
    parser.add_argument("--image-size", type=int, default=int(d.get("image_size", 120)),
                        help="camera image side in px (default 120)")
    parser.add_argument("--through-ros", action="store_true", help="run the real node graph (lockstep)")
    parser.add_argument("--dagger", metavar="CKPT",
                        help="DAgger: this MoRE checkpoint drives the expert's episodes, the expert labels "
                             "every frame (quality 'relabelled')")
    parser.add_argument("--finish-s", type=float, default=float(d.get("finish_s", FINISH_S)),
                        help="after a success, record on for up to this many seconds until the expert "
                             f"stands (in-process; default {FINISH_S:g}; 0: stop at the sim's decision)")
    parser.add_argument("--compression", choices=("zstd", "none"), default=d.get("compression", "zstd"),
                        help="MCAP chunk compression (default zstd, about 10x smaller)")
    parser.add_argument("--episodes-per-bag", type=int, default=int(d.get("episodes_per_bag", 100)),
                        help="start a new bag after this many episodes (keeps conversion memory bounded)")
    parser.add_argument("--no-progress", action="store_true")


def run(args) -> int:
    from tqdm import tqdm

    from sim_bridge.suite import Suite

    suite = Suite.load(args.suite)
    tasks = args.tasks.split(",") if args.tasks else list(suite.tasks)
    unknown = [t for t in tasks if t not in suite.tasks]
    if unknown:
        print(f"error: {args.suite}: no task(s) {', '.join(unknown)}", file=sys.stderr)
        return 2
    if args.dagger and args.through_ros:
        print("error: --dagger runs in-process only (drop --through-ros)", file=sys.stderr)
        return 2
    if args.dagger and not Path(args.dagger).is_file():
        print(f"error: --dagger {args.dagger}: no such checkpoint", file=sys.stderr)
        return 2
    try:
        plan = plan_episodes(tasks, suite.base_seed, args.episodes, args.suboptimal_fraction, args.shard_index,
                             args.num_shards, args.policies.split(",") if args.policies else None,
                             dagger=bool(args.dagger))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    workers = max(1, min(args.workers, len(plan)))
    jobs = worker_jobs(plan, out, args.shard_index, workers, max(1, args.episodes_per_bag))
    paths = [Path(path) for worker in jobs for _, path in worker]
    existing = [str(p) for p in paths if p.exists()]
    if existing:
        print(f"error: {', '.join(existing)} exist already", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(j, args.suite, args.image_size, args.through_ros,
                                               args.compression == "zstd", queue, args.dagger, args.finish_s))
             for j in jobs]
    start = time.monotonic()
    for p in procs:
        p.start()
    results, errors, finished = [], [], 0
    bar = tqdm(total=len(plan), unit="ep", desc="collect", disable=args.no_progress, file=sys.stderr)
    while finished < len(procs):
        kind, payload = queue.get()
        if kind == "episode":
            results.append(payload)
            bar.update(1)
            bar.set_postfix(success=f"{np.mean([r['success'] for r in results]):.2f}")
        else:
            finished += 1
            if kind == "error":
                errors.append(payload)
    bar.close()
    for p in procs:
        p.join()
    minutes = (time.monotonic() - start) / 60.0
    summary = {"episodes": len(results), "wall_min": round(minutes, 2),
               "episodes_per_min": round(len(results) / minutes, 2) if minutes > 0 else None,
               "workers": workers, "through_ros": bool(args.through_ros), "bags": [str(p) for p in paths],
               "table": summarise(results)}
    print(json.dumps(summary, indent=2))
    for err in errors:
        print(f"error: worker failed: {err}", file=sys.stderr)
    return 1 if errors else 0
