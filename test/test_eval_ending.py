"""How an evaluation episode ended (more_ros.eval.ending), on real scenes of the train suite."""
import numpy as np
import pytest

from more_ros import command as cmd
from more_ros.eval import TASK_ORDER, runner
from more_ros.eval.ending import (ENDED_BY_POLICY, STILL_WALKING, STOOD_STILL, WENT_TO_DECOY, count_failures,
                                  describe, episode_ending, failure_kind)

WALK = cmd.make_command(vx=0.6)
DONE = cmd.STAND_COMMAND  # T = 1


@pytest.fixture(scope="module")
def sim():
    from sim_bridge.sim import Go2Sim
    from sim_bridge.suite import Suite

    sim = Go2Sim(64, 64, suite=Suite.load("suite_train.yaml"))
    yield sim
    sim.close()


def track(points, seconds: float = 15.0, stand: bool = True):
    """A 5 Hz base trajectory along straight lines through ``points``; then standing at the last
    point until ``seconds`` (``stand``), or still moving at the end (not ``stand``)."""
    points = [np.asarray(p, float) for p in points]
    path = [a + (b - a) * f for a, b in zip(points, points[1:]) for f in np.linspace(0, 1, 20, endpoint=False)]
    path.append(points[-1])
    if stand:
        path += [points[-1]] * max(0, int(seconds * 5) - len(path))
    return [(i / 5, *xy) for i, xy in enumerate(path)]


def kind(task, trajectory, commands, reason="time limit 15 s"):
    return failure_kind(False, reason, episode_ending(task, trajectory, commands))


def test_every_task_names_its_goal_its_prop_and_its_decoys(sim):
    for task in TASK_ORDER:
        sim.reset(task, 3)
        t = sim.task
        goal, prop = np.asarray(t.goal_xy_m()), np.asarray(t.target_prop_xy_m())
        assert goal.shape == prop.shape == (2,)
        assert np.hypot(*(goal - t.start_xy)) > 0.5, task  # the goal is not where the robot starts
        for decoy in t.decoy_xys_m():
            assert np.hypot(*(np.asarray(decoy) - prop)) > 0.2, task  # another prop than the named one
    sim.reset("go_through", 3)
    assert np.hypot(*(sim.task.goal_xy_m() - sim.task.target_prop_xy_m())) > 1.0  # past the tunnel, not in it


def test_time_limit_failures_are_told_apart(sim):
    sim.reset("go_through", 0)
    t = sim.task
    start, centre, goal = t.start_xy, t.target_prop_xy_m(), t.goal_xy_m()
    decoy = np.asarray(t.decoy_xys_m()[0])
    assert kind(t, track([start]), []) == STOOD_STILL
    assert kind(t, track([start, centre]), [WALK, DONE]) == ENDED_BY_POLICY  # stopped in the tunnel, said done
    assert kind(t, track([start, centre]), [WALK, WALK]) == STOOD_STILL  # stopped there without saying so
    assert kind(t, track([start, decoy]), [WALK, DONE]) == WENT_TO_DECOY  # the other tunnel comes first
    far = start + 8.0 * (centre - start) / np.hypot(*(centre - start))
    assert kind(t, track([start, far], stand=False), [WALK]) == STILL_WALKING
    ending = episode_ending(t, track([start, centre, goal]), [WALK, DONE])
    assert ending["goal_distance_m"] == pytest.approx(0.0, abs=1e-6)
    assert ending["closest_prop_distance_m"] == pytest.approx(0.0, abs=1e-6)
    assert failure_kind(True, "went through the tunnel", ending) is None


def test_a_failure_is_described_with_its_kind_and_the_distance_left(sim):
    sim.reset("go_through", 0)
    t = sim.task
    ending = episode_ending(t, track([t.start_xy, t.target_prop_xy_m()]), [WALK, DONE])
    left = np.hypot(*(t.goal_xy_m() - t.target_prop_xy_m()))
    assert describe(False, "time limit 15 s", ending) == \
        f"time limit 15 s: ended by the policy, {left:.1f} m from the goal"
    assert describe(False, "hit the bar", ending) == f"hit the bar: {left:.1f} m from the goal"
    assert describe(False, "went to letter b", ending) == f"went to letter b: {left:.1f} m from the goal"
    assert describe(True, "went through the red triangle tunnel", ending) == "went through the red triangle tunnel"


def test_other_failures_keep_the_simulators_reason_without_its_details():
    assert failure_kind(False, "went to letter b", None) == "wrong letter"
    assert failure_kind(False, "ball in the red traybox", None) == "ball in another traybox"
    assert failure_kind(False, "hit the bar", None) == "hit the bar"
    assert failure_kind(False, "fell", {"goal_distance_m": 2.0}) == "fell"
    assert failure_kind(False, "time limit 20 s", None) == "time limit"  # no trajectory to judge by


def test_the_summary_the_table_and_the_plot_count_the_kinds(tmp_path):
    rows = [{"task": "go_through", "success": False, "time_s": 15.0, "failure": ENDED_BY_POLICY},
            {"task": "go_through", "success": False, "time_s": 15.0, "failure": ENDED_BY_POLICY},
            {"task": "go_through", "success": False, "time_s": 15.0, "failure": STOOD_STILL},
            {"task": "crawl", "success": True, "time_s": 8.0, "failure": None}]
    assert count_failures(rows) == {ENDED_BY_POLICY: 2, STOOD_STILL: 1}
    result = runner.summarise(rows, "train", "ckpt", "direct", 3)
    assert result["tasks"]["go_through"]["failures"] == {ENDED_BY_POLICY: 2, STOOD_STILL: 1}
    assert result["tasks"]["crawl"]["failures"] == {}
    assert "failures: go_through 2 ended by the policy, 1 stood still" in runner.markdown_table(result)
    from imageio.v3 import imread

    from more_ros.eval.media import plot_success

    picture = imread(plot_success(result["tasks"], tmp_path / "success.png", "a title"))
    assert picture.ndim == 3 and picture.shape[1] > 1000  # the rates and, beside them, the endings
    old = {task: {k: v for k, v in rates.items() if k != "failures"} for task, rates in result["tasks"].items()}
    assert plot_success(old, tmp_path / "old.png", "an eval.json from before the kinds").stat().st_size > 0
