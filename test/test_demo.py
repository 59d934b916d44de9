"""`more-ros demo` (what `make demo` runs): the scene it picks for an instruction, and its outputs."""
import json
from pathlib import Path

import pytest

from more_ros import cli
from more_ros.config import config_path
from more_ros.demo import SCENE_SEED, scene_for, task_for

SUITE = str(config_path("suite_train.yaml"))


def test_an_instruction_gets_the_first_scene_whose_target_it_names():
    seed, why = scene_for("go_to", "walk over to the red ball with a bounding gait", SUITE)
    assert seed == 100_023 and "red ball" in why  # seeds 100000-100022 have other targets
    assert scene_for("go_to", "please walk over to the red ball, pacing", SUITE)[0] == 100_023  # "ball," too
    assert scene_for("go_to", None, SUITE)[0] == SCENE_SEED  # the scene's own instruction
    seed, why = scene_for("go_to", "walk forward", SUITE)  # names no colour or object
    assert seed == SCENE_SEED and "names none" in why


@pytest.mark.parametrize("instruction, task", [
    ("walk over to the red ball with a bounding gait", "go_to"), (None, "go_to"),
    ("Can you squeeze under the bar?", "crawl"), ("go through the red triangle tunnel", "go_through"),
    ("unload the ball into the red traybox", "unload"), ("go to the red ball and avoid the obstacle", "go_avoid"),
    ("find the box marked c", "distinguish")])
def test_without_task_the_demo_picks_the_scene_the_instruction_points_to(instruction, task):
    assert task_for(instruction)[0] == task


@pytest.mark.ros
@pytest.mark.slow
def test_the_demo_writes_its_video_plots_and_summary(tmp_path):
    assert cli.main(["demo", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["seed"] == SCENE_SEED and summary["instruction"].startswith("go to the yellow cylinder")
    assert summary["gait"] == "trot" and summary["walking_speed_mps"] > 0  # the scene's own words: trotting
    # within the 1 m of success, but for the last tick's step between two 50 Hz /odom samples
    assert summary["success"] and summary["failure"] is None and summary["ending"]["closest_goal_distance_m"] < 1.05
    for name in ("video", "first_frame", "trajectory"):
        path = Path(summary["files"][name])
        assert path.parent == tmp_path and path.stat().st_size > 0, name
