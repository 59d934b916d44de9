"""GaitController: the 12-D MoRE command to Go2 joint torques, one 500 Hz tick at a time.

The pipeline of one tick (unitree_guide-style split, each step its own module):

1. validate + clamp the command (:mod:`more_ros.command`), rate-limit it;
2. advance the phase clock (:mod:`.gait_scheduler`, walk-these-ways foot phases);
3. stance feet move in the heading frame at the commanded body twist, swing
   feet fly from lift-off to a Raibert touchdown point (:mod:`.foot_placement`,
   :mod:`.swing`) with apex ``hzf``;
4. the heading-frame foot targets are rotated by the commanded pitch ``phi``
   into the base frame, offset by the hips and solved by analytic IK
   (:mod:`.kinematics`);
5. joint PD plus a gravity feed-forward tau = J^T F on the stance legs, clipped
   to :data:`more_ros.go2.TORQUE_LIMITS_NM`.

Velocity feedback uses ``lin_vel_body``: in simulation the true base velocity
(odometry). A real Go2 has no such sensor; it would estimate the body velocity
by leg odometry (stance-foot velocities from joint encoders via the Jacobian,
rotated by the IMU attitude) fused with the IMU acceleration in a Kalman filter,
as Unitree's and MIT Cheetah's state estimators do. Pass ``None`` to run
without velocity feedback (feed-forward stepping only).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from more_ros import command as cmd
from more_ros import go2
from more_ros.control import foot_placement, kinematics, swing
from more_ros.control.gait_scheduler import GaitScheduler

GRAVITY_MPS2 = 9.81
NODE_NAME = "gait_controller_node"
CONFIG_FILE = "gait.yaml"

_I = cmd.INDEX


@dataclass
class GaitParams:
    """Gains and limits (config/gait.yaml, section gait_controller_node)."""

    kp_stance: tuple[float, float, float] = (60.0, 60.0, 60.0)  # N m / rad, hip thigh calf
    kd_stance: tuple[float, float, float] = (2.0, 2.0, 2.0)  # N m s / rad
    kp_swing: tuple[float, float, float] = (40.0, 40.0, 40.0)
    kd_swing: tuple[float, float, float] = (1.5, 1.5, 1.5)
    damping_kd: float = 3.0  # legs-in-damping mode (no valid state / command)
    duty: float = 0.5  # stance fraction of each foot's cycle
    gravity_feedforward: float = 1.0  # fraction of m g carried by stance-leg feed-forward
    raibert_gain_s: float = 0.1  # k in p_td = ... + k (v_meas - v_cmd)
    velocity_filter_tau_s: float = 0.05
    velocity_integrator_gain: float = 1.0  # 1/s
    velocity_integrator_limit_mps: float = 0.3
    yaw_integrator_gain: float = 1.0
    yaw_integrator_limit_radps: float = 0.4
    accel_limit_mps2: float = 2.0  # command ramp
    yaw_accel_limit_radps2: float = 4.0
    height_rate_mps: float = 0.3
    pitch_rate_radps: float = 1.0
    width_rate_mps: float = 0.3
    phase_rate_cps: float = 1.0  # theta change, cycles per second
    foot_x_offset_m: float = 0.0  # nominal foot x relative to the hip x
    stand_ramp_s: float = 0.6  # stand-up interpolation after reset
    stop_speed_mps: float = 0.05  # below this a stopping gait plants its feet

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None) -> "GaitParams":
        values = dict(values or {})
        known = {f.name: f for f in fields(cls)}
        unknown = set(values) - set(known) - {"command_timeout_s", "joint_state_timeout_s", "use_sim_time"}
        if unknown:
            raise ValueError(f"unknown gait parameters {sorted(unknown)}")
        out = {}
        for name, f in known.items():
            if name in values:
                v = values[name]
                out[name] = tuple(float(x) for x in v) if isinstance(f.default, tuple) else float(v)
        return cls(**out)

    @classmethod
    def from_config(cls, path=None) -> "GaitParams":
        from more_ros.config import config_path, load_params

        return cls.from_mapping(load_params(path or config_path(CONFIG_FILE), NODE_NAME))


def _rate_limit(current: float, target: float, max_step: float) -> float:
    return current + min(max(target - current, -max_step), max_step)


def _rotation_wxyz(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / math.sqrt(float(q @ q))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


class GaitController:
    """One 500 Hz tick: ``torques = ctl.step(command12, q, dq, quat_wxyz, gyro_body, lin_vel_body)``."""

    def __init__(self, params: GaitParams | Mapping[str, Any] | None = None):
        if params is None:
            params = GaitParams.from_config()
        elif not isinstance(params, GaitParams):
            params = GaitParams.from_mapping(params)
        self.params = params
        p = params
        self.kp_stance = np.tile(p.kp_stance, (4, 1))
        self.kd_stance = np.tile(p.kd_stance, (4, 1))
        self.kp_swing = np.tile(p.kp_swing, (4, 1))
        self.kd_swing = np.tile(p.kd_swing, (4, 1))
        self.torque_limits = go2.TORQUE_LIMITS_NM.reshape(4, 3)
        self.hip_xy_sign = np.array([[go2.LEG_SIGN_X[leg], go2.LEG_SIGN_Y[leg]] for leg in go2.LEGS])
        self.scheduler = GaitScheduler(p.duty)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        self.mode = "standup"
        self.mode_time_s = 0.0
        self.time_s = 0.0
        self.command = cmd.STAND_COMMAND.copy()
        self.v_xy = np.zeros(2)  # rate-limited commanded planar velocity (H frame)
        self.wz = 0.0
        self.height_m = cmd.NOMINAL_BODY_HEIGHT_M
        self.pitch_rad = 0.0
        self.width_m = cmd.NOMINAL_STANCE_WIDTH_M
        self.offsets = self.scheduler.offsets.copy()
        self.v_meas_xy = np.zeros(2)
        self.wz_meas = 0.0
        self.v_integral = np.zeros(2)
        self.wz_integral = 0.0
        self.feet_h = None  # (4, 3) foot targets in the heading frame
        self.start_feet_h = None
        self.liftoff_h = np.zeros((4, 3))
        self.stance = np.ones(4, dtype=bool)
        self.frozen = np.zeros(4, dtype=bool)
        self.q_des_prev = None
        self.scheduler.reset(0.0)

    def set_command(self, command12) -> np.ndarray:
        """Validate (CommandError on wrong length / non-finite) and clamp to the spec."""
        self.command = cmd.clamp(cmd.validate(command12))
        return self.command

    # ------------------------------------------------------------ geometry
    def nominal_feet_h(self) -> np.ndarray:
        """Stand / nominal foot centres (4, 3) in the heading frame for the current h, phi, sy."""
        feet = np.empty((4, 3))
        feet[:, 0] = self.hip_xy_sign[:, 0] * (go2.HIP_OFFSET_X_M * math.cos(self.pitch_rad)) \
            + self.params.foot_x_offset_m
        feet[:, 1] = self.hip_xy_sign[:, 1] * (0.5 * self.width_m)
        feet[:, 2] = -(self.height_m - go2.FOOT_RADIUS_M)
        return feet

    def _heading_to_base(self, feet_h: np.ndarray) -> np.ndarray:
        """Rotate H-frame points into the desired base frame (pitch phi, roll 0): p_B = R_y(phi)^T p_H."""
        c, s = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        out = np.empty_like(feet_h)
        out[:, 0] = c * feet_h[:, 0] - s * feet_h[:, 2]
        out[:, 1] = feet_h[:, 1]
        out[:, 2] = s * feet_h[:, 0] + c * feet_h[:, 2]
        return out

    # ---------------------------------------------------------------- tick
    def damping_torques(self, joint_vel) -> np.ndarray:
        """Legs in damping: tau = -kd dq (zero where the velocity is not finite)."""
        dq = np.nan_to_num(np.asarray(joint_vel, dtype=np.float64).reshape(-1), nan=0.0, posinf=0.0, neginf=0.0)
        return np.clip(-self.params.damping_kd * dq, -go2.TORQUE_LIMITS_NM, go2.TORQUE_LIMITS_NM)

    def step(self, command12, joint_pos, joint_vel, quat_wxyz, gyro_body, lin_vel_body=None,
             dt: float = go2.CONTROL_DT_S) -> np.ndarray:
        """One control tick -> joint torques (12,) in JOINT_NAMES order.

        ``command12`` None keeps the last command; a malformed one raises
        :class:`more_ros.command.CommandError` before any state changes.
        """
        if command12 is not None:
            self.set_command(command12)
        p = self.params
        c = self.command
        q = np.asarray(joint_pos, dtype=np.float64).reshape(4, 3)
        dq = np.asarray(joint_vel, dtype=np.float64).reshape(4, 3)
        rot = _rotation_wxyz(np.asarray(quat_wxyz, dtype=np.float64))
        # heading frame: remove yaw
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        cy, sy_ = math.cos(yaw), math.sin(yaw)
        rz_t = np.array([[cy, sy_, 0.0], [-sy_, cy, 0.0], [0.0, 0.0, 1.0]])
        rot_hb = rz_t @ rot  # body -> heading

        # measured twist in H (low-pass filtered)
        alpha = min(1.0, dt / max(p.velocity_filter_tau_s, dt))
        wz_now = float(rot_hb[2] @ np.asarray(gyro_body, dtype=np.float64))
        self.wz_meas += alpha * (wz_now - self.wz_meas)
        if lin_vel_body is not None:
            v_now = rot_hb[:2] @ np.asarray(lin_vel_body, dtype=np.float64)
            self.v_meas_xy += alpha * (v_now - self.v_meas_xy)
            have_velocity = True
        else:
            have_velocity = False

        # rate-limited references
        standing_wanted = cmd.is_terminal(c)
        v_target = np.zeros(2) if standing_wanted else c[[_I["vx"], _I["vy"]]]
        wz_target = 0.0 if standing_wanted else float(c[_I["wz"]])
        dv = p.accel_limit_mps2 * dt
        self.v_xy[0] = _rate_limit(self.v_xy[0], v_target[0], dv)
        self.v_xy[1] = _rate_limit(self.v_xy[1], v_target[1], dv)
        self.wz = _rate_limit(self.wz, wz_target, p.yaw_accel_limit_radps2 * dt)
        self.height_m = _rate_limit(self.height_m, cmd.NOMINAL_BODY_HEIGHT_M + c[_I["hz"]], p.height_rate_mps * dt)
        self.pitch_rad = _rate_limit(self.pitch_rad, c[_I["phi"]], p.pitch_rate_radps * dt)
        self.width_m = _rate_limit(self.width_m, c[_I["sy"]], p.width_rate_mps * dt)
        target_offsets = np.array([c[_I["theta1"]] + c[_I["theta2"]] + c[_I["theta3"]], c[_I["theta2"]],
                                   c[_I["theta3"]], c[_I["theta1"]]]) % 1.0
        delta = (target_offsets - self.offsets + 0.5) % 1.0 - 0.5
        self.offsets = (self.offsets + np.clip(delta, -p.phase_rate_cps * dt, p.phase_rate_cps * dt)) % 1.0
        frequency = float(c[_I["f"]])
        apex = float(c[_I["hzf"]])

        if self.feet_h is None:  # first tick after reset: start from where the feet are
            feet_b = kinematics.forward_base(q)
            self.feet_h = feet_b @ rot_hb.T
            self.start_feet_h = self.feet_h.copy()

        nominal = self.nominal_feet_h()
        self.time_s += dt
        self.mode_time_s += dt

        # ----- mode logic
        if self.mode == "standup":
            s = min(1.0, self.mode_time_s / p.stand_ramp_s)
            b = s * s * (3.0 - 2.0 * s)
            self.feet_h = self.start_feet_h + b * (nominal - self.start_feet_h)
            self.stance[:] = True
            if s >= 1.0:
                self._enter("stand")
        elif self.mode == "stand":
            # feet slide slowly to the nominal stance (hz, sy, phi changes while standing)
            step = 0.2 * dt
            self.feet_h += np.clip(nominal - self.feet_h, -step, step)
            self.stance[:] = True
            if not standing_wanted:
                self._enter("walk")
                self.scheduler.reset(0.0)
                self.frozen[:] = False
                self.v_integral[:] = 0.0
                self.wz_integral = 0.0
        if self.mode in ("walk", "stop"):
            self._walk_tick(nominal, frequency, apex, have_velocity, standing_wanted, dt)

        # ----- joint targets and torques
        feet_b = self._heading_to_base(self.feet_h)
        q_des = kinematics.inverse(feet_b - kinematics.HIP_POSITIONS)
        if self.q_des_prev is None:
            dq_des = np.zeros((4, 3))
        else:
            dq_des = (q_des - self.q_des_prev) / dt
        self.q_des_prev = q_des
        st = self.stance[:, None]
        kp = np.where(st, self.kp_stance, self.kp_swing)
        kd = np.where(st, self.kd_stance, self.kd_swing)
        tau = kp * (q_des - q) + kd * (dq_des - dq)
        # gravity feed-forward on stance legs: each pushes m g / (4 duty) down (stand: m g / n)
        n_support = 4.0 * p.duty if self.mode == "walk" else max(1.0, float(self.stance.sum()))
        fz = p.gravity_feedforward * go2.TOTAL_MASS_KG * GRAVITY_MPS2 / n_support
        down_b = -rot[2]  # world -z in base coordinates
        force = np.where(st, fz * down_b[None, :], 0.0)
        tau += kinematics.force_to_torque(q, force)
        return np.clip(tau, -self.torque_limits, self.torque_limits).reshape(-1)

    def _enter(self, mode: str) -> None:
        self.mode = mode
        self.mode_time_s = 0.0

    def _walk_tick(self, nominal, frequency, apex, have_velocity, standing_wanted, dt) -> None:
        p = self.params
        if standing_wanted and self.mode == "walk":
            self._enter("stop")
        elif not standing_wanted and self.mode == "stop":
            self._enter("walk")
            self.frozen[:] = False
        # velocity integrator (only while walking with feedback)
        if have_velocity and self.mode == "walk":
            self.v_integral += p.velocity_integrator_gain * (self.v_xy - self.v_meas_xy) * dt
            np.clip(self.v_integral, -p.velocity_integrator_limit_mps, p.velocity_integrator_limit_mps,
                    out=self.v_integral)
            self.wz_integral += p.yaw_integrator_gain * (self.wz - self.wz_meas) * dt
            self.wz_integral = min(max(self.wz_integral, -p.yaw_integrator_limit_radps), p.yaw_integrator_limit_radps)
        elif self.mode == "stop":
            self.v_integral *= 1.0 - min(1.0, 5.0 * dt)
            self.wz_integral *= 1.0 - min(1.0, 5.0 * dt)
        v_step = self.v_xy + self.v_integral
        wz_step = self.wz + self.wz_integral

        sched = self.scheduler
        sched.offsets[:] = self.offsets
        sched.advance(dt, frequency)
        if self.mode == "stop" and math.hypot(*self.v_xy) < p.stop_speed_mps and abs(self.wz) < 2 * p.stop_speed_mps:
            self.frozen |= sched.in_stance
        stance = sched.in_stance | self.frozen
        lifting = self.stance & ~stance
        if lifting.any():
            self.liftoff_h[lifting] = self.feet_h[lifting]
        self.stance = stance

        foot_placement.advance_stance_feet(self.feet_h, v_step, wz_step, dt, mask=stance)
        v_meas = self.v_meas_xy if have_velocity else self.v_xy
        # the feedback term compares the measured with the commanded (not integrator-shifted) velocity
        touchdown = foot_placement.touchdown_targets(
            nominal[:, :2], v_step, wz_step, v_meas - self.v_xy, sched.stance_duration_s(frequency),
            p.raibert_gain_s)
        target = np.empty((4, 3))
        target[:, :2] = touchdown
        target[:, 2] = nominal[:, 2]
        swinging = swing.swing_position(self.liftoff_h, target, sched.progress, nominal[:, 2], apex)
        self.feet_h = np.where(stance[:, None], self.feet_h, swinging)
        # planted feet settle to the commanded height / pitch
        self.feet_h[:, 2] = np.where(stance, nominal[:, 2], self.feet_h[:, 2])
        if self.mode == "stop" and self.frozen.all():
            self._enter("stand")
