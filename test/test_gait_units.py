"""Unit tests of the gait controller's parts: scheduler, swing, kinematics, foot placement, params."""
import math

import numpy as np
import pytest

from more_ros import command as cmd
from more_ros import go2
from more_ros.config import config_path, load_params
from more_ros.control import foot_placement, kinematics, swing
from more_ros.control.controller import NODE_NAME, GaitController, GaitParams
from more_ros.control.gait_scheduler import GaitScheduler, foot_phase_offsets

FL, FR, RL, RR = range(4)


def stance_pattern(theta, ticks=200, f=3.0):
    sched = GaitScheduler(0.5)
    sched.offsets = foot_phase_offsets(*theta)
    pattern = []
    for _ in range(ticks):
        sched.advance(0.002, f)
        pattern.append(tuple(sched.in_stance))
    return pattern


@pytest.mark.parametrize("gait, pairs", [
    ("trot", [(FL, RR), (FR, RL)]), ("pace", [(FL, RL), (FR, RR)]),
    ("bound", [(FL, FR), (RL, RR)]), ("pronk", [(FL, FR), (RL, RR), (FL, RL)]),
])
def test_presets_move_the_right_feet_together(gait, pairs):
    pattern = stance_pattern(cmd.GAIT_PRESETS[gait])
    for a, b in pairs:
        assert all(s[a] == s[b] for s in pattern)
    if gait != "pronk":  # the two pairs alternate: one is planted while the other swings
        (a, _), (c, _) = pairs
        assert all(s[a] != s[c] for s in pattern)


def test_walk_these_ways_phase_formula():
    assert foot_phase_offsets(0.1, 0.2, 0.3) == pytest.approx([0.6, 0.2, 0.3, 0.1])
    sched = GaitScheduler(0.5)
    sched.offsets = foot_phase_offsets(0.25, 0.0, 0.0)
    sched.advance(0.1, 1.0)  # clock 0.1
    assert sched.phase == pytest.approx([0.35, 0.1, 0.1, 0.35])
    assert sched.in_stance == [True, True, True, True]
    sched.advance(0.2, 1.0)  # clock 0.3: FL, RR at 0.55 swing, 10 % into it
    assert sched.in_stance == [False, True, True, False]
    assert sched.progress[FL] == pytest.approx(0.1)
    assert sched.progress[FR] == pytest.approx(0.6)


def test_duty_is_the_stance_fraction():
    pattern = stance_pattern(cmd.GAIT_PRESETS["trot"], ticks=1500, f=2.0)
    assert np.mean([s[FL] for s in pattern]) == pytest.approx(0.5, abs=0.01)
    with pytest.raises(ValueError):
        GaitScheduler(1.0)


def test_swing_starts_and_ends_on_the_ground_with_apex_mid_way():
    assert swing.swing_height(0.0, 0.08) == pytest.approx(0.0)
    assert swing.swing_height(1.0, 0.08) == pytest.approx(0.0, abs=1e-12)
    assert swing.swing_height(0.5, 0.08) == pytest.approx(0.08)
    assert max(swing.swing_height(s, 0.12) for s in np.linspace(0, 1, 101)) == pytest.approx(0.12)
    assert swing.horizontal_blend(0.0) == 0.0 and swing.horizontal_blend(1.0) == 1.0
    blends = [swing.horizontal_blend(s) for s in np.linspace(0, 1, 50)]
    assert all(b2 >= b1 for b1, b2 in zip(blends, blends[1:]))
    x, y, z = swing.swing_point((0.0, 0.1), (0.2, 0.1), 1.0, -0.25, 0.08)
    assert (x, y, z) == pytest.approx((0.2, 0.1, -0.25))


def random_joint_angles(rng, n=4):
    """Leg poses with the foot below the thigh joint (the branch the IK solves for)."""
    out = []
    while len(out) < n:
        q = [rng.uniform(-0.6, 0.6), rng.uniform(-0.8, 2.0), rng.uniform(-2.6, -0.9)]
        if -kinematics.L1 * math.cos(q[1]) - kinematics.L2 * math.cos(q[1] + q[2]) < -0.05:
            out.append(q)
    return np.array(out)


def test_inverse_kinematics_inverts_forward():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = random_joint_angles(rng)
        p = kinematics.forward(q)
        assert np.allclose(kinematics.forward(kinematics.inverse(p)), p, atol=1e-9)
        assert np.allclose(kinematics.inverse(p), q, atol=1e-9)


def test_forward_kinematics_matches_the_mujoco_model():
    from sim_bridge.sim import Go2Sim

    sim = Go2Sim(image_width=32, image_height=32)
    rng = np.random.default_rng(1)
    q = random_joint_angles(rng)
    sim.data.qpos[:7] = [0, 0, 1.0, 1, 0, 0, 0]
    sim.data.qpos[sim._qadr] = q.reshape(-1)
    import mujoco

    mujoco.mj_forward(sim.model, sim.data)
    feet_base = sim.foot_positions_world() - sim.base_position()
    assert np.allclose(kinematics.forward_base(q), feet_base, atol=1e-9)


def test_jacobian_and_force_torques():
    rng = np.random.default_rng(2)
    q = random_joint_angles(rng)
    jac = kinematics.jacobian(q)
    eps = 1e-6
    for j in range(3):
        dq = np.zeros_like(q)
        dq[:, j] = eps
        numeric = (kinematics.forward(q + dq) - kinematics.forward(q - dq)) / (2 * eps)
        assert np.allclose(jac[:, :, j], numeric, atol=1e-7)
    force = rng.normal(size=(4, 3))
    torques = [kinematics.leg_force_torque(*q[i], kinematics.THIGH_OFFSETS_Y[i], *force[i]) for i in range(4)]
    assert np.allclose(torques, np.einsum("lij,li->lj", jac, force))  # tau = J^T F


