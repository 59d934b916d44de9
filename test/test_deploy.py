"""`more-ros up` and `more-ros instruct` as real processes over DDS, and the launch file's graph.

Every process joins a DDS domain of this test process's own (150-199), so nothing else on the
machine is heard; each test stops what it started and checks that no node survives it.
"""
import argparse
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import pytest
import yaml

from more_ros import topics
from more_ros.deploy import up

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parent.parent
DOMAIN = 150 + os.getpid() % 50
CLI = [sys.executable, "-m", "more_ros.cli"]
STARTED = re.compile(r"^\[up\] started (\S+) \(pid (\d+)\)")


class Output:
    """A child's stdout, read line by line on a thread (so its pipe never fills)."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self.changed = threading.Condition()
        self.thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self.thread.start()

    def _read(self, stream):
        for line in stream:
            with self.changed:
                self.lines.append(line.rstrip("\n"))
                self.changed.notify_all()

    def wait_for(self, pattern: str, timeout_s: float) -> bool:
        with self.changed:
            return self.changed.wait_for(lambda: any(re.search(pattern, ln) for ln in self.lines), timeout_s)

    @property
    def text(self) -> str:
        self.thread.join(timeout=5)
        return "\n".join(self.lines)

    def pids(self) -> dict[str, int]:
        return {m[1]: int(m[2]) for m in map(STARTED.match, list(self.lines)) if m}


def start_up(*args) -> tuple[subprocess.Popen, Output]:
    proc = subprocess.Popen([*CLI, "up", "--domain-id", str(DOMAIN), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    return proc, Output(proc.stdout)


def gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return True
    return state == "Z"  # exited, only not yet reaped by whoever adopted it


def assert_all_gone(pids, timeout_s: float = 3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not all(gone(p) for p in pids):
        time.sleep(0.05)  # the kernel has no event for another process's exit to wait on
    assert [p for p in pids if not gone(p)] == []


def exit_code(proc: subprocess.Popen, timeout_s: float) -> int:
    """`up`'s exit status within ``timeout_s`` (killed, and the wait's error raised, if it does not exit)."""
    try:
        return proc.wait(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()


def stop_up(proc: subprocess.Popen, out: Output) -> str:
    """SIGINT `up`, expect exit 0 within a few seconds, and no child left."""
    pids = out.pids()
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    code = exit_code(proc, 10)
    text = out.text
    assert code == 0, text
    assert_all_gone(pids.values())
    return text


@pytest.fixture
def ros_node():
    """A node (with its executor) of a fresh rclpy context on the test's domain."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = Node("deploy_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    context.try_shutdown()


