"""``more-ros demo`` (``make demo``): the whole node graph on one instruction, with pictures.

sim_node (lockstep) + gait_controller_node + vla_node with the shipped
checkpoint; a user node publishes the instruction on /instruction. Prints the
outcome and the gait and speed it commanded, and writes ``runs/demo/``: the video
(the robot's camera beside a view of the robot from its side, where the gait
shows), a top-down trajectory plot, the first camera frame and a JSON summary.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from more_ros.config import config_path
from more_ros.eval.compliance import commanded_gait, walking_speed_mps
from more_ros.eval.media import episode_video, plot_trajectory
from more_ros.model.normalise import normalise_instruction


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", default=None, choices=TASKS,
                        help="task scene (default: go_to, or with --instruction the task its words point to: "
                             "\"crawl under the bar\" a crawl scene)")
    parser.add_argument("--seed", type=int, default=None,
                        help="scene seed (eval seeds start at 100000; default 100000, or with --instruction the "
                             "first scene from 100000 whose target is the colour and object the instruction names)")
    parser.add_argument("--instruction", default=None, help="instruction to publish (default: the scene's own)")
    parser.add_argument("--checkpoint", default="", help="MoRE checkpoint (default: the shipped one)")
    parser.add_argument("--out", default="runs/demo", help="output folder")
    parser.add_argument("--image-size", type=int, default=120)


TASKS = ("go_to", "go_avoid", "go_through", "crawl", "distinguish", "unload")
SCENE_SEED = 100_000
SCENE_SEARCH = 200  # scenes tried for one whose target the instruction names


def _words(text: str) -> set[str]:
    """The lower-case words of ``text``, without the punctuation around them ("ball," is "ball")."""
    return set(re.findall(r"[a-z]+", text.lower()))


def task_for(instruction: str | None) -> tuple[str, str]:
    """The task whose scene suits ``instruction`` (the one its words point to, as vla_node reads
    them: more_ros.model.normalise), and why."""
    if not instruction:
        return "go_to", "the default task"
    reading = normalise_instruction(instruction)
    if reading.task is None:
        return "go_to", f"the default task (the instruction {reading.note})"
    return reading.task, "the task its words point to"


def scene_for(task: str, instruction: str | None, suite_path: str) -> tuple[int, str]:
    """The first scene seed from SCENE_SEED whose own instruction names the colour and object words that
    ``instruction`` names (success is judged on the scene's target), and why it was chosen."""
    if instruction is None:
        return SCENE_SEED, "the default scene"
    # MuJoCo loads only when a scene is searched for: `more-ros demo --help` stays fast
    from sim_bridge.sim import Go2Sim
    from sim_bridge.suite import Suite

    suite = Suite.load(suite_path)
    spec = suite.task(task)
    words = _words(instruction)
    wanted = [w for w in (*spec.colours, *spec.objects) if w in words]
    if not wanted:
        return SCENE_SEED, "the default scene (the instruction names none of the task's colours and objects)"
    sim = Go2Sim(64, 64, suite=suite)
    try:
        for seed in range(SCENE_SEED, SCENE_SEED + SCENE_SEARCH):
            if set(wanted) <= _words(sim.reset(task, seed).instruction):
                return seed, f"the first scene whose target is the {' '.join(wanted)}"
    finally:
        sim.close()
    return SCENE_SEED, f"the default scene (no {' '.join(wanted)} target in {SCENE_SEARCH} scenes)"


def run(args) -> int:
    # rclpy, torch, MuJoCo (graph_episode) and imageio load when the demo runs: `more-ros demo --help` stays fast
    import rclpy
    import torch
    from imageio.v3 import imwrite

    from more_ros.eval.ending import describe, failure_kind
    from more_ros.eval.graph_episode import run_graph_episode
    from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy

    torch.set_num_threads(2)
    checkpoint = args.checkpoint or str(DEFAULT_CHECKPOINT)
    policy = MorePolicy.from_checkpoint(checkpoint)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    suite = str(config_path("suite_train.yaml"))
    task, task_why = (args.task, "--task") if args.task else task_for(args.instruction)
    seed, why = (args.seed, "--seed") if args.seed is not None else scene_for(task, args.instruction, suite)
    try:
        print(f"demo: task {task} ({task_why}), seed {seed} ({why}), checkpoint {checkpoint}", file=sys.stderr)
        outcome = run_graph_episode(context, policy, task, seed, suite=suite, image_size=args.image_size,
                                    instruction=args.instruction, record=True)
    finally:
        context.try_shutdown()
    why = describe(outcome.success, outcome.reason, outcome.ending)
    files = {}
    if outcome.frames:
        files["video"] = str(episode_video(outcome, out / "demo.mp4"))
        files["first_frame"] = str(out / "camera_first.png")
        imwrite(files["first_frame"], outcome.frames[0])
    if outcome.topdown is not None:
        verdict = "success" if outcome.success else f"failure ({why})"
        files["trajectory"] = str(plot_trajectory(outcome.topdown, outcome.extent, outcome.trajectory,
                                                  out / "trajectory.png",
                                                  f"{outcome.instruction!r}: {verdict} at {outcome.time_s:.1f} s"))
    gait, share = commanded_gait(outcome.commands)
    speed = walking_speed_mps(outcome.commands)
    summary = {"task": task, "seed": seed, "instruction": outcome.instruction,
               "success": outcome.success, "reason": outcome.reason,
               "failure": failure_kind(outcome.success, outcome.reason, outcome.ending),
               "ending": outcome.ending, "sim_time_s": round(outcome.time_s, 2),
               "wall_time_s": round(outcome.wall_s, 2), "gait": gait, "gait_share": round(share, 3),
               "walking_speed_mps": None if speed is None else round(speed, 2), "checkpoint": checkpoint,
               "files": files}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"\ninstruction: {outcome.instruction!r}")
    reading = normalise_instruction(outcome.instruction)
    print(f"read as:     {reading.text!r}" if reading.normalised else f"read as:     typed ({reading.note})")
    print(f"result:      {'SUCCESS' if outcome.success else 'FAILURE'} ({why}) after "
          f"{outcome.time_s:.1f} s sim time, {outcome.wall_s:.1f} s wall time")
    speed_text = "" if speed is None else f", walking at {speed:.2f} m/s"
    print(f"commanded:   {gait or 'no gait preset'} in {100 * share:.0f} % of {len(outcome.commands)} commands"
          f"{speed_text}")
    for name, path in files.items():
        print(f"{name + ':':<13}{path}")
    return 0
