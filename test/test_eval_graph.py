"""The shipped checkpoint through the real node graph (sim + gait + vla), and --direct agreeing with it."""
import argparse

import numpy as np
import pytest

from more_ros.config import config_path
from more_ros.eval import runner
from more_ros.eval.ending import failure_kind
from more_ros.eval.graph_episode import run_graph_episode
from more_ros.eval.media import beside
from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy

SUITE = str(config_path("suite_train.yaml"))
# Scenes (eval seeds) on which the two paths are compared.
AGREEMENT_EPISODES = [("go_to", 100_001), ("distinguish", 100_004)]  # a success and a failure (wrong letter)


@pytest.fixture(scope="module")
def policy():
    import torch

    torch.set_num_threads(1)
    return MorePolicy.from_checkpoint(DEFAULT_CHECKPOINT)


def _direct(policy, task, seed):
    parser = argparse.ArgumentParser()
    runner.add_arguments(parser)
    args = parser.parse_args(["--suite", SUITE])  # every eval option at its default, as the CLI has them
    direct = runner._DirectRunner(policy, args)
    try:
        return direct.run(task, seed)
    finally:
        direct.close()


def test_shipped_checkpoint_moves_the_robot_through_the_graph(ros_context, policy):
    outcome = run_graph_episode(ros_context, policy, "go_to", 100_000, suite=SUITE, record=True)
    xy = np.array([p[1:] for p in outcome.trajectory])
    assert len(xy) > 10 and outcome.time_s > 0.5
    assert np.linalg.norm(xy[-1] - xy[0]) > 0.5, "the VLA-driven robot did not walk"
    assert outcome.frames and outcome.frames[0].shape == (120, 120, 3)
    # the robot from beside it at 25 Hz of sim time, each with the camera frame of its moment
    indices = [i for i, _ in outcome.follow_frames]
    assert abs(len(indices) - 25 * outcome.time_s) <= 3 and indices == sorted(indices)
    assert indices[-1] == len(outcome.frames) - 1 and outcome.follow_frames[0][1].shape == (240, 320, 3)
    video = beside(outcome.frames, outcome.follow_frames)
    index, side = outcome.follow_frames[-1]
    assert video[-1].shape == (240, 560, 3) and np.array_equal(video[-1][:, 240:], side)
    assert np.array_equal(video[-1][:240:2, :240:2], outcome.frames[index])  # the camera frame, scaled x2


@pytest.mark.slow
def test_graph_and_direct_agree(ros_context, policy):
    outcomes = set()
    for task, seed in AGREEMENT_EPISODES:
        graph = run_graph_episode(ros_context, policy, task, seed, suite=SUITE)
        direct = _direct(policy, task, seed)
        assert graph.instruction == direct.instruction
        assert graph.success == direct.success, (task, seed, graph.reason, direct.reason)
        outcomes.add(graph.success)
        # the same episode tick for tick, not just the same outcome (rollout mirrors the graph's timing)
        assert graph.time_s == pytest.approx(direct.time_s, abs=1e-6)
        odom = {round(t, 3): (x, y) for t, x, y in graph.trajectory}  # 50 Hz; direct's is at 5 Hz decisions
        common = [(odom[round(t, 3)], (x, y)) for t, x, y in direct.trajectory if round(t, 3) in odom]
        assert len(common) > 10 and np.allclose([g for g, _ in common], [d for _, d in common], atol=1e-9)
        # the commands vla_node published are the ones --direct reports (compliance is computed on them)
        np.testing.assert_array_equal(np.float32(graph.commands), np.float32(direct.commands))
        # and their endings are judged alike (the graph's track is /odom's 50 Hz, direct's the decisions' 5 Hz)
        assert graph.ending["policy_ended"] == direct.ending["policy_ended"]
        assert failure_kind(graph.success, graph.reason, graph.ending) == \
            failure_kind(direct.success, direct.reason, direct.ending)
    assert outcomes == {True, False}  # a success and a failure


def test_summary_and_table():
    rows = [{"task": "go_to", "success": True, "time_s": 3.0}, {"task": "go_to", "success": False, "time_s": 20.0},
            {"task": "crawl", "success": True, "time_s": 8.0}]
    result = runner.summarise(rows, "train", "ckpt", "direct", 2)
    assert result["tasks"]["go_to"]["success_rate"] == 0.5 and result["tasks"]["crawl"]["success_rate"] == 1.0
    assert result["average"] == pytest.approx(0.75)
    assert "| go_to | crawl | average |" in runner.markdown_table(result)


@pytest.mark.ros
@pytest.mark.slow
def test_workers_split_the_episodes_and_merge_them_in_order(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "eval"
    proc = subprocess.run([sys.executable, "-m", "more_ros.cli", "eval", "--direct", "--workers", "2",
                           "--episodes", "1", "--tasks", "go_through", "go_to", "--threads", "1",
                           "--out", str(out), "--json"], capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert [(r["task"], r["seed"]) for r in result["episodes"]] == [("go_to", 100_000), ("go_through", 100_000)]
    assert set(result["tasks"]) == {"go_to", "go_through"} and result["episodes_per_task"] == 1
    assert json.loads((out / "eval.json").read_text())["episodes"] == result["episodes"]
    assert not (out / "shards").exists()  # merged, nothing half-written left behind
