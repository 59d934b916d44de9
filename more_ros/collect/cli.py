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
``OUT/part-SSS-WW-BBB`` of at most ``--episodes-per-bag`` episodes (bounded
bags keep ``bag2dataset``'s memory bounded, as it holds one bag's raw messages
at a time). A bag is written as ``NAME.partial`` (flushed after every episode)
and renamed to NAME when complete, so a bag under its final name is always
whole. Run a killed collection again with the same arguments and it goes on:
complete bags are kept, partial ones collected again, and since every episode
is fixed by the plan the result is the uninterrupted run's. ``OUT/collect.json``
records the arguments; other arguments into the same OUT are refused. Both paths write the same schema:
in-process (sim + GaitController + policy in a Python loop, the fast path)
and ``--through-ros`` (sim_node, gait_controller_node, expert_node and
recorder_node in one executor, lockstep). In-process, a success is recorded on
until the expert stands (``--finish-s``, more_ros.episode); through ROS an
episode ends at the sim's decision.

``--dagger CKPT`` (DAgger, Ross et al. 2011, in-process only): in the episodes
the plan gives the expert, the MoRE checkpoint drives from the camera image and
the expert labels every frame (policy "dagger", quality "relabelled").
Imitation on such frames teaches the learner to recover from the states its
own mistakes lead to, which expert-driven episodes never show it.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing as mp
import os
import shutil
import sys
import threading
import time
from functools import partial
from pathlib import Path
from queue import Queue

import numpy as np
from tqdm import tqdm

from more_ros.collect.plan import FINISH_S, plan_episodes, summarise, worker_jobs
from more_ros.config import ConfigError, config_path, load_params
from sim_bridge.suite import Suite

PARTIAL = ".partial"
MANIFEST = "collect.json"
# The arguments that fix what a collection's bags hold (a rerun must repeat them to resume).
PLAN_ARGS = ("suite", "episodes", "suboptimal_fraction", "policies", "shard_index", "num_shards", "tasks",
             "image_size", "through_ros", "dagger", "finish_s", "max_episode_s", "compression", "episodes_per_bag",
             "workers")


def _worker(jobs, suite_path, image_size, through_ros, compress, queue, dagger=None, finish_s=FINISH_S,
            max_episode_s=None):
    """One worker (a process, or a thread when there is only one): each job is (plan chunk, bag path)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        # Imported in the worker, after MUJOCO_GL is set: the parent process needs neither MuJoCo nor rclpy.
        if through_ros:
            from more_ros.collect.through_ros import collect_through_ros as run  # MuJoCo and rclpy
        else:
            from more_ros.collect.in_process import collect_in_process  # MuJoCo

            run = partial(collect_in_process, dagger=dagger, finish_s=finish_s, max_episode_s=max_episode_s)
        for plan, bag_path in jobs:
            unfinished = Path(bag_path + PARTIAL)
            run(plan, unfinished, suite_path, image_size,
                report=lambda r: queue.put(("episode", r.__dict__)), compress=compress)
            os.replace(unfinished, bag_path)  # whole: only now under its final name
        queue.put(("done", None))
    except BaseException as exc:  # report, never hang the parent
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


CONFIG_FILE = "collect.yaml"
CONFIG_SECTION = "collect"


def _claim(out: Path, plan_args: dict, dagger: str | None) -> None:
    """Record ``plan_args`` in OUT/collect.json, or check that a collection there used the same."""
    if dagger:  # the driving weights decide the DAgger episodes, not only the path
        plan_args = dict(plan_args, dagger_sha256=hashlib.sha256(Path(dagger).read_bytes()).hexdigest())
    manifest = out / MANIFEST
    if manifest.is_file():
        before = json.loads(manifest.read_text())
        changed = sorted(k for k in set(before) | set(plan_args) if before.get(k) != plan_args.get(k))
        if changed:
            raise ValueError(f"{out} holds a collection made with other arguments ({', '.join(changed)}); "
                             "use another --out or the same arguments to resume it")
        return
    if out.is_dir() and any(out.iterdir()):
        raise ValueError(f"{out} is not empty and holds no {MANIFEST}: not a collection to resume")
    out.mkdir(parents=True, exist_ok=True)
    tmp = manifest.with_name(MANIFEST + PARTIAL)
    tmp.write_text(json.dumps(plan_args, indent=1, sort_keys=True))
    os.replace(tmp, manifest)


def config_defaults() -> dict:
    """The ``collect`` section of config/collect.yaml (empty if the file is absent)."""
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
    parser.add_argument("--max-episode-s", type=float, metavar="S",
                        help="cap every task's time limit at S sim seconds (in-process; for quick trial runs)")
    parser.add_argument("--compression", choices=("zstd", "none"), default=d.get("compression", "zstd"),
                        help="MCAP chunk compression (default zstd, about 10x smaller)")
    parser.add_argument("--episodes-per-bag", type=int, default=int(d.get("episodes_per_bag", 100)),
                        help="start a new bag after this many episodes (keeps conversion memory bounded)")
    parser.add_argument("--no-progress", action="store_true")


def run(args) -> int:
    suite = Suite.load(args.suite)
    tasks = args.tasks.split(",") if args.tasks else list(suite.tasks)
    unknown = [t for t in tasks if t not in suite.tasks]
    if unknown:
        print(f"error: {args.suite}: no task(s) {', '.join(unknown)}", file=sys.stderr)
        return 2
    for flag, value in (("--dagger", args.dagger), ("--max-episode-s", args.max_episode_s)):
        if value is not None and args.through_ros:
            print(f"error: {flag} runs in-process only (drop --through-ros)", file=sys.stderr)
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
    try:
        _claim(out, {k: getattr(args, k) for k in PLAN_ARGS}, args.dagger)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    done = [path for worker in jobs for _, path in worker if Path(path).is_dir()]
    for worker in jobs:
        for _, path in worker:
            shutil.rmtree(path + PARTIAL, ignore_errors=True)
    jobs = [[(chunk, path) for chunk, path in worker if path not in done] for worker in jobs]
    jobs = [worker for worker in jobs if worker]
    if done:
        print(f"resuming: {len(done)} of {len(paths)} bags are complete", file=sys.stderr)
    plan = [item for worker in jobs for chunk, _ in worker for item in chunk]
    if len(jobs) == 1:  # one worker runs on a thread here: no process to spawn, no second torch import
        queue, make = Queue(), lambda **kw: threading.Thread(daemon=True, **kw)
    else:
        ctx = mp.get_context("spawn")
        queue, make = ctx.Queue(), ctx.Process
    procs = [make(target=_worker, args=(j, args.suite, args.image_size, args.through_ros, args.compression == "zstd",
                                        queue, args.dagger, args.finish_s, args.max_episode_s))
             for j in jobs]
    start = time.monotonic()
    for p in procs:
        p.start()
    results, errors, finished = [], [], 0
    bar = tqdm(total=len(plan), unit="ep", desc="collect", disable=args.no_progress, file=sys.stderr)
    while finished < len(procs):  # (no jobs left: nothing to wait for)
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
