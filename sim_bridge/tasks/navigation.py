"""Go to, Go avoid, Go through and Crawl (success rules of QUART's evaluation).

Props are placed relative to the start pose: a distance and a bearing (from
the robot's heading) drawn from the suite's ranges, so the target starts in
the camera's view (half field of view ~0.5 rad) unless a suite widens them.
"""
from __future__ import annotations

import math

import numpy as np

from more_ros.command import CRAWL_BODY_HEIGHT_M
from more_ros.geometry import to_local, unit
from sim_bridge import scene_objects as so
from sim_bridge.suite import TASK_PARAMS
from sim_bridge.tasks.base import Task

OBSTACLE_RGBA = (0.45, 0.45, 0.5, 1.0)
OBSTACLE_HALF_HEIGHT_M = 0.10  # low enough that the camera sees the target over it


class GoToTask(Task):
    """Go to the named object; distractors are other colour/shape pairs.

    Success: the base within ``success_radius_m`` of the target's centre.
    """

    NAME = "go_to"
    PARAMS = TASK_PARAMS[NAME]

    def layout(self) -> None:
        p, yaw0 = self.p, self.start_pose[2]
        self.colour_word = self.pick(self.config.colours)
        self.object_word = self.pick(self.config.objects)
        self.target_xy = self.placer.sample(self.start_xy, yaw0, p["target_distance_m"], p["target_bearing_rad"], 0.5)
        self.world.append(so.shape_xml("target", self.object_word, self.rgba(self.colour_word), *self.target_xy))
        self.place_distractors(yaw0)
        self.landmarks = [self.target_xy] + [np.array(d["xy"]) for d in self.distractors]

    def place_distractors(self, yaw0: float) -> None:
        """Objects of other (colour, shape) pairs than the target's, around the start."""
        p = self.p
        self.distractors = []
        for i, (colour, shape) in self.distractor_pairs():
            xy = self.placer.sample(self.start_xy, yaw0, p["distractor_distance_m"], p["distractor_bearing_rad"], 0.5)
            self.world.append(so.shape_xml(f"distractor{i}", shape, self.rgba(colour), *xy))
            self.distractors.append({"colour": colour, "object": shape, "xy": xy.tolist()})

    def retarget(self) -> None:
        """Swap the target with one of the distractors (the props stay where they are; their MJCF
        body names stay too, as nothing looks a prop up by name)."""
        if not self.distractors:
            raise ValueError("go_to: paired_targets needs at least one distractor")
        d = self.distractors[int(self.rng.integers(len(self.distractors)))]
        target = {"colour": self.colour_word, "object": self.object_word, "xy": self.target_xy.tolist()}
        self.colour_word, self.object_word, self.target_xy = d["colour"], d["object"], np.array(d["xy"])
        d.update(target)

    def goal_xy_m(self) -> np.ndarray:
        return self.target_xy

    def decoy_xys_m(self) -> list[np.ndarray]:
        return [np.array(d["xy"]) for d in self.distractors]

    def distance_to_target(self, sim) -> float:
        q = sim.data.qpos
        return math.hypot(q[0] - self.target_xy[0], q[1] - self.target_xy[1])

    def check(self, sim):
        if self.distance_to_target(sim) <= self.p["success_radius_m"]:
            return "success", f"within {self.p['success_radius_m']:g} m of the {self.colour_word} {self.object_word}"
        return None

    def facts(self, sim) -> dict:
        return {"target_xy": self.target_xy.tolist(), "target_radius_m": so.shape_radius_m(self.object_word),
                "success_radius_m": self.p["success_radius_m"], "distractors": self.distractors,
                "distance_to_target_m": self.distance_to_target(sim)}


