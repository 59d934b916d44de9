"""The package's shape: imports go one way, the core needs no rclpy, sim_bridge stands on the leaves only.

Read from the source with ``ast`` (nothing is imported), so a new cycle or a stray rclpy import
fails here with the modules named, before it breaks an install.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("more_ros", "sim_bridge")
# The ROS layer: nodes and what runs them. Every other module is core and must not reach rclpy.
ROS_LAYER = ("more_ros.nodes", "more_ros.node_main", "more_ros.deploy", "more_ros.demo", "more_ros.eval.runner",
             "more_ros.eval.graph_episode", "more_ros.collect.through_ros", "more_ros.bench.gait",
             "sim_bridge.sim_node", "more_ros.collect.cli", "more_ros.bench.soak",
             "more_ros.bench.vla")  # collect.cli, bench.vla: only --through-ros and --graph start nodes
# What sim_bridge may use of more_ros: the leaf modules, never training, data or evaluation.
SIM_BRIDGE_MAY_USE = {"more_ros", "more_ros.command", "more_ros.go2", "more_ros.geometry", "more_ros.glyphs",
                      "more_ros.msgs", "more_ros.faults", "more_ros.config", "more_ros.topics", "more_ros.node_main"}


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module an import name lands in (a symbol's module, a package's __init__)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str) -> list[tuple[str, bool, ast.AST]]:
    """(imported name, inside a function?, node) for every import statement of ``module``."""
    path = MODULES[module]
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    local = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
             for n in ast.walk(f)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, id(node) in local, node) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            # `from pkg import mod` imports the module pkg.mod; `from mod import symbol`, the module mod
            for alias in node.names:
                target = f"{base}.{alias.name}"
                found.append((target if target in MODULES else base, id(node) in local, node))
    return found


def _edges() -> dict[str, set[str]]:
    edges = {}
    for module in MODULES:
        targets = {_resolve(name) for name, _, _ in _imports(module)}
        edges[module] = {t for t in targets if t and t != module and not module.startswith(t + ".")}
    return edges


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        state[node] = 2
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def _in(module: str, prefixes) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def test_module_imports_form_a_dag():
    assert _cycle(_edges()) is None


def test_subpackage_imports_form_a_dag():
    def unit(module):  # more_ros.data.convert -> more_ros.data; more_ros.command stays itself
        parts = module.split(".")
        return ".".join(parts[:2])

    graph: dict[str, set[str]] = {}
    for module, targets in _edges().items():
        graph.setdefault(unit(module), set()).update(unit(t) for t in targets if unit(t) != unit(module))
    graph["more_ros"] = set()  # the top-level __init__ holds only the version
    assert _cycle(graph) is None


def test_the_core_never_reaches_rclpy():
    offenders = []
    for module in MODULES:
        if _in(module, ROS_LAYER):
            continue
        for name, _, _ in _imports(module):
            if name.split(".")[0] == "rclpy" or _in(_resolve(name) or "", ROS_LAYER):
                offenders.append(f"{module} imports {name}")
    assert offenders == []


def test_sim_bridge_uses_only_the_leaves_of_more_ros():
    used = {t for m, targets in _edges().items() if m.startswith("sim_bridge") for t in targets
            if t.startswith("more_ros")}
    assert used <= SIM_BRIDGE_MAY_USE, sorted(used - SIM_BRIDGE_MAY_USE)


def _explained(lines: list[str], index: int) -> bool:
    """A comment on the import's line, or in the block of imports (and blank lines) it ends."""
    while index >= 0:
        line = lines[index].strip()
        if "#" in line:
            return True
        if line and not line.startswith(("import ", "from ", ")")) and not line.endswith((",", "(")):
            return False
        index -= 1
    return False


def test_every_function_local_import_says_why():
    # Local imports are for optional or heavy dependencies only, and each carries a comment on its
    # line or the line above saying so.
    missing = []
    for module, path in MODULES.items():
        lines = path.read_text().splitlines()
        for name, local, node in _imports(module):
            if not local:
                continue
            if not _explained(lines, node.lineno - 1):
                missing.append(f"{path.relative_to(ROOT)}:{node.lineno}: {name}")
    assert sorted(set(missing)) == []


@pytest.mark.parametrize("cycle, expected", [
    ({"a": {"b"}, "b": {"a"}}, ["a", "b", "a"]), ({"a": {"b"}, "b": set()}, None)])
def test_the_cycle_finder_finds_cycles(cycle, expected):
    assert _cycle(cycle) == expected