def test_unreachable_targets_give_a_stretched_leg_not_nan():
    q = kinematics.inverse(np.tile([0.0, 0.1, -2.0], (4, 1)))
    assert np.all(np.isfinite(q))
    assert np.allclose(q[:, 2], -math.acos(((kinematics.L1 + kinematics.L2 - 1e-3) ** 2 - kinematics.L1 ** 2
                                            - kinematics.L2 ** 2) / (2 * kinematics.L1 * kinematics.L2)))


def test_raibert_touchdown_is_symmetric_about_nominal():
    t_stance = 0.2
    x, y = foot_placement.touchdown_point(0.19, 0.14, 0.5, 0.0, 0.0, 0.0, 0.0, t_stance, 0.1)
    assert (x, y) == pytest.approx((0.19 + 0.5 * t_stance / 2, 0.14))
    # after a stance at the same velocity the foot ends as far behind nominal
    for _ in range(100):
        x, y = foot_placement.planted_foot_step(x, y, 0.5, 0.0, 0.0, t_stance / 100)
    assert (x, y) == pytest.approx((0.19 - 0.5 * t_stance / 2, 0.14))
    # moving faster than commanded: step further out
    x_fast, _ = foot_placement.touchdown_point(0.19, 0.14, 0.5, 0.0, 0.0, 0.2, 0.0, t_stance, 0.1)
    assert x_fast == pytest.approx(x + 0.5 * t_stance + 0.02)
    # yaw: a left foot (y > 0) sweeps backwards in a counter-clockwise turn
    x_yaw, y_yaw = foot_placement.planted_foot_step(0.19, 0.14, 0.0, 0.0, 1.0, 0.01)
    assert x_yaw > 0.19 and y_yaw < 0.14


def test_config_file_matches_the_defaults():
    section = load_params(config_path("gait.yaml"), NODE_NAME)
    assert GaitParams.from_config() == GaitParams()
    from more_ros.nodes.gait_controller_node import NODE_PARAMETERS

    for name, value in NODE_PARAMETERS.items():
        if name in section:
            assert section[name] == value, name
    with pytest.raises(ValueError):
        GaitParams.from_mapping({"kp_stanse": [1, 2, 3]})


def test_malformed_commands_raise_and_leave_the_command_alone():
    ctl = GaitController(GaitParams())
    good = cmd.make_command(vx=0.3)
    ctl.set_command(good)
    for bad in ([0.0] * 11, [float("nan")] + [0.0] * 11, [float("inf")] * 12, "walk"):
        with pytest.raises(cmd.CommandError):
            ctl.set_command(bad)
    assert np.array_equal(ctl.command, good)
    clamped = ctl.set_command(cmd.make_command(vx=5.0, hz=-1.0, f=10.0))
    assert clamped[cmd.INDEX["vx"]] == cmd.HIGH[cmd.INDEX["vx"]]
    assert clamped[cmd.INDEX["hz"]] == cmd.LOW[cmd.INDEX["hz"]]
    assert clamped[cmd.INDEX["f"]] == cmd.HIGH[cmd.INDEX["f"]]


def test_torques_stay_within_the_motor_limits_for_any_state():
    ctl = GaitController(GaitParams())
    rng = np.random.default_rng(3)
    ctl.set_command(cmd.make_command(vx=1.0, wz=1.0))
    for _ in range(300):
        q = rng.uniform(go2.JOINT_RANGES[:, 0], go2.JOINT_RANGES[:, 1])
        dq = rng.normal(scale=30.0, size=12)
        quat = rng.normal(size=4)
        tau = ctl.step(None, q, dq, quat, rng.normal(size=3), rng.normal(size=3))
        assert np.all(np.abs(tau) <= go2.TORQUE_LIMITS_NM + 1e-12)
    assert np.all(np.abs(ctl.damping_torques([float("nan")] * 12)) == 0.0)


def test_stride_governor_scales_infeasible_twists_and_leaves_feasible_ones():
    ctl = GaitController(GaitParams())
    p = ctl.params
    # trot at f = 3 Hz, vx 0.6: the stride fits, the command passes unchanged
    assert ctl._stride_governor(0.6, 0.0, 0.0, 3.0, p.stride_margin_m) == pytest.approx((0.6, 0.0, 0.0))
    # f = 2 Hz with a large lateral + yaw command: one factor scales all three, and the
    # governed lateral half-stride sits on the governor's limit
    vx, vy, wz = ctl._stride_governor(0.5, 0.6, 0.8, 2.0, p.stride_margin_m)
    scale = vx / 0.5
    assert 0.0 < scale < 1.0 and vy == pytest.approx(0.6 * scale) and wz == pytest.approx(0.8 * scale)
    half_t = 0.5 * p.duty / 2.0
    dy = (abs(vy) + abs(wz) * go2.HIP_OFFSET_X_M) * half_t
    dx = (abs(vx) + abs(wz) * 0.5 * ctl.width_m) * half_t
    assert max(dy / (p.max_foot_offset_m[1] - p.stride_margin_m[1]),
               dx / (p.max_foot_offset_m[0] - p.stride_margin_m[0])) == pytest.approx(1.0)
