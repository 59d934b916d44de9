"""The 12-D MoRE command: the one home of its order, names, units, ranges and bins.

MoRE (and QUART before it) predicts, per step, the command

    [vx, vy, wz, theta1, theta2, theta3, f, hz, phi, sy, hzf, T]

(paper eq. 4; each dimension means what its walk-these-ways namesake does,
e.g. theta1..3 = phase, offset, bound; T has none). Each dimension is
tokenised into ``NUM_BINS`` uniform bins over its [low, high] range. Bin ``i``
decodes to ``low + i * (high - low) / (NUM_BINS - 1)``, so both range ends
(and the gait presets' 0 / 0.5 phases, T in {0, 1}) are representable.

The ranges are those of walk-these-ways adapted to the Go2's size: the body
height ``hz`` is an offset from ``NOMINAL_BODY_HEIGHT_M``; its lower end is the
crawl height. Everything else in the project (tokenizer, gait controller,
experts, datasets, nodes) reads this module; nothing keeps a second copy.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

NUM_BINS = 256

# Go2 geometry the ranges are built around (metres).
NOMINAL_BODY_HEIGHT_M = 0.28  # base height of the walking stance
CRAWL_BODY_HEIGHT_M = 0.17  # lowest commanded base height: passes under the crawl bar
NOMINAL_STANCE_WIDTH_M = 0.28  # foot-to-foot lateral distance, ~ 2 * (hip y + thigh offset)
NOMINAL_FOOT_SWING_HEIGHT_M = 0.08


class CommandError(ValueError):
    """A command of the wrong length or with non-finite values."""


@dataclass(frozen=True)
class Dimension:
    index: int
    name: str
    unit: str
    low: float
    high: float
    description: str


DIMENSIONS: tuple[Dimension, ...] = (
    Dimension(0, "vx", "m/s", -1.0, 1.0, "forward velocity in the body frame"),
    Dimension(1, "vy", "m/s", -0.6, 0.6, "lateral velocity in the body frame (left positive)"),
    Dimension(2, "wz", "rad/s", -1.0, 1.0, "yaw rate (counter-clockwise positive)"),
    Dimension(3, "theta1", "cycle", 0.0, 1.0, "gait phase offset 'phase' (FL and RR)"),
    Dimension(4, "theta2", "cycle", 0.0, 1.0, "gait phase offset 'offset' (FL and FR)"),
    Dimension(5, "theta3", "cycle", 0.0, 1.0, "gait phase offset 'bound' (FL and RL)"),
    Dimension(6, "f", "Hz", 2.0, 4.0, "step frequency"),
    Dimension(7, "hz", "m", CRAWL_BODY_HEIGHT_M - NOMINAL_BODY_HEIGHT_M, 0.05,
              "body height offset from NOMINAL_BODY_HEIGHT_M"),
    Dimension(8, "phi", "rad", -0.4, 0.4, "body pitch (nose down positive)"),
    Dimension(9, "sy", "m", 0.20, 0.40, "stance width, foot-to-foot lateral distance"),
    Dimension(10, "hzf", "m", 0.03, 0.15, "foot swing apex height"),
    Dimension(11, "T", "flag", 0.0, 1.0, "terminate: 1 only on the episode's last step"),
)

NUM_DIMS = len(DIMENSIONS)
NAMES: tuple[str, ...] = tuple(d.name for d in DIMENSIONS)
INDEX: dict[str, int] = {d.name: d.index for d in DIMENSIONS}
LOW = np.array([d.low for d in DIMENSIONS], dtype=np.float64)
HIGH = np.array([d.high for d in DIMENSIONS], dtype=np.float64)

# The dimensions a gait preset sets, and (theta1, theta2, theta3) of the named gaits (walk-these-ways).
GAIT_DIMS: tuple[str, ...] = ("theta1", "theta2", "theta3")
GAIT_INDICES: list[int] = [INDEX[n] for n in GAIT_DIMS]
GAIT_PRESETS: dict[str, tuple[float, float, float]] = {
    "trot": (0.5, 0.0, 0.0),
    "pronk": (0.0, 0.0, 0.0),
    "bound": (0.0, 0.5, 0.0),
    "pace": (0.0, 0.0, 0.5),
}

# Phrases an instruction may add for the other dimensions a person asks for -> their values
# (the scripted experts command them; a task's own need wins, e.g. the crouch under the crawl bar).
STYLE_PHRASES: dict[str, dict[str, float]] = {
    "with quick steps": {"f": 3.75},
    "with slow steps": {"f": 2.25},
    "with high steps": {"hzf": 0.12},
    "with low steps": {"hzf": 0.05},
    "with a wide stance": {"sy": 0.35},
    "with a narrow stance": {"sy": 0.23},
    "standing tall": {"hz": 0.04},
}
# What a style phrase may set: not the velocities (the task's), the gait (the gait word's) or T.
STYLE_DIMENSIONS = ("f", "hz", "sy", "hzf")

_DEFAULTS = {
    "vx": 0.0, "vy": 0.0, "wz": 0.0, "f": 3.0, "hz": 0.0, "phi": 0.0,
    "sy": NOMINAL_STANCE_WIDTH_M, "hzf": NOMINAL_FOOT_SWING_HEIGHT_M, "T": 0.0,
}


def validate(command: Sequence[float] | np.ndarray) -> np.ndarray:
    """Return ``command`` as a float64 array, or raise CommandError if malformed.

    Malformed means a length other than 12 or a NaN / inf value. Out-of-range
    values are *not* an error here: callers clamp them with :func:`clamp`.
    """
    try:
        arr = np.asarray(command, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise CommandError(f"command is not numeric: {exc}") from exc
    if arr.shape[0] != NUM_DIMS:
        raise CommandError(f"command has {arr.shape[0]} values, expected {NUM_DIMS} ({', '.join(NAMES)})")
    bad = [NAMES[i] for i in np.flatnonzero(~np.isfinite(arr))]
    if bad:
        raise CommandError(f"command has non-finite values in {', '.join(bad)}")
    return arr


def clamp(command: Sequence[float] | np.ndarray) -> np.ndarray:
    """Clip every dimension into its range (works on (..., 12) arrays)."""
    return np.clip(np.asarray(command, dtype=np.float64), LOW, HIGH)


def encode(command: Sequence[float] | np.ndarray) -> np.ndarray:
    """Continuous command(s) (..., 12) -> bin indices (..., 12), int64 in [0, NUM_BINS)."""
    unit = (clamp(command) - LOW) / (HIGH - LOW)
    return np.rint(unit * (NUM_BINS - 1)).astype(np.int64)


def decode(bins: Sequence[int] | np.ndarray) -> np.ndarray:
    """Bin indices (..., 12) -> continuous command(s) (..., 12)."""
    b = np.asarray(bins)
    if np.any(b < 0) or np.any(b >= NUM_BINS):
        raise CommandError(f"bin index outside [0, {NUM_BINS})")
    unit = b.astype(np.float64) / (NUM_BINS - 1)
    return LOW * (1.0 - unit) + HIGH * unit  # exact at both range ends


def make_command(gait: str = "trot", **values: float) -> np.ndarray:
    """A full 12-D command: defaults, the named gait's phases, then ``values`` by name."""
    if gait not in GAIT_PRESETS:
        raise CommandError(f"unknown gait {gait!r}; known: {', '.join(GAIT_PRESETS)}")
    unknown = set(values) - set(NAMES)
    if unknown:
        raise CommandError(f"unknown command dimensions {sorted(unknown)}; known: {', '.join(NAMES)}")
    merged = dict(_DEFAULTS)
    merged.update(zip(GAIT_DIMS, GAIT_PRESETS[gait]))
    merged.update(values)
    return np.array([merged[n] for n in NAMES], dtype=np.float64)


STAND_COMMAND = make_command(T=1.0)


def as_dict(command: Sequence[float] | np.ndarray) -> dict[str, float]:
    return {n: float(v) for n, v in zip(NAMES, validate(command))}


def from_dict(values: Mapping[str, float]) -> np.ndarray:
    missing = [n for n in NAMES if n not in values]
    if missing:
        raise CommandError(f"command dict lacks {', '.join(missing)}")
    return validate([values[n] for n in NAMES])


def is_terminal(command: Sequence[float] | np.ndarray) -> bool:
    return float(np.asarray(command)[INDEX["T"]]) >= 0.5


def spec_dict() -> dict:
    """Everything a checkpoint or dataset must agree on to share this spec."""
    return {
        "num_bins": NUM_BINS,
        "nominal_body_height_m": NOMINAL_BODY_HEIGHT_M,
        "dimensions": [
            {"name": d.name, "unit": d.unit, "low": d.low, "high": d.high} for d in DIMENSIONS
        ],
    }


def spec_id() -> str:
    """Short stable hash of :func:`spec_dict`, stamped into checkpoints and datasets."""
    blob = json.dumps(spec_dict(), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]
