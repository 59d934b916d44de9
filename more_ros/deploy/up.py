"""``more-ros up``: the node graph as separate OS processes, from one YAML file.

The launch-file equivalent for machines without the ROS 2 CLI (launch/more_ros.launch.py
is the one for a full ROS 2 install; both read config/graph.yaml). Every enabled node of
the graph runs as ``<executable> --ros-args --params-file F -p name:=value ...``; its
output comes back line by line, prefixed with ``[node_name]``.

Stopping: SIGINT (Ctrl-C), SIGTERM or SIGHUP stops every child (SIGINT, then after a
grace period SIGTERM, then SIGKILL) and exits 0. A child that exits on its own is
reported with its exit code, the others are stopped, and ``up`` exits 1. A config error
exits 2 before anything starts. Each child is also bound to ``up``'s life (Linux:
PR_SET_PDEATHSIG), so even a killed ``up`` leaves no node behind.

One thread does everything (a select loop over the children's pipes and a signal wakeup
pipe), so the signal handlers only record the signal, and fork + exec of the children
never races another thread.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import os
import selectors
import shlex
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from more_ros.config import ConfigError, config_path, load_yaml
from more_ros.node_main import NODES

SIM, VLA, RECORDER = "sim_node", "vla_node", "recorder_node"  # nodes that options of `up` address
NODE_KEYS = {"executable", "params_file", "parameters", "enabled"}
STOP_TIMEOUT_S = 5.0  # SIGINT grace period (--stop-timeout)
TERM_WAIT_S = 2.0  # then SIGTERM, and this long before SIGKILL
KILL_WAIT_S = 2.0
PUMP_PERIOD_S = 0.2  # the select timeout: how soon a child that closed its pipe but lives on is noticed
PR_SET_PDEATHSIG = 1

EPILOG = """\
example:
  more-ros up                                  # sim (go_to, seed 100000) + gait + vla
  more-ros instruct "go to the yellow cylinder" --task go_to --seed 100000   # another shell

  more-ros up --checkpoint runs/train/more/model.safetensors --record bags/run1 --domain-id 42
  more-ros up --no-vla --task crawl --seed 100003 --dry-run   # print the commands only

The graph file lists each node's executable, params file (config/*.yaml), extra
parameters (-p name:=value) and whether it is enabled; see config/graph.yaml.
Each child runs as:  EXE --ros-args --params-file FILE -p name:=value ...
Its stdout and stderr lines are printed prefixed with [node_name]; up's own with [up].

