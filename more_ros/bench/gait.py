"""``more-ros bench gait``: controller tick time, command tracking, gaits, height, soak, ROS real-time factor.

Prints ONE JSON object on stdout (progress goes to stderr):

* ``tick_us``: median wall time of one GaitController.step in closed loop (trot, vx 0.5;
  mean and p99 in ``tick_us_stats``: on a shared machine the mean carries preemptions);
* ``tracking``: rows {command, measured, rel_error, fell} over vx in {-0.5, 0.3, 0.6, 1.0},
  vy in {-0.3, 0.3}, wz in {-0.8, 0.8} (trot, nominal height), each measured over the last
  ``--window`` seconds of a ``--seconds`` run from a stand;
* ``gaits``: trot / pace / bound / pronk at vx 0.4 for 10 s: {fell, vx_rel_error};
* ``height``: commanded vs measured base height over the hz range (stand and trot at 0.3 m/s);
* ``unload_pitch``: in the Unload scene, a pitch command tips the ball off the robot;
* ``soak_falls``: falls in ``--soak-runs`` runs of 60 s of random in-range commands
  changing every 2 s (every dimension uniform over its range, T = 1 with p = 0.1);
* ``ros_realtime_factor``: sim_node (lockstep) + gait_controller_node + a command publisher
  in one in-process executor (node_main.make_executor), sim seconds per wall second.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import rclpy
from tqdm import tqdm

from more_ros import command as cmd
from more_ros.control.closed_loop import simulate
from more_ros.control.controller import GaitController, GaitParams
from more_ros.nodes.graph import GaitGraph, private_domain_id
from sim_bridge.sim import Go2Sim

TRACKING_GRID = [{"vx": v} for v in (-0.5, 0.3, 0.6, 1.0)] + [{"vy": v} for v in (-0.3, 0.3)] \
    + [{"wz": v} for v in (-0.8, 0.8)]
GAIT_SPEED_MPS = 0.4
SOAK_SECONDS, SOAK_PERIOD_S = 60.0, 2.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the JSON object only (the default output)")
    parser.add_argument("--seconds", type=float, default=6.0, help="length of each tracking run (s)")
    parser.add_argument("--window", type=float, default=3.0, help="measure over the last WINDOW s of a run")
    parser.add_argument("--soak-seed", type=int, default=0, help="seed of the first soak run")
    parser.add_argument("--soak-runs", type=int, default=5, help="number of 60 s soak runs (seeds in a row)")
    parser.add_argument("--ros-seconds", type=float, default=5.0, help="sim seconds of the ROS graph run")
    parser.add_argument("--skip-ros", action="store_true", help="leave ros_realtime_factor null")
    parser.add_argument("--config", default=None, help="gait parameter file (default config/gait.yaml)")


def _new_sim():
    sim = Go2Sim(image_width=64, image_height=64)
    sim.reset(None, 0)
    return sim


def _run(params: GaitParams, command, seconds: float, **kwargs):
    return simulate(_new_sim(), GaitController(params), command, seconds, **kwargs)


def tick_time_us(params: GaitParams) -> dict:
    """Wall time of GaitController.step per tick in closed loop (trot at vx 0.5, after the stand-up)."""
    run = _run(params, cmd.make_command(vx=0.5), 4.0, time_controller=True)
    walking = np.array(run.controller_s[int(1.0 / 0.002):]) * 1e6
    return {"median": float(np.median(walking)), "mean": float(walking.mean()),
            "p99": float(np.percentile(walking, 99)), "ticks": int(walking.size)}


def tracking_rows(params: GaitParams, seconds: float, window: float, progress) -> list[dict]:
    rows = []
    for values in TRACKING_GRID:
        run = _run(params, cmd.make_command("trot", **values), seconds)
        measured = run.mean_velocity(window)
        rel = {k: abs(measured[k] - v) / abs(v) for k, v in values.items()}
        rows.append({"command": {"vx": 0.0, "vy": 0.0, "wz": 0.0, **values},
                     "measured": {k: round(v, 4) for k, v in measured.items()},
                     "rel_error": {k: round(v, 4) for k, v in rel.items()}, "fell": run.fell})
        progress.update()
    return rows


def gait_rows(params: GaitParams, window: float, progress) -> dict:
    out = {}
    for gait in ("trot", "pace", "bound", "pronk"):
        run = _run(params, cmd.make_command(gait, vx=GAIT_SPEED_MPS), 10.0)
        vx = run.mean_velocity(window)["vx"]
        out[gait] = {"fell": run.fell, "vx_measured": round(vx, 4),
                     "vx_rel_error": round(abs(vx - GAIT_SPEED_MPS) / GAIT_SPEED_MPS, 4)}
        progress.update()
    return out


def height_rows(params: GaitParams, progress) -> list[dict]:
    lo, hi = cmd.DIMENSIONS[cmd.INDEX["hz"]].low, cmd.DIMENSIONS[cmd.INDEX["hz"]].high
    rows = []
    for hz in np.linspace(lo, hi, 5):
        target = cmd.NOMINAL_BODY_HEIGHT_M + hz
        stand = _run(params, cmd.make_command(hz=hz, T=1.0), 3.0)
        walk = _run(params, cmd.make_command(vx=0.3, hz=hz), 5.0)
        rows.append({"hz": round(float(hz), 4), "commanded_height_m": round(float(target), 4),
                     "stand_height_m": round(stand.mean_height(1.0), 4),
                     "walk_height_m": round(walk.mean_height(2.0), 4),
                     "max_abs_error_m": round(max(abs(stand.mean_height(1.0) - target),
                                                  abs(walk.mean_height(2.0) - target)), 4),
                     "walk_vx_measured": round(walk.mean_velocity(2.0)["vx"], 4),
                     "fell": stand.fell or walk.fell})
        progress.update()
    return rows


def unload_pitch(params: GaitParams) -> dict:
    """Unload scene: walk 2 s with the ball, stand 1 s, then pitch to the top of the phi range."""
    sim = Go2Sim(image_width=64, image_height=64)
    sim.reset("unload", 0)
    ctl = GaitController(params)
    simulate(sim, ctl, cmd.make_command(vx=0.3), 2.0)
    simulate(sim, ctl, cmd.make_command(T=1.0), 1.0)
    carried = bool(sim.privileged()["ball_on_robot"])
    phi = float(cmd.HIGH[cmd.INDEX["phi"]])
    off_after = None
    for k in range(30):  # 3 s in 0.1 s slices
        run = simulate(sim, ctl, cmd.make_command(T=1.0, phi=phi), 0.1)
        if not sim.privileged()["ball_on_robot"]:
            off_after = round(0.1 * (k + 1), 2)
            break
    return {"phi": phi, "ball_carried_while_walking": carried, "ball_off_after_s": off_after,
            "fell": bool(run.fell or sim.fallen), "task_phase": sim.task_status()["phase"]}


def soak_commands(seed: int, count: int) -> list[np.ndarray]:
    """Random in-range commands: every dimension uniform over its range; T = 1 with probability 0.1."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        c = rng.uniform(cmd.LOW, cmd.HIGH)
        c[cmd.INDEX["T"]] = float(rng.random() < 0.1)
        out.append(c)
    return out


