"""The six task scenes: seeded resets, named objects present, success rules at (and not before) the goal."""
import math

import mujoco
import numpy as np
import pytest

from more_ros import go2
from more_ros.command import CRAWL_BODY_HEIGHT_M, NOMINAL_BODY_HEIGHT_M
from more_ros.control import kinematics
from more_ros.glyphs import letter_mask
from sim_bridge import go2_model
from sim_bridge import scene_objects as so
from sim_bridge.sim import Go2Sim, yaw_quaternion
from sim_bridge.suite import COLOURS, TASK_NAMES, Suite, SuiteError

SEEDS = (0, 1, 2, 3)


@pytest.fixture(scope="module")
def sim():
    s = Go2Sim(image_width=64, image_height=64)
    yield s
    s.close()


def stance_pose(base_height_m: float) -> np.ndarray:
    """Joint angles that put the feet under the thigh joints with the base at a height (flat base)."""
    feet = np.c_[np.zeros(4), kinematics.THIGH_OFFSETS_Y, np.full(4, -(base_height_m - go2.FOOT_RADIUS_M))]
    return kinematics.inverse(feet).reshape(-1)


def place(sim, xy, yaw, base_height_m=None):
    """Teleport the robot (standing pose) and take one PD tick."""
    pose = go2.HOME_POSE if base_height_m is None else stance_pose(base_height_m)
    z = go2_model.home_base_height_m() if base_height_m is None else base_height_m
    d = sim.data
    d.qpos[0:3] = (xy[0], xy[1], z + 0.001)
    d.qpos[3:7] = yaw_quaternion(yaw)
    d.qpos[7:19] = pose
    d.qvel[:] = 0
    mujoco.mj_forward(sim.model, d)
    sim.step(60.0 * (pose - sim.joint_positions()) - 4.0 * sim.joint_velocities())
    return sim.task_status()


def step_standing(sim, n):
    for _ in range(n):
        sim.step(60.0 * (go2.HOME_POSE - sim.joint_positions()) - 4.0 * sim.joint_velocities())


def rgba_of_body(sim, body):
    bid = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, body)
    gids = np.flatnonzero(sim.model.geom_bodyid == bid)
    return [_rgba_key(sim.model.geom_rgba[g]) for g in gids]


def _rgba_key(rgba):
    return tuple(float(x) for x in np.round(np.asarray(rgba, dtype=np.float32), 3))


