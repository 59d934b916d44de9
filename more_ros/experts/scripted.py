"""The scripted experts, one per task family, over ``sim.privileged()``.

Each behaves like a QUARD demonstrator at 5 Hz: walk at the instruction's
speed with its gait, steer on the heading error, and command T = 1 once its
own reading of the task's success rule says the goal is reached.

- go_to: straight at the target, side-stepping distractors in the way.
- go_avoid: round the near side of the obstacle (two waypoints beside it),
  facing the target all the way (vx and vy), so that it stays in the camera.
- go_through: to a line-up point on the tunnel's axis, then along the axis
  (heading held, lateral offset corrected) through it to the goal.
- crawl: the same passage logic, the body lowered to the crawl height
  (hz = command.LOW of hz) from the line-up point to the goal past the bar.
- distinguish: to a point in front of the lettered face, then up to the box,
  facing the box all the way.
- unload: to a stand-off point before the traybox, face it, stop, and pitch
  the body nose-down so the ball rolls out of the tray over the head.

Every reaching expert (go_to, go_avoid, distinguish, and go_through and crawl at
their goal past the prop) stops STOP_MARGIN_M inside the success radius
(distinguish: the reach distance): the sim decides success when the
robot crosses it, and collection (``finish_s``) records the expert walking on
to that stop and standing, so a learner stops inside the radius, not on its edge.
"""
from __future__ import annotations

import math

import numpy as np

from more_ros import command as cmd
from more_ros.experts.base import WaypointExpert
from more_ros.geometry import to_local, unit, wrap_angle

CRAWL_HZ_M = float(cmd.LOW[cmd.INDEX["hz"]])
ROBOT_HALF_WIDTH_M = 0.22  # base centre to the outside of the feet, with a margin
OBJECT_CLEARANCE_M = 0.45  # from a prop's edge to the base centre when passing it
UNLOAD_PITCH_RAD = float(cmd.HIGH[cmd.INDEX["phi"]])
STOP_MARGIN_M = 0.3  # reaching experts stand this far inside the success radius (module docstring)
# go_avoid: the expert passes the obstacle this far outside the robot's half-width, and runs on
# past it this far beyond its far face before turning in. Once alongside, the obstacle has left the
# camera's view, so a one-frame policy cannot see when it has passed and turns in early; the
# margins are what its early turn still clears (were 0.3 / 0.55: docs/experiments.md, "Expert
# fixes for Go avoid and the passages"). It steps out to its side line AVOID_RUN_UP_M before the
# obstacle's near face, which the camera still shows.
AVOID_SIDE_MARGIN_M = 0.5
AVOID_RUN_ON_M = 0.8
AVOID_RUN_UP_M = 0.55
# The distinguish success rule (QUART's evaluation): lateral offset or heading error within these.
LATERAL_TOLERANCE_M = 0.2
HEADING_TOLERANCE_RAD = math.radians(5.0)


def detour(start_xy, goal_xy, obstacles, clearance_m: float):
    """Waypoints from start to goal passing beside each (xy, radius) obstacle near the segment."""
    start, goal = np.asarray(start_xy, float), np.asarray(goal_xy, float)
    seg = goal - start
    length = float(np.hypot(*seg))
    if length < 1e-6:
        return [goal]
    yaw = math.atan2(seg[1], seg[0])
    points = []
    for xy, radius in obstacles:
        along, lateral = to_local(xy, start, yaw)
        if 0.2 < along < length - 0.3 and abs(lateral) < radius + clearance_m:
            side = -1.0 if lateral > 0 else 1.0  # pass on the far side from the obstacle
            offset = lateral + side * (radius + clearance_m)
            points.append((along, start + along * unit(yaw) + offset * unit(yaw + math.pi / 2)))
    return [p for _, p in sorted(points, key=lambda x: x[0])] + [goal]


