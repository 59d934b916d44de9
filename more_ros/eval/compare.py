"""``more-ros compare A B``: two evaluations of the same episodes, episode by episode.

    more-ros eval --direct --seed-base 200000 --out runs/eval/a --checkpoint a.safetensors
    more-ros eval --direct --seed-base 200000 --out runs/eval/b --checkpoint b.safetensors
    more-ros compare runs/eval/a runs/eval/b

Two checkpoints run on the same scenes (task and seed) fail and succeed on many of the same
episodes, so their difference is measured on pairs: per task and overall, the successes of A
and of B, the episodes B won and lost against A, B - A with the standard error of a paired
difference (smaller than that of two independent rates), and how the failure kinds
(more_ros.eval.ending) moved. Episodes in only one of the two are left out and counted.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path

from more_ros.eval import task_rank


class CompareError(ValueError):
    pass


def load(path: str | Path) -> dict:
    """An eval.json (or the folder that holds one); refused by name when it is not one."""
    path = Path(path)
    path = path / "eval.json" if path.is_dir() else path
    try:
        result = json.loads(path.read_text())
        if not all({"task", "seed", "success"} <= set(e) for e in result["episodes"]):
            raise KeyError("an episode row without task, seed or success")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CompareError(f"{path}: not an eval.json of more-ros eval ({type(exc).__name__}: {exc})") from None
    return result


def paired(a: list[bool], b: list[bool]) -> dict:
    """Successes of each, B's wins and losses, and B - A with its paired standard error."""
    n = len(a)
    d = [int(y) - int(x) for x, y in zip(a, b)]
    mean = sum(d) / n if n else 0.0
    se = math.sqrt(sum((v - mean) ** 2 for v in d) / (n - 1) / n) if n > 1 else 0.0
    return {"episodes": n, "a": sum(a) / n if n else 0.0, "b": sum(b) / n if n else 0.0,
            "won": d.count(1), "lost": d.count(-1), "difference": mean, "se": se}


def compare(a: dict, b: dict) -> dict:
    key = lambda e: (e["task"], e["seed"])  # noqa: E731
    rows_a, rows_b = {key(e): e for e in a["episodes"]}, {key(e): e for e in b["episodes"]}
    common = [k for k in rows_a if k in rows_b]
    if not common:
        raise CompareError("the two evaluations share no episode (task and seed): run them on the same "
                           "suite, --seed-base and --episodes")
    tasks = sorted({t for t, _ in common}, key=task_rank)
    out = {"a": a.get("checkpoint"), "b": b.get("checkpoint"), "suite": (a.get("suite"), b.get("suite")),
           "left_out": len(rows_a) + len(rows_b) - 2 * len(common), "tasks": {}}
    for task in tasks:
        mine = [k for k in common if k[0] == task]
        out["tasks"][task] = paired([rows_a[k]["success"] for k in mine], [rows_b[k]["success"] for k in mine])
    out["overall"] = paired([rows_a[k]["success"] for k in common], [rows_b[k]["success"] for k in common])
    kinds_a = Counter(rows_a[k].get("failure") for k in common if not rows_a[k]["success"])
    kinds_b = Counter(rows_b[k].get("failure") for k in common if not rows_b[k]["success"])
    names = sorted(set(kinds_a) | set(kinds_b), key=lambda k: (-(kinds_a[k] + kinds_b[k]), str(k)))
    out["failures"] = {str(k or "unknown (an eval.json from before failure kinds)"): [kinds_a[k], kinds_b[k]]
                       for k in names}
    return out


def markdown(result: dict) -> str:
    lines = [f"A: {result['a']}", f"B: {result['b']}", "",
             "| task | episodes | A | B | B won | B lost | B - A (paired SE) |", "|---|---|---|---|---|---|---|"]
    for name, r in [*result["tasks"].items(), ("overall", result["overall"])]:
        lines.append(f"| {name} | {r['episodes']} | {r['a']:.3f} | {r['b']:.3f} | {r['won']} | {r['lost']} | "
                     f"{r['difference']:+.3f} ({r['se']:.3f}) |")
    if result["failures"]:
        lines += ["", "| failure kind | A | B |", "|---|---|---|"]
        lines += [f"| {kind} | {na} | {nb} |" for kind, (na, nb) in result["failures"].items()]
    if result["left_out"]:
        lines += ["", f"{result['left_out']} episodes are in only one of the two and are left out."]
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("a", help="the first evaluation: an eval.json or its folder")
    parser.add_argument("b", help="the second evaluation, on the same episodes (suite, --seed-base, --episodes)")
    parser.add_argument("--json", action="store_true", help="print the comparison as JSON")


def run(args) -> int:
    try:
        result = compare(load(args.a), load(args.b))
    except CompareError as exc:
        print(f"more-ros compare: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2) if args.json else markdown(result))
    return 0
