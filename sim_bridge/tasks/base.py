"""The task base class: one seeded scene of one task family over the shared Go2 + arena.

A task object is made per reset (dm_control style, all randomness from one
seeded generator, no global state):

    task = GoToTask(config, suite, seed)    # draws start pose, props, colours, words
    model = task.build_model()              # compiles the scene (Go2 + arena + props)
    task.initialise(model, data)            # after the robot is placed (e.g. the unload ball)
    phase, reason = task.evaluate(sim)      # after every physics tick
    task.privileged(sim)                    # scene facts for scripted experts

Subclasses implement ``layout`` (props and instruction words), ``check``
(success / task-specific failure) and ``facts`` (privileged state).
"""
from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from more_ros.command import STYLE_PHRASES
from sim_bridge import go2_model
from sim_bridge.scene_objects import Placer
from sim_bridge.suite import COLOURS, TASK_NAMES, Suite, TaskConfig, template_fields

ROBOT_CLEARANCE_M = 0.6  # no prop closer than this to the start position


class Task:
    """Base of the six task families (see the module docstring)."""

    NAME = ""
    PARAMS: dict[str, Any] = {}  # task-specific parameters: defaults, floats or (low, high) ranges

    def __init__(self, config: TaskConfig, suite: Suite, seed: int):
        self.config, self.suite, self.seed = config, suite, int(seed)
        self.p = dict(self.PARAMS, **config.params)
        # Paired targets (a task with the ``paired_targets`` parameter, for training data): seeds
        # 2k and 2k + 1 build one scene, and the odd one names another prop of it as the target.
        # The same first frame then asks for two actions, which only the instruction can tell
        # apart, so a policy cannot learn to find the target from the layout alone.
        paired = bool(self.p.get("paired_targets", 0.0))
        self.rng = np.random.default_rng([self.seed // 2 if paired else self.seed, TASK_NAMES.index(self.NAME)])
        rng, start = self.rng, suite.start
        x, y, yaw = rng.uniform(*start.x_m), rng.uniform(*start.y_m), rng.uniform(*start.yaw_rad)
        self.start_pose = (float(x), float(y), float(yaw))
        self.start_xy = np.array([x, y])
        pairs = suite.speed_gait_pairs(self.NAME)
        if pairs is None:  # drawn here, before the layout, as they always were (the same scenes per seed)
            self.speed_word = str(rng.choice(sorted(suite.speeds)))
            self.gait_word = str(rng.choice(suite.gait_words(self.NAME)))
        self.placer = Placer(rng)
        self.placer.reserve(self.start_xy, ROBOT_CLEARANCE_M)
        self.assets: list[str] = []
        self.world: list[str] = []
        self.loose: list[str] = []
        self.loose_qpos: list[float] = []
        self.touch_geoms: list[str] = []  # scene geoms whose contact with the robot is sensed
        self.with_tray = False
        self.colour_word, self.object_word = "", ""
        self.landmarks: list[np.ndarray] = []  # points the top-down view should include
        self.layout()
        if paired and self.seed % 2:
            self.retarget()
        template = str(rng.choice(list(config.templates)))
        named = template_fields(template)
        if pairs is not None:  # a pair the template can say: what it does not name is the default
            fits = [(sp, g) for sp, g in pairs if ("speed" in named or sp == suite.default_speed)
                    and ("gait" in named or g == suite.default_gait)]
            if not fits:
                raise ValueError(f"{self.NAME}: template {template!r} leaves none of the suite's (speed, gait) "
                                 "pairs to draw")
            self.speed_word, self.gait_word = fits[int(rng.integers(len(fits)))]
        if "speed" not in named:  # the short form: what it means is the suite's default
            self.speed_word = suite.default_speed
        if "gait" not in named:
            self.gait_word = suite.default_gait
        self.speed_scale = float(suite.speeds[self.speed_word])
        self.gait = suite.gaits[self.gait_word]
        # a {style} template draws its phrase last (no other template takes a draw for it)
        self.style_phrase = str(rng.choice(list(suite.styles))) if "style" in named else ""
        self.instruction = template.format(colour=self.colour_word, object=self.object_word,
                                           speed=self.speed_word, gait=self.gait_word, style=self.style_phrase)
        self.model = None

    # -------------------------------------------------------------- for subclasses
    def layout(self) -> None:
        raise NotImplementedError

    def check(self, sim) -> tuple[str, str] | None:
        """(phase, reason) once the episode is decided, else None."""
        raise NotImplementedError

    def facts(self, sim) -> dict:
        raise NotImplementedError

    def goal_xy_m(self) -> np.ndarray:
        """The point the success rule wants the base near: the target, the goal past a passage."""
        raise NotImplementedError

    def target_prop_xy_m(self) -> np.ndarray:
        """The centre of the prop the instruction names (the goal itself, but past a passage)."""
        return self.goal_xy_m()

    def decoy_xys_m(self) -> list[np.ndarray]:
        """Centres of the scene's other props a policy could take for the named one."""
        return []

    def retarget(self) -> None:
        """Hook of the tasks with ``paired_targets``: make another prop of the layout the target."""
        raise NotImplementedError(f"{self.NAME} has no paired targets")

    def on_compiled(self, model: mujoco.MjModel) -> None:
        """Hook: after compiling (look up ids, paint textures)."""

    def initialise(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Hook: after the robot is placed at the start pose (before the first step)."""

    # -------------------------------------------------------------- helpers
    def rgba(self, colour: str):
        return COLOURS[colour]

    def pick(self, options, exclude=()):
        """A uniform choice from ``options`` minus ``exclude`` (sorted, so seeds are stable)."""
        choices = [o for o in options if o not in exclude]
        if not choices:
            raise ValueError(f"{self.NAME}: nothing left to choose from {list(options)} without {list(exclude)}")
        return choices[int(self.rng.integers(len(choices)))]

    def distractor_count(self) -> int:
        lo, hi = self.config.distractors
        return int(self.rng.integers(lo, hi + 1))

    def distractor_pairs(self):
        """(index, (colour, shape)) for each distractor: pairs other than the target's, no repeats.

        A generator, so each pair is drawn just before its distractor is placed (seeded order).
        """
        used = {(self.colour_word, self.object_word)}
        pairs = [(c, o) for c in self.config.colours for o in self.config.objects]
        for i in range(self.distractor_count()):
            pair = self.pick(pairs, exclude=used)
            used.add(pair)
            yield i, pair

    def heading_to(self, xy) -> float:
        d = np.asarray(xy) - self.start_xy
        return math.atan2(d[1], d[0])

    def watch_touch(self, geom: str) -> None:
        """Add a contact sensor between ``geom`` and the robot (call in ``layout``)."""
        self.touch_geoms.append(geom)

    def robot_touches(self, data: mujoco.MjData, geom: str) -> bool:
        """Whether the robot touches a watched geom (its contact sensor, read after each step)."""
        return data.sensordata[self._touch_adr[geom]] > 0

    # -------------------------------------------------------------- used by Go2Sim
    def build_model(self, image_size_px: int = 640) -> mujoco.MjModel:
        model = go2_model.build_model(assets="".join(self.assets), world="\n    ".join(self.world),
                                      with_tray=self.with_tray, loose_bodies="\n    ".join(self.loose),
                                      loose_qpos=tuple(self.loose_qpos), image_size_px=image_size_px,
                                      sensors="\n    ".join(go2_model.touch_sensor_xml(f"touch_{g}", g)
                                                             for g in self.touch_geoms))
        self._touch_adr = {g: int(model.sensor(f"touch_{g}").adr[0]) for g in self.touch_geoms}
        self.model = model
        self.on_compiled(model)
        return model

    def evaluate(self, sim) -> tuple[str, str]:
        if sim.fallen:
            return "failure", "fell"
        decided = self.check(sim)
        if decided is not None:
            return decided
        if sim.time_s >= self.config.time_limit_s:
            return "failure", f"time limit {self.config.time_limit_s:g} s"
        return "running", ""

    def privileged(self, sim) -> dict:
        out = {"time_limit_s": self.config.time_limit_s, "speed_scale": self.speed_scale,
               "gait_preset": self.gait, "style": self.style_phrase,
               "style_values": dict(STYLE_PHRASES.get(self.style_phrase, {})),
               "colour": self.colour_word, "object": self.object_word,
               "start_pose": list(self.start_pose)}
        out.update(self.facts(sim))
        return out

    def view_centre_span(self, sim) -> tuple[np.ndarray, float]:
        pts = np.array([self.start_xy, sim.base_position()[:2], *self.landmarks])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return (lo + hi) / 2, float(max(hi - lo)) + 1.5
