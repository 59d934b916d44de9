"""Instruction-grounding probe (``more-ros probe``): does the policy turn towards what it is told?

A success rate mixes perception, grounding and control. The probe isolates grounding. The
scripted expert walks each scene towards its target, and at chosen moments of that walk
(``at_s``: the start, then 1 s and 2 s in) the policy sees the camera frame once per object in
view (its centre within the camera's field of view; frames with fewer than two are skipped),
each time with an instruction naming that object. The instruction is the task's first
template with the suite's first speed and gait words.

For each pair of named objects whose bearings differ by more than ``min_separation_rad``, the
pair is *ordered* when the policy's expected turn rate (``MorePolicy.expected_commands``, wz,
positive to the left) is larger for the object further to the left. The score is ordered pairs
over pairs:

- 0.5: the policy is blind to which object is named;
- 1.0: it turns the named object's way every time.

A probe of 60 scenes takes about 20 s per task on one core, where a success-rate
evaluation takes minutes.

- Distinguish: each box is named by its letter.
- Go to and Go avoid: the target and each distractor are named by their (colour, shape), if no
  other prop in the scene has the same pair.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import sys

import numpy as np

from more_ros import command
from more_ros.control.controller import GaitController
from more_ros.episode import run_episode
from more_ros.experts.base import DECISION_HZ, Policy
from more_ros.experts.suboptimal import make_policy
from more_ros.geometry import bearing
from sim_bridge.go2_model import CAMERA_FOVY_DEG
from sim_bridge.suite import Suite

PROBED_TASKS = ("distinguish", "go_to", "go_avoid")
TURN = command.INDEX["wz"]
# The front camera's image is square, so its horizontal field of view is its vertical one.
VIEW_HALF_ANGLE_RAD = math.radians(CAMERA_FOVY_DEG) / 2


def named_objects(task: str, privileged: dict) -> list[tuple[str, str, list[float]]]:
    """(colour, object word, xy) of every prop an instruction can name unambiguously."""
    if task == "distinguish":
        return [(box["colour"], box["letter"], box["xy"]) for box in privileged["boxes"]]
    if task not in PROBED_TASKS:
        raise ValueError(f"probe: task {task!r} is not probed; probed: {', '.join(PROBED_TASKS)}")
    props = [(privileged["colour"], privileged["object"], privileged["target_xy"])]
    props += [(d["colour"], d["object"], d["xy"]) for d in privileged["distractors"]]
    names = [(c, o) for c, o, _ in props]
    return [p for p in props if names.count(p[:2]) == 1]


def ordered_pairs(bearings_rad, turn_rates, min_separation_rad: float) -> tuple[int, int]:
    """(ordered, pairs) over the pairs whose bearings differ by more than ``min_separation_rad``."""
    ordered = pairs = 0
    for i, j in itertools.combinations(range(len(bearings_rad)), 2):
        apart = bearings_rad[i] - bearings_rad[j]
        if abs(apart) > min_separation_rad:
            pairs += 1
            ordered += bool(apart * (turn_rates[i] - turn_rates[j]) > 0)
    return ordered, pairs


class _WalkDone(Exception):
    """Raised by _ProbedWalk after its last asked step: the rest of the episode is not needed."""


class _ProbedWalk(Policy):
    """The expert's walk; at the chosen steps the probed policy is asked about every named prop."""

    def __init__(self, sim, policy, instruction, steps, min_separation_rad: float):
        self.sim, self.policy, self.instruction = sim, policy, instruction
        self.steps, self.min_separation_rad = frozenset(steps), min_separation_rad
        self.last_step = max(self.steps)
        self.ordered = self.pairs = self.frames = 0

    def reset(self, privileged: dict, rng: np.random.Generator) -> None:
        super().reset(privileged, rng)
        self.expert = make_policy("expert", privileged["task"])
        self.expert.reset(privileged, rng)
        self.props = named_objects(privileged["task"], privileged)
        self.step = 0

    def act(self, privileged: dict) -> np.ndarray:
        if self.step in self.steps and len(self.props) > 1:
            self._ask()
        if self.step >= self.last_step:
            raise _WalkDone
        self.step += 1
        return self.expert.act(privileged)

    def _ask(self) -> None:
        x, y, _ = self.sim.base_position()
        yaw = self.sim.base_yaw_rad()
        bearings = [bearing(xy, (x, y), yaw) for _, _, xy in self.props]
        # only what the camera sees: a policy cannot rank a prop it has no pixels of
        in_view = [i for i, b in enumerate(bearings) if abs(b) < VIEW_HALF_ANGLE_RAD]
        if len(in_view) < 2:
            return
        props, bearings = [self.props[i] for i in in_view], [bearings[i] for i in in_view]
        images = np.stack([self.sim.render_camera()] * len(props))
        turns = self.policy.expected_commands(images, [self.instruction(c, o) for c, o, _ in props])[:, TURN]
        ordered, pairs = ordered_pairs(bearings, turns, self.min_separation_rad)
        self.ordered, self.pairs, self.frames = self.ordered + ordered, self.pairs + pairs, self.frames + 1


