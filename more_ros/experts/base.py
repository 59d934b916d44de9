"""What every scripted policy shares: the 5 Hz interface and a waypoint follower.

A policy sees ``sim.privileged()`` (a dict: robot pose, the task's scene
facts, the instruction's speed scale and gait preset) once per decision step
(5 Hz, like the human demonstrators of QUARD) and returns a 12-D command
(more_ros.command). Styles follow the instruction: the speed word's
``speed_scale`` times :data:`TOP_SPEED_MPS`, the gait word's preset phases.
"""
from __future__ import annotations

import math

import numpy as np

from more_ros import command as cmd
from more_ros.geometry import to_local, wrap_angle

DECISION_HZ = 5.0
TOP_SPEED_MPS = 1.0  # "quickly"; the suite's speed words scale it (1/3, 2/3, 1 in QUARD)
MIN_SPEED_MPS = 0.2  # below this the Go2 shuffles more than it walks
TURN_GAIN = 2.0  # yaw rate per rad of heading error (1/s)
MAX_YAW_RATE = cmd.HIGH[cmd.INDEX["wz"]]
TURN_IN_PLACE_RAD = 0.9  # beyond this heading error, turn before walking
MAX_STRAFE_MPS = 0.3  # the largest lateral velocity a scripted policy commands
# Velocity grid of every scripted command (m/s, m/s, rad/s). A continuous controller would
# spread its commands over all 256 bins of each dimension, so each bin a learner must pick
# would be seen a few dozen times in a dataset; on this grid vx has 13 levels (the speed
# words' 1/3 and 2/3 among them), vy 13 and wz 9, each seen thousands of times.
VELOCITY_GRID = {"vx": 1.0 / 6.0, "vy": 0.1, "wz": 0.25}


def on_velocity_grid(command: np.ndarray) -> np.ndarray:
    """``command`` with vx, vy, wz rounded to :data:`VELOCITY_GRID` (a new array)."""
    out = np.array(command, dtype=np.float64)
    for name, step in VELOCITY_GRID.items():
        i = cmd.INDEX[name]
        out[i] = float(np.clip(np.round(out[i] / step) * step, cmd.LOW[i], cmd.HIGH[i]))
    return out


class Policy:
    """A 5 Hz policy over privileged state. ``name`` labels its episodes in the bag."""

    name = "policy"
    quality = "expert"

    def reset(self, privileged: dict, rng: np.random.Generator) -> None:
        self.rng = rng

    def act(self, privileged: dict) -> np.ndarray:
        raise NotImplementedError


class Expert(Policy):
    """Base of the scripted experts: style from the instruction, waypoint following."""

    name = "expert"

    def reset(self, privileged: dict, rng: np.random.Generator) -> None:
        super().reset(privileged, rng)
        self.speed_mps = max(MIN_SPEED_MPS, TOP_SPEED_MPS * float(privileged.get("speed_scale", 0.67)))
        self.gait = str(privileged.get("gait_preset", "trot"))
        self.style_values = dict(privileged.get("style_values", {}))  # the instruction's style phrase
        self.done = False

    def style(self, **values) -> np.ndarray:
        """The instruction's gait and style phrase; ``values`` (what the task needs) win over the phrase."""
        return on_velocity_grid(cmd.make_command(self.gait, **{**self.style_values, **values}))

    def stand(self, **values) -> np.ndarray:
        """The final command: T = 1 (the gait controller stands)."""
        return self.style(T=1.0, **values)

    def steer(self, priv: dict, target_xy, speed_mps: float | None = None, heading_rad: float | None = None,
              lateral_gain: float = 0.0, axis=None, slow_radius_m: float = 0.0, **values) -> np.ndarray:
        """Walk towards ``target_xy``: yaw rate on the heading error, speed cut while misaligned.

        ``heading_rad`` (optional) is the heading to hold instead of facing the target;
        ``axis`` = (origin_xy, yaw) adds a lateral velocity pulling the robot onto that line.
        """
        xy, yaw = np.asarray(priv["robot_xy"]), float(priv["robot_yaw"])
        delta = np.asarray(target_xy, dtype=float) - xy
        distance = float(np.hypot(*delta))
        want = math.atan2(delta[1], delta[0]) if heading_rad is None else heading_rad
        err = wrap_angle(want - yaw)
        wz = float(np.clip(TURN_GAIN * err, -MAX_YAW_RATE, MAX_YAW_RATE))
        speed = self.speed_mps if speed_mps is None else speed_mps
        if slow_radius_m > 0:
            speed = min(speed, max(MIN_SPEED_MPS, speed * distance / slow_radius_m))
        vx = 0.0 if abs(err) > TURN_IN_PLACE_RAD else speed * max(0.0, math.cos(err))
        vy = 0.0
        if axis is not None:
            lateral = float(to_local(xy, axis[0], axis[1])[1])
            # body-frame lateral velocity that reduces the offset from the axis
            body_left = -lateral_gain * lateral
            vy = float(np.clip(body_left * math.cos(wrap_angle(yaw - axis[1])), -MAX_STRAFE_MPS, MAX_STRAFE_MPS))
        return self.style(vx=vx, vy=vy, wz=wz, **values)

    def strafe(self, priv: dict, target_xy, face_xy, **values) -> np.ndarray:
        """Walk towards ``target_xy`` while facing ``face_xy``: the yaw rate holds the heading on
        ``face_xy``, the walking direction is split into vx and vy (vy at most MAX_STRAFE_MPS,
        both scaled down together so the direction holds). A camera-driven learner can only
        follow what stays in its view: this keeps the goal in it while walking round something."""
        xy, yaw = np.asarray(priv["robot_xy"]), float(priv["robot_yaw"])
        face = np.asarray(face_xy, dtype=float) - xy
        err = wrap_angle(math.atan2(face[1], face[0]) - yaw)
        wz = float(np.clip(TURN_GAIN * err, -MAX_YAW_RATE, MAX_YAW_RATE))
        if abs(err) > TURN_IN_PLACE_RAD:
            return self.style(vx=0.0, vy=0.0, wz=wz, **values)
        delta = np.asarray(target_xy, dtype=float) - xy
        direction = wrap_angle(math.atan2(delta[1], delta[0]) - yaw)
        vx, vy = self.speed_mps * math.cos(direction), self.speed_mps * math.sin(direction)
        scale = min(1.0, MAX_STRAFE_MPS / abs(vy)) if vy else 1.0
        return self.style(vx=vx * scale, vy=vy * scale, wz=wz, **values)


class WaypointExpert(Expert):
    """Follows a list of waypoints (switching within ``reach_m``), then its own finish."""

    reach_m = 0.3

    def reset(self, privileged: dict, rng: np.random.Generator) -> None:
        super().reset(privileged, rng)
        self.waypoints = [np.asarray(w, dtype=float) for w in self.plan(privileged)]

    def plan(self, priv: dict) -> list:
        raise NotImplementedError

    def next_waypoint(self, priv: dict):
        xy = np.asarray(priv["robot_xy"])
        while len(self.waypoints) > 1 and np.hypot(*(self.waypoints[0] - xy)) < self.reach_m:
            self.waypoints.pop(0)
        return self.waypoints[0]
