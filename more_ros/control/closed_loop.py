"""Closed-loop runs of GaitController on Go2Sim (no ROS): for the benchmark, tests and tuning.

    sim = Go2Sim(); sim.reset(None)
    run = simulate(sim, GaitController(), command_schedule, seconds=6.0)
    run.mean_velocity(last_s=3.0)   # heading-frame vx, vy and yaw rate over the last 3 s

The controller reads the sim's true base velocity as its odometry (see
more_ros.control.controller for what a real robot would estimate instead).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence, Union

import numpy as np

from more_ros import go2
from more_ros.control.controller import GaitController

CommandSchedule = Union[Sequence[float], np.ndarray, Callable[[float], Sequence[float]]]


@dataclass
class Rollout:
    """Per-tick log of a run (arrays of length n_ticks) and whether / when the robot fell."""
    time_s: np.ndarray
    position: np.ndarray  # (n, 3) base position, world
    yaw_rad: np.ndarray  # unwrapped
    velocity_heading: np.ndarray  # (n, 2) base velocity in the heading (yaw-aligned) frame
    fell: bool
    fall_time_s: float | None
    controller_s: list[float] = field(default_factory=list)  # wall time of each controller tick

    def window(self, last_s: float) -> np.ndarray:
        return self.time_s > self.time_s[-1] - last_s

    def mean_velocity(self, last_s: float) -> dict[str, float]:
        """Mean heading-frame vx, vy (m/s) and yaw rate wz (rad/s) over the last ``last_s`` seconds."""
        w = self.window(last_s)
        t, yaw = self.time_s[w], self.yaw_rad[w]
        wz = float((yaw[-1] - yaw[0]) / (t[-1] - t[0])) if t.size > 1 else 0.0
        vx, vy = self.velocity_heading[w].mean(axis=0)
        return {"vx": float(vx), "vy": float(vy), "wz": wz}

    def mean_height(self, last_s: float) -> float:
        return float(self.position[self.window(last_s), 2].mean())

    def distance_m(self) -> float:
        return float(np.linalg.norm(self.position[-1, :2] - self.position[0, :2]))


def simulate(sim, controller: GaitController, command: CommandSchedule, seconds: float,
             time_controller: bool = False, stop_on_fall: bool = True) -> Rollout:
    """Run ``seconds`` of sim time; ``command`` is a 12-D command or a function of time (s) -> command."""
    n = int(round(seconds / go2.CONTROL_DT_S))
    t0 = sim.time_s
    times, pos, yaw, vel = np.zeros(n), np.zeros((n, 3)), np.zeros(n), np.zeros((n, 2))
    timing: list[float] = []
    schedule = command if callable(command) else None
    if schedule is None:
        controller.set_command(command)
    last_command = None
    fell, fall_time = False, None
    prev_yaw, turns = None, 0.0
    i = -1
    for i in range(n):
        t = sim.time_s - t0
        if schedule is not None:
            c = schedule(t)
            if c is not last_command:
                controller.set_command(c)
                last_command = c
        args = (None, sim.joint_positions(), sim.joint_velocities(), sim.base_quaternion(),
                sim.base_angular_velocity_body(), sim.base_linear_velocity_body())
        if time_controller:
            start = time.perf_counter()
            tau = controller.step(*args)
            timing.append(time.perf_counter() - start)
        else:
            tau = controller.step(*args)
        sim.step(tau)
        rot = sim.base_rotation()
        y = math.atan2(rot[1, 0], rot[0, 0])
        if prev_yaw is not None:
            turns += (y - prev_yaw + math.pi) % (2 * math.pi) - math.pi
        else:
            turns = y
        prev_yaw = y
        v = sim.data.qvel[0:2]
        cy, sy = math.cos(y), math.sin(y)
        times[i], pos[i], yaw[i] = t + go2.CONTROL_DT_S, sim.base_position(), turns
        vel[i] = (cy * v[0] + sy * v[1], -sy * v[0] + cy * v[1])
        if sim.fallen and not fell:
            fell, fall_time = True, t
            if stop_on_fall:
                break
    k = i + 1
    return Rollout(times[:k], pos[:k], yaw[:k], vel[:k], fell, fall_time, timing)