Ctrl-C (or SIGTERM) stops every node: SIGINT, after --stop-timeout SIGTERM, then SIGKILL;
a second Ctrl-C skips the wait. Exit status: 0 when stopped by a signal, 1 when a node
exited on its own (up names it and its exit code, and stops the others), 2 on a bad
config or option.
"""


class GraphError(ValueError):
    """A graph file or option that cannot give a runnable graph."""


@dataclass
class NodeSpec:
    name: str
    executable: str
    params_file: Path | None = None
    parameters: dict = field(default_factory=dict)
    enabled: bool = True


@dataclass
class Graph:
    path: Path
    nodes: dict[str, NodeSpec]
    env: dict[str, str] = field(default_factory=dict)

    def node(self, name: str, option: str) -> NodeSpec:
        if name not in self.nodes:
            raise GraphError(f"{option}: the graph {self.path} has no {name}")
        return self.nodes[name]


# ---------------------------------------------------------------- the graph file
def _check_value(where: str, value):
    scalar = (bool, int, float, str)
    if isinstance(value, scalar) or (isinstance(value, list) and value and all(isinstance(v, scalar) for v in value)):
        return value
    raise GraphError(f"{where}: {value!r} is not a scalar or a non-empty list of scalars")


def _params_file(where: str, value, graph_dir: Path) -> Path:
    path = Path(str(value)).expanduser()
    if path.is_absolute():
        if path.is_file():
            return path
    else:
        if (graph_dir / path).is_file():
            return (graph_dir / path).resolve()
        try:
            return config_path(str(path)).resolve()
        except ConfigError:
            pass
    raise GraphError(f"{where}: params file {str(value)!r} not found (looked next to the graph file and in config/)")


def load_graph(path: str | Path) -> Graph:
    """The graph file at ``path`` (see config/graph.yaml)."""
    path = Path(path)
    try:
        data = load_yaml(path)
    except ConfigError as exc:
        raise GraphError(str(exc)) from exc
    nodes, env = data.get("nodes"), data.get("env") or {}
    if not isinstance(nodes, dict) or not nodes:
        raise GraphError(f"{path}: expected a 'nodes:' mapping of node name -> entry")
    if not isinstance(env, dict):
        raise GraphError(f"{path}: 'env:' must be a mapping of variable -> value")
    specs = {}
    for name, entry in nodes.items():
        where = f"{path}: {name}"
        entry = entry or {}
        if not isinstance(entry, dict):
            raise GraphError(f"{where}: expected a mapping")
        unknown = set(entry) - NODE_KEYS
        if unknown:
            raise GraphError(f"{where}: unknown keys {sorted(unknown)} (known: {sorted(NODE_KEYS)})")
        parameters = entry.get("parameters") or {}
        if not isinstance(parameters, dict):
            raise GraphError(f"{where}: 'parameters:' must be a mapping of name -> value")
        enabled = entry.get("enabled", True)
        if not isinstance(enabled, bool):
            raise GraphError(f"{where}: 'enabled:' must be true or false")
        params_file = entry.get("params_file")
        specs[str(name)] = NodeSpec(
            name=str(name), executable=str(entry.get("executable") or name),
            params_file=_params_file(where, params_file, path.parent) if params_file else None,
            parameters={str(k): _check_value(f"{where}: parameter {k}", v) for k, v in parameters.items()},
            enabled=enabled)
    return Graph(path, specs, {str(k): str(v) for k, v in env.items()})


def apply_options(graph: Graph, args) -> None:
    """What the command-line options change in the graph."""
    if args.task is not None:
        graph.node(SIM, "--task").parameters["task"] = args.task
    if args.seed is not None:
        graph.node(SIM, "--seed").parameters["seed"] = int(args.seed)
    if args.no_vla:
        if args.checkpoint:
            raise GraphError("--checkpoint and --no-vla: the checkpoint is vla_node's")
        graph.node(VLA, "--no-vla").enabled = False
    if args.checkpoint:
        checkpoint = Path(args.checkpoint).expanduser()
        if not checkpoint.is_file():
            raise GraphError(f"--checkpoint: {checkpoint} is not a file")
        vla = graph.node(VLA, "--checkpoint")
        vla.enabled = True
        vla.parameters["checkpoint"] = str(checkpoint.resolve())
    if args.record:
        bag = Path(args.record).expanduser().resolve()
        if bag.exists():
            raise GraphError(f"--record: {bag} exists (the recorder never overwrites a bag)")
        recorder = graph.node(RECORDER, "--record")
        recorder.enabled = True
        recorder.parameters["bag_path"] = str(bag)


# ---------------------------------------------------------------- command lines
def param_text(value) -> str:
    """A parameter value as ``-p name:=TEXT`` needs it (ROS parses TEXT as YAML)."""
    if isinstance(value, str):
        try:
            plain = value != "" and yaml.safe_load(value) == value
        except yaml.YAMLError:
            plain = False
        return value if plain else json.dumps(value)  # a JSON string is a YAML string
    return json.dumps(value)  # bools, numbers and lists of them: JSON is YAML


def executable_argv(spec: NodeSpec) -> list[str]:
    """How to run ``spec.executable``: a path, a console script of this install, or its module."""
    exe = spec.executable
    if os.sep in exe:
        path = Path(exe).expanduser()
        if path.is_file() and os.access(path, os.X_OK):
            return [str(path)]
        raise GraphError(f"{spec.name}: executable {exe} is not an executable file")
    # beside this Python (a venv's bin/), else beside the running more-ros script (colcon's lib/more_ros/)
    for folder in dict.fromkeys((Path(sys.executable).parent, Path(sys.argv[0]).absolute().parent)):
        script = folder / exe
        if script.is_file() and os.access(script, os.X_OK):
            return [str(script)]
    if exe in NODES:  # an uninstalled source tree: the node modules have no __main__ block
        module, func = NODES[exe].split(":")
        return [sys.executable, "-c", f"import sys; from {module} import {func}; sys.exit({func}())"]
    raise GraphError(f"{spec.name}: no executable {exe!r} next to {sys.executable}, and it is not a node of "
                     f"this package ({', '.join(NODES)})")


def node_command(spec: NodeSpec) -> list[str]:
    ros = []
    if spec.params_file is not None:
        ros += ["--params-file", str(spec.params_file)]
    for name, value in spec.parameters.items():
        ros += ["-p", f"{name}:={param_text(value)}"]
    return executable_argv(spec) + (["--ros-args", *ros] if ros else [])


def child_env(graph: Graph, domain_id: int | None, colour: bool) -> dict[str, str]:
    env = dict(os.environ)
    for key, value in graph.env.items():
        env.setdefault(key, value)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"  # a pipe would otherwise hold a node's prints back
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "1"  # line-buffered ROS log lines
    if colour:  # the log colours survive the pipe when up itself prints to a terminal
        env.setdefault("RCUTILS_COLORIZED_OUTPUT", "1")
    return env


# ---------------------------------------------------------------- supervision
def _load_prctl():
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _load_prctl()


def _bind_to_parent(parent_pid: int):
    """A preexec_fn: the child is killed when ``up`` dies, however it dies."""
    def preexec():
        if _PRCTL is not None:
            # SIGKILL, not SIGTERM: with up gone, nobody would escalate for a node that hangs
            _PRCTL(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        if os.getppid() != parent_pid:  # up died before the prctl took hold
            os._exit(127)
    return preexec


def describe_exit(code: int | None) -> str:
    if code is None:
        return "no exit yet"
    if code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"code {code}"


class Child:
    def __init__(self, name: str, argv: list[str]):
        self.name, self.argv = name, argv
        self.proc: subprocess.Popen | None = None
        self.partial = b""
        self.open = False  # its output pipe is registered

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        try:  # the whole process group: the node and anything it started
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass
        except PermissionError:
            self.proc.send_signal(sig)


class Supervisor:
    def __init__(self, children: list[Child], env: dict[str, str], stop_timeout_s: float = STOP_TIMEOUT_S,
                 out=None):
        self.children = children
        self.env = env
        self.stop_timeout_s = stop_timeout_s
        self.out = out or sys.stdout
        self.signals: list[int] = []
        self.selector = selectors.DefaultSelector()
        self._wake_r = self._wake_w = None

    # -------------------------------------------------------- output
    def emit(self, name: str, line: str) -> None:
        if self.out is None:
            return
        try:
            self.out.write(f"[{name}] {line}\n")
            self.out.flush()
        except (OSError, ValueError):  # our reader went away (a closed pipe): keep supervising, silently
            self.out = None

    def say(self, line: str) -> None:
        self.emit("up", line)

    def _read(self, child: Child) -> None:
        try:
            data = os.read(child.proc.stdout.fileno(), 65536)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:  # EOF
            if child.partial:
                self.emit(child.name, child.partial.decode(errors="replace").rstrip("\r"))
                child.partial = b""
            self.selector.unregister(child.proc.stdout)
            child.open = False
            return
        *lines, child.partial = (child.partial + data).split(b"\n")
        for line in lines:
            self.emit(child.name, line.decode(errors="replace").rstrip("\r"))

    def pump(self, timeout: float) -> None:
        """Wait up to ``timeout`` for output or a signal; print what came."""
        for key, _ in self.selector.select(max(0.0, timeout)):
            if key.data is None:  # the signal wakeup pipe
                try:
                    while os.read(self._wake_r, 512):
                        pass
                except BlockingIOError:
                    pass
            else:
                self._read(key.data)

    def drain(self) -> None:
        """Print whatever the children already wrote (without waiting for more)."""
        for _ in range(1000):
            if not any(c.open for c in self.children):
                return
            ready = self.selector.select(0)
            if not any(key.data is not None for key, _ in ready):
                return
            for key, _ in ready:
                if key.data is not None:
                    self._read(key.data)

    # -------------------------------------------------------- lifecycle
    def _on_signal(self, signum, _frame) -> None:
        self.signals.append(signum)  # nothing else here: the loop acts on it

    def start(self, child: Child) -> None:
        child.proc = subprocess.Popen(child.argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, env=self.env, start_new_session=True,
                                      preexec_fn=_bind_to_parent(os.getpid()))
        os.set_blocking(child.proc.stdout.fileno(), False)
        self.selector.register(child.proc.stdout, selectors.EVENT_READ, child)
        child.open = True
        self.say(f"started {child.name} (pid {child.proc.pid}): {shlex.join(child.argv)}")

    def alive(self) -> list[Child]:
        return [c for c in self.children if c.alive()]

    def stop(self) -> None:
        """SIGINT every child still running, then SIGTERM, then SIGKILL, each after its wait."""
        seen = len(self.signals)
        stages = ((signal.SIGINT, self.stop_timeout_s), (signal.SIGTERM, TERM_WAIT_S),
                  (signal.SIGKILL, KILL_WAIT_S))
        for sig, wait_s in stages:
            alive = self.alive()
            if not alive:
                break
            if sig != signal.SIGINT:
                self.say(f"still running: {', '.join(c.name for c in alive)}; sending {sig.name}")
            for child in alive:
                child.signal(sig)
            deadline = time.monotonic() + wait_s
            while self.alive() and time.monotonic() < deadline:
                self.pump(min(0.1, deadline - time.monotonic()))
                if len(self.signals) > seen:
                    seen = len(self.signals)
                    self.say("signalled again: not waiting any longer")
                    break
        self.drain()

    def restart(self, child: Child) -> None:
        """Start a child that exited again (for a caller that keeps the graph going, e.g. a soak)."""
        if child.alive():
            raise RuntimeError(f"{child.name} is still running")
        if child.proc is not None:
            self.drain()
            if child.open:  # exited, but its pipe has not reached EOF yet (a grandchild holds it)
                self.selector.unregister(child.proc.stdout)
                child.open = False
            child.proc.stdout.close()
            child.partial = b""
        self.start(child)

    def open(self) -> None:
        """Take over SIGINT / SIGTERM / SIGHUP (they only set ``signals``) until :meth:`close`.

        :meth:`run` brackets its loop with these two; a caller with a loop of its own
        (start / pump / restart / stop) does the same.
        """
        handled = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
        self._previous = {s: signal.signal(s, self._on_signal) for s in handled}
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._previous_wakeup = signal.set_wakeup_fd(self._wake_w, warn_on_full_buffer=False)
        self.selector.register(self._wake_r, selectors.EVENT_READ, None)

    def close(self) -> None:
        """SIGKILL whatever still runs, reap every child, give the signals back."""
        for child in self.children:  # only alive here after an error of the caller itself
            if child.alive():
                child.signal(signal.SIGKILL)
            if child.proc is not None:
                child.proc.wait()
                child.proc.stdout.close()
        signal.set_wakeup_fd(self._previous_wakeup)
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self.selector.close()
        os.close(self._wake_r)
        os.close(self._wake_w)

    def run(self) -> int:
        self.open()
        try:
            return self._supervise()
        finally:
            self.close()

    def _supervise(self) -> int:
        for child in self.children:
            if self.signals:
                break
            try:
                self.start(child)
            except OSError as exc:
                self.say(f"cannot start {child.name}: {exc}; stopping the others")
                self.stop()
                return 1
        if not self.signals:
            count = len(self.children)
            self.say(f"{count} node{'s' if count != 1 else ''} running; Ctrl-C stops them all")
        while True:
            if self.signals:
                self.say(f"{signal.Signals(self.signals[0]).name}: stopping "
                         f"{', '.join(c.name for c in self.alive()) or 'nothing'}")
                self.stop()
                self.summary()
                return 0
            exited = [c for c in self.children if c.proc.poll() is not None]
            if exited:
                self.drain()
                for child in exited:
                    self.say(f"{child.name} exited on its own with {describe_exit(child.proc.returncode)}")
                others = self.alive()
                if others:
                    self.say(f"stopping {', '.join(c.name for c in others)}")
                self.stop()
                self.summary()
                return 1
            self.pump(PUMP_PERIOD_S)

    def summary(self) -> None:
        self.say("stopped: " + ", ".join(f"{c.name} ({describe_exit(c.proc.returncode)})"
                                         for c in self.children if c.proc is not None))


# ---------------------------------------------------------------- the command
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Start the node graph (sim_node, gait_controller_node, vla_node; recorder_node with\n"
                          "--record) as separate processes from one YAML file, and stop them together.")
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--config", default=None, metavar="GRAPH_YAML",
                        help="the graph file (default: config/graph.yaml)")
    parser.add_argument("--checkpoint", default=None, metavar="PATH",
                        help="MoRE checkpoint for vla_node (its checkpoint parameter; default: the shipped one)")
    parser.add_argument("--task", default=None,
                        help="sim_node's task scene: go_to, go_avoid, go_through, crawl, distinguish, unload, "
                             "or '' for the empty arena (default: the graph file's, go_to)")
    parser.add_argument("--seed", type=int, default=None, help="sim_node's scene seed (default: the graph file's, "
                                                                "100000)")
    parser.add_argument("--record", default=None, metavar="BAG_DIR",
                        help="also start recorder_node, writing a rosbag2 (MCAP) bag to BAG_DIR (must not exist)")
    parser.add_argument("--domain-id", type=int, default=None, metavar="N",
                        help="ROS_DOMAIN_ID for the nodes (default: the inherited environment's)")
    parser.add_argument("--no-vla", action="store_true", help="leave vla_node out (drive /more/command yourself)")
    parser.add_argument("--stop-timeout", type=float, default=STOP_TIMEOUT_S, metavar="SECONDS",
                        help=f"how long stopping waits after SIGINT before SIGTERM (default {STOP_TIMEOUT_S:g})")
    parser.add_argument("--dry-run", action="store_true", help="print each node's command line and exit")


def build(args) -> tuple[Graph, list[Child]]:
    graph = load_graph(args.config if args.config else config_path("graph.yaml"))
    apply_options(graph, args)
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise GraphError(f"--domain-id: {args.domain_id} is not in 0..232")
    children = [Child(spec.name, node_command(spec)) for spec in graph.nodes.values() if spec.enabled]
    if not children:
        raise GraphError(f"{graph.path}: no node is enabled")
    return graph, children


def run(args) -> int:
    try:
        graph, children = build(args)
    except (GraphError, ConfigError) as exc:
        print(f"more-ros up: error: {exc}", file=sys.stderr)
        return 2
    if args.dry_run:
        if args.domain_id is not None:
            print(f"# ROS_DOMAIN_ID={args.domain_id}")
        for child in children:
            print(f"# {child.name}\n{shlex.join(child.argv)}")
        return 0
    env = child_env(graph, args.domain_id, colour=sys.stdout.isatty())
    domain = env.get("ROS_DOMAIN_ID", "unset (0)")
    print(f"[up] graph {graph.path}: {', '.join(c.name for c in children)} (ROS_DOMAIN_ID {domain})", flush=True)
    return Supervisor(children, env, args.stop_timeout).run()
