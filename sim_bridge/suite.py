"""Task suites: which tasks, objects, colours, phrasings, seeds and limits an evaluation uses.

A suite is a ROS 2 parameter file with one ``suite:`` section (so it can also
be handed to a node with ``--params-file``), e.g. ``config/suite_train.yaml``:

    suite:
      ros__parameters:
        name: train
        seeds: {base: 0, count: 50}
        speeds: {slowly: 0.33, normally: 0.67, quickly: 1.0}   # word -> fraction of top speed
        gaits: {trotting: trot}                                  # word -> more_ros.command gait preset
        defaults: {speed: normally, gait: trotting}   # what a template without {speed} / {gait} means
        start: {x_m: [-0.3, 0.3], y_m: [-0.3, 0.3], yaw_rad: [-0.3, 0.3]}
        tasks:
          go_to:
            time_limit_s: 20.0
            objects: [ball, cube]
            colours: [red, green, blue, yellow]
            templates: ["go to the {colour} {object} {speed} with a {gait} gait"]
            distractors: [1, 2]          # min, max (inclusive)
            params: {target_distance_m: [2.0, 3.0]}   # task-specific, see each task's PARAMS
            gaits: [trotting]            # optional: the gait words this task draws (default: all)

A scene draws a speed word and a gait word, then a template; a template that does not name one
of them (the short form a person types, "walk over to the red ball") means the suite's default
for it, and that is what the robot is asked to do.

Every error names the offending field (``tasks.go_to.colours[2]: unknown colour 'teal'``).
"""
from __future__ import annotations

import math
import string
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from more_ros.command import GAIT_PRESETS, STYLE_PHRASES
from more_ros.config import ConfigError, config_path, load_params

TASK_NAMES: tuple[str, ...] = ("go_to", "go_avoid", "go_through", "crawl", "distinguish", "unload")

# RGBA of every colour word a suite may use (the held-out ones are unseen in training).
COLOURS: dict[str, tuple[float, float, float, float]] = {
    "red": (0.85, 0.1, 0.1, 1), "green": (0.1, 0.7, 0.15, 1), "blue": (0.1, 0.25, 0.9, 1),
    "yellow": (0.95, 0.85, 0.1, 1), "white": (0.95, 0.95, 0.95, 1), "black": (0.08, 0.08, 0.08, 1),
    "cyan": (0.1, 0.8, 0.85, 1), "brown": (0.5, 0.3, 0.12, 1), "magenta": (0.9, 0.1, 0.85, 1),
    "gold": (0.83, 0.69, 0.22, 1), "orange": (1.0, 0.5, 0.05, 1), "pink": (1.0, 0.5, 0.7, 1),
    "purple": (0.5, 0.15, 0.7, 1),
}

# What "objects" names for each task family.
OBJECT_CHOICES: dict[str, tuple[str, ...]] = {
    "go_to": ("ball", "cube", "cylinder"),
    "go_avoid": ("ball", "cube", "cylinder"),
    "go_through": ("rectangle", "triangle"),
    "crawl": ("bar",),
    "distinguish": tuple(string.ascii_lowercase),
    "unload": ("traybox",),
}

# Each task family's parameters (a suite's ``tasks.NAME.params`` overrides them): defaults,
# floats or (low, high) ranges drawn per episode. The task classes read them from here.
TASK_PARAMS: dict[str, dict[str, Any]] = {
    "go_to": {"target_distance_m": (2.0, 3.0), "target_bearing_rad": (-0.4, 0.4),
              "distractor_distance_m": (1.5, 3.5), "distractor_bearing_rad": (-0.7, 0.7),
              "success_radius_m": 1.0, "paired_targets": 0.0},
    "go_avoid": {"target_distance_m": (3.0, 3.8), "target_bearing_rad": (-0.3, 0.3),
                 "distractor_distance_m": (2.0, 4.0), "distractor_bearing_rad": (-0.8, 0.8),
                 "obstacle_fraction": (0.42, 0.55), "obstacle_half_width_m": (0.3, 0.5),
                 "obstacle_offset_m": (-0.15, 0.15), "success_radius_m": 1.0},
    "go_through": {"tunnel_distance_m": (1.6, 2.2), "tunnel_bearing_rad": (-0.3, 0.3),
                   "tunnel_yaw_jitter_rad": (-0.3, 0.3),
                   "distractor_distance_m": (1.6, 2.6), "distractor_bearing_rad": (-0.9, 0.9),
                   "goal_beyond_m": 1.0, "success_radius_m": 1.0},
    "crawl": {"bar_distance_m": (1.2, 1.8), "bar_bearing_rad": (-0.2, 0.2), "bar_yaw_jitter_rad": (-0.2, 0.2),
              "bar_underside_m": (0.295, 0.31), "goal_beyond_m": 2.5, "success_radius_m": 1.0},
    "distinguish": {"row_distance_m": (2.0, 2.8), "row_bearing_rad": (-0.2, 0.2), "box_spacing_m": (0.7, 0.9),
                    "reach_distance_m": 1.0, "lateral_tolerance_m": 0.2, "heading_tolerance_rad": math.radians(5.0),
                    "wrong_box_distance_m": 0.7, "paired_targets": 0.0},
    "unload": {"traybox_distance_m": (1.6, 2.3), "traybox_bearing_rad": (-0.3, 0.3),
               "traybox_yaw_jitter_rad": (-0.3, 0.3), "distractor_distance_m": (1.6, 3.0),
               "distractor_bearing_rad": (-0.9, 0.9), "success_margin_m": 0.10},
}