class GoToExpert(WaypointExpert):
    name = "expert"

    def plan(self, priv):
        obstacles = [(d["xy"], 0.15) for d in priv.get("distractors", [])]
        return detour(priv["robot_xy"], priv["target_xy"], obstacles, OBJECT_CLEARANCE_M)

    def act(self, priv):
        if priv["distance_to_target_m"] <= priv["success_radius_m"] - STOP_MARGIN_M:
            return self.stand()
        return self.walk(priv, self.next_waypoint(priv))

    def walk(self, priv, waypoint):
        return self.steer(priv, waypoint)


class GoAvoidExpert(GoToExpert):
    def walk(self, priv, waypoint):
        return self.strafe(priv, waypoint, face_xy=priv["target_xy"])

    def plan(self, priv):
        start, target = np.asarray(priv["robot_xy"], float), np.asarray(priv["target_xy"], float)
        obstacle = np.asarray(priv["obstacle_xy"], float)
        yaw = float(priv["obstacle_yaw"])
        half_along, half_across = priv["obstacle_half_size_m"][:2]
        across = unit(yaw + math.pi / 2)
        distractors = [np.asarray(d["xy"], float) for d in priv.get("distractors", [])]

        def side_waypoints(side):
            off = (half_across + ROBOT_HALF_WIDTH_M + AVOID_SIDE_MARGIN_M) * side
            return [obstacle - (half_along + AVOID_RUN_UP_M) * unit(yaw) + off * across,
                    obstacle + (half_along + AVOID_RUN_ON_M) * unit(yaw) + off * across]

        def clearance(points):
            return min((float(np.hypot(*(p - d))) for p in points for d in distractors), default=np.inf)

        lateral = float(to_local(start, obstacle, yaw)[1])
        near = 1.0 if lateral >= 0 else -1.0  # the side of the obstacle the robot starts on
        sides = [near, -near]
        if clearance(side_waypoints(near)) < 0.8:  # a distractor crowds the near side
            sides.sort(key=lambda s: -clearance(side_waypoints(s)))
        before, after = side_waypoints(sides[0])
        obstacles = [(d, 0.15) for d in distractors]
        return [before, after] + detour(after, target, obstacles, OBJECT_CLEARANCE_M)


class PassageExpert(WaypointExpert):
    """Line up with a passage (tunnel, bar) and go through it along its axis."""

    lineup_m = 0.9

    def plan(self, priv):
        self.axis_yaw = float(priv["axis_yaw"])
        self.centre = np.asarray(priv["centre_xy"], float)
        entry = np.asarray(priv["entry_xy"], float)
        self.lineup = entry - self.lineup_m * unit(self.axis_yaw)
        self.stage = "approach"
        return [self.lineup]

    def extra(self, priv, along: float) -> dict:
        return {}

    def speed_limit(self, along: float) -> float:
        return self.speed_mps

    def act(self, priv):
        along, lateral = to_local(priv["robot_xy"], self.centre, self.axis_yaw)
        to_goal = np.hypot(*(np.asarray(priv["robot_xy"]) - priv["goal_xy"]))
        if priv["passed"] and to_goal <= priv["success_radius_m"] - STOP_MARGIN_M:
            return self.stand(**self.extra(priv, along))
        if self.stage == "approach":
            on_axis = abs(lateral) < 0.12 and along > -self.lineup_m - 0.6
            if np.hypot(*(np.asarray(priv["robot_xy"]) - self.lineup)) < 0.2 or on_axis or along > -self.lineup_m:
                self.stage = "align"
            else:
                return self.steer(priv, self.lineup, slow_radius_m=0.6, **self.extra(priv, along))
        if self.stage == "align" and abs(wrap_angle(float(priv["robot_yaw"]) - self.axis_yaw)) < 0.15:
            self.stage = "through"
        goal = np.asarray(priv["goal_xy"], float)
        speed = self.speed_limit(along)
        if self.stage == "align":
            speed = 0.0 if abs(lateral) > 0.1 else min(speed, 0.3)
        return self.steer(priv, goal, heading_rad=self.axis_yaw, axis=(self.centre, self.axis_yaw),
                          lateral_gain=1.5, speed_mps=speed, **self.extra(priv, along))


class GoThroughExpert(PassageExpert):
    pass


