"""``more-ros table2``: the paper's Table II (the ablation) from a finished ablation recipe.

    more-ros recipe run config/ablation.yaml      # train and evaluate every row (`make ablation`)
    more-ros table2 --recipe config/ablation.yaml --out docs/results

The recipe's ``table.rows`` names each row's train stage; the row's figures are the recipe's eval
stages of that stage's model, one per suite. Writes ``table2.json`` (rows -> suite -> average,
standard error, tasks; steps and frames trained), ``table2.png`` (bars per row and suite) and
``table2.md``, and prints the markdown.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import textwrap
from pathlib import Path

from more_ros.config import ConfigError, find, load_params
from more_ros.eval import EVAL_SEED_BASE, TASK_ORDER
from more_ros.eval.media import save_figure
from more_ros.model import checkpoint as ckpt
from more_ros.recipe import SECTION, Recipe, Runner

# The paper's Table II (its simulator, 25 episodes per task), for the figure's reference line.
PAPER_AVERAGE = {"more": 0.60, "wo_rl": 0.51, "wo_moe": 0.48, "wo_suboptimal": 0.56, "quart_like": 0.44}


def standard_error(rate: float, episodes: int) -> float:
    return math.sqrt(max(rate * (1.0 - rate), 0.0) / episodes) if episodes else float("nan")


def collect_rows(recipe_path: str | Path, runner: Runner) -> dict:
    """Row name -> {label, config, objective, steps, frames, <suite>: {...}} for every finished row."""
    table = load_params(find(recipe_path), SECTION).get("table") or {}
    rows_spec = table.get("rows")
    if not isinstance(rows_spec, dict) or not rows_spec:
        raise ConfigError(f"{recipe_path}: recipe.table.rows: expected a mapping of row name -> train stage")
    labels = table.get("labels") or {}
    rows = {}
    for row, stage_name in rows_spec.items():
        stage = runner.by_name.get(stage_name)
        if stage is None or stage.kind != "train":
            raise ConfigError(f"{recipe_path}: table row {row!r}: {stage_name!r} is not a train stage")
        model = runner.marker(stage)
        entry = {"label": labels.get(row, row), "stage": stage_name, "config": stage.spec["config"],
                 "set": stage.spec.get("set") or {}}
        if model.exists():
            _, meta, _ = ckpt.header(model)
            extra = json.loads(meta.get("extra") or "{}")
            train = extra.get("train", {})
            entry.update(steps=int(meta.get("step", 0)), frames=int(extra.get("frames", 0)),
                         objective=train.get("objective"), variant=train.get("variant"),
                         data_filter=train.get("data_filter"))
        diag = last_diagnostics(runner.output(stage) / "metrics.csv")
        if diag:
            entry["diagnostics"] = diag
        for ev in table_evals(runner.recipe, stage_name):
            path = runner.marker(ev)
            if not path.exists():
                continue
            result = json.loads(path.read_text())
            n = sum(t["episodes"] for t in result["tasks"].values())
            entry[result["suite"]] = {
                "average": result["average"], "se": standard_error(result["average"], n), "episodes": n,
                "tasks": {t: result["tasks"][t]["success_rate"] for t in TASK_ORDER if t in result["tasks"]},
                "eval": str(path)}
        rows[row] = entry
    return rows


def table_evals(recipe, stage_name: str) -> list:
    """The eval stages of a train stage's model that the table reports: the evaluation seeds'.
    An eval with its own ``seed_base`` is a selection among candidates, kept out of the table."""
    return [s for s in recipe.stages
            if s.kind == "eval" and s.spec["checkpoint"] == stage_name and "seed_base" not in s.spec]


DIAGNOSTICS = ("diag_agree", "diag_agree_vx", "diag_agree_wz", "diag_q_mc_spearman", "diag_action_gap_median",
               "diag_q_success", "diag_q_failure")


def last_diagnostics(metrics_csv: Path) -> dict:
    """The run's last Q diagnostics (more_ros.rl.diagnostics) from its metrics.csv; {} without any."""
    if not metrics_csv.is_file():
        return {}
    with metrics_csv.open() as f:
        rows = [r for r in csv.DictReader(f) if r.get("diag_agree")]
    if not rows:
        return {}
    last = rows[-1]
    return {"step": int(last["step"]), **{k.removeprefix("diag_"): float(last[k]) for k in DIAGNOSTICS if last.get(k)}}


def keep_unrun_rows(rows: dict, previous_json: Path) -> list[str]:
    """Rows trained and evaluated nowhere under this runs folder take their entry from an earlier
    table2.json; returns their names. A row that has any run here is left as collected."""
    if not previous_json.is_file():
        raise ConfigError(f"--update: {previous_json} does not exist")
    try:
        previous = json.loads(previous_json.read_text())["rows"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"--update: {previous_json} is not a table2.json ({exc})") from exc
    kept = []
    for name, entry in rows.items():
        unrun = "steps" not in entry and not any(isinstance(v, dict) and "average" in v for v in entry.values())
        if unrun and name in previous:
            rows[name] = previous[name]
            kept.append(name)
    return kept


