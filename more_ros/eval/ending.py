"""How an evaluation episode ended: where the robot was, and for a failure, what kind it was.

A time-limit failure says little by itself. The policy may have stopped and ended the
episode (T = 1) far from its goal, stood still without ending it, walked to another prop of
the scene, or still been on its way. Each episode row of ``eval.json`` carries the facts
(``ending``) and the kind (``failure``), and the summary counts the kinds per task, so a
comparison of two checkpoints shows which failures moved. The kinds:

- ``ended by the policy``: its last published command has T = 1 (vla_node publishes T = 1
  only once confirmed, so this is the episode's end as the policy declared it);
- ``went to another prop``: it came within ``DECOY_RADIUS_M`` of a prop that is not the
  named one, nearer than it ever came to the named one;
- ``stood still``: it moved less than ``STILL_DISTANCE_M`` in the last ``STILL_WINDOW_S``;
- ``still walking``: none of these;
- any other failure keeps the simulator's reason, with its details left out ("went to letter
  b" is ``wrong letter``), so that it can be counted.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np

from more_ros import command as cmd

DECOY_RADIUS_M = 0.75   # a base this near a prop's centre has gone to that prop
STILL_WINDOW_S = 3.0    # the end of an episode over which a standing robot is told from a slow one
STILL_DISTANCE_M = 0.15

ENDED_BY_POLICY = "ended by the policy"
WENT_TO_DECOY = "went to another prop"
STOOD_STILL = "stood still"
STILL_WALKING = "still walking"
# the simulator's failure reasons whose wording names the scene's props, by their start
_REASON_KINDS = (("went to letter", "wrong letter"), ("ball in the", "ball in another traybox"),
                 ("time limit", "time limit"))


def episode_ending(task, trajectory, commands) -> dict:
    """The facts of an episode's end. ``task``: the scene's sim_bridge Task; ``trajectory``:
    (t_s, x, y) of the base, in order; ``commands``: the 12-D commands the policy published."""
    track = np.asarray(trajectory, dtype=float).reshape(-1, 3)
    goal, prop = np.asarray(task.goal_xy_m(), float), np.asarray(task.target_prop_xy_m(), float)
    decoys = [np.asarray(d, float) for d in task.decoy_xys_m()]
    policy_ended = bool(len(commands)) and cmd.is_terminal(np.asarray(commands[-1]))
    if not len(track):
        return {"goal_distance_m": None, "closest_goal_distance_m": None, "closest_prop_distance_m": None,
                "closest_decoy_distance_m": None, "moved_last_m": None, "policy_ended": policy_ended}
    xy = track[:, 1:]
    to_goal = np.hypot(*(xy - goal).T)
    closest_decoy = min((float(np.hypot(*(xy - d).T).min()) for d in decoys), default=None)
    recent = xy[track[:, 0] >= track[-1, 0] - STILL_WINDOW_S]
    return {"goal_distance_m": round(float(to_goal[-1]), 3),
            "closest_goal_distance_m": round(float(to_goal.min()), 3),
            "closest_prop_distance_m": round(float(np.hypot(*(xy - prop).T).min()), 3),
            "closest_decoy_distance_m": None if closest_decoy is None else round(closest_decoy, 3),
            "moved_last_m": round(float(math.hypot(*(recent[-1] - recent[0]))), 3),
            "policy_ended": policy_ended}


def failure_kind(success: bool, reason: str, ending: dict | None) -> str | None:
    """The kind of a failed episode (see the module docstring); None for a success."""
    if success:
        return None
    kind = next((k for start, k in _REASON_KINDS if reason.startswith(start)), reason)
    if kind != "time limit" or not ending or ending.get("goal_distance_m") is None:
        return kind
    decoy = ending["closest_decoy_distance_m"]
    if decoy is not None and decoy <= DECOY_RADIUS_M and decoy < ending["closest_prop_distance_m"]:
        return WENT_TO_DECOY
    if ending["policy_ended"]:
        return ENDED_BY_POLICY
    if ending["moved_last_m"] < STILL_DISTANCE_M:
        return STOOD_STILL
    return STILL_WALKING


def describe(success: bool, reason: str, ending: dict | None) -> str:
    """The simulator's reason, with the failure's kind and the distance left where they add to it:
    "time limit 15 s: ended by the policy, 2.1 m from the goal"."""
    kind = failure_kind(success, reason, ending)
    if kind is None or not ending or ending.get("goal_distance_m") is None:
        return reason
    extra = f"{kind}, " if reason.startswith("time limit") else ""  # other reasons say what happened
    return f"{reason}: {extra}{ending['goal_distance_m']:.1f} m from the goal"


def count_failures(rows: list[dict]) -> dict[str, int]:
    """Failure kinds of the rows (episode rows of eval.json), the most frequent first."""
    return dict(Counter(r["failure"] for r in rows if r.get("failure")).most_common())