def soak(params: GaitParams, seed: int) -> dict:
    """One 60 s run of :func:`soak_commands`, a new command every 2 s; whether and when it fell."""
    commands = soak_commands(seed, int(SOAK_SECONDS / SOAK_PERIOD_S))
    run = _run(params, lambda t: commands[min(int(t / SOAK_PERIOD_S), len(commands) - 1)], SOAK_SECONDS)
    out = {"seed": seed, "fell": run.fell}
    if run.fell:
        out["fall_time_s"] = round(run.fall_time_s, 3)
        k = min(int(run.fall_time_s / SOAK_PERIOD_S), len(commands) - 1)
        out["fall_command"] = {n: round(v, 3) for n, v in cmd.as_dict(commands[k]).items()}
    return out


def ros_realtime_factor(sim_seconds: float) -> tuple[float | None, str]:
    """Sim seconds per wall second of the lockstep graph walking at 0.5 m/s (after a 1 s warm-up)."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=private_domain_id())
    try:
        with GaitGraph(context, lambda: cmd.make_command(vx=0.5)) as graph:
            graph.begin()
            graph.spin_sim(1.0)
            t0 = graph.sim.time_s
            wall = graph.spin_sim(sim_seconds, wall_limit_s=10 * sim_seconds)
            factor = (graph.sim.time_s - t0) / wall
            fell = graph.sim.fallen
    finally:
        context.try_shutdown()
    return round(factor, 3), (f"sim_node lockstep (64x64 camera at its default rate, /clock on) + "
                              f"gait_controller_node + command publisher, one {type(graph.executor).__name__}, "
                              f"{sim_seconds:g} sim s at vx 0.5{' (fell)' if fell else ''}")


def run(args) -> int:
    params = GaitParams.from_config(args.config) if args.config else GaitParams.from_config()
    progress = tqdm(total=len(TRACKING_GRID) + 4 + 5 + args.soak_runs + 2, file=sys.stderr, desc="bench gait")
    tick = tick_time_us(params)
    result = {"tick_us": round(tick["median"], 2), "tick_us_stats": {k: round(v, 2) for k, v in tick.items()}}
    progress.update()
    result["tracking"] = tracking_rows(params, args.seconds, args.window, progress)
    result["gaits"] = gait_rows(params, 5.0, progress)
    result["height"] = height_rows(params, progress)
    result["unload_pitch"] = unload_pitch(params)
    runs = []
    for seed in range(args.soak_seed, args.soak_seed + args.soak_runs):
        runs.append(soak(params, seed))
        progress.update()
    result["soak_falls"] = sum(r["fell"] for r in runs)
    result["soak"] = {"runs": len(runs), "seconds_each": SOAK_SECONDS, "command_period_s": SOAK_PERIOD_S,
                      "distribution": "every dimension uniform over its command range; T = 1 with p = 0.1",
                      "results": runs}
    if args.skip_ros:
        result["ros_realtime_factor"], note = None, "skipped (--skip-ros)"
    else:
        result["ros_realtime_factor"], note = ros_realtime_factor(args.ros_seconds)
    result["ros_realtime_note"] = note
    progress.update()
    progress.close()
    result["notes"] = (f"measured on {os.cpu_count()} CPU cores shared with other work; "
                       "velocity feedback from the sim's true base velocity")
    print(json.dumps(result))
    return 0