def probe_task(policy, sim, suite, task: str, seeds, at_s=(0.0, 1.0, 2.0), min_separation_rad: float = 0.2) -> dict:
    """The probe on one task over ``seeds`` (a sim of ``suite``): counts and score."""
    template = suite.task(task).templates[0]
    speed, gait = next(iter(suite.speeds)), next(iter(suite.gaits))
    controller = GaitController()
    walk = _ProbedWalk(sim, policy, lambda c, o: template.format(colour=c, object=o, speed=speed, gait=gait),
                       [round(t * DECISION_HZ) for t in at_s], min_separation_rad)
    for seed in seeds:
        try:  # an episode the sim decides before the last asked step ends by itself
            run_episode(sim, controller, walk, task, int(seed), np.random.default_rng(int(seed)))
        except _WalkDone:
            pass
    return {"task": task, "frames": walk.frames, "pairs": walk.pairs, "ordered": walk.ordered,
            "score": round(walk.ordered / walk.pairs, 3) if walk.pairs else None}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", default=None, help="MoRE checkpoint (.safetensors); default: the shipped one")
    parser.add_argument("--suite", default="suite_train.yaml", help="task suite YAML (its scenes and wording)")
    parser.add_argument("--tasks", nargs="*", default=None,
                        help=f"tasks to probe (default: those of {', '.join(PROBED_TASKS)} in the suite)")
    parser.add_argument("--scenes", type=int, default=60, help="scenes per task")
    parser.add_argument("--seed-base", type=int, default=None, help="first scene seed (default: the suite's)")
    parser.add_argument("--at-s", type=float, nargs="+", default=[0.0, 1.0, 2.0],
                        help="moments of the expert's walk (s from the start) at which the policy is asked")
    parser.add_argument("--min-separation-rad", type=float, default=0.2,
                        help="pairs of objects closer in bearing than this are not scored")
    parser.add_argument("--image-size", type=int, default=120,
                        help="camera resolution (default: that of the training data and of eval)")
    parser.add_argument("--json", action="store_true", help="print the result JSON on stdout (table to stderr)")


def run(args) -> int:
    # torch (the policy) and MuJoCo (the sim) load when the probe runs, not for `more-ros probe --help`
    from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy
    from sim_bridge.sim import Go2Sim

    suite = Suite.load(args.suite)
    tasks = args.tasks or [t for t in PROBED_TASKS if t in suite.tasks]
    unknown = [t for t in tasks if t not in PROBED_TASKS or t not in suite.tasks]
    if unknown:
        raise SystemExit(f"probe: cannot probe {', '.join(unknown)}: a task must be one of "
                         f"{', '.join(PROBED_TASKS)} and in the suite ({', '.join(suite.tasks)})")
    checkpoint = args.checkpoint or DEFAULT_CHECKPOINT
    policy = MorePolicy.from_checkpoint(checkpoint)
    base = suite.base_seed if args.seed_base is None else args.seed_base
    sim = Go2Sim(args.image_size, args.image_size, suite=suite)
    try:
        rows = [probe_task(policy, sim, suite, t, range(base, base + args.scenes), args.at_s, args.min_separation_rad)
                for t in tasks]
    finally:
        sim.close()
    result = {"checkpoint": str(checkpoint), "suite": suite.name, "seed_base": base, "tasks": rows}
    table = sys.stderr if args.json else sys.stdout  # --json keeps stdout for the JSON
    print("| task | frames | pairs | ordered | score (0.5 = blind) |\n|---|---|---|---|---|", file=table)
    for r in rows:
        print(f"| {r['task']} | {r['frames']} | {r['pairs']} | {r['ordered']} | {r['score']} |", file=table)
    if args.json:
        print(json.dumps(result))
    return 0
