"""Distinguish: walk up to the box that carries the named letter (others are distractors).

Boxes stand in a row across the robot's view, their lettered faces towards
the start. Success (QUART's rule): the base is within ``reach_distance_m`` of the
target box and either its lateral offset from the box's facing axis is below
``lateral_tolerance_m`` or its heading points at the box within
``heading_tolerance_rad``. Failure: the robot gets closer than
``wrong_box_distance_m`` to another box (and nearer to it than to the target).
"""
from __future__ import annotations

import math

import numpy as np

from more_ros.geometry import unit, wrap_angle
from sim_bridge import scene_objects as so
from sim_bridge.suite import TASK_PARAMS
from sim_bridge.tasks.base import Task


class DistinguishTask(Task):
    NAME = "distinguish"
    PARAMS = TASK_PARAMS[NAME]

    def layout(self) -> None:
        p, rng = self.p, self.rng
        letters = list(self.config.objects)
        self.object_word = self.pick(letters)
        n = 1 + self.distractor_count()
        others = [x for x in letters if x != self.object_word]
        if len(others) < n - 1:
            raise ValueError(f"distinguish: {n - 1} distractor letters asked for but only {len(others)} "
                             f"other letters in the suite's objects")
        chosen = [self.object_word] + list(rng.choice(others, size=n - 1, replace=False))
        rng.shuffle(chosen)
        d = rng.uniform(*p["row_distance_m"])
        b = self.start_pose[2] + rng.uniform(*p["row_bearing_rad"])
        row_centre = self.start_xy + d * unit(b)
        facing = b + math.pi  # the lettered faces look back at the start
        spacing = rng.uniform(*p["box_spacing_m"])
        across = unit(b + math.pi / 2)
        self.boxes = []
        for i, letter in enumerate(chosen):
            xy = row_centre + (i - (n - 1) / 2) * spacing * across
            colour = self.pick(self.config.colours)
            name = f"letterbox{i}"
            self.assets.append(so.letter_box_asset_xml(name, self.rgba(colour)))
            self.world.append(so.letter_box_xml(name, *xy, facing))
            self.placer.reserve(xy, 0.3)
            self.boxes.append({"letter": str(letter), "colour": colour, "xy": xy.tolist(), "yaw": facing,
                               "name": name})
        self.target_facing = facing
        self._aim_at(self.object_word)
        self.landmarks = [np.array(bx["xy"]) for bx in self.boxes]

    def _aim_at(self, letter: str) -> None:
        target = next(bx for bx in self.boxes if bx["letter"] == letter)
        self.object_word, self.colour_word = letter, target["colour"]
        self.target_xy = np.array(target["xy"])

    def goal_xy_m(self) -> np.ndarray:
        return self.target_xy

    def decoy_xys_m(self) -> list[np.ndarray]:
        return [np.array(bx["xy"]) for bx in self.boxes if bx["letter"] != self.object_word]

    def retarget(self) -> None:
        """Name another box's letter (the row stays as it is)."""
        others = [bx["letter"] for bx in self.boxes if bx["letter"] != self.object_word]
        self._aim_at(others[int(self.rng.integers(len(others)))])

    def on_compiled(self, model) -> None:
        for bx in self.boxes:
            so.paint_letter(model, f"{bx['name']}_tex", bx["letter"], self.rgba(bx["colour"]))

    def _alignment(self, sim) -> tuple[float, float, float]:
        """(distance to target box, lateral offset from its facing axis, heading error to it)."""
        x, y = sim.data.qpos[0], sim.data.qpos[1]
        dx, dy = self.target_xy[0] - x, self.target_xy[1] - y
        dist = math.hypot(dx, dy)
        c, s = math.cos(self.target_facing), math.sin(self.target_facing)
        lateral = s * dx - c * dy  # the robot's lateral coordinate in the box's (facing, left) frame
        return dist, lateral, abs(wrap_angle(math.atan2(dy, dx) - sim.base_yaw_rad()))

    def check(self, sim):
        x, y = sim.data.qpos[0], sim.data.qpos[1]
        dist, lateral, heading_err = self._alignment(sim)
        for bx in self.boxes:
            if bx["letter"] == self.object_word:
                continue
            d_other = math.hypot(bx["xy"][0] - x, bx["xy"][1] - y)
            if d_other < self.p["wrong_box_distance_m"] and d_other < dist:
                return "failure", f"went to letter {bx['letter']}"
        if dist <= self.p["reach_distance_m"] and (abs(lateral) < self.p["lateral_tolerance_m"]
                                                   or heading_err < self.p["heading_tolerance_rad"]):
            return "success", f"reached letter {self.object_word}"
        return None

    def facts(self, sim) -> dict:
        dist, lateral, heading_err = self._alignment(sim)
        return {"letter": self.object_word, "target_xy": self.target_xy.tolist(),
                "target_facing_yaw": self.target_facing,
                "boxes": [{k: v for k, v in bx.items() if k != "name"} for bx in self.boxes],
                "box_half_size_m": so.LETTER_BOX_HALF_M, "reach_distance_m": self.p["reach_distance_m"],
                "distance_to_target_m": dist, "lateral_offset_m": lateral, "heading_error_rad": heading_err}