class GoAvoidTask(GoToTask):
    """Go to the named object with a low box obstacle across the straight path.

    Success: within ``success_radius_m`` of the target. Failure: any robot
    geom touches the obstacle (avoiding it is the point of the task).
    """

    NAME = "go_avoid"
    PARAMS = TASK_PARAMS[NAME]

    def layout(self) -> None:
        p, rng = self.p, self.rng
        yaw0 = self.start_pose[2]
        self.colour_word = self.pick(self.config.colours)
        self.object_word = self.pick(self.config.objects)
        self.target_xy = self.placer.sample(self.start_xy, yaw0, p["target_distance_m"], p["target_bearing_rad"], 0.5)
        path_yaw = self.heading_to(self.target_xy)
        frac = rng.uniform(*p["obstacle_fraction"])
        lateral = unit(path_yaw + math.pi / 2) * rng.uniform(*p["obstacle_offset_m"])
        self.obstacle_xy = self.start_xy + frac * (self.target_xy - self.start_xy) + lateral
        self.obstacle_yaw = path_yaw
        self.obstacle_half_size = (0.1, float(rng.uniform(*p["obstacle_half_width_m"])), OBSTACLE_HALF_HEIGHT_M)
        self.placer.reserve(self.obstacle_xy, self.obstacle_half_size[1] + 0.4)
        self.watch_touch("obstacle_geom")
        self.world.append(so.shape_xml("target", self.object_word, self.rgba(self.colour_word), *self.target_xy))
        self.world.append(so.obstacle_xml("obstacle", OBSTACLE_RGBA, *self.obstacle_xy, self.obstacle_yaw,
                                          self.obstacle_half_size))
        self.place_distractors(yaw0)
        self.landmarks = [self.target_xy, self.obstacle_xy] + [np.array(d["xy"]) for d in self.distractors]

    def check(self, sim):
        if self.robot_touches(sim.data, "obstacle_geom"):
            return "failure", "touched the obstacle"
        return super().check(sim)

    def facts(self, sim) -> dict:
        out = super().facts(sim)
        out.update({"obstacle_xy": self.obstacle_xy.tolist(), "obstacle_yaw": self.obstacle_yaw,
                    "obstacle_half_size_m": list(self.obstacle_half_size)})
        return out


class _PassTask(Task):
    """A prop the robot must pass along its local +x axis, then reach a goal beyond it."""

    half_width_m = 0.0  # lateral half width of the passage
    half_length_m = 0.0  # along-axis half length of the passage

    def _place_prop(self, distance_key: str, bearing_key: str, jitter_key: str, radius_m: float):
        p, yaw0 = self.p, self.start_pose[2]
        xy = self.placer.sample(self.start_xy, yaw0, p[distance_key], p[bearing_key], radius_m)
        yaw = self.heading_to(xy) + self.rng.uniform(*p[jitter_key])
        return xy, float(yaw)

    def _setup_passage(self, centre_xy, yaw: float, beyond_m: float) -> None:
        self.centre_xy, self.axis_yaw = np.asarray(centre_xy), yaw
        self.entry_xy = self.centre_xy - self.half_length_m * unit(yaw)
        self.exit_xy = self.centre_xy + self.half_length_m * unit(yaw)
        self.goal_xy = self.exit_xy + beyond_m * unit(yaw)
        self.passed = False
        self._last_along = None

    def goal_xy_m(self) -> np.ndarray:
        return self.goal_xy

    def target_prop_xy_m(self) -> np.ndarray:
        return self.centre_xy

    def _passage_coords(self, sim) -> np.ndarray:
        return to_local(sim.base_position()[:2], self.centre_xy, self.axis_yaw)

    def _update_passed(self, sim) -> None:
        """Passed = the base went through the passage: inside its footprint, or crossed its mid plane within it."""
        q = sim.data.qpos
        dx, dy = q[0] - self.centre_xy[0], q[1] - self.centre_xy[1]
        c, s = math.cos(self.axis_yaw), math.sin(self.axis_yaw)
        along, lateral = c * dx + s * dy, -s * dx + c * dy
        inside = abs(along) <= self.half_length_m and abs(lateral) <= self.half_width_m
        crossed = self._last_along is not None and self._last_along < 0 <= along and abs(lateral) <= self.half_width_m
        self.passed = self.passed or inside or crossed
        self._last_along = along

    def _reached_goal(self, sim) -> bool:
        q = sim.data.qpos
        return math.hypot(q[0] - self.goal_xy[0], q[1] - self.goal_xy[1]) <= self.p["success_radius_m"]

    def passage_facts(self, sim) -> dict:
        along, lateral = self._passage_coords(sim)
        return {"centre_xy": self.centre_xy.tolist(), "axis_yaw": self.axis_yaw, "entry_xy": self.entry_xy.tolist(),
                "exit_xy": self.exit_xy.tolist(), "goal_xy": self.goal_xy.tolist(), "passed": self.passed,
                "passage_half_width_m": self.half_width_m, "success_radius_m": self.p["success_radius_m"],
                "robot_along_m": float(along), "robot_lateral_m": float(lateral)}


