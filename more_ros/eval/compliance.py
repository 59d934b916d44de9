"""Does the robot walk the way its instruction says? Gait and speed compliance of an episode's commands.

* ``gait_compliance``: the share of the episode's commands whose gait phases (theta1, theta2,
  theta3) are the named gait's preset (more_ros.command.GAIT_PRESETS), bin for bin.
* ``speed_compliance``: whether the episode's walking speed is the speed word's: the 90th
  percentile of the planar speed (vx, vy) over the commands that walk (above ``WALKING_MPS``)
  at the normal body height, within ``SPEED_TOLERANCE_MPS`` of the speed the scripted experts
  command for that word (its share of ``TOP_SPEED_MPS``, at least ``MIN_SPEED_MPS``). The
  percentile, not the maximum or the mean: the experts slow down to turn, to strafe and near a
  goal, and one fast step is no compliance. Crouched commands (hz below half its range's low
  end: under the crawl bar, where the experts cap the speed at 0.5 m/s for a stable low trot)
  are not judged. None when fewer than ``MIN_WALKING`` commands are left (nothing to judge).
* ``style_compliance``: for an instruction with a style phrase (more_ros.command.STYLE_PHRASES,
  "with high steps"), the share of the episode's commands whose style dimensions are the
  phrase's values, bin for bin; None without one. The experts let a task's own need win over a
  phrase (the crouch under the crawl bar), so their own figure, not 1.0, is the reference there.

The scripted experts on 120 scenes of suite_train_language.yaml: gait compliance 1.00, speed
compliance 119 of 120 (a Go avoid episode that strafes most of the way).
"""
from __future__ import annotations

import numpy as np

from more_ros import command as cmd
from more_ros.experts.base import MIN_SPEED_MPS, TOP_SPEED_MPS, VELOCITY_GRID

WALKING_MPS = 0.1
PERCENTILE = 90
MIN_WALKING = 3
SPEED_TOLERANCE_MPS = VELOCITY_GRID["vx"]  # one step of the experts' velocity grid (1/6 m/s)
CROUCHED_HZ_M = 0.5 * float(cmd.LOW[cmd.INDEX["hz"]])


def expected_speed_mps(speed_scale: float) -> float:
    """The forward speed the scripted experts command for a speed word of this scale."""
    return max(MIN_SPEED_MPS, TOP_SPEED_MPS * float(speed_scale))


def _share_in_bins(commands: np.ndarray, target: np.ndarray, dims: list[int]) -> float | None:
    """Share of ``commands`` (N, 12) whose bins in ``dims`` are ``target``'s; None for no commands."""
    commands = np.asarray(commands, dtype=np.float64).reshape(-1, cmd.NUM_DIMS)
    if not len(commands):
        return None
    return float(np.mean((cmd.encode(commands)[:, dims] == cmd.encode(target)[dims]).all(axis=1)))


def gait_compliance(commands: np.ndarray, gait_preset: str) -> float | None:
    """Share of ``commands`` (N, 12) in ``gait_preset``'s phases; None for no commands."""
    return _share_in_bins(commands, cmd.make_command(gait_preset), cmd.GAIT_INDICES)


def style_compliance(commands: np.ndarray, style_values: dict[str, float]) -> float | None:
    """Share of ``commands`` (N, 12) whose dimensions named in ``style_values`` are those values."""
    if not style_values:
        return None
    return _share_in_bins(commands, cmd.make_command(**style_values), [cmd.INDEX[n] for n in style_values])


def commanded_gait(commands: np.ndarray) -> tuple[str | None, float]:
    """The gait preset that most of ``commands`` are in, and the share of them; (None, 0.0) for none."""
    shares = {gait: gait_compliance(commands, gait) or 0.0 for gait in cmd.GAIT_PRESETS}
    gait = max(shares, key=shares.get)
    return (gait, shares[gait]) if shares[gait] > 0 else (None, 0.0)


def walking_speed_mps(commands: np.ndarray) -> float | None:
    """The PERCENTILE-th percentile of the planar speed over the upright walking commands, or None."""
    c = np.asarray(commands, dtype=np.float64).reshape(-1, cmd.NUM_DIMS)
    speed = np.hypot(c[:, cmd.INDEX["vx"]], c[:, cmd.INDEX["vy"]])
    upright = c[:, cmd.INDEX["hz"]] > CROUCHED_HZ_M
    walking = speed[(speed > WALKING_MPS) & upright]
    return float(np.percentile(walking, PERCENTILE)) if len(walking) >= MIN_WALKING else None


def _speed_matches(speed: float | None, speed_scale: float) -> bool | None:
    if speed is None:
        return None
    return abs(speed - expected_speed_mps(speed_scale)) <= SPEED_TOLERANCE_MPS + 1e-9


def speed_compliance(commands: np.ndarray, speed_scale: float) -> bool | None:
    return _speed_matches(walking_speed_mps(commands), speed_scale)


def episode_compliance(commands, gait_preset: str, speed_scale: float, style_values: dict | None = None) -> dict:
    """The figures of one episode, for its eval row."""
    speed = walking_speed_mps(commands)
    return {"gait_compliance": gait_compliance(commands, gait_preset),
            "speed_compliance": _speed_matches(speed, speed_scale),
            "style_compliance": style_compliance(commands, style_values or {}),
            "walking_speed_mps": None if speed is None else round(speed, 3)}


def summarise(rows: list[dict]) -> dict:
    """Mean gait and style compliance and the share of speed-compliant episodes over ``rows`` (None-free)."""
    judged = {key: [r[key] for r in rows if r.get(key) is not None]
              for key in ("gait_compliance", "speed_compliance", "style_compliance")}
    out = {key: float(np.mean(values)) if values else None for key, values in judged.items()}
    return {**out, "speed_judged": len(judged["speed_compliance"]), "style_judged": len(judged["style_compliance"])}
