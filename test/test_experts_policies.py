"""Scripted experts solve their tasks; sub-optimal policies are labelled by the sim; plans are sharded."""
import numpy as np
import pytest

from more_ros import command as cmd
from more_ros.collect.plan import plan_episodes
from more_ros.experts.base import VELOCITY_GRID
from more_ros.experts.expert_session import ExpertSession
from more_ros.experts.suboptimal import SUBOPTIMAL, make_policy

TASKS = ("go_to", "go_avoid", "go_through", "crawl", "distinguish", "unload")


@pytest.fixture(scope="module")
def sim_and_controller():
    from more_ros.control.controller import GaitController
    from sim_bridge.sim import Go2Sim

    sim = Go2Sim(image_width=32, image_height=32)
    yield sim, GaitController()
    sim.close()


@pytest.mark.parametrize("task", TASKS)
def test_expert_succeeds_and_ends_with_t1(sim_and_controller, task):
    from more_ros.collect.plan import FINISH_S
    from more_ros.episode import run_episode

    sim, controller = sim_and_controller
    expert = make_policy("expert", task)
    result = run_episode(sim, controller, expert, task, 3, np.random.default_rng(0), finish_s=FINISH_S)
    assert result.success, result.reason
    assert cmd.is_terminal(expert.act(sim.privileged()))  # T = 1 once its goal is reached
    assert result.duration_s <= sim.time_s < result.duration_s + FINISH_S  # the sim's decision time is kept


@pytest.mark.parametrize("task", ["go_to", "go_avoid", "distinguish", "go_through", "crawl"])
def test_reaching_experts_stop_inside_the_radius_and_keep_the_target_in_view(sim_and_controller, task):
    """The sim decides on the radius; the expert walks on to STOP_MARGIN_M inside it (go_through and
    crawl: of their goal past the prop), and go_avoid faces its target all the way round the
    obstacle (vy), inside the camera's field of view."""
    import math

    from more_ros.episode import run_episode
    from more_ros.experts.scripted import STOP_MARGIN_M
    from sim_bridge.go2_model import CAMERA_FOVY_DEG

    sim, controller = sim_and_controller
    expert = make_policy("expert", task)
    bearings, lateral = [], []
    act = expert.act

    def watched(priv):
        c = act(priv)
        delta = np.asarray(priv.get("target_xy", priv.get("goal_xy"))) - np.asarray(priv["robot_xy"])
        bearings.append(abs(math.remainder(math.atan2(delta[1], delta[0]) - priv["robot_yaw"], math.tau)))
        lateral.append(abs(c[cmd.INDEX["vy"]]))
        return c

    expert.act = watched
    stopped = run_episode(sim, controller, expert, task, 5, np.random.default_rng(0), finish_s=3.0)
    priv = sim.privileged()
    radius = priv["reach_distance_m"] if task == "distinguish" else priv["success_radius_m"]
    distance = priv["distance_to_target_m"] if "target_xy" in priv else \
        float(np.hypot(*(np.asarray(priv["goal_xy"]) - priv["robot_xy"])))
    assert stopped.success and distance <= radius - STOP_MARGIN_M + 0.05
    if task == "go_avoid":  # the square camera: the horizontal field of view is the vertical one
        assert max(bearings) < math.radians(CAMERA_FOVY_DEG / 2) and max(lateral) > 0
    decided = run_episode(sim, controller, make_policy("expert", task), task, 5, np.random.default_rng(0))
    assert decided.success and sim.time_s == pytest.approx(decided.duration_s)  # finish_s 0: stop at the decision


