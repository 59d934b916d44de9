"""GaitController on the real MuJoCo Go2 (Go2Sim, flat arena), no ROS."""
import math

import pytest

from more_ros import command as cmd
from more_ros.control.closed_loop import simulate
from more_ros.control.controller import GaitController, GaitParams


@pytest.fixture
def sim():
    from sim_bridge.sim import Go2Sim

    s = Go2Sim(image_width=32, image_height=32)
    s.reset(None, 0)
    return s


def test_stands_and_stays_up(sim):
    ctl = GaitController(GaitParams())
    run = simulate(sim, ctl, cmd.STAND_COMMAND, 3.0)
    assert not run.fell
    assert ctl.mode == "stand"
    assert run.mean_height(1.0) == pytest.approx(cmd.NOMINAL_BODY_HEIGHT_M, abs=0.02)
    assert run.distance_m() < 0.05


def test_forward_command_moves_forward(sim):
    run = simulate(sim, GaitController(GaitParams()), cmd.make_command(vx=0.5), 4.0)
    assert not run.fell
    assert run.position[-1, 0] - run.position[0, 0] > 1.0
    assert abs(run.position[-1, 1]) < 0.2
    assert run.mean_velocity(1.5)["vx"] == pytest.approx(0.5, rel=0.1)


@pytest.mark.parametrize("wz", [0.6, -0.6])
def test_yaw_command_turns_the_right_way(sim, wz):
    run = simulate(sim, GaitController(GaitParams()), cmd.make_command(wz=wz), 3.5)
    assert not run.fell
    turned = run.yaw_rad[-1] - run.yaw_rad[0]
    assert math.copysign(1.0, turned) == math.copysign(1.0, wz)  # positive wz = counter-clockwise
    assert abs(turned) > 0.8


def test_terminate_flag_stops_and_stands(sim):
    ctl = GaitController(GaitParams())
    walk, stop = cmd.make_command(vx=0.6), cmd.make_command(vx=0.6, T=1.0)
    run = simulate(sim, ctl, lambda t: walk if t < 2.5 else stop, 5.0)
    assert not run.fell
    assert run.mean_velocity(2.5)["vx"] < 0.7  # it was walking
    assert abs(run.mean_velocity(0.5)["vx"]) < 0.05
    assert ctl.mode == "stand" and all(ctl.stance)


def test_out_of_range_command_is_clamped_not_obeyed(sim):
    ctl = GaitController(GaitParams())
    run = simulate(sim, ctl, cmd.make_command(vx=3.0, f=9.0, hz=0.4), 4.0)
    assert not run.fell
    assert ctl.command[cmd.INDEX["vx"]] == cmd.HIGH[cmd.INDEX["vx"]]
    assert run.mean_velocity(1.0)["vx"] < 1.15
    assert run.mean_height(1.0) < cmd.NOMINAL_BODY_HEIGHT_M + cmd.HIGH[cmd.INDEX["hz"]] + 0.02


def test_walks_at_crawl_height(sim):
    crawl = cmd.CRAWL_BODY_HEIGHT_M - cmd.NOMINAL_BODY_HEIGHT_M
    run = simulate(sim, GaitController(GaitParams()), cmd.make_command(vx=0.3, hz=crawl), 5.0)
    assert not run.fell
    assert run.mean_height(2.0) == pytest.approx(cmd.CRAWL_BODY_HEIGHT_M, abs=0.02)
    assert run.position[-1, 0] - run.position[0, 0] > 0.8


def test_no_velocity_feedback_still_walks(sim):
    """lin_vel_body None (no odometry): feed-forward stepping keeps it walking forward."""
    ctl = GaitController(GaitParams())
    ctl.set_command(cmd.make_command(vx=0.4))
    x0 = sim.base_position()[0]
    for _ in range(1500):
        tau = ctl.step(None, sim.joint_positions(), sim.joint_velocities(), sim.base_quaternion(),
                       sim.base_angular_velocity_body(), None)
        sim.step(tau)
    assert not sim.fallen
    assert sim.base_position()[0] - x0 > 0.3


def test_pitch_command_tips_the_ball_off_in_the_unload_scene(sim):
    sim.reset("unload", 0)
    ctl = GaitController(GaitParams())
    run = simulate(sim, ctl, cmd.make_command(vx=0.3), 2.0)  # walking carries the ball
    assert not run.fell and sim.privileged()["ball_on_robot"]
    simulate(sim, ctl, cmd.make_command(T=1.0), 1.0)
    assert sim.privileged()["ball_on_robot"]
    phi_max = cmd.HIGH[cmd.INDEX["phi"]]
    run = simulate(sim, ctl, cmd.make_command(T=1.0, phi=phi_max), 2.0)
    assert not run.fell
    assert not sim.privileged()["ball_on_robot"]