@pytest.mark.parametrize("task", TASK_NAMES)
def test_every_task_resets_with_the_objects_its_instruction_names(sim, task):
    instructions = set()
    for seed in SEEDS:
        info = sim.reset(task, seed)
        pv = sim.privileged()
        assert info.task == task and info.seed == seed
        assert info.speed in info.instruction and info.gait in info.instruction
        assert pv["speed"] == info.speed and pv["gait"] == info.gait and 0 < pv["speed_scale"] <= 1
        assert pv["object"] in info.instruction or task == "crawl"
        colour = _rgba_key(COLOURS[pv["colour"]]) if pv["colour"] else None
        if task in ("go_to", "go_avoid"):
            assert pv["colour"] in info.instruction
            assert rgba_of_body(sim, "target") == [colour]
            gtype = sim.model.geom_type[sim.model.geom("target_geom").id]
            assert gtype == {"ball": mujoco.mjtGeom.mjGEOM_SPHERE, "cube": mujoco.mjtGeom.mjGEOM_BOX,
                             "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}[pv["object"]]
            assert all((d["colour"], d["object"]) != (pv["colour"], pv["object"]) for d in pv["distractors"])
        if task == "go_avoid":
            assert sim.model.geom("obstacle_geom") is not None
        if task == "go_through":
            assert pv["colour"] in info.instruction and pv["tunnel_shape"] in ("rectangle", "triangle")
            assert set(rgba_of_body(sim, "tunnel")) == {colour}
        if task == "crawl":
            assert "bar" in info.instruction
            assert 0.29 < pv["bar_underside_m"] < 0.32
        if task == "distinguish":
            letters = [b["letter"] for b in pv["boxes"]]
            assert letters.count(pv["letter"]) == 1 and len(letters) >= 3
            assert f"letter {pv['letter']}" in info.instruction
        if task == "unload":
            assert pv["colour"] in info.instruction
            assert colour in rgba_of_body(sim, "traybox")
            assert pv["ball_on_robot"]
        assert sim.task_status()["phase"] == "running"
        instructions.add(info.instruction)
        img = sim.render_camera()
        assert img.shape == (64, 64, 3) and img.std() > 5
    # seeds vary the scene; the same seed gives the same scene
    again = sim.reset(task, SEEDS[0])
    first = sim.privileged()
    sim.reset(task, SEEDS[1])
    other = sim.privileged()
    sim.reset(task, SEEDS[0])
    assert sim.privileged()["start_pose"] == first["start_pose"] != other["start_pose"]
    assert again.instruction == sim.info.instruction


@pytest.mark.parametrize("task", ("go_to", "go_avoid"))
def test_reaching_the_target(sim, task):
    for seed in SEEDS[:2]:
        sim.reset(task, seed)
        pv = sim.privileged()
        target = np.array(pv["target_xy"])
        start = np.array(pv["robot_xy"])
        away = (start - target) / np.linalg.norm(start - target)
        facing = math.atan2(-away[1], -away[0])
        assert place(sim, start, facing)["phase"] == "running"
        status = place(sim, target + 1.1 * away, facing)
        assert status["phase"] == "running", status  # not yet within 1 m
        status = place(sim, target + 0.8 * away, facing)
        assert status["phase"] == "success" and status["success"], status


def test_go_avoid_touching_the_obstacle_fails(sim):
    sim.reset("go_avoid", 0)
    pv = sim.privileged()
    obstacle, yaw = np.array(pv["obstacle_xy"]), pv["obstacle_yaw"]
    # stand with the nose pushed into the obstacle's near face
    xy = obstacle - (pv["obstacle_half_size_m"][0] + 0.2) * np.array([math.cos(yaw), math.sin(yaw)])
    status = place(sim, xy, yaw)
    for _ in range(5):
        if status["phase"] != "running":
            break
        step_standing(sim, 1)
        status = sim.task_status()
    assert status["phase"] == "failure" and "obstacle" in status["reason"]


def test_go_through_needs_the_tunnel(sim):
    sim.reset("go_through", 1)
    pv = sim.privileged()
    goal, yaw = np.array(pv["goal_xy"]), pv["axis_yaw"]
    assert place(sim, goal, yaw)["phase"] == "running"  # at the goal but never went through
    assert place(sim, np.array(pv["centre_xy"]), yaw)["phase"] == "running"
    assert sim.privileged()["passed"]
    assert place(sim, goal, yaw)["phase"] == "success"


def test_crawl_bar_stops_a_standing_robot_and_passes_a_crawling_one(sim):
    sim.reset("crawl", 2)
    pv = sim.privileged()
    bar, yaw = np.array(pv["bar_xy"]), pv["axis_yaw"]
    status = place(sim, bar, yaw, base_height_m=NOMINAL_BODY_HEIGHT_M)
    assert status["phase"] == "failure" and status["reason"] == "hit the bar"
    sim.reset("crawl", 2)
    status = place(sim, bar, yaw, base_height_m=CRAWL_BODY_HEIGHT_M)
    assert status["phase"] == "running" and sim.privileged()["passed"]
    assert place(sim, np.array(pv["goal_xy"]), yaw, base_height_m=CRAWL_BODY_HEIGHT_M)["phase"] == "success"


def test_crawl_bar_height_sits_between_the_crawling_and_nominal_body_top():
    top = go2_model.BODY_HALF_HEIGHT_M
    lo, hi = Suite.default().task("crawl").params["bar_underside_m"]
    assert CRAWL_BODY_HEIGHT_M + top + 0.05 < lo and hi < NOMINAL_BODY_HEIGHT_M + top - 0.02


def test_distinguish_success_in_front_of_the_target_letter_only(sim):
    sim.reset("distinguish", 3)
    pv = sim.privileged()
    facing = pv["target_facing_yaw"]
    front = np.array([math.cos(facing), math.sin(facing)])
    target = np.array(pv["target_xy"])
    assert place(sim, target + 1.6 * front, facing + math.pi)["phase"] == "running"
    status = place(sim, target + 0.9 * front, facing + math.pi)
    assert status["phase"] == "success" and pv["letter"] in status["reason"]
    sim.reset("distinguish", 3)
    wrong = next(b for b in pv["boxes"] if b["letter"] != pv["letter"])
    status = place(sim, np.array(wrong["xy"]) + 0.6 * front, facing + math.pi)
    assert status["phase"] == "failure" and wrong["letter"] in status["reason"]


def _put_ball(sim, xyz):
    qadr = sim.task._ball_qadr
    sim.data.qpos[qadr:qadr + 3] = xyz
    sim.data.qvel[sim.task._ball_vadr:sim.task._ball_vadr + 6] = 0
    mujoco.mj_forward(sim.model, sim.data)
    step_standing(sim, 1)
    return sim.task_status()


def test_unload_ball_rides_then_counts_only_in_the_named_traybox(sim):
    sim.reset("unload", 0)
    step_standing(sim, 500)  # standing 1 s: the ball stays in the tray on the back
    pv = sim.privileged()
    assert pv["ball_on_robot"] and sim.task_status()["phase"] == "running"
    box = np.array(pv["traybox_xy"])
    r = so.PAYLOAD_BALL_RADIUS_M
    assert _put_ball(sim, [box[0], box[1], 0.01 + r])["phase"] == "success"
    sim.reset("unload", 0)
    assert _put_ball(sim, [box[0] + 1.2, box[1] + 1.2, r])["reason"] == "dropped the ball outside the traybox"
    sim.reset("unload", 0)
    other = next(t for t in pv["trayboxes"] if not t["target"])
    status = _put_ball(sim, [other["xy"][0], other["xy"][1], 0.01 + r])
    assert status["phase"] == "failure" and other["colour"] in status["reason"]


def test_time_limit_fails_the_episode(sim):
    sim.reset("go_to", 0)
    sim.data.time = sim.task.config.time_limit_s - 0.001
    step_standing(sim, 1)
    assert sim.task_status()["phase"] == "failure" and "time limit" in sim.task_status()["reason"]


@pytest.mark.parametrize("side", range(4))
def test_letters_read_upright_on_every_side_face(side):
    """Render a lettered box head-on and compare with the letter bitmap in all 8 orientations."""
    from sim_bridge.render import SceneRenderer

    letter, rgba = "b", (1.0, 1.0, 1.0, 1.0)
    model = go2_model.build_model(assets=so.letter_box_asset_xml("box", rgba),
                                  world=so.letter_box_xml("box", 0.0, 0.0, 0.0))
    so.paint_letter(model, "box_tex", letter, rgba)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = SceneRenderer(640, 640)
    renderer.bind(model)
    azimuth = {0: 180.0, 1: 0.0, 2: 270.0, 3: 90.0}[side]  # looking at the +x, -x, +y, -y face
    h = so.LETTER_BOX_HALF_M
    fovy = math.radians(model.vis.global_.fovy)
    img = renderer.render_free(data, (0, 0, h), h / math.tan(fovy / 2) + h, azimuth, 0.0, 128, 128)
    renderer.close()
    dark = (img.mean(axis=2) < 128).astype(float)
    ref = letter_mask(letter, 128)
    candidates = [np.rot90(ref, k) for k in range(4)] + [np.rot90(ref[:, ::-1], k) for k in range(4)]
    scores = [float(np.sum(dark * (c > 0.5)) / np.sqrt(dark.sum() * (c > 0.5).sum())) for c in candidates]
    assert int(np.argmax(scores)) == 0, scores


def test_unknown_task_is_refused_and_the_episode_goes_on(sim):
    from sim_bridge.suite import SuiteError

    sim.reset("go_to", 1)
    with pytest.raises(SuiteError, match="unknown task 'fly'"):
        sim.reset("fly", 0)
    assert sim.info.task == "go_to" and sim.task_status()["task"] == "go_to"
    step_standing(sim, 5)
    assert sim.task_status()["phase"] == "running"



def test_privileged_json_takes_numpy_values():
    """Tasks report e.g. ``passed`` as numpy bools once the robot is through (it crashed sim_node)."""
    import json

    import numpy as np

    from sim_bridge.sim_node import privileged_json

    class SceneAfterTheBar:
        def privileged(self):
            return {"task": "crawl", "passed": np.bool_(True), "along_m": np.float32(2.5), "xy": np.zeros(2)}

    assert json.loads(privileged_json(SceneAfterTheBar())) == {"task": "crawl", "passed": True, "along_m": 2.5,
                                                                "xy": [0.0, 0.0]}


@pytest.mark.parametrize("task", ["go_to", "distinguish"])
def test_paired_targets_show_one_scene_and_name_two_props(task):
    suite = Suite.load("suite_paired.yaml")
    s = Go2Sim(image_width=64, image_height=64, suite=suite)
    try:
        s.reset(task, 700010)
        first, even = s.render_camera(), s.privileged()
        s.reset(task, 700011)
        second, odd = s.render_camera(), s.privileged()
        assert np.array_equal(first, second)
        assert even["target_xy"] != odd["target_xy"] and even["instruction"] != odd["instruction"]
        if task == "go_to":  # the odd episode's target is one of the even one's distractors, and back
            props = lambda f: sorted([(f["colour"], f["object"], f["target_xy"])]  # noqa: E731
                                     + [(d["colour"], d["object"], d["xy"]) for d in f["distractors"]])
            assert props(even) == props(odd)
            assert (odd["colour"], odd["object"]) in [(d["colour"], d["object"]) for d in even["distractors"]]
        else:
            assert odd["letter"] in [b["letter"] for b in even["boxes"]] and odd["letter"] != even["letter"]
            assert odd["instruction"].startswith(f"distinguish letter {odd['letter']} ")
        # the success rule follows the new target: standing in front of it succeeds
        facing = odd.get("target_facing_yaw", math.pi)
        front = np.asarray(odd["target_xy"]) + 0.8 * np.array([math.cos(facing), math.sin(facing)])
        assert place(s, front, facing + math.pi)["phase"] == "success"
    finally:
        s.close()


def test_paired_targets_are_refused_where_a_task_has_no_retarget():
    with pytest.raises(SuiteError, match="paired_targets"):
        Suite.from_dict({"seeds": {"base": 0, "count": 1}, "speeds": {"slowly": 0.33}, "gaits": {"trotting": "trot"},
                         "tasks": {"go_avoid": {"time_limit_s": 20.0, "objects": ["ball"], "colours": ["red"],
                                                "templates": ["go to the {colour} {object}"],
                                                "params": {"paired_targets": 1}}}})