@pytest.mark.parametrize("seed", [3, 5])
def test_go_avoid_expert_passes_wide_and_runs_on_before_turning_in(sim_and_controller, seed):
    """A one-frame policy cannot see the obstacle beside it and turns in early; the expert's
    margins are what that early turn still clears, so they are kept in the sim, not only planned."""
    from more_ros.episode import run_episode
    from more_ros.experts.scripted import AVOID_RUN_ON_M, AVOID_SIDE_MARGIN_M, ROBOT_HALF_WIDTH_M
    from more_ros.geometry import to_local

    sim, controller = sim_and_controller
    expert = make_policy("expert", "go_avoid")
    local = []
    act = expert.act

    def watched(priv):
        along, lateral = to_local(priv["robot_xy"], priv["obstacle_xy"], priv["obstacle_yaw"])
        local.append((along, lateral, *priv["obstacle_half_size_m"][:2]))
        return act(priv)

    expert.act = watched
    assert run_episode(sim, controller, expert, "go_avoid", seed, np.random.default_rng(0)).success
    along, lateral, half_along, half_across = map(np.array, zip(*local))
    beside = np.abs(along) <= half_along  # the base centre level with the obstacle
    assert beside.any()
    clearance = np.abs(lateral[beside]) - half_across[beside]  # base centre to the obstacle's side face
    assert clearance.min() > ROBOT_HALF_WIDTH_M + AVOID_SIDE_MARGIN_M - 0.15  # it tracks its line within 0.15 m
    past = along > half_along
    run_on = along[past][np.abs(lateral[past]) - half_across[past] < ROBOT_HALF_WIDTH_M + AVOID_SIDE_MARGIN_M - 0.25]
    assert run_on.size == 0 or run_on.min() > half_along[0] + AVOID_RUN_ON_M - 0.3  # no turn in right behind it


def test_wrong_target_fails_by_the_sims_rule(sim_and_controller):
    from more_ros.episode import run_episode

    sim, controller = sim_and_controller
    policy = make_policy("wrong_target", "distinguish")
    result = run_episode(sim, controller, policy, "distinguish", 3, np.random.default_rng(0))
    assert (result.quality, result.policy, result.success) == ("suboptimal", "wrong_target", False)
    assert "went to letter" in result.reason or "time limit" in result.reason


def test_policy_commands_are_valid_seeded_and_on_the_velocity_grid():
    priv = {"task": "go_to", "seed": 1, "robot_xy": [0.0, 0.0], "robot_yaw": 0.0, "speed_scale": 0.67,
            "gait_preset": "trot", "target_xy": [2.0, 0.5], "distance_to_target_m": 2.06, "success_radius_m": 1.0,
            "distractors": [{"xy": [1.5, -1.0]}]}
    for name in ("expert", *SUBOPTIMAL):
        runs = []
        for _ in range(2):
            policy = make_policy(name, "go_to")
            policy.reset(priv, np.random.default_rng(5))
            runs.append(np.stack([policy.act(priv) for _ in range(40)]))
        assert np.array_equal(runs[0], runs[1]), name
        assert np.all(runs[0] >= cmd.LOW - 1e-9) and np.all(runs[0] <= cmd.HIGH + 1e-9), name
        for dim, step in VELOCITY_GRID.items():  # every policy's velocities lie on the grid
            levels = runs[0][:, cmd.INDEX[dim]] / step
            assert np.allclose(levels, np.round(levels)), (name, dim)
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("lazy", "go_to")


def test_plan_is_deterministic_and_shards_partition_it():
    full = plan_episodes(TASKS, 0, 60, 0.5)
    assert full == plan_episodes(TASKS, 0, 60, 0.5)
    shards = [plan_episodes(TASKS, 0, 60, 0.5, shard_index=s, num_shards=4) for s in range(4)]
    assert sorted((e["index"] for s in shards for e in s)) == list(range(60))
    assert sorted((e for s in shards for e in s), key=lambda e: e["index"]) == full
    assert len({(e["task"], e["seed"]) for e in full}) == 60
    share = np.mean([e["policy"] != "expert" for e in plan_episodes(TASKS, 0, 600, 0.3)])
    assert 0.25 < share < 0.35
    assert all(e["policy"] == "expert" for e in plan_episodes(TASKS, 0, 30, 0.0))


def test_session_uses_the_planned_policy_per_episode():
    session = ExpertSession()
    priv = {"task": "go_to", "seed": 4, "robot_xy": [0.0, 0.0], "robot_yaw": 0.0, "speed_scale": 1.0,
            "gait_preset": "trot", "target_xy": [3.0, 0.0], "distance_to_target_m": 3.0, "success_radius_m": 1.0}
    session.plan("go_to", 4, "early_stop", rng_seed=1)
    assert session.step(priv) is not None and session.policy.name == "early_stop"
    assert session.step(dict(priv, seed=5)) is not None and session.policy.name == "expert"
    assert session.step({"task": None}) is None