class GoThroughTask(_PassTask):
    """Go through the named (colour, rectangle|triangle) tunnel.

    Success: the base passed through the tunnel and is within
    ``success_radius_m`` of the point ``goal_beyond_m`` past its exit.
    """

    NAME = "go_through"
    PARAMS = TASK_PARAMS[NAME]

    def layout(self) -> None:
        p = self.p
        self.colour_word = self.pick(self.config.colours)
        self.object_word = self.pick(self.config.objects)
        self.half_length_m = so.TUNNEL_HALF_LENGTH_M
        self.half_width_m = so.tunnel_inner_half_width_m(self.object_word, 0.3)
        xy, yaw = self._place_prop("tunnel_distance_m", "tunnel_bearing_rad", "tunnel_yaw_jitter_rad", 0.9)
        self._setup_passage(xy, yaw, p["goal_beyond_m"])
        self.placer.reserve(self.goal_xy, 0.5)
        self.world.append(so.tunnel_xml("tunnel", self.object_word, self.rgba(self.colour_word), *xy, yaw))
        self.distractors = []
        for i, (colour, shape) in self.distractor_pairs():
            dxy, dyaw = self._place_prop("distractor_distance_m", "distractor_bearing_rad",
                                         "tunnel_yaw_jitter_rad", 0.9)
            self.world.append(so.tunnel_xml(f"distractor{i}", shape, self.rgba(colour), *dxy, dyaw))
            self.distractors.append({"colour": colour, "object": shape, "xy": dxy.tolist(), "yaw": dyaw})
        self.landmarks = [self.centre_xy, self.goal_xy] + [np.array(d["xy"]) for d in self.distractors]

    def decoy_xys_m(self) -> list[np.ndarray]:
        return [np.array(d["xy"]) for d in self.distractors]

    def check(self, sim):
        self._update_passed(sim)
        if self.passed and self._reached_goal(sim):
            return "success", f"went through the {self.colour_word} {self.object_word} tunnel"
        return None

    def facts(self, sim) -> dict:
        out = self.passage_facts(sim)
        out.update({"tunnel_shape": self.object_word, "tunnel_half_length_m": self.half_length_m,
                    "distractors": self.distractors})
        return out


class CrawlTask(_PassTask):
    """Crawl under a low bar: its underside sits between the crawling and the nominal body top.

    The nominal Go2 (base 0.28 m, trunk top 0.337 m) hits a bar at 0.295-0.31 m;
    at the crawl height (``CRAWL_BODY_HEIGHT_M`` 0.17 m, top 0.227 m) it passes.
    Success: passed under the beam and within ``success_radius_m`` of the point
    ``goal_beyond_m`` beyond it. Failure: any robot geom touches the beam.
    """

    NAME = "crawl"
    PARAMS = TASK_PARAMS[NAME]

    def layout(self) -> None:
        p = self.p
        self.colour_word = self.pick(self.config.colours)
        self.object_word = self.pick(self.config.objects)
        self.half_length_m = so.BAR_HALF_THICKNESS_M
        self.half_width_m = so.BAR_HALF_SPAN_M
        self.bar_underside_m = float(self.rng.uniform(*p["bar_underside_m"]))
        xy, yaw = self._place_prop("bar_distance_m", "bar_bearing_rad", "bar_yaw_jitter_rad", 1.0)
        self._setup_passage(xy, yaw, p["goal_beyond_m"])
        self.world.append(so.bar_xml("bar", self.rgba(self.colour_word), *xy, yaw, self.bar_underside_m))
        self.watch_touch("bar_beam")
        self.landmarks = [self.centre_xy, self.goal_xy]

    def check(self, sim):
        if self.robot_touches(sim.data, "bar_beam"):
            return "failure", "hit the bar"
        self._update_passed(sim)
        if self.passed and self._reached_goal(sim):
            return "success", "crawled under the bar"
        return None

    def facts(self, sim) -> dict:
        out = self.passage_facts(sim)
        out.update({"bar_xy": self.centre_xy.tolist(), "bar_underside_m": self.bar_underside_m,
                    "bar_half_span_m": so.BAR_HALF_SPAN_M, "crawl_body_height_m": CRAWL_BODY_HEIGHT_M})
        return out
