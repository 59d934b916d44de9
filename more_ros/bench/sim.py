"""``more-ros bench sim``: physics steps per second and camera render time of the Go2 sim.

Goals on a 2-core CPU, so that lockstep episodes with the camera run faster
than real time: physics >= 20x real time, a 224x224 frame <= 10 ms.
Physics is timed in a task scene with a PD stand controller in the loop (the
cost a lockstep episode pays per tick, ROS transport excluded).
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from more_ros import go2
from more_ros.bench import report
from sim_bridge.sim import Go2Sim


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--task", default="go_to", help="task scene to time (default go_to)")
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per physics run")
    parser.add_argument("--frames", type=int, default=100, help="frames for the render timing")
    parser.add_argument("--image-rate-hz", type=float, default=5.0, help="camera rate of the combined run")


def _physics(sim, ticks: int) -> float:
    t0 = time.perf_counter()
    for _ in range(ticks):
        sim.step(sim.hold_home_torques())
    return ticks / (time.perf_counter() - t0)


def measure(task: str = "go_to", seconds: float = 4.0, frames: int = 100, image_rate_hz: float = 5.0) -> dict:
    sim = Go2Sim(224, 224)
    ticks = int(round(seconds / go2.CONTROL_DT_S))
    sim.reset(task, 0)
    sim.render_camera()  # warm-up: suite file, imports, GL context
    reset_ms, first_frame_ms = [], []
    for seed in range(1, 11):
        t0 = time.perf_counter()
        sim.reset(task, seed)  # scene generation + MJCF compile
        t1 = time.perf_counter()
        sim.render_camera()  # the first frame of a new scene uploads the model to the GL context
        reset_ms.append(1e3 * (t1 - t0))
        first_frame_ms.append(1e3 * (time.perf_counter() - t1))
    steps_per_s = _physics(sim, ticks)
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        sim.render_camera()
        times.append(1e3 * (time.perf_counter() - t0))
    per_task = {}
    for name in ("go_to", "go_avoid", "go_through", "crawl", "distinguish", "unload"):
        sim.reset(name, 0)
        sim.render_camera()
        t0 = time.perf_counter()
        for _ in range(20):
            sim.render_camera()
        per_task[name] = round(1e3 * (time.perf_counter() - t0) / 20, 2)
    sim.reset(task, 0)
    every = max(1, int(round(1.0 / (image_rate_hz * go2.CONTROL_DT_S))))
    t0 = time.perf_counter()
    for k in range(ticks):
        if k % every == 0:
            sim.render_camera()
        sim.step(sim.hold_home_torques())
    with_camera = seconds / (time.perf_counter() - t0)
    sim.close()
    return {
        "task": task,
        "physics_steps_per_s": round(steps_per_s, 1),
        "realtime_factor_physics": round(steps_per_s * go2.CONTROL_DT_S, 2),
        "render_ms_224": round(statistics.median(times), 2),
        "render_ms_224_p90": round(float(np.percentile(times, 90)), 2),
        "render_ms_224_by_task": per_task,
        "realtime_factor_with_camera": round(with_camera, 2),
        "image_rate_hz": image_rate_hz,
        "reset_ms": round(statistics.median(reset_ms), 2),
        "first_frame_ms": round(statistics.median(first_frame_ms), 2),
    }


def run(args) -> int:
    result = measure(args.task, args.seconds, args.frames, args.image_rate_hz)
    return report(result, args.json)
