"""``more-ros``: one command line over the core libraries.

Each sub-command lives in its own module, imported only when it runs (so
``more-ros --help`` does not pay for torch or MuJoCo). A module exposes
``add_arguments(parser)`` and ``run(args) -> int``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "collect": ("more_ros.collect.cli", "run experts and sub-optimal policies, record rosbag2 (MCAP)"),
    "bag2dataset": ("more_ros.data.convert", "convert rosbag2 runs into a LeRobot-v3-layout dataset"),
    "dataset": ("more_ros.data.dataset", "inspect a converted dataset (more-ros dataset info DIR)"),
    "train": ("more_ros.rl.trainer", "train MoRE (offline RL / IL / ablations) from a dataset"),
    "critic": ("more_ros.rl.feature_critic",
               "fit a critic on a trained policy's frozen features (IQL); write every frame's advantage"),
    "eval": ("more_ros.eval.runner", "evaluate a checkpoint on a task suite, through the node graph"),
    "compare": ("more_ros.eval.compare", "two evaluations of the same episodes, episode by episode"),
    "probe": ("more_ros.eval.probe", "does the policy turn towards the object its instruction names?"),
    "demo": ("more_ros.demo", "run the node graph on one instruction, write video and plots"),
    "up": ("more_ros.deploy.up", "start the node graph as processes (config/graph.yaml); Ctrl-C stops all"),
    "instruct": ("more_ros.deploy.instruct", "send the running graph an instruction, follow /task/status"),
    "read": ("more_ros.model.normalise", "how vla_node reads an instruction: what the model is given, and why"),
    "recipe": ("more_ros.recipe", "run a training recipe (config/recipe.yaml: make checkpoint), resumably"),
    "table2": ("more_ros.eval.table2", "the paper's Table II from the ablation recipe's runs (make ablation)"),
}

# more-ros bench NAME -> module
BENCHES: dict[str, tuple[str, str]] = {
    "sim": ("more_ros.bench.sim", "physics steps/s and camera render time"),
    "gait": ("more_ros.bench.gait", "gait controller tick time and command tracking"),
    "vla": ("more_ros.bench.vla", "MoRE action latency against the roofline, KV cache, MoE, training speed"),
    "convert": ("more_ros.bench.convert", "bag-to-dataset conversion speed"),
    "late": ("more_ros.bench.late", "falls when the gait controller's torques arrive late (real-time timing)"),
    "soak": ("more_ros.bench.soak", "the deployed graph for minutes: falls, restarts, RSS growth, command age"),
    "fuyu8b": ("more_ros.bench.fuyu8b",
               "the fuyu-8b-shaped MoRE on a CUDA GPU: a training step, ms per action, memory"),
}


def _dispatch(table: dict[str, tuple[str, str]], name: str, argv: list[str], prog: str) -> int:
    module = importlib.import_module(table[name][0])
    parser = argparse.ArgumentParser(prog=prog, description=table[name][1])
    module.add_arguments(parser)
    return int(module.run(parser.parse_args(argv)) or 0)


def _usage(table: dict[str, tuple[str, str]], prog: str, what: str) -> str:
    rows = "\n".join(f"  {name:<12} {help_}" for name, (_, help_) in table.items())
    return (f"usage: {prog} {{{','.join(table)}}} ...\n\n{what}:\n{rows}\n\n"
            f"Run '{prog} NAME --help' for the options of one.")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    top = dict(COMMANDS, bench=("", "benchmarks, each printing one JSON object with --json"))
    if not argv or argv[0] in ("-h", "--help"):
        print("more-ros: train, evaluate and deploy MoRE on a simulated Unitree Go2.\n")
        print(_usage(top, "more-ros", "commands"))
        return 0
    name, rest = argv[0], argv[1:]
    if name == "bench":
        if not rest or rest[0] in ("-h", "--help") or rest[0] not in BENCHES:
            print(_usage(BENCHES, "more-ros bench", "benchmarks"))
            return 0 if not rest or rest[0] in ("-h", "--help") else 2
        return _dispatch(BENCHES, rest[0], rest[1:], f"more-ros bench {rest[0]}")
    if name not in COMMANDS:
        print(f"more-ros: unknown command {name!r}\n\n" + _usage(top, "more-ros", "commands"), file=sys.stderr)
        return 2
    return _dispatch(COMMANDS, name, rest, f"more-ros {name}")


if __name__ == "__main__":
    sys.exit(main())