# Template fields every task fills in ({object} is the shape, tunnel shape, letter, ...).
TEMPLATE_FIELDS = frozenset({"colour", "object", "speed", "gait", "style"})

DEFAULT_SUITE = "suite_train.yaml"


class SuiteError(ConfigError):
    """A malformed suite; the message starts with the field at fault."""


@dataclass(frozen=True)
class StartRanges:
    """Robot start pose ranges (uniform), world frame."""
    x_m: tuple[float, float] = (0.0, 0.0)
    y_m: tuple[float, float] = (0.0, 0.0)
    yaw_rad: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class TaskConfig:
    name: str
    time_limit_s: float
    templates: tuple[str, ...]
    colours: tuple[str, ...]
    objects: tuple[str, ...]
    distractors: tuple[int, int] = (0, 0)
    params: Mapping[str, Any] = field(default_factory=dict)
    gaits: tuple[str, ...] = ()  # the gait words this task draws from (empty: the suite's)


def template_fields(template: str) -> set[str]:
    """The {fields} a template names (ValueError if it is malformed)."""
    return {f for _, f, _, _ in string.Formatter().parse(template) if f is not None}


@dataclass(frozen=True)
class Suite:
    name: str
    base_seed: int
    num_seeds: int
    speeds: Mapping[str, float]
    gaits: Mapping[str, str]
    start: StartRanges
    tasks: Mapping[str, TaskConfig]
    source: str = ""
    default_speed: str = ""  # the speed word a template without {speed} means
    default_gait: str = ""   # the gait word a template without {gait} means
    # (speed word, gait word) pairs a scene may not draw, or the only ones it may: held-out pairs
    pairs_excluded: frozenset = frozenset()
    pairs_only: frozenset = frozenset()
    styles: tuple[str, ...] = ()  # the more_ros.command.STYLE_PHRASES a {style} template draws from

    def gait_words(self, task: str) -> tuple[str, ...]:
        """The gait words scenes of ``task`` draw from, sorted (seeded draws stay stable)."""
        return tuple(sorted(self.tasks[task].gaits or self.gaits))

    def speed_gait_pairs(self, task: str) -> list[tuple[str, str]] | None:
        """The (speed, gait) word pairs scenes of ``task`` draw from, when the suite restricts them
        (None: speed and gait are drawn independently, as suites without the restriction always were)."""
        if not (self.pairs_excluded or self.pairs_only):
            return None
        pairs = [(s, g) for s in sorted(self.speeds) for g in self.gait_words(task)
                 if (s, g) not in self.pairs_excluded and (not self.pairs_only or (s, g) in self.pairs_only)]
        if not pairs:
            raise SuiteError(f"{self.source}: tasks.{task}: no (speed, gait) pair is left to draw")
        return pairs

    @classmethod
    def load(cls, path: str | Path) -> "Suite":
        """Read and validate a suite file (raises SuiteError naming the field).

        A bare file name that is not in the working directory is looked up in the package's
        config directory (source tree or installed share), e.g. ``Suite.load("suite_heldout.yaml")``.
        """
        path = Path(path)
        if not path.exists() and path.parent == Path("."):
            try:
                path = config_path(path.name)
            except ConfigError:
                pass  # reported below as "no such file"
        try:
            params = load_params(path, "suite")
        except ConfigError as exc:
            raise SuiteError(str(exc)) from exc
        return cls.from_dict(params, source=str(path))

    def with_time_limit(self, max_s: float) -> "Suite":
        """This suite with every task's time limit capped at ``max_s`` (for quick trial collections)."""
        tasks = {n: replace(t, time_limit_s=min(t.time_limit_s, float(max_s))) for n, t in self.tasks.items()}
        return replace(self, tasks=tasks)

    @classmethod
    def default(cls) -> "Suite":
        return cls.load(config_path(DEFAULT_SUITE))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>") -> "Suite":
        v = _Validator(source)
        d = v.mapping(d, "suite")
        v.known_keys(d, "", {"name", "seeds", "speeds", "gaits", "defaults", "speed_gait_pairs", "styles", "start",
                             "tasks"})
        seeds = v.mapping(v.required(d, "seeds", ""), "seeds")
        v.known_keys(seeds, "seeds.", {"base", "count"})
        base = v.integer(v.required(seeds, "base", "seeds."), "seeds.base", minimum=0)
        count = v.integer(v.required(seeds, "count", "seeds."), "seeds.count", minimum=1)
        speeds = {str(k): v.number(x, f"speeds.{k}", 0.05, 1.0)
                  for k, x in v.mapping(v.required(d, "speeds", ""), "speeds").items()}
        if not speeds:
            raise SuiteError(f"{source}: speeds: needs at least one speed word")
        gaits = {}
        for k, x in v.mapping(v.required(d, "gaits", ""), "gaits").items():
            if x not in GAIT_PRESETS:
                raise SuiteError(f"{source}: gaits.{k}: unknown gait preset {x!r}; known: {', '.join(GAIT_PRESETS)}")
            gaits[str(k)] = str(x)
        if not gaits:
            raise SuiteError(f"{source}: gaits: needs at least one gait word")
        defaults = v.mapping(d.get("defaults", {}), "defaults")
        v.known_keys(defaults, "defaults.", {"speed", "gait"})
        for key, words in (("speed", speeds), ("gait", gaits)):
            if key in defaults and defaults[key] not in words:
                raise SuiteError(f"{source}: defaults.{key}: {defaults[key]!r} is not one of the suite's "
                                 f"{key} words ({', '.join(words)})")
        pairs_d = v.mapping(d.get("speed_gait_pairs", {}), "speed_gait_pairs")
        v.known_keys(pairs_d, "speed_gait_pairs.", {"exclude", "only"})
        pairs = {}
        for key, listed in pairs_d.items():
            where = f"speed_gait_pairs.{key}"
            if not isinstance(listed, list):
                raise SuiteError(f"{source}: {where}: expected a list of [speed word, gait word] pairs")
            for i, pair in enumerate(listed):
                if not (isinstance(pair, list) and len(pair) == 2 and pair[0] in speeds and pair[1] in gaits):
                    raise SuiteError(f"{source}: {where}[{i}]: {pair!r} is not [speed word, gait word] of the "
                                     f"suite (speeds {', '.join(speeds)}; gaits {', '.join(gaits)})")
            pairs[key] = frozenset(tuple(p) for p in listed)
        styles = v.strings(d["styles"], "styles", tuple(STYLE_PHRASES)) if "styles" in d else ()
        start_d = v.mapping(d.get("start", {}), "start")
        v.known_keys(start_d, "start.", {"x_m", "y_m", "yaw_rad"})
        start = StartRanges(**{k: v.pair(start_d[k], f"start.{k}") for k in start_d})
        tasks_d = v.mapping(v.required(d, "tasks", ""), "tasks")
        if not tasks_d:
            raise SuiteError(f"{source}: tasks: needs at least one task")
        tasks = {}
        for tname, td in tasks_d.items():
            if tname not in TASK_NAMES:
                raise SuiteError(f"{source}: tasks.{tname}: unknown task; known: {', '.join(TASK_NAMES)}")
            tasks[tname] = v.task(tname, v.mapping(td, f"tasks.{tname}"), tuple(gaits))
            if not styles and any("style" in template_fields(t) for t in tasks[tname].templates):
                raise SuiteError(f"{source}: tasks.{tname}.templates: a template names {{style}} but the suite "
                                 "has no styles to draw")
            for key in ("speed", "gait"):
                short = [t for t in tasks[tname].templates if key not in template_fields(t)]
                if short and key not in defaults:
                    raise SuiteError(f"{source}: tasks.{tname}.templates: {short[0]!r} names no {key}, "
                                     f"and the suite has no defaults.{key} to mean")
        suite = cls(str(d.get("name", Path(source).stem)), base, count, speeds, gaits, start, tasks, source,
                    str(defaults.get("speed", "")), str(defaults.get("gait", "")),
                    pairs.get("exclude", frozenset()), pairs.get("only", frozenset()), styles)
        for tname in tasks:
            suite.speed_gait_pairs(tname)  # raises if a task has nothing left to draw
        return suite

    def seeds(self) -> range:
        return range(self.base_seed, self.base_seed + self.num_seeds)

    def episodes(self) -> list[tuple[str, int]]:
        """Every (task, seed) pair of the suite, task-major."""
        return [(t, s) for t in self.tasks for s in self.seeds()]

    def task(self, name: str) -> TaskConfig:
        if name not in TASK_NAMES:
            raise SuiteError(f"task: unknown task {name!r}; known: {', '.join(TASK_NAMES)}")
        if name not in self.tasks:
            raise SuiteError(f"task: {name!r} is not in suite {self.name!r} ({', '.join(self.tasks)})")
        return self.tasks[name]


