"""``more-ros eval``: success rates of a checkpoint per task family, like the paper's Table I.

By default every episode runs through the real node graph (sim_node in
lockstep + gait_controller_node + vla_node, one in-process executor);
``--direct`` runs the same sim, controller and policy in one Python loop.
Episodes use seeds ``seed_base + i`` of the suite's scene distribution, so
they are scenes the training data (seeds from 0) never showed.

``--workers N`` splits the episodes over N child processes (``--shard k/N``),
each with its own ROS_DOMAIN_ID so that their node graphs never hear each
other; every child appends one JSON line per finished episode to
``<out>/shards/<k>/episodes.jsonl`` and the parent merges them.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml
from tqdm import tqdm

from more_ros.config import config_path, find, load_params
from more_ros.control.controller import GaitController
from more_ros.episode import run_episode
from more_ros.eval import EVAL_SEED_BASE, TASK_ORDER, compliance, task_rank
from more_ros.eval.direct import DecisionBatcher, VlaRolloutPolicy
from more_ros.eval.ending import count_failures, episode_ending, failure_kind
from more_ros.eval.media import episode_video, plot_success
from more_ros.model.rephrase import DEFAULT_GAIT, DEFAULT_SPEED
from more_ros.model.vla_session import TERMINAL_CONFIRMATIONS
from sim_bridge.suite import Suite, SuiteError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", default="", help="MoRE checkpoint (.safetensors); default: the shipped one")
    parser.add_argument("--suite", default=str(config_path("suite_train.yaml")), help="task suite YAML")
    parser.add_argument("--episodes", type=int, default=25, help="episodes per task (paper: 25)")
    parser.add_argument("--tasks", nargs="*", default=None, help="subset of tasks (default: all of the suite)")
    parser.add_argument("--template", action="append", default=None, metavar="TEXT",
                        help="a phrasing to evaluate on the suite's scenes instead of its templates, for every "
                             "task run (pick them with --tasks); repeat for several. Placeholders {colour} "
                             "{object} (a letter in Distinguish), {speed} {gait}; without the last two: "
                             "normally, trotting. The suite run is written to OUT/suite.yaml")
    parser.add_argument("--direct", action="store_true", help="in-process loop instead of the node graph")
    parser.add_argument("--videos", action="store_true", help="write one camera video per episode")
    parser.add_argument("--json", action="store_true", help="print the result JSON on stdout (table to stderr)")
    parser.add_argument("--out", default="", help="output folder (default runs/eval/<suite>-<graph|direct>)")
    parser.add_argument("--seed-base", type=int, default=EVAL_SEED_BASE, help="first scene seed of each task")
    parser.add_argument("--image-size", type=int, default=120, help="camera resolution fed to the policy")
    parser.add_argument("--threads", type=int, default=2, help="torch threads for inference (per worker)")
    parser.add_argument("--engine", choices=["torch", "onnx"], default="torch",
                        help="inference engine (the same bins; onnx exports a checkpoint's graphs on first use, "
                             "about 15 s, and per action the two are level)")
    parser.add_argument("--batch", type=int, default=1,
                        help="--direct: episodes run at once in each process (threads), their decisions "
                             "decoded as one batch (bins equal to one at a time on the 2,016 golden frames; "
                             "with --engine onnx each batch size exports its graphs once)")
    parser.add_argument("--workers", type=int, default=1,
                        help="parallel episode processes (each gets its own ROS_DOMAIN_ID); about one per core")
    parser.add_argument("--terminal-confirmations", type=int, default=TERMINAL_CONFIRMATIONS,
                        help="consecutive T = 1 steps that end an episode (the vla_node parameter)")
    parser.add_argument("--raw-instructions", action="store_true",
                        help="give the policy each instruction as typed (the vla_node parameter "
                             "normalise_instructions false); by default it is said again in the training "
                             "templates' words where its words leave no doubt (more_ros.model.normalise)")
    parser.add_argument("--shard", default="", help=argparse.SUPPRESS)  # "k/N": a worker's share (internal)


def _episode_row(outcome) -> dict:
    loco = outcome.locomotion
    row = {"task": outcome.task, "seed": outcome.seed, "instruction": outcome.instruction,
           "success": outcome.success, "reason": outcome.reason,
           "time_s": round(outcome.time_s, 3), "wall_s": round(outcome.wall_s, 3),
           "speed": loco.get("speed"), "gait": loco.get("gait"), "style": loco.get("style") or None,
           "commands": len(outcome.commands), "failure": failure_kind(outcome.success, outcome.reason, outcome.ending),
           "ending": outcome.ending or None}
    if loco:
        row.update(compliance.episode_compliance(np.array(outcome.commands), loco["gait_preset"],
                                                 loco["speed_scale"], loco.get("style_values")))
    return row


def run(args) -> int:
    # torch loads when an evaluation runs, not for `more-ros eval --help`
    import torch

    from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy

    torch.set_num_threads(max(1, args.threads))
    suite = Suite.load(args.suite)
    tasks = [t for t in TASK_ORDER if t in suite.tasks] if args.tasks is None else list(args.tasks)
    unknown = [t for t in tasks if t not in suite.tasks]
    if unknown:
        print(f"more-ros eval: tasks {unknown} are not in suite {args.suite}", file=sys.stderr)
        return 2
    mode = "direct" if args.direct else "graph"
    if args.template:
        try:
            args.suite = str(_suite_with_templates(args, tasks, Path(args.out or f"runs/eval/custom-{mode}")))
        except SuiteError as exc:
            print(f"more-ros eval: --template: {exc}", file=sys.stderr)
            return 2
        suite = Suite.load(args.suite)
    if args.batch < 1 or (args.batch > 1 and not args.direct):
        print(f"more-ros eval: --batch {args.batch}: needs --direct and at least 1 (the node graph runs one "
              "episode at a time)", file=sys.stderr)
        return 2
    checkpoint = args.checkpoint or str(DEFAULT_CHECKPOINT)
    policy = MorePolicy.from_checkpoint(checkpoint, engine=args.engine)
    out = Path(args.out or f"runs/eval/{suite.name}-{mode}")
    out.mkdir(parents=True, exist_ok=True)

    episodes = [(t, args.seed_base + i) for t in tasks for i in range(args.episodes)]
    if args.shard:
        return _run_shard(args, policy, episodes, out)
    if args.workers > 1:
        rows = _run_workers(args, len(episodes), out)
    else:
        rows = _run_episodes(args, policy, episodes, out, progress=True)

    result = summarise(rows, suite.name, checkpoint, mode, args.episodes)
    result["terminal_confirmations"] = args.terminal_confirmations
    result["normalise_instructions"] = not args.raw_instructions
    result["seed_base"] = args.seed_base
    result["engine"] = args.engine
    tmp = out / "eval.json.tmp"  # whole or absent: the recipe's eval stages take eval.json as done
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, out / "eval.json")
    plot_success(result["tasks"], out / "success.png",
                 f"{Path(checkpoint).name} on {suite.name} ({mode}), average {result['average']:.2f}")
    table = markdown_table(result)
    print(table, file=sys.stderr if args.json else sys.stdout)
    print(f"wrote {out / 'eval.json'} and {out / 'success.png'}", file=sys.stderr)
    if args.json:
        print(json.dumps(result))
    return 0


def _suite_with_templates(args, tasks: list[str], out: Path) -> Path:
    """``args.suite`` with ``args.template`` as the templates of ``tasks``, written to OUT/suite.yaml
    (checked as any suite is: a placeholder the suite cannot fill is refused)."""
    params = load_params(find(args.suite), "suite")
    params["name"] = "custom"
    params.setdefault("defaults", {"speed": DEFAULT_SPEED, "gait": DEFAULT_GAIT})
    for task in tasks:
        params["tasks"][task]["templates"] = list(args.template)
    params["tasks"] = {task: params["tasks"][task] for task in tasks}
    Suite.from_dict(params, source="--template")
    out.mkdir(parents=True, exist_ok=True)
    path = out / "suite.yaml"
    path.write_text(f"# {args.suite} with the templates of `more-ros eval --template`\n"
                    + yaml.safe_dump({"suite": {"ros__parameters": params}}, sort_keys=False))
    return path.resolve()


def _run_episodes(args, policy, episodes, out: Path, progress: bool, log=None) -> list[dict]:
    if args.direct and args.batch > 1:
        return _run_batched(args, policy, episodes, out, progress, log)
    runner = _DirectRunner(policy, args) if args.direct else _GraphRunner(policy, args)
    rows = []
    try:
        for task, seed in tqdm(episodes, desc=f"eval ({'direct' if args.direct else 'graph'})", unit="ep",
                               file=sys.stderr, disable=not progress):
            rows.append(_finished(runner.run(task, seed), args, out, log))
    finally:
        runner.close()
    return rows


def _finished(outcome, args, out: Path, log=None) -> dict:
    """An episode's row, appended to ``log`` (a shard's episodes.jsonl), its video written if asked."""
    row = _episode_row(outcome)
    if log is not None:
        log.write(json.dumps(row) + "\n")
        log.flush()
    if args.videos and outcome.frames:
        episode_video(outcome, out / "videos" / f"{outcome.task}-{outcome.seed}.mp4")
    return row


def _run_batched(args, policy, episodes, out: Path, progress: bool, log=None) -> list[dict]:
    """``--batch N``: N threads, each with its own sim and controller, take the episodes in turn;
    their VLA decisions are decoded as one batch (eval.direct.DecisionBatcher). An episode runs
    as it would alone (its own seed, session and timing), so its row is the same."""
    todo = list(enumerate(episodes))
    lock = threading.Lock()
    rows: dict[int, dict] = {}
    errors: list[BaseException] = []
    slots = min(args.batch, len(episodes))
    batcher = DecisionBatcher(policy, slots)
    bar = tqdm(total=len(episodes), desc=f"eval (direct, batch {slots})", unit="ep", file=sys.stderr,
               disable=not progress)

    def episodes_of(k: int) -> None:
        runner = _DirectRunner(batcher.slot(k), args)  # built in its thread: the GL context is the thread's
        try:
            while not errors:
                with lock:
                    if not todo:
                        return
                    i, (task, seed) = todo.pop(0)
                outcome = runner.run(task, seed)
                with lock:
                    rows[i] = _finished(outcome, args, out, log)
                    bar.update(1)
        finally:
            runner.close()

    def work(k: int) -> None:
        try:
            try:
                episodes_of(k)
            finally:
                batcher.leave(k)  # may decode the others' round: inside the try, so its error is kept too
        except BaseException as exc:  # re-raised in the caller's thread below
            with lock:
                errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,), name=f"eval-slot-{k}") for k in range(slots)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    bar.close()
    if errors:
        raise errors[0]
    return [rows[i] for i in range(len(episodes))]


def _run_shard(args, policy, episodes, out: Path) -> int:
    """A worker: every N-th episode from the k-th, rows appended to <out>/shards/<k>/episodes.jsonl."""
    k, n = (int(v) for v in args.shard.split("/"))
    log_path = out / "shards" / str(k) / "episodes.jsonl"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with log_path.open("w") as log:
        _run_episodes(args, policy, episodes[k::n], out, progress=False, log=log)
    return 0


def _read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]


def _run_workers(args, total: int, out: Path) -> list[dict]:
    """Run ``args.workers`` shard processes, show their progress, merge their rows in episode order."""
    n = args.workers
    base_domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    shards = out / "shards"
    argv = ["eval", "--suite", args.suite, "--episodes", str(args.episodes), "--seed-base", str(args.seed_base),
            "--image-size", str(args.image_size), "--threads", str(args.threads), "--engine", args.engine,
            "--batch", str(args.batch),
            "--out", str(out), "--terminal-confirmations", str(args.terminal_confirmations)]
    argv += ["--checkpoint", args.checkpoint] if args.checkpoint else []
    argv += ["--tasks", *args.tasks] if args.tasks else []
    argv += ["--direct"] if args.direct else []
    argv += ["--videos"] if args.videos else []
    argv += ["--raw-instructions"] if args.raw_instructions else []
    shutil.rmtree(shards, ignore_errors=True)  # a killed earlier run's partial rows
    shards.mkdir(parents=True)
    procs, outputs = [], []
    for k in range(n):
        env = {**os.environ, "ROS_DOMAIN_ID": str((base_domain + 1 + k) % 230)}
        cmd = [sys.executable, "-m", "more_ros.cli", *argv, "--shard", f"{k}/{n}"]
        outputs.append((shards / f"worker-{k}.log").open("w"))
        procs.append(subprocess.Popen(cmd, env=env, stdout=outputs[-1], stderr=subprocess.STDOUT))
    logs = [shards / str(k) / "episodes.jsonl" for k in range(n)]
    with tqdm(total=total, desc=f"eval ({n} workers)", unit="ep", file=sys.stderr) as bar:
        while any(p.poll() is None for p in procs):
            time.sleep(1.0)
            bar.update(sum(len(_read_rows(path)) for path in logs) - bar.n)
        bar.update(sum(len(_read_rows(path)) for path in logs) - bar.n)
    for output in outputs:
        output.close()
    failed = [k for k, p in enumerate(procs) if p.returncode != 0]
    if failed:
        raise RuntimeError(f"eval workers {failed} failed; see {shards}/worker-<k>.log")
    rows = [row for path in logs for row in _read_rows(path)]
    shutil.rmtree(shards)  # merged into eval.json (kept above when a worker failed)
    return sorted(rows, key=lambda r: (*task_rank(r["task"]), r["seed"]))


def _rates(mine: list[dict]) -> dict:
    wins = sum(r["success"] for r in mine)
    return {"success_rate": wins / len(mine), "episodes": len(mine), "successes": wins,
            "failures": count_failures(mine), **compliance.summarise(mine)}


def _rates_by(rows: list[dict], key: str) -> dict:
    """_rates per value of ``key`` (a gait word, a style phrase), over the rows that have one."""
    return {v: _rates([r for r in rows if r.get(key) == v]) for v in sorted({r[key] for r in rows if r.get(key)})}


def summarise(rows: list[dict], suite: str, checkpoint: str, mode: str, episodes_per_task: int) -> dict:
    """Success and gait / speed / style compliance per task, per gait word, per style phrase, and on average."""
    tasks = {}
    for task in dict.fromkeys(r["task"] for r in rows):
        mine = [r for r in rows if r["task"] == task]
        tasks[task] = {**_rates(mine), "mean_time_s": float(np.mean([r["time_s"] for r in mine]))}
    gaits, styles = _rates_by(rows, "gait"), _rates_by(rows, "style")
    average = float(np.mean([t["success_rate"] for t in tasks.values()])) if tasks else 0.0
    overall = compliance.summarise(rows)
    return {"suite": suite, "checkpoint": checkpoint, "mode": mode, "episodes_per_task": episodes_per_task,
            "tasks": tasks, "gaits": gaits, "styles": styles, "average": average,
            "gait_compliance": overall["gait_compliance"], "speed_compliance": overall["speed_compliance"],
            "style_compliance": overall["style_compliance"], "failures": count_failures(rows), "episodes": rows}


def markdown_table(result: dict) -> str:
    """Success, gait compliance and speed compliance per task (rows), with their averages."""
    names = list(result["tasks"])
    fmt = lambda x: "-" if x is None else f"{x:.2f}"  # noqa: E731
    rows = [("success", "success_rate", result["average"]),
            ("gait compliance", "gait_compliance", result.get("gait_compliance")),
            ("speed compliance", "speed_compliance", result.get("speed_compliance"))]
    if result.get("style_compliance") is not None:  # a suite whose instructions carry style phrases
        rows.append(("style compliance", "style_compliance", result["style_compliance"]))
    lines = ["| | " + " | ".join(names + ["average"]) + " |", "|---|" + "---|" * (len(names) + 1)]
    for label, key, overall in rows:
        lines.append(f"| {label} | " + " | ".join(fmt(result["tasks"][n].get(key)) for n in names)
                     + f" | {fmt(overall)} |")
    failed = [(n, result["tasks"][n].get("failures")) for n in names if result["tasks"][n].get("failures")]
    if failed:  # what kind of failure each task's were (eval.ending)
        lines += ["", "failures: " + "; ".join(
            f"{n} " + ", ".join(f"{count} {kind}" for kind, count in kinds.items()) for n, kinds in failed)]
    return "\n".join(lines)


class _DirectRunner:
    def __init__(self, policy, args):
        from sim_bridge.sim import Go2Sim  # MuJoCo: loaded when episodes run

        self.sim = Go2Sim(args.image_size, args.image_size, suite=Suite.load(args.suite))
        self.controller = GaitController()
        self.policy = VlaRolloutPolicy(self.sim, policy, record=args.videos,
                                       terminal_confirmations=args.terminal_confirmations,
                                       normalise_instructions=not args.raw_instructions)

    def run(self, task: str, seed: int):
        from more_ros.eval.graph_episode import EpisodeOutcome, locomotion  # its module pulls rclpy and MuJoCo

        start = time.monotonic()
        r = run_episode(self.sim, self.controller, self.policy, task, seed, np.random.default_rng(seed))
        commands = self.policy.published_commands()
        return EpisodeOutcome(task, seed, r.instruction, r.success, r.reason, r.duration_s,
                              time.monotonic() - start, list(self.policy.frames), list(self.policy.trajectory),
                              commands=commands, locomotion=locomotion(self.sim),
                              ending=episode_ending(self.sim.task, self.policy.trajectory, commands))

    def close(self) -> None:
        self.sim.close()


class _GraphRunner:
    def __init__(self, policy, args):
        import rclpy  # only the node-graph mode needs ROS

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.policy, self.args = policy, args

    def run(self, task: str, seed: int):
        from more_ros.eval.graph_episode import run_graph_episode  # rclpy and MuJoCo: graph mode only

        return run_graph_episode(self.context, self.policy, task, seed, suite=self.args.suite,
                                 image_size=self.args.image_size, record=self.args.videos,
                                 terminal_confirmations=self.args.terminal_confirmations,
                                 normalise_instructions=not self.args.raw_instructions)

    def close(self) -> None:
        self.context.try_shutdown()
