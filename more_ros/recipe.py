"""``more-ros recipe``: run a declarative training recipe (``config/recipe.yaml``), resumably.

    more-ros recipe run config/recipe.yaml                 # what `make checkpoint` runs
    more-ros recipe run config/recipe.yaml --tiny          # every stage at toy scale (a test)
    more-ros recipe plan config/recipe.yaml                # the commands it would run now
    more-ros recipe run config/recipe.yaml --from language_bags  # only the last stages, on outputs in place

A recipe is a list of stages, each making one output from the outputs of earlier ones:

- ``collect``: ``more-ros collect`` into DATA/NAME (``dagger: STAGE``: that run drives);
- ``convert``: ``more-ros bag2dataset`` of the named collections into DATA/NAME;
- ``train``: ``more-ros train`` into RUNS/NAME (``init_from: STAGE``: start from that run;
  ``critic: STAGE``: that run's Q-function weighs the imitation (objective critic_weighted);
  ``set: {KEY: VALUE}``: ``--set`` overrides of the config; ``tiny_set``: more of them, for
  ``--tiny`` only);
- ``critic``: ``more-ros critic`` into RUNS/NAME: a critic fitted on the frozen features of a train
  stage's policy (``policy: STAGE``) over a dataset (``data: STAGE``; ``set:`` its settings), whose
  ``advantages.npz`` a train stage's ``critic: NAME`` then reads (awr_advantage frame);
- ``eval``: ``more-ros eval --direct`` of a train stage's model on a suite into EVAL/NAME
  (``seed_base: N``; ``raw_instructions: true``: the instructions as typed, not normalised).

A stage is done when its output's marker exists and is newer than every input's marker (as make
decides): a collection's ``NAME.done`` stamp, a dataset's ``meta/info.json``, a run's
``model.safetensors``, a critic's ``advantages.npz``, an evaluation's ``eval.json``. Each is written
only once the output is complete, so a killed recipe goes on where it stopped: a collection keeps
its complete bags and redoes the unfinished one, a conversion replaces its dataset in one rename,
and training resumes from its last checkpoint (a critic from its cached features).

``--from STAGE`` runs that stage and the ones after it only: the earlier stages are taken as given,
so the outputs that the later ones read must already be in place (for example the shipped
checkpoint copied to RUNS/more_glyphs/model.safetensors, to run only the recipe's last round);
a given output newer than what was made from it still has that redone.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

from more_ros import cli
from more_ros.config import ConfigError, find, load_params

SECTION = "recipe"
KINDS = ("collect", "convert", "train", "critic", "eval")
SHIPPED = Path(__file__).resolve().parent / "assets" / "more_default.safetensors"


@dataclass
class Stage:
    name: str
    kind: str
    spec: dict | list
    inputs: list[str] = field(default_factory=list)  # names of the stages it reads


@dataclass
class Recipe:
    stages: list[Stage]
    ship: str
    tiny: dict

    @classmethod
    def load(cls, path: str | Path) -> "Recipe":
        path = find(path)
        p = load_params(path, SECTION)
        raw = p.get("stages")
        if not isinstance(raw, list) or not raw:
            raise ConfigError(f"{path}: recipe.stages: expected a non-empty list")
        stages: dict[str, Stage] = {}
        for i, item in enumerate(raw):
            where = f"{path}: recipe.stages[{i}]"
            kinds = [k for k in KINDS if isinstance(item, dict) and k in item]
            if not isinstance(item, dict) or not isinstance(item.get("name"), str) or len(kinds) != 1:
                raise ConfigError(f"{where}: expected {{name: ..., one of {'/'.join(KINDS)}: ...}}")
            name, kind = item["name"], kinds[0]
            if name in stages:
                raise ConfigError(f"{where}: stage {name!r} is defined twice")
            spec = item[kind]
            inputs = _inputs(kind, spec, where)
            for ref in inputs:
                if ref not in stages:
                    raise ConfigError(f"{where}: {name} reads {ref!r}, which no earlier stage makes")
            stages[name] = Stage(name, kind, spec, inputs)
        ship = str(p.get("ship", ""))
        if ship and (ship not in stages or stages[ship].kind != "train"):
            raise ConfigError(f"{path}: recipe.ship: {ship!r} is not a train stage")
        return cls(list(stages.values()), ship, dict(p.get("tiny") or {}))


def _inputs(kind: str, spec, where: str) -> list[str]:
    if kind == "convert":
        if not isinstance(spec, list) or not spec or not all(isinstance(s, str) for s in spec):
            raise ConfigError(f"{where}: convert: expected a list of collect stage names")
        return list(spec)
    if not isinstance(spec, dict):
        raise ConfigError(f"{where}: {kind}: expected a mapping")
    if kind == "collect":
        for key in ("suite", "episodes"):
            if key not in spec:
                raise ConfigError(f"{where}: collect: {key} is required")
        return [spec["dagger"]] if spec.get("dagger") else []
    if kind == "eval":
        for key in ("checkpoint", "suite"):
            if key not in spec:
                raise ConfigError(f"{where}: eval: {key} is required")
        return [spec["checkpoint"]]
    if kind == "critic":
        for key in ("policy", "data"):
            if key not in spec:
                raise ConfigError(f"{where}: critic: {key} is required")
        if not isinstance(spec.get("set", {}), dict):
            raise ConfigError(f"{where}: critic: set: expected a mapping of critic settings")
        return [spec["data"], spec["policy"]]
    for key in ("config", "data"):
        if key not in spec:
            raise ConfigError(f"{where}: train: {key} is required")
    if not isinstance(spec.get("set", {}), dict):
        raise ConfigError(f"{where}: train: set: expected a mapping of more_train parameters")
    return [spec["data"]] + [spec[key] for key in ("init_from", "critic") if spec.get(key)]


class Runner:
    """Where a recipe's outputs go and the command each stage runs."""

    def __init__(self, recipe: Recipe, data_dir: Path, runs_dir: Path, tiny: bool = False, workers: int = 2,
                 threads: int = 2, eval_dir: Path = Path("runs/eval"), start: str | None = None):
        self.recipe, self.data, self.runs, self.tiny = recipe, Path(data_dir), Path(runs_dir), tiny
        self.evals = Path(eval_dir)
        self.workers = int(recipe.tiny.get("workers", 1)) if tiny else workers
        self.threads = threads
        self.by_name = {s.name: s for s in recipe.stages}
        names = [s.name for s in recipe.stages]
        if start is not None and start not in self.by_name:
            raise ConfigError(f"--from {start}: no such stage (the stages: {', '.join(names)})")
        self.given = set(names[:names.index(start)]) if start else set()  # taken as done, never run

    def missing_given(self) -> list[str]:
        """The given stages whose outputs a stage still to run reads, but that are not in place."""
        read = {i for s in self.recipe.stages if s.name not in self.given for i in s.inputs}
        return [f"{n} ({self.marker(self.by_name[n])})" for n in sorted(read & self.given)
                if not self.marker(self.by_name[n]).exists()]

    def output(self, stage: Stage) -> Path:
        return {"train": self.runs, "critic": self.runs, "eval": self.evals}.get(stage.kind, self.data) / stage.name

    def marker(self, stage: Stage) -> Path:
        out = self.output(stage)
        return {"collect": out.with_name(out.name + ".done"), "convert": out / "meta" / "info.json",
                "train": out / "model.safetensors", "critic": out / "advantages.npz",
                "eval": out / "eval.json"}[stage.kind]

    def done(self, stage: Stage) -> bool:
        if stage.name in self.given:  # taken as it is (run() refuses a missing one that is read)
            return True
        marker = self.marker(stage)
        if not marker.exists():
            return False
        mtime = marker.stat().st_mtime
        return all(self.done(self.by_name[i]) and self.marker(self.by_name[i]).stat().st_mtime <= mtime
                   for i in stage.inputs)

    def argv(self, stage: Stage) -> list[str]:
        """The ``more-ros`` arguments of the stage (its command line, minus ``more-ros``)."""
        spec, out = stage.spec, str(self.output(stage))
        if stage.kind == "convert":
            return ["bag2dataset", *(str(self.output(self.by_name[n])) for n in spec), "--out", out, "--overwrite"]
        if stage.kind == "collect":
            episodes = int(self.recipe.tiny.get("episodes", 2)) if self.tiny else int(spec["episodes"])
            argv = ["collect", "--workers", str(self.workers), "--suite", str(spec["suite"]), "--episodes",
                    str(episodes), "--suboptimal-fraction", str(spec.get("suboptimal_fraction", 0.0)), "--out", out]
            if spec.get("dagger"):
                argv += ["--dagger", str(self.marker(self.by_name[spec["dagger"]]))]
            if self.tiny:
                argv += ["--max-episode-s", str(self.recipe.tiny.get("max_episode_s", 2.0)), "--no-progress"]
            return argv
        if stage.kind == "eval":
            episodes = int(self.recipe.tiny.get("eval_episodes", 1)) if self.tiny else int(spec.get("episodes", 25))
            argv = ["eval", "--direct", "--suite", str(spec["suite"]), "--episodes", str(episodes),
                    "--workers", str(self.workers), "--threads", "1",
                    "--checkpoint", str(self.marker(self.by_name[spec["checkpoint"]])), "--out", out]
            if "seed_base" in spec:
                argv += ["--seed-base", str(int(spec["seed_base"]))]
            if spec.get("raw_instructions"):  # the model's own reading (vla_node's normalisation off)
                argv += ["--raw-instructions"]
            if self.tiny and self.recipe.tiny.get("eval_tasks"):
                argv += ["--tasks", *map(str, self.recipe.tiny["eval_tasks"])]
            return argv
        if stage.kind == "critic":
            policy = self.marker(self.by_name[spec["policy"]])
            argv = ["critic", "--threads", str(self.threads), "--policy", str(policy),
                    "--data", str(self.output(self.by_name[spec["data"]])), "--out", out]
            argv += self.settings(spec)
            if self.tiny:  # a train stage's toy budget: a couple of small steps
                argv += ["--set", f"steps={int(self.recipe.tiny.get('steps', 2))}",
                         "--set", f"batch_size={int(self.recipe.tiny.get('batch_size', 4))}", "--no-progress"]
            return argv
        argv = ["train", "--threads", str(self.threads), "--config", str(spec["config"]), "--data",
                str(self.output(self.by_name[spec["data"]])), "--out", out]
        for key in ("init_from", "critic"):
            if spec.get(key):
                argv += [f"--{key.replace('_', '-')}", str(self.marker(self.by_name[spec[key]]))]
        steps = self.recipe.tiny.get("steps", 2) if self.tiny else spec.get("steps")
        if steps is not None:
            argv += ["--steps", str(int(steps))]
        argv += self.settings(spec)
        if self.tiny:
            argv += ["--batch-size", str(int(self.recipe.tiny.get("batch_size", 4))), "--no-progress"]
        return argv

    def settings(self, spec: dict) -> list[str]:
        """A stage's ``set`` (and under --tiny its ``tiny_set``) as ``--set KEY=VALUE`` arguments."""
        settings = dict(spec.get("set") or {})
        if self.tiny:  # what a toy-scale run cannot have (no toy episode reaches its goal, say)
            settings.update(spec.get("tiny_set") or {})
        # JSON is YAML: the command reads each value back exactly
        return [arg for key, value in settings.items() for arg in ("--set", f"{key}={json.dumps(value)}")]

    def pending(self) -> list[Stage]:
        return [s for s in self.recipe.stages if not self.done(s)]

    def run_stage(self, stage: Stage) -> None:
        marker = self.marker(stage)
        if stage.kind == "collect" and marker.exists():  # finished, but an input was redone since: start over
            shutil.rmtree(self.output(stage), ignore_errors=True)
            marker.unlink()
        argv = self.argv(stage)
        print(f"[recipe] {stage.name}: more-ros {' '.join(argv)}", file=sys.stderr, flush=True)
        rc = cli.main(argv)
        if rc != 0:
            raise RuntimeError(f"stage {stage.name} failed (exit {rc}): more-ros {' '.join(argv)}")
        if stage.kind == "collect":
            marker.touch()
        if not marker.exists():
            raise RuntimeError(f"stage {stage.name} finished without writing {marker}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=("run", "plan"), help="run the pending stages, or list their commands")
    parser.add_argument("recipe", nargs="?", default="recipe.yaml", help="recipe file (default config/recipe.yaml)")
    parser.add_argument("--data-dir", default="runs/data", help="where collections and datasets go")
    parser.add_argument("--runs-dir", default="runs/train", help="where training runs go")
    parser.add_argument("--eval-dir", default="runs/eval", help="where evaluations go")
    parser.add_argument("--tiny", action="store_true",
                        help="every stage at the recipe's toy scale (a few episodes, a few steps)")
    parser.add_argument("--from", dest="start", metavar="STAGE",
                        help="run this stage and the later ones only; the earlier stages' outputs that they read "
                             "must be in place")
    parser.add_argument("--workers", type=int, default=2, help="collection worker processes")
    parser.add_argument("--threads", type=int, default=2, help="torch threads of training")
    parser.add_argument("--ship", action="store_true",
                        help=f"copy the recipe's ship stage's model.safetensors to {SHIPPED.name} at the end")


def run(args) -> int:
    try:
        recipe = Recipe.load(args.recipe)
        runner = Runner(recipe, args.data_dir, args.runs_dir, tiny=args.tiny, workers=args.workers,
                        threads=args.threads, eval_dir=args.eval_dir, start=args.start)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    missing = runner.missing_given()
    if missing:
        print(f"error: --from {args.start}: the outputs of earlier stages that it reads are missing: "
              f"{', '.join(missing)}", file=sys.stderr)
        return 2
    pending = runner.pending()
    if args.action == "plan":
        for stage in pending:
            print("more-ros " + " ".join(runner.argv(stage)))
        return 0
    print(f"[recipe] {len(recipe.stages) - len(pending)} of {len(recipe.stages)} stages done; "
          f"running {len(pending)}", file=sys.stderr)
    for stage in recipe.stages:  # in order: a stage may depend on one redone before it
        if not runner.done(stage):
            runner.run_stage(stage)
    if args.ship and recipe.ship:
        source = runner.marker(runner.by_name[recipe.ship])
        tmp = SHIPPED.with_suffix(".tmp")
        shutil.copyfile(source, tmp)
        tmp.replace(SHIPPED)
        print(f"[recipe] shipped {source} -> {SHIPPED}", file=sys.stderr)
    return 0
