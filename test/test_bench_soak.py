"""`more-ros bench soak` end to end: a one-minute soak of the real graph, through the CLI.

No figure is asserted (they depend on the machine): the run must not crash a node, must
send at least two instructions, report every key, and leave no process of its own behind.
"""
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from more_ros.bench.vla import GRAPH_FIGURES

ROOT = Path(__file__).resolve().parent.parent
# a domain of this test process's own, apart from conftest's 1-100, test_deploy's 150-199 and
# private_domain_id's 101-200
DOMAIN = 201 + os.getpid() % 29
STARTED = re.compile(r"^\[up\] started (\S+) \(pid (\d+)\)", re.M)
KEYS = {
    "falls", "falls_odom", "fall_method", "node_restarts", "crashes", "exits", "rss_growth_mb", "rss_mb",
    "command_age_ms_p50", "command_age_ms_p99", "command_age_method", "instructions", "episodes", "successes",
    "minutes", "load_avg", "episodes_cut", "sim_realtime_factor", "interrupted", "suite",
}
NODES = {"sim_node", "gait_controller_node", "vla_node"}


def gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return True
    return state == "Z"


@pytest.mark.ros
@pytest.mark.slow
def test_a_one_minute_soak_sends_instructions_and_crashes_nothing():
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "more_ros.cli", "bench", "soak", "--minutes", "1", "--json",
                           "--domain-id", str(DOMAIN), "--suite", "suite_train_language.yaml"],
                          capture_output=True, text=True, timeout=200, cwd=ROOT)
    elapsed = time.monotonic() - t0
    log = proc.stderr[-6000:]
    # whole in the report of a failure (pytest shortens an assertion's message in the middle)
    print(proc.stderr[-20000:], file=sys.stderr)
    assert proc.returncode == 0, log
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, proc.stdout  # ONE JSON object, progress on stderr
    result = json.loads(lines[0])
    assert KEYS <= set(result), sorted(KEYS - set(result))
    assert set(GRAPH_FIGURES) <= set(result)  # what `bench vla --graph` reports of a soak
    assert result["vla_commands_aged"] > 0 and result["vla_command_age_ms_p50"] > 0  # vla_node ages its commands
    assert 0 < result["vla_decision_ms_p50"] <= result["vla_command_age_ms_p99"]  # its own time: a part of the age
    assert set(result["rss_mb"]) == NODES and set(result["rss_growth_mb"]) == NODES
    assert result["crashes"] == 0, (result["exits"], log)
    assert result["instructions"] >= 2, log
    assert result["interrupted"] is False
    assert result["suite"] == "suite_train_language.yaml"  # the scenes and instructions it was told to draw
    assert elapsed < 120, elapsed  # the run's own deadlines: a minute, plus start and stop
    pids = {int(pid) for _, pid in STARTED.findall(proc.stderr)}
    assert len(pids) >= 4  # the three nodes and the driver
    assert [p for p in pids if not gone(p)] == []