class _Validator:
    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, what: str):
        raise SuiteError(f"{self.source}: {where}: {what}")

    def mapping(self, x, where) -> dict:
        if not isinstance(x, Mapping):
            self.fail(where, f"expected a mapping, got {type(x).__name__}")
        return dict(x)

    def required(self, d, key, prefix):
        if key not in d:
            self.fail(f"{prefix}{key}", "missing")
        return d[key]

    def known_keys(self, d, prefix, allowed):
        for k in d:
            if k not in allowed:
                self.fail(f"{prefix}{k}", f"unknown field; allowed: {', '.join(sorted(allowed))}")

    def number(self, x, where, lo=None, hi=None) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            self.fail(where, f"expected a number, got {x!r}")
        if (lo is not None and x < lo) or (hi is not None and x > hi):
            self.fail(where, f"{x} outside [{lo}, {hi}]")
        return float(x)

    def integer(self, x, where, minimum=None) -> int:
        if isinstance(x, bool) or not isinstance(x, int):
            self.fail(where, f"expected an integer, got {x!r}")
        if minimum is not None and x < minimum:
            self.fail(where, f"{x} is below {minimum}")
        return int(x)

    def pair(self, x, where) -> tuple[float, float]:
        if not isinstance(x, (list, tuple)) or len(x) != 2:
            self.fail(where, f"expected [low, high], got {x!r}")
        lo, hi = (self.number(e, f"{where}[{i}]") for i, e in enumerate(x))
        if lo > hi:
            self.fail(where, f"low {lo} > high {hi}")
        return lo, hi

    def strings(self, x, where, choices=None) -> tuple[str, ...]:
        if not isinstance(x, (list, tuple)) or not x:
            self.fail(where, f"expected a non-empty list, got {x!r}")
        for i, e in enumerate(x):
            if not isinstance(e, str):
                self.fail(f"{where}[{i}]", f"expected a string, got {e!r}")
            if choices is not None and e not in choices:
                self.fail(f"{where}[{i}]", f"unknown value {e!r}; known: {', '.join(choices)}")
        return tuple(x)

    def task(self, name: str, d: dict, gait_words: tuple[str, ...]) -> TaskConfig:
        p = f"tasks.{name}."
        self.known_keys(d, p, {"time_limit_s", "templates", "colours", "objects", "distractors", "params",
                               "gaits"})
        limit = self.number(self.required(d, "time_limit_s", p), p + "time_limit_s", 1.0, 600.0)
        templates = self.strings(self.required(d, "templates", p), p + "templates")
        for i, t in enumerate(templates):
            try:
                fields = template_fields(t)
            except ValueError as exc:
                self.fail(f"{p}templates[{i}]", f"malformed template: {exc}")
            unknown = fields - TEMPLATE_FIELDS
            if unknown:
                self.fail(f"{p}templates[{i}]", f"unknown fields {sorted(unknown)}; "
                                                f"allowed: {sorted(TEMPLATE_FIELDS)}")
        colours = self.strings(self.required(d, "colours", p), p + "colours", tuple(COLOURS))
        objects = self.strings(self.required(d, "objects", p), p + "objects", OBJECT_CHOICES[name])
        distractors = (0, 0)
        if "distractors" in d:
            lo, hi = self.pair(d["distractors"], p + "distractors")
            if lo != int(lo) or hi != int(hi) or lo < 0 or hi > 8:
                self.fail(p + "distractors", f"expected integers in [0, 8], got {d['distractors']!r}")
            distractors = (int(lo), int(hi))
        params = self._params(name, self.mapping(d.get("params", {}), p + "params"), p + "params.")
        gaits = self.strings(d["gaits"], p + "gaits", gait_words) if "gaits" in d else ()
        return TaskConfig(name, limit, templates, colours, objects, distractors, params, gaits)

    def _params(self, name: str, d: dict, prefix: str) -> dict:
        defaults = TASK_PARAMS[name]
        self.known_keys(d, prefix, set(defaults))
        out = dict(defaults)
        for k, x in d.items():
            out[k] = self.pair(x, prefix + k) if isinstance(defaults[k], tuple) else self.number(x, prefix + k)
        return out