def markdown(rows: dict, suites: list[str]) -> str:
    tasks = [t for t in TASK_ORDER if any(t in r.get(s, {}).get("tasks", {}) for r in rows.values() for s in suites)]
    head = "| row | suite | " + " | ".join(tasks) + " | average (SE) | steps | frames |"
    lines = [head, "|" + "---|" * (len(tasks) + 5)]
    for r in rows.values():
        for s in suites:
            res = r.get(s)
            if res is None:
                lines.append(f"| {r['label']} | {s} | " + " | ".join("-" for _ in tasks) + " | not run | "
                             f"{r.get('steps', '-')} | {r.get('frames', '-')} |")
                continue
            cells = " | ".join(f"{res['tasks'][t]:.2f}" if t in res["tasks"] else "-" for t in tasks)
            lines.append(f"| {r['label']} | {s} | {cells} | **{res['average']:.3f}** ({res['se']:.3f}) | "
                         f"{r.get('steps', '-')} | {r.get('frames', '-')} |")
    diag = [(r["label"], r["diagnostics"]) for r in rows.values() if r.get("diagnostics")]
    if diag:
        names = [k.removeprefix("diag_") for k in DIAGNOSTICS]
        lines += ["", "| row (Q diagnostics, held-out episodes, last step) | " + " | ".join(names) + " |",
                  "|" + "---|" * (len(names) + 1)]
        lines += [f"| {label} | " + " | ".join(f"{d[n]:.3f}" if n in d else "-" for n in names) + " |"
                  for label, d in diag]
    return "\n".join(lines)


def differences(rows: dict, suites: list[str], reference: str = "more") -> dict:
    """Reference row minus each other row, per suite, with the standard error of the difference
    (the two averages' errors combined as independent: conservative for the same scenes)."""
    ref = rows.get(reference, {})
    out = {}
    for name, r in rows.items():
        if name == reference:
            continue
        for s in suites:
            if s in ref and s in r:
                d = ref[s]["average"] - r[s]["average"]
                out.setdefault(name, {})[s] = {"difference": d, "se": math.hypot(ref[s]["se"], r[s]["se"])}
    return out


def plot(rows: dict, suites: list[str], path: Path) -> Path:
    import matplotlib  # heavy: only the figure needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after use("Agg"): no display needed

    names = list(rows)
    fig, ax = plt.subplots(figsize=(max(8.0, 1.15 * len(names)), 3.6))
    width = 0.8 / max(len(suites), 1)
    colours = ("tab:blue", "tab:orange", "tab:green")
    for k, s in enumerate(suites):
        xs = [i + (k - (len(suites) - 1) / 2) * width for i in range(len(names))]
        values = [rows[n].get(s, {}).get("average", 0.0) for n in names]
        errors = [rows[n].get(s, {}).get("se", 0.0) for n in names]
        ax.bar(xs, values, width, yerr=errors, capsize=3, color=colours[k % len(colours)], label=f"suite_{s}")
        for x, v, e, n in zip(xs, values, errors, names):
            ax.text(x, v + e + 0.02, f"{v:.2f}" if s in rows[n] else "not run", ha="center", fontsize=7)
    for i, n in enumerate(names):
        if n in PAPER_AVERAGE:
            ax.plot([i - 0.4, i + 0.4], [PAPER_AVERAGE[n]] * 2, "k--", lw=1,
                    label="the paper (its simulator)" if i == 0 else None)
    ax.set_xticks(range(len(names)), [textwrap.fill(rows[n]["label"], 14) for n in names], fontsize=8)
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("success rate (25 episodes per task)")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("Table II ablation in our simulator (bars: mean; whiskers: one standard error)", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, path, dpi=120)


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--recipe", default="ablation.yaml", help="the ablation recipe (default config/ablation.yaml)")
    parser.add_argument("--data-dir", default="runs/data", help="as given to `more-ros recipe run`")
    parser.add_argument("--runs-dir", default="runs/train", help="as given to `more-ros recipe run`")
    parser.add_argument("--eval-dir", default="runs/eval", help="as given to `more-ros recipe run`")
    parser.add_argument("--out", default="docs/results", help="folder for table2.json, table2.png, table2.md")
    parser.add_argument("--update", action="store_true",
                        help="rows with no run under --runs-dir keep their figures from the existing "
                             "<out>/table2.json (a row added to a finished ablation, run on another machine)")


def run(args) -> int:
    try:
        recipe = Recipe.load(args.recipe)
        runner = Runner(recipe, args.data_dir, args.runs_dir, eval_dir=args.eval_dir)
        rows = collect_rows(args.recipe, runner)
        out = Path(args.out)
        if args.update:
            kept = keep_unrun_rows(rows, out / "table2.json")
            print(f"kept from {out / 'table2.json'}: {', '.join(kept) or 'no row'}", file=sys.stderr)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    suites = sorted({s for r in rows.values() for s, v in r.items() if isinstance(v, dict) and "average" in v},
                    key=lambda s: (s != "train", s))
    out.mkdir(parents=True, exist_ok=True)
    per_task = sorted({r[s]["episodes"] // max(len(r[s]["tasks"]), 1) for r in rows.values() for s in suites
                       if s in r})
    result = {"rows": rows,
              "differences_from_more": differences(rows, suites),
              "episodes_per_task": per_task[0] if len(per_task) == 1 else per_task,
              "seeds": f"scene seeds {EVAL_SEED_BASE} + 0..episodes_per_task-1 per task "
                       "(evaluation seeds, never in the training data); every row trained with seed 0",
              "command": "make ablation"}
    table = markdown(rows, suites)
    _atomic_text(out / "table2.json", json.dumps(result, indent=2) + "\n")
    _atomic_text(out / "table2.md", table + "\n")
    plot(rows, suites, out / "table2.png")
    print(table)
    print(f"wrote {out / 'table2.json'}, {out / 'table2.md'} and {out / 'table2.png'}", file=sys.stderr)
    return 0