def spin_until(executor, predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


def run_instruct(executor, *args, timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    """`more-ros instruct ARGS`, spinning the test's own nodes meanwhile."""
    proc = subprocess.Popen([*CLI, "instruct", "--domain-id", str(DOMAIN), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    out, err = Output(proc.stdout), Output(proc.stderr)
    try:
        assert spin_until(executor, lambda: proc.poll() is not None, timeout_s), "instruct did not exit"
    finally:
        if proc.poll() is None:
            proc.kill()
    return subprocess.CompletedProcess(proc.args, proc.wait(), out.text, err.text)


# ------------------------------------------------------------------------ up
def test_up_runs_sim_and_gait_and_sigint_stops_every_node(ros_node):
    from sensor_msgs.msg import JointState

    from more_ros.nodes.gait_controller_node import RELIABLE

    node, executor = ros_node
    torques = []
    node.create_subscription(JointState, topics.JOINT_TORQUES, torques.append, RELIABLE)
    proc, out = start_up("--no-vla")  # the shipped graph: sim_node (real time, go_to) + gait_controller_node
    try:
        # the loop is closed: the controller answers the sim's joint states with torques
        assert spin_until(executor, lambda: len(torques) >= 10 or proc.poll() is not None, 20.0), out.lines
        assert proc.poll() is None, out.lines
        assert sorted(out.pids()) == ["gait_controller_node", "sim_node"]
        assert spin_until(executor, lambda: node.count_publishers(topics.TASK_STATUS) == 1, 5.0)
    finally:
        text = stop_up(proc, out)
    assert re.search(r"^\[sim_node\] .*reset task=go_to seed=100000", text, re.M), text
    assert "[up] stopped: sim_node (code 0), gait_controller_node (code 0)" in text


def test_up_names_a_node_that_exits_and_stops_the_others(tmp_path):
    graph = tmp_path / "graph.yaml"
    graph.write_text(yaml.safe_dump({"nodes": {
        "gait_controller_node": {"executable": "gait_controller_node", "params_file": "gait.yaml"},
        "sim_node": {"executable": "sim_node", "params_file": "sim.yaml", "parameters": {"mode": "warp"}},
    }}))
    proc, out = start_up("--config", str(graph))
    code = exit_code(proc, 20)
    text = out.text
    assert code == 1, text
    assert "[up] sim_node exited on its own with code 1" in text
    assert re.search(r"^\[sim_node\] .*'warp' is not 'lockstep' or 'realtime'", text, re.M), text
    assert_all_gone(out.pids().values())


def test_up_refuses_a_bad_graph_before_starting_anything(tmp_path):
    graph = tmp_path / "graph.yaml"
    graph.write_text("nodes:\n  sim_node: {executable: no_such_node}\n")
    done = subprocess.run([*CLI, "up", "--config", str(graph)], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and "no executable 'no_such_node'" in done.stderr
    assert "[up] started" not in done.stdout


def test_up_options_shape_the_command_lines(tmp_path, monkeypatch):
    checkpoint = tmp_path / "model.safetensors"
    checkpoint.write_bytes(b"")
    args = argparse.Namespace(config=None, checkpoint=str(checkpoint), task="", seed=7, record=str(tmp_path / "bag"),
                              no_vla=False, domain_id=None)
    _, children = up.build(args)
    commands = {c.name: c.argv for c in children}
    assert list(commands) == ["sim_node", "gait_controller_node", "vla_node", "recorder_node"]
    sim = commands["sim_node"]
    assert sim[0] == str(Path(sys.executable).parent / "sim_node")  # the venv's console script
    assert sim[1:3] == ["--ros-args", "--params-file"] and Path(sim[3]) == ROOT / "config" / "sim.yaml"
    assert {"mode:=realtime", 'task:=""', "seed:=7", "publish_instruction:=false"} <= set(sim)
    assert f"checkpoint:={checkpoint}" in commands["vla_node"]
    assert f"bag_path:={tmp_path / 'bag'}" in commands["recorder_node"]
    assert up.param_text("true") == '"true"' and up.param_text([0.5, 1.0]) == "[0.5, 1.0]"
    assert up.param_text("a: b") == '"a: b"'
    # without installed console scripts a node runs from its module (which has no __main__ block)
    monkeypatch.setattr(up.sys, "executable", str(tmp_path / "python"))
    monkeypatch.setattr(up.sys, "argv", [str(tmp_path / "more-ros")])
    argv = up.executable_argv(up.NodeSpec("vla_node", "vla_node"))
    assert argv[:2] == [str(tmp_path / "python"), "-c"] and "from more_ros.nodes.vla_node import main" in argv[2]


# ------------------------------------------------------------------------ instruct
def test_instruct_resets_the_sim_and_reports_the_outcome(ros_node, tmp_path):
    from std_msgs.msg import String

    node, executor = ros_node
    suite = yaml.safe_load((ROOT / "config" / "suite_train.yaml").read_text())
    tasks = suite["suite"]["ros__parameters"]["tasks"]
    tasks["go_to"]["time_limit_s"] = 1.0  # decided quickly: nobody walks (no controller here)
    suite["suite"]["ros__parameters"]["tasks"] = {"go_to": tasks["go_to"]}
    (tmp_path / "suite.yaml").write_text(yaml.safe_dump(suite))
    (tmp_path / "graph.yaml").write_text(yaml.safe_dump({"nodes": {"sim_node": {
        "executable": "sim_node", "params_file": "sim.yaml",
        "parameters": {"mode": "realtime", "task": "", "image_width": 32, "image_height": 32,
                       "suite": str(tmp_path / "suite.yaml"), "publish_instruction": False}}}}))
    heard = []  # stands in for vla_node
    node.create_subscription(String, topics.INSTRUCTION, lambda m: heard.append(m.data), 10)
    proc, out = start_up("--config", str(tmp_path / "graph.yaml"))
    try:
        done = run_instruct(executor, "walk over to the red ball", "--task", "go_to", "--seed", "7",
                            "--timeout", "25")
        assert proc.poll() is None, out.lines
    finally:
        stop_up(proc, out)
    assert done.returncode == 1, (done.stdout, done.stderr)
    lines = done.stdout.splitlines()
    assert lines[0].startswith("reset: task go_to seed 7 (the scene's own instruction: ")
    assert lines[1] == "instruction 'walk over to the red ball' -> /instruction (1 subscriber)"
    assert re.fullmatch(r"\[ +\d+\.\d\d s\] running", lines[2])
    assert re.fullmatch(r"\[ +\d+\.\d\d s\] failure: (time limit 1 s|fell)", lines[3])
    assert re.match(r"result: FAILURE \((time limit 1 s|fell)\) after \d+\.\d s sim time", lines[4])
    assert heard == ["walk over to the red ball"]


def test_instruct_follows_a_status_to_success_and_prints_json(ros_node):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    node, executor = ros_node
    status = {"task": "go_to", "seed": 3, "instruction": "", "phase": "running", "success": False, "reason": "",
              "time_s": 0.0}
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(String, topics.TASK_STATUS, reliable)

    def on_instruction(msg):  # a scene that is reached at once
        status.update(instruction=msg.data, phase="success", success=True, reason="reached the red ball")

    def tick():
        status["time_s"] += 0.2
        pub.publish(String(data=json.dumps(status)))

    node.create_subscription(String, topics.INSTRUCTION, on_instruction, 10)
    node.create_timer(0.2, tick)
    done = run_instruct(executor, "walk over to the red ball", "--json", "--timeout", "20")
    assert done.returncode == 0, (done.stdout, done.stderr)
    final = json.loads(done.stdout)
    assert final["phase"] == "success" and final["instruction"] == "walk over to the red ball"


def test_instruct_with_nobody_listening_exits_2_after_its_timeout(ros_node):
    _, executor = ros_node
    start = time.monotonic()
    done = run_instruct(executor, "go to the red ball", "--timeout", "1.5")
    assert done.returncode == 2
    assert "no subscriber on /instruction within 1.5 s" in done.stderr
    assert 1.5 <= time.monotonic() - start < 15


# ------------------------------------------------------------------------ launch file
def test_launch_file_starts_the_graph_files_nodes(monkeypatch):
    """The launch file (no `launch` package here) run against stand-ins that record what it builds."""
    def recorder(name):
        return type(name, (), {"__init__": lambda self, *a, **kw: self.__dict__.update(args=a, **kw)})

    fakes = {
        "launch": {"LaunchDescription": recorder("LaunchDescription")},
        "launch.actions": {n: recorder(n) for n in ("DeclareLaunchArgument", "SetEnvironmentVariable")},
        "launch.conditions": {"IfCondition": recorder("IfCondition")},
        "launch.substitutions": {n: recorder(n) for n in ("EnvironmentVariable", "LaunchConfiguration",
                                                          "PythonExpression")},
        "launch_ros": {}, "launch_ros.actions": {"Node": recorder("Node")},
        "launch_ros.parameter_descriptions": {"ParameterValue": recorder("ParameterValue")},
    }
    for name, attrs in fakes.items():
        monkeypatch.setitem(sys.modules, name, types.SimpleNamespace(**attrs))
    import ament_index_python.packages

    monkeypatch.setattr(ament_index_python.packages, "get_package_share_directory", lambda package: str(ROOT))
    import runpy

    description = runpy.run_path(str(ROOT / "launch" / "more_ros.launch.py"))["generate_launch_description"]()
    nodes = [a for a in description.args[0] if type(a).__name__ == "Node"]
    assert [n.executable for n in nodes] == ["sim_node", "gait_controller_node", "vla_node", "recorder_node"]
    assert [n.condition is not None for n in nodes] == [False, False, True, True]
    assert Path(nodes[0].parameters[0]) == ROOT / "config" / "sim.yaml"
    assert nodes[0].parameters[1]["mode"] == "realtime" and nodes[0].parameters[1]["seed"].value_type is int