class CrawlExpert(PassageExpert):
    lineup_m = 0.9
    crawl_speed_mps = 0.5  # low trotting gets bouncy faster than this

    def _low(self, along: float) -> bool:
        # Low from before the bar to the goal: under the bar and past it the camera shows the
        # same empty floor, so rising once past it would be a label a one-frame learner cannot
        # tell from rising under the bar (it did, and hit the bar).
        return along > -self.lineup_m - 0.4

    def extra(self, priv, along: float) -> dict:
        return {"hz": CRAWL_HZ_M} if self._low(along) else {}

    def speed_limit(self, along: float) -> float:
        return min(self.speed_mps, self.crawl_speed_mps) if self._low(along) else self.speed_mps


class DistinguishExpert(WaypointExpert):
    """Approach along the target box's facing axis, then walk up to it, facing it."""

    front_m = 1.6

    def plan(self, priv):
        target = np.asarray(priv["target_xy"], float)
        facing = float(priv["target_facing_yaw"])
        self.front = target + self.front_m * unit(facing)
        lateral = to_local(priv["robot_xy"], target, facing)[1]
        return [self.front, target] if abs(lateral) > 0.3 else [target]

    def act(self, priv):
        dist, lateral, heading_err = (priv["distance_to_target_m"], priv["lateral_offset_m"],
                                      priv["heading_error_rad"])
        stop_m = priv["reach_distance_m"] - STOP_MARGIN_M
        if dist <= stop_m and (abs(lateral) < LATERAL_TOLERANCE_M or heading_err < HEADING_TOLERANCE_RAD):
            return self.stand()
        target = np.asarray(priv["target_xy"], float)
        if dist < stop_m + 0.05:  # close but not lined up: turn to face it
            return self.steer(priv, target, speed_mps=0.0)
        return self.strafe(priv, self.next_waypoint(priv), face_xy=target)  # the letter stays in view


class UnloadExpert(WaypointExpert):
    """Stop facing the traybox ``standoff_m`` from its centre, then pitch nose-down to tip the ball."""

    standoff_m = 0.55
    reach_m = 0.12

    def plan(self, priv):
        box = np.asarray(priv["traybox_xy"], float)
        start = np.asarray(priv["robot_xy"], float)
        yaw = math.atan2(*(box - start)[::-1])
        self.box = box
        self.stage = "approach"
        self.stage_steps = 0
        obstacles = [(t["xy"], 0.4) for t in priv.get("trayboxes", []) if not t.get("target")]
        return detour(start, box - self.standoff_m * unit(yaw), obstacles, 0.35)

    def act(self, priv):
        xy = np.asarray(priv["robot_xy"], float)
        face = math.atan2(*(self.box - xy)[::-1])
        self.stage_steps += 1
        if self.stage == "approach":
            wp = self.next_waypoint(priv)
            dist = float(np.hypot(*(wp - xy)))
            if len(self.waypoints) == 1 and dist < self.reach_m:
                self.stage, self.stage_steps = "face", 0
            else:
                return self.steer(priv, wp, slow_radius_m=0.8)
        if self.stage == "face":
            err = wrap_angle(face - float(priv["robot_yaw"]))
            if abs(err) < 0.06 or self.stage_steps > 15:
                self.stage, self.stage_steps = "tip", 0
            else:
                return self.steer(priv, self.box, speed_mps=0.0)
        if priv.get("ball_on_robot", True) and self.stage_steps < 25:
            return self.style(vx=0.0, phi=UNLOAD_PITCH_RAD)
        return self.stand(phi=UNLOAD_PITCH_RAD)


EXPERTS = {
    "go_to": GoToExpert,
    "go_avoid": GoAvoidExpert,
    "go_through": GoThroughExpert,
    "crawl": CrawlExpert,
    "distinguish": DistinguishExpert,
    "unload": UnloadExpert,
}


def make_expert(task: str) -> WaypointExpert:
    try:
        return EXPERTS[task]()
    except KeyError:
        raise ValueError(f"no scripted expert for task {task!r}; known: {', '.join(EXPERTS)}") from None
