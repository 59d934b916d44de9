"""The Go2 MJCF against the published parameters (more_ros.go2), and the flat-arena sim core."""
import math

import mujoco
import numpy as np
import pytest

from more_ros import go2
from sim_bridge import go2_model
from sim_bridge.sim import Go2Sim


@pytest.fixture(scope="module")
def sim():
    s = Go2Sim(image_width=96, image_height=64)
    yield s
    s.close()


def _published_foot_positions(base_height_m: float) -> np.ndarray:
    """Home-pose foot centres from the leg geometry alone (planar 2-link leg per side)."""
    hip_q, thigh_q, calf_q = go2.HOME_POSE[:3]
    assert hip_q == 0.0
    out = []
    for leg in go2.LEGS:
        hip = go2.hip_position(leg)
        # thigh and calf swing in the sagittal plane; positive thigh angle moves the knee backwards
        x = -go2.THIGH_LENGTH_M * math.sin(thigh_q) - go2.CALF_LENGTH_M * math.sin(thigh_q + calf_q)
        z = -go2.THIGH_LENGTH_M * math.cos(thigh_q) - go2.CALF_LENGTH_M * math.cos(thigh_q + calf_q)
        y = go2.LEG_SIGN_Y[leg] * go2.THIGH_OFFSET_Y_M
        out.append(hip + np.array([x, y, z + base_height_m]))
    return np.array(out)


def test_total_mass_is_about_15_kg():
    model = go2_model.build_model()
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
    assert model.body_subtreemass[base] == pytest.approx(15.0, abs=0.3)
    assert model.body_mass[base] == pytest.approx(go2.BASE_MASS_KG)


def test_joints_and_motors_follow_the_published_table():
    model = go2_model.build_model()
    for i, name in enumerate(go2.JOINT_NAMES):
        j = model.joint(name)
        np.testing.assert_allclose(j.range, go2.JOINT_RANGES[i], atol=1e-5)
        assert j.damping[0] == go2.JOINT_DAMPING and j.armature[0] == go2.JOINT_ARMATURE
        np.testing.assert_allclose(model.actuator(f"{name}_motor").ctrlrange,
                                   [-go2.TORQUE_LIMITS_NM[i], go2.TORQUE_LIMITS_NM[i]], atol=1e-5)
    assert model.opt.timestep == go2.CONTROL_DT_S
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_home_pose_feet_match_published_kinematics(sim):
    sim.reset(None, 0)
    np.testing.assert_allclose(sim.joint_positions(), go2.HOME_POSE)
    expected = _published_foot_positions(sim.base_position()[2])
    np.testing.assert_allclose(sim.foot_positions_world(), expected, atol=1e-6)
    # the home keyframe puts the feet on the floor
    assert np.all(np.abs(sim.foot_positions_world()[:, 2] - go2.FOOT_RADIUS_M) < 0.005)


def test_pd_hold_at_home_pose_keeps_standing(sim):
    sim.reset(None, 0)
    for _ in range(500):  # 1 s
        q, dq = sim.joint_positions(), sim.joint_velocities()
        sim.step(60.0 * (go2.HOME_POSE - q) - 4.0 * dq)
    assert sim.time_s == pytest.approx(1.0)
    assert not sim.fallen
    assert 0.22 < sim.base_position()[2] < 0.30
    assert np.linalg.norm(sim.base_linear_velocity_body()) < 0.05
    assert sim.imu()["accelerometer"][2] == pytest.approx(9.81, abs=0.3)  # at rest the IMU reads gravity
    assert sim.task_status()["phase"] == "running"


def test_zero_torque_collapses_and_is_detected_as_fallen(sim):
    sim.reset(None, 0)
    for _ in range(1000):
        sim.step(np.zeros(12))
    # the legs fold under the weight and the trunk sinks onto them
    assert sim.base_position()[2] < 0.12
    assert sim.fallen
    assert sim.task_status()["phase"] == "failure" and sim.task_status()["reason"] == "fell"


def test_torques_are_clipped_and_bad_torques_refused(sim):
    sim.reset(None, 0)
    sim.step(np.full(12, 1e3))
    np.testing.assert_allclose(sim.data.ctrl, go2.TORQUE_LIMITS_NM)
    with pytest.raises(ValueError):
        sim.step(np.full(11, 0.0))
    with pytest.raises(ValueError):
        sim.step([np.nan] * 12)


def test_fallen_when_tilted(sim):
    sim.reset(None, 0)
    assert not sim.fallen
    sim.data.qpos[3:7] = [math.cos(0.7), math.sin(0.7), 0, 0]  # rolled 1.4 rad
    mujoco.mj_forward(sim.model, sim.data)
    assert sim.fallen


def test_front_camera_renders_rgb(sim):
    sim.reset(None, 0)
    img = sim.render_camera()
    assert img.shape == (64, 96, 3) and img.dtype == np.uint8
    # the floor fills the lower half, the backdrop the upper: the picture is not blank
    assert img[:20].mean() != pytest.approx(img[-20:].mean(), abs=5)
    top = sim.render_topdown(80, 80)
    assert top.shape == (80, 80, 3)


def _brightest_blob_world_xy(img, extent):
    x0, x1, y0, y1 = extent
    h, w = img.shape[:2]
    grey_white = (img.min(axis=2) > 170) & (np.ptp(img, axis=2) < 30)  # the trunk, not coloured props
    rows, cols = np.nonzero(grey_white)
    return x0 + (cols.mean() + 0.5) / w * (x1 - x0), y1 - (rows.mean() + 0.5) / h * (y1 - y0)


def test_topdown_extent_maps_world_to_pixels():
    """The robot's light-grey trunk lands in the picture where the returned extent puts it."""
    sim = Go2Sim(32, 32)
    sim.reset("go_to", 1)
    for dx, dy in ((0.0, 0.0), (0.6, -0.4)):
        sim.data.qpos[0:2] = sim.task.start_xy + (dx, dy)
        mujoco.mj_forward(sim.model, sim.data)
        img, extent = sim.render_topdown_with_extent(120, 80)
        assert img.shape == (80, 120, 3)
        assert (extent[1] - extent[0]) / (extent[3] - extent[2]) == pytest.approx(120 / 80)
        x, y = _brightest_blob_world_xy(img, extent)
        base = sim.base_position()
        assert abs(x - base[0]) < 0.12 and abs(y - base[1]) < 0.12, (x, y, base)
    sim.close()
