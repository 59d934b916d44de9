"""Sub-optimal policies in the QUARD-Auto spirit: broad, cheap, mostly failing or late.

Each wraps the task's scripted expert and spoils it one way; whether an
episode succeeded is decided by the sim's own success rule, never here.

- ``noisy``: Gaussian noise on the velocity commands (and a little on the rest), plus a
  steady yaw-rate bias.
- ``delayed``: the expert's command from ``delay`` decisions ago (0.6-1.4 s late).
- ``wrong_target``: the expert aimed at the wrong thing (a distractor, another
  letter box, or a point 1.2-2 m beside the goal).
- ``early_stop``: the expert until a random moment, then T = 1 for good.
- ``wander``: smooth random walking (an Ornstein-Uhlenbeck velocity), now and
  then turning towards the goal.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from more_ros import command as cmd
from more_ros.experts.base import Policy, on_velocity_grid
from more_ros.experts.scripted import make_expert
from more_ros.geometry import to_local, unit, wrap_angle

_I = cmd.INDEX
XY_KEYS = ("target_xy", "obstacle_xy", "centre_xy", "entry_xy", "exit_xy", "goal_xy", "traybox_xy", "bar_xy")


class _Wrapped(Policy):
    quality = "suboptimal"

    def __init__(self, task: str):
        self.task = task
        self.expert = make_expert(task)

    def reset(self, privileged, rng):
        super().reset(privileged, rng)
        self.expert.reset(self.view(privileged), rng)

    def view(self, priv: dict) -> dict:
        """What the wrapped expert is shown (the truth, unless a subclass distorts it)."""
        return priv

    def act(self, priv):
        return self.expert.act(self.view(priv))


class NoisyPolicy(_Wrapped):
    name = "noisy"

    def reset(self, privileged, rng):
        super().reset(privileged, rng)
        self.sigma = rng.uniform(0.8, 1.6)
        self.yaw_bias = rng.normal(0, 0.3)  # a steady pull to one side, as an inattentive operator

    def act(self, priv):
        c = np.array(super().act(priv), dtype=np.float64)
        s = self.sigma
        c[_I["vx"]] += self.rng.normal(0, 0.5 * s)
        c[_I["vy"]] += self.rng.normal(0, 0.3 * s)
        c[_I["wz"]] += self.yaw_bias + self.rng.normal(0, 0.8 * s)
        c[_I["hz"]] += self.rng.normal(0, 0.03 * s)
        c[_I["phi"]] += self.rng.normal(0, 0.05 * s)
        c[_I["T"]] = 1.0 if self.rng.random() < 0.01 else c[_I["T"]]
        return on_velocity_grid(cmd.clamp(c))


class DelayedPolicy(_Wrapped):
    name = "delayed"

    def reset(self, privileged, rng):
        super().reset(privileged, rng)
        self.queue = deque([self.expert.style()] * int(rng.integers(3, 8)))  # standing, in the named gait

    def act(self, priv):
        self.queue.append(super().act(priv))
        return self.queue.popleft()


class WrongTargetPolicy(_Wrapped):
    name = "wrong_target"

    def reset(self, privileged, rng):
        self.rng = rng
        self.shift = self._choose_shift(privileged, rng)
        super().reset(privileged, rng)

    def _choose_shift(self, priv, rng) -> np.ndarray:
        truth = np.asarray(priv.get("target_xy") or priv.get("centre_xy") or priv.get("traybox_xy"), float)
        others = [b["xy"] for b in priv.get("boxes", []) if b["letter"] != priv.get("letter")]
        others += [d["xy"] for d in priv.get("distractors", [])]
        others += [t["xy"] for t in priv.get("trayboxes", []) if not t.get("target")]
        if others:
            return np.asarray(others[int(rng.integers(len(others)))], float) - truth
        yaw = float(priv.get("axis_yaw", priv.get("robot_yaw", 0.0)))
        return rng.choice([-1.0, 1.0]) * rng.uniform(1.2, 2.0) * unit(yaw + math.pi / 2)

    def view(self, priv):
        fake = dict(priv)
        for key in XY_KEYS:
            if key in fake:
                fake[key] = (np.asarray(fake[key], float) + self.shift).tolist()
        xy = np.asarray(priv["robot_xy"], float)
        if "target_xy" in fake:
            target = np.asarray(fake["target_xy"], float)
            fake["distance_to_target_m"] = float(np.hypot(*(xy - target)))
            if "target_facing_yaw" in fake:
                fake["lateral_offset_m"] = float(to_local(xy, target, fake["target_facing_yaw"])[1])
                bearing = math.atan2(*(target - xy)[::-1])
                fake["heading_error_rad"] = abs(wrap_angle(bearing - float(priv["robot_yaw"])))
        return fake


class EarlyStopPolicy(_Wrapped):
    name = "early_stop"

    def reset(self, privileged, rng):
        super().reset(privileged, rng)
        self.stop_after = int(rng.integers(5, 30))  # decisions (1-6 s)
        self.steps = 0

    def act(self, priv):
        self.steps += 1
        if self.steps > self.stop_after:
            return self.expert.stand()  # the instruction's gait and style, T = 1
        return super().act(priv)


class WanderPolicy(_Wrapped):
    name = "wander"

    def reset(self, privileged, rng):
        super().reset(privileged, rng)
        self.v = np.zeros(3)
        self.pull = rng.uniform(0.0, 0.4)  # chance per decision of following the expert

    def act(self, priv):
        expert = super().act(priv)
        theta = 0.3  # OU mean reversion per decision
        self.v += -theta * self.v + self.rng.normal(0, [0.25, 0.1, 0.4])
        c = np.array(expert, dtype=np.float64)
        if self.rng.random() >= self.pull:
            c[_I["vx"]] = 0.3 + self.v[0]
            c[_I["vy"]] = self.v[1]
            c[_I["wz"]] = self.v[2]
            c[_I["T"]] = 0.0
        return on_velocity_grid(cmd.clamp(c))


SUBOPTIMAL = {cls.name: cls for cls in (NoisyPolicy, DelayedPolicy, WrongTargetPolicy, EarlyStopPolicy, WanderPolicy)}


def make_policy(name: str, task: str) -> Policy:
    """``"expert"`` or one of :data:`SUBOPTIMAL` for ``task``."""
    if name == "expert":
        return make_expert(task)
    try:
        return SUBOPTIMAL[name](task)
    except KeyError:
        raise ValueError(f"unknown policy {name!r}; known: expert, {', '.join(SUBOPTIMAL)}") from None
