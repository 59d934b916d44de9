"""GaitController: the 12-D MoRE command to Go2 joint torques, one 500 Hz tick at a time.

The pipeline of one tick (unitree_guide-style split, each step its own module):

1. validate + clamp the command (:mod:`more_ros.command`), rate-limit it;
2. advance the phase clock (:mod:`.gait_scheduler`, walk-these-ways foot phases);
3. stance feet move in the heading frame at the commanded body twist, swing
   feet fly from lift-off to a Raibert touchdown point (:mod:`.foot_placement`,
   :mod:`.swing`) with apex ``hzf``;
4. the heading-frame foot targets go into the base frame -- planted feet by
   the commanded attitude (pitch ``phi``, no roll), so their PD pulls the body
   towards it; swing feet by the measured attitude, so they land where planned --
   offset by the hips and solved by analytic IK (:mod:`.kinematics`);
5. joint PD (stance / swing gains) plus a gravity feed-forward tau = J^T F on
   the stance legs (each pushes m g / (4 duty): on average 4 duty feet are
   planted, so the gait carries m g whatever theta1..3 are), clipped to
   :data:`more_ros.go2.TORQUE_LIMITS_NM`.

Body height ``hz`` is an offset from ``command.NOMINAL_BODY_HEIGHT_M``; stance
width ``sy`` is the foot-to-foot lateral distance; the command's velocities
ramp at ``accel_limit_mps2`` and a small integrator on the velocity error
removes the steady-state lag (the usual Raibert-trot recipe: with it a PD + analytic-IK trot
tracks vx 0.3-0.8 m/s within a few per cent; ``more-ros bench gait`` measures this one).

Feasibility limits on the command (the command space holds combinations the
legs cannot do):

* foot targets stay within ``max_foot_offset_m`` of their nominal points (the
  legs' workspace: a long stride at a low step frequency slows the robot
  instead of over-stretching the legs). Measured on 150 random constant
  commands from a stand: 13 % fell with a 0.18 / 0.10 m box, 5 % with 0.12 / 0.05 m;
* the pitch is limited so that no hip comes below ``min_hip_height_m``;
* the swing apex is limited so that no swing foot comes within
  ``min_leg_length_m`` of its hip (a low body cannot lift its feet far);
* stride governor: the commanded twist (vx, vy, wz) is scaled by one factor
  until every foot's half-stride (v + wz x p_nominal) T_stance / 2 fits in
  ``max_foot_offset_m - stride_margin_m`` (T_stance = duty / f: a low step
  frequency allows a slower walk), and the stepping twist (ramped command plus
  velocity integrator) is governed the same way; while it cuts, the integrators
  hold (anti-windup: a wound-up integrator overstrode at the next, slower
  command). The benchmark's tracking rows are measured against the command as
  sent, not the governed one;
* at a low step frequency the stance fraction rises from ``duty`` to
  1 - f ``max_swing_s`` (rate-limited), so no swing lasts longer than
  ``max_swing_s`` (at f >= 3 Hz the duty stays 0.55; the step frequency is f
  as commanded). 20 random-command soaks (60 s, seeds 0..19): 13 falls before
  these limits, 2 with the governor and ``phase_rate_cps`` 0.5 (theta1..3
  blend more slowly through the phase clock; 1.0 before), 1 with max_swing_s too,
  0 with ``min_leg_length_m`` 0.12 (0.10 before: a lower swing apex at a low body).

The stance fraction is 0.55 rather than walk-these-ways' 0.5: it cut the falls
of eight 60 s random-command soaks from 7 to 5.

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
from more_ros.config import config_path, load_params
from more_ros.control import foot_placement, kinematics, swing
from more_ros.control.gait_scheduler import GaitScheduler, foot_phase_offsets

GRAVITY_MPS2 = 9.81
NODE_NAME = "gait_controller_node"
CONFIG_FILE = "gait.yaml"

_I = cmd.INDEX
_VX, _VY, _WZ, _TH1, _TH2, _TH3 = (_I[n] for n in ("vx", "vy", "wz", "theta1", "theta2", "theta3"))
_F, _HZ, _PHI, _SY, _HZF, _T = (_I[n] for n in ("f", "hz", "phi", "sy", "hzf", "T"))


@dataclass
class GaitParams:
    """Gains and limits (config/gait.yaml, section gait_controller_node)."""

    kp_stance: tuple[float, float, float] = (60.0, 60.0, 60.0)  # N m / rad, hip thigh calf
    kd_stance: tuple[float, float, float] = (2.0, 2.0, 2.0)  # N m s / rad
    kp_swing: tuple[float, float, float] = (40.0, 40.0, 40.0)
    kd_swing: tuple[float, float, float] = (1.5, 1.5, 1.5)
    damping_kd: float = 3.0  # legs-in-damping mode (no valid state / command)
    duty: float = 0.55  # stance fraction of each foot's cycle (walk-these-ways: 0.5)
    gravity_feedforward: float = 1.0  # fraction of m g carried by stance-leg feed-forward
    raibert_gain_s: float = 0.1  # k in p_td = ... + k (v_meas - v_cmd)
    velocity_filter_tau_s: float = 0.05
    velocity_integrator_gain: float = 3.0  # 1/s
    velocity_integrator_limit_mps: float = 0.5
    yaw_integrator_gain: float = 3.0
    yaw_integrator_limit_radps: float = 0.4
    accel_limit_mps2: float = 2.0  # command ramp
    yaw_accel_limit_radps2: float = 4.0
    height_rate_mps: float = 0.3
    pitch_rate_radps: float = 1.0
    width_rate_mps: float = 0.3
    phase_rate_cps: float = 0.5  # theta change, cycles per second
    foot_x_offset_m: float = 0.0  # nominal foot x relative to the hip x
    stand_ramp_s: float = 0.6  # stand-up interpolation after reset
    stop_speed_mps: float = 0.05  # below this a stopping gait plants its feet
    max_foot_offset_m: tuple[float, float] = (0.13, 0.05)  # |x|, |y| of a foot target from its nominal point
    min_hip_height_m: float = 0.12  # pitch is limited so that no hip comes lower (low body + big pitch)
    min_leg_length_m: float = 0.12  # swing apex is limited so that no swing foot comes closer to its hip
    swing_measured_attitude: bool = True  # swing feet placed with the measured (not commanded) tilt
    max_swing_s: float = 0.15  # > 0: at low f the duty rises (0.5 / s) so a swing lasts at most this long
    stride_margin_m: tuple[float, float] = (0.0, 0.015)  # governor: reach kept free for feedback, |x|, |y|

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None) -> "GaitParams":
        """Parameters by name (unknown names are an error); missing ones keep their defaults."""
        values = dict(values or {})
        known = {f.name: f for f in fields(cls)}
        unknown = set(values) - set(known)
        if unknown:
            raise ValueError(f"unknown gait parameters {sorted(unknown)}; known: {', '.join(known)}")
        out = {}
        for name, value in values.items():
            default = known[name].default
            if isinstance(default, tuple):
                if len(value) != len(default):
                    raise ValueError(f"gait parameter {name} needs {len(default)} values, got {value!r}")
                out[name] = tuple(float(x) for x in value)
            elif isinstance(default, bool):
                out[name] = bool(value)
            else:
                out[name] = float(value)
        return cls(**out)

    @classmethod
    def from_config(cls, path=None) -> "GaitParams":
        """The controller's entries of config/gait.yaml (the node's own entries are skipped)."""
        section = load_params(path or config_path(CONFIG_FILE), NODE_NAME)
        names = {f.name for f in fields(cls)}
        return cls.from_mapping({k: v for k, v in section.items() if k in names})

    def as_dict(self) -> dict[str, Any]:
        return {f.name: (list(getattr(self, f.name)) if isinstance(f.default, tuple) else getattr(self, f.name))
                for f in fields(self)}


def _rate_limit(current: float, target: float, max_step: float) -> float:
    return current + min(max(target - current, -max_step), max_step)


def _clip(x: np.ndarray, low, high, out: np.ndarray | None = None) -> np.ndarray:
    """np.clip without its Python-level overhead (this runs several times per tick)."""
    return np.minimum(np.maximum(x, low, out=out), high, out=out)


def heading_rotation(quat_wxyz) -> tuple[np.ndarray, float]:
    """(R_HB, yaw): body -> heading-frame rotation (roll and pitch only) and the yaw angle."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    norm2 = w * w + x * x + y * y + z * z
    if not norm2 > 1e-12:  # no usable orientation (also NaN): assume level
        w, x, y, z, norm2 = 1.0, 0.0, 0.0, 0.0, 1.0
    n = 1.0 / math.sqrt(norm2)
    w, x, y, z = w * n, x * n, y * n, z * n
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    yaw = math.atan2(r10, r00)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rot_hb = np.array([[cy * r00 + sy * r10, cy * r01 + sy * r11, cy * r02 + sy * r12],
                       [-sy * r00 + cy * r10, -sy * r01 + cy * r11, -sy * r02 + cy * r12],
                       [r20, r21, r22]])
    return rot_hb, yaw


class GaitController:
    """One 500 Hz tick: ``torques = ctl.step(command12, q, dq, quat_wxyz, gyro_body, lin_vel_body)``.

    Modes: ``standup`` (after reset: the feet move from where they are to the
    stand pose over ``stand_ramp_s``), ``stand`` (all feet planted; T = 1),
    ``walk`` (the gait runs; T = 0, also at zero velocity: stepping in place),
    ``stop`` (T = 1 while walking: the velocity ramps to zero, then each foot
    stays planted once it lands, then ``stand``).
    """

    def __init__(self, params: GaitParams | Mapping[str, Any] | None = None):
        if params is None:
            params = GaitParams.from_config()
        elif not isinstance(params, GaitParams):
            params = GaitParams.from_mapping(params)
        self.params = params
        p = params
        self.kp = {True: np.array(p.kp_stance), False: np.array(p.kp_swing)}
        self.kd = {True: np.array(p.kd_stance), False: np.array(p.kd_swing)}
        self._gain_cache: dict[tuple[bool, ...], tuple[np.ndarray, np.ndarray]] = {}
        self.torque_limits = go2.TORQUE_LIMITS_NM.copy()
        self.sign_x = [go2.LEG_SIGN_X[leg] for leg in go2.LEGS]
        self.sign_y = [go2.LEG_SIGN_Y[leg] for leg in go2.LEGS]
        self.hips = [tuple(h) for h in kinematics.HIP_POSITIONS.tolist()]
        self.thigh_offsets = kinematics.THIGH_OFFSETS_Y.tolist()
        self.scheduler = GaitScheduler(p.duty)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        self.mode = "standup"
        self.mode_time_s = 0.0
        self.time_s = 0.0
        self.command = cmd.STAND_COMMAND.copy()
        self.v_xy = [0.0, 0.0]  # rate-limited commanded planar velocity (heading frame)
        self.wz = 0.0
        self.twist_target = (0.0, 0.0, 0.0)  # the governed (vx, vy, wz) the ramps move towards
        self.height_m = cmd.NOMINAL_BODY_HEIGHT_M
        self.pitch_rad = 0.0
        self.width_m = cmd.NOMINAL_STANCE_WIDTH_M
        self.offsets = foot_phase_offsets(*cmd.GAIT_PRESETS["trot"])
        self.have_velocity = False
        self.v_meas_xy = [0.0, 0.0]
        self.wz_meas = 0.0
        self.v_integral = [0.0, 0.0]
        self.wz_integral = 0.0
        self.feet_h: list[list[float]] | None = None  # foot targets in the heading frame, per leg
        self.start_feet_h: list[list[float]] = []
        self.liftoff_h = [[0.0, 0.0, 0.0] for _ in range(4)]
        self.stance = [True] * 4
        self.frozen = [False] * 4
        self.q_des = np.zeros(12)
        self.q_des_prev: np.ndarray | None = None
        self.scheduler.duty = self.params.duty
        self.scheduler.reset(0.0)

    def set_command(self, command12) -> np.ndarray:
        """Validate (CommandError on wrong length / non-finite) and clamp to the spec."""
        self.command = cmd.clamp(cmd.validate(command12))
        return self.command

    # ------------------------------------------------------------ geometry
    def nominal_foot(self, leg: int) -> tuple[float, float, float]:
        """Stand / nominal foot centre of ``leg`` in the heading frame for the current h, phi, sy."""
        return (self.sign_x[leg] * go2.HIP_OFFSET_X_M * math.cos(self.pitch_rad) + self.params.foot_x_offset_m,
                self.sign_y[leg] * 0.5 * self.width_m,
                -(self.height_m - go2.FOOT_RADIUS_M))

    # ---------------------------------------------------------------- tick
    def damping_torques(self, joint_vel) -> np.ndarray:
        """Legs in damping: tau = -kd dq (zero where the velocity is not finite)."""
        dq = np.nan_to_num(np.asarray(joint_vel, dtype=np.float64).reshape(-1), nan=0.0, posinf=0.0, neginf=0.0)
        return _clip(-self.params.damping_kd * dq, -go2.TORQUE_LIMITS_NM, go2.TORQUE_LIMITS_NM)

    def step(self, command12, joint_pos, joint_vel, quat_wxyz, gyro_body, lin_vel_body=None,
             dt: float = go2.CONTROL_DT_S) -> np.ndarray:
        """One control tick -> joint torques (12,) in JOINT_NAMES order.

        ``command12`` None keeps the last command; a malformed one raises
        :class:`more_ros.command.CommandError` before any state changes.
        ``lin_vel_body`` None: no velocity feedback this tick.
        """
        if command12 is not None:
            self.set_command(command12)
        p = self.params
        q = np.asarray(joint_pos, dtype=np.float64).reshape(-1)
        dq = np.asarray(joint_vel, dtype=np.float64).reshape(-1)
        if q.shape[0] != go2.NUM_JOINTS or dq.shape[0] != go2.NUM_JOINTS:
            raise ValueError(f"joint state must have {go2.NUM_JOINTS} positions and velocities")
        rot_hb, _ = heading_rotation(quat_wxyz)
        q_list = q.tolist()
        self._measure(rot_hb, gyro_body, lin_vel_body, dt)
        standing_wanted = self._track_references(dt)
        if self.feet_h is None:  # first tick after reset: start from where the feet are
            feet_b = kinematics.forward_base(q.reshape(4, 3))
            self.feet_h = (feet_b @ rot_hb.T).tolist()
            self.start_feet_h = [list(f) for f in self.feet_h]
        nominal = [self.nominal_foot(leg) for leg in range(4)]
        self.time_s += dt
        self.mode_time_s += dt

        if self.mode == "standup":
            s = min(1.0, self.mode_time_s / p.stand_ramp_s)
            b = s * s * (3.0 - 2.0 * s)
            for leg in range(4):
                start, nom = self.start_feet_h[leg], nominal[leg]
                self.feet_h[leg] = [start[k] + b * (nom[k] - start[k]) for k in range(3)]
            self.stance = [True] * 4
            if s >= 1.0:
                self._enter("stand")
        elif self.mode == "stand":
            # planted feet slide slowly to the nominal stance (hz, sy, phi changes while standing)
            step = 0.2 * dt
            for leg in range(4):
                foot, nom = self.feet_h[leg], nominal[leg]
                self.feet_h[leg] = [foot[k] + min(max(nom[k] - foot[k], -step), step) for k in range(3)]
            self.stance = [True] * 4
            if not standing_wanted:
                self._enter("walk")
                self.scheduler.reset(0.0)
                self.frozen = [False] * 4
                self.v_integral = [0.0, 0.0]
                self.wz_integral = 0.0
        if self.mode in ("walk", "stop"):
            self._walk_tick(nominal, standing_wanted, dt)
        return self._joint_torques(q, q_list, dq, rot_hb, dt)

    # ------------------------------------------------------------ tick parts
    def _measure(self, rot_hb: np.ndarray, gyro_body, lin_vel_body, dt: float) -> None:
        """Low-pass filtered heading-frame twist from the IMU gyro and the body velocity."""
        alpha = min(1.0, dt / max(self.params.velocity_filter_tau_s, dt))
        r = rot_hb.tolist()
        g = [float(v) for v in gyro_body]
        wz_now = r[2][0] * g[0] + r[2][1] * g[1] + r[2][2] * g[2]
        self.wz_meas += alpha * (wz_now - self.wz_meas)
        self.have_velocity = lin_vel_body is not None
        if self.have_velocity:
            v = [float(x) for x in lin_vel_body]
            for i in (0, 1):
                now = r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2]
                self.v_meas_xy[i] += alpha * (now - self.v_meas_xy[i])

    def _track_references(self, dt: float) -> bool:
        """Rate-limit the commanded references; True when the command asks to stand (T = 1)."""
        p = self.params
        c = self.command.tolist()
        standing_wanted = c[_T] >= 0.5
        moving = self.mode == "walk" and not standing_wanted  # velocity ramps only once stepping
        dv = p.accel_limit_mps2 * dt
        if moving:
            self.twist_target = self._stride_governor(c[_VX], c[_VY], c[_WZ], c[_F], p.stride_margin_m)
        else:
            self.twist_target = (0.0, 0.0, 0.0)
        self.v_xy[0] = _rate_limit(self.v_xy[0], self.twist_target[0], dv)
        self.v_xy[1] = _rate_limit(self.v_xy[1], self.twist_target[1], dv)
        self.wz = _rate_limit(self.wz, self.twist_target[2], p.yaw_accel_limit_radps2 * dt)
        self.height_m = _rate_limit(self.height_m, cmd.NOMINAL_BODY_HEIGHT_M + c[_HZ], p.height_rate_mps * dt)
        # a low body cannot pitch far: keep both hip pairs min_hip_height_m above the ground
        room = max(0.0, min(1.0, (self.height_m - p.min_hip_height_m) / go2.HIP_OFFSET_X_M))
        max_pitch = math.asin(room)
        pitch_target = min(max(c[_PHI], -max_pitch), max_pitch)
        self.pitch_rad = _rate_limit(self.pitch_rad, pitch_target, p.pitch_rate_radps * dt)
        self.width_m = _rate_limit(self.width_m, c[_SY], p.width_rate_mps * dt)
        targets = foot_phase_offsets(c[_TH1], c[_TH2], c[_TH3])
        max_step = p.phase_rate_cps * dt
        off = self.offsets
        for i in range(4):  # move each foot's phase offset the short way round the circle
            delta = (targets[i] - off[i] + 0.5) % 1.0 - 0.5
            if delta != 0.0:
                off[i] = (off[i] + min(max(delta, -max_step), max_step)) % 1.0
        return standing_wanted

    def _stride_governor(self, vx: float, vy: float, wz: float, frequency: float,
                         margin: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float, float]:
        """The twist scaled down (one factor for all three) until every stance foot's half-stride
        (v + wz x p_nominal) T_stance / 2 fits in ``max_foot_offset_m - margin``."""
        p = self.params
        half_t = 0.5 * self.scheduler.stance_duration_s(frequency)
        gx = max(1e-3, p.max_foot_offset_m[0] - margin[0])
        gy = max(1e-3, p.max_foot_offset_m[1] - margin[1])
        ny = 0.5 * self.width_m
        nx = go2.HIP_OFFSET_X_M
        dx = (abs(vx) + abs(wz) * ny) * half_t
        dy = (abs(vy) + abs(wz) * nx) * half_t
        scale = min(1.0, gx / max(dx, 1e-9), gy / max(dy, 1e-9))
        return vx * scale, vy * scale, wz * scale

    def _enter(self, mode: str) -> None:
        self.mode = mode
        self.mode_time_s = 0.0

    def _walk_tick(self, nominal, standing_wanted: bool, dt: float) -> None:
        """Advance the gait clock and move every foot target one tick (stance drift or swing)."""
        p = self.params
        c = self.command
        if standing_wanted and self.mode == "walk":
            self._enter("stop")
        elif not standing_wanted and self.mode == "stop":
            self._enter("walk")
            self.frozen = [False] * 4
        frequency = float(c[_F])
        # the stepping twist (ramped command + integrator) is governed too; while the governor
        # cuts it the integrator holds (anti-windup: a wound-up integrator overstrides at the
        # next, slower command)
        vx, vy, wz = self._stride_governor(self.v_xy[0] + self.v_integral[0], self.v_xy[1] + self.v_integral[1],
                                           self.wz + self.wz_integral, frequency, p.stride_margin_m)
        self._integrate_velocity_error(dt, hold=abs(vx - self.v_xy[0] - self.v_integral[0])
                                       + abs(vy - self.v_xy[1] - self.v_integral[1])
                                       + abs(wz - self.wz - self.wz_integral) > 1e-9)
        # a low body cannot lift its feet far: keep min_leg_length_m between hip and swing foot
        apex = min(float(c[_HZF]), max(0.0, self.height_m - go2.FOOT_RADIUS_M - p.min_leg_length_m))
        sched = self.scheduler
        if p.max_swing_s > 0.0:
            duty_target = max(p.duty, 1.0 - frequency * p.max_swing_s)
            sched.duty = _rate_limit(sched.duty, duty_target, 0.5 * dt)
        sched.offsets = self.offsets
        sched.advance(dt, frequency)
        planting = (self.mode == "stop" and math.hypot(self.v_xy[0], self.v_xy[1]) < p.stop_speed_mps
                    and abs(self.wz) < 2.0 * p.stop_speed_mps)
        # the feedback term compares the measured with the commanded (not integrator-shifted) velocity
        if self.have_velocity:
            ex, ey = self.v_meas_xy[0] - self.v_xy[0], self.v_meas_xy[1] - self.v_xy[1]
        else:
            ex = ey = 0.0
        t_stance = sched.stance_duration_s(frequency)
        reach_x, reach_y = p.max_foot_offset_m
        for leg in range(4):
            if planting and sched.in_stance[leg]:
                self.frozen[leg] = True  # a stopping gait plants each foot as it lands
            stance = sched.in_stance[leg] or self.frozen[leg]
            foot = self.feet_h[leg]
            nx, ny, nz = nominal[leg]
            if stance:
                x, y = foot_placement.planted_foot_step(foot[0], foot[1], vx, vy, wz, dt)
                z = nz  # planted feet settle to the commanded height / pitch
            else:
                if self.stance[leg]:  # lift-off
                    self.liftoff_h[leg] = list(foot)
                tx, ty = foot_placement.touchdown_point(nx, ny, vx, vy, wz, ex, ey, t_stance, p.raibert_gain_s)
                # keep the touchdown in the leg's workspace around its nominal point
                tx = min(max(tx, nx - reach_x), nx + reach_x)
                ty = min(max(ty, ny - reach_y), ny + reach_y)
                x, y, z = swing.swing_point(self.liftoff_h[leg], (tx, ty), sched.progress[leg], nz, apex)
            self.feet_h[leg] = [min(max(x, nx - reach_x), nx + reach_x), min(max(y, ny - reach_y), ny + reach_y), z]
            self.stance[leg] = stance
        if self.mode == "stop" and all(self.frozen):
            self._enter("stand")

    def _integrate_velocity_error(self, dt: float, hold: bool = False) -> None:
        """The small velocity integrator: steps at v_cmd + I, dI/dt = k (v_cmd - v_meas).

        It runs only while walking with velocity feedback and once the command
        ramp has settled (the lag while accelerating is not an error); it decays
        while stopping.
        """
        p = self.params
        target = self.twist_target
        settled = abs(self.v_xy[0] - target[0]) + abs(self.v_xy[1] - target[1]) < 1e-9
        if hold:  # the governor cuts the stepping twist: the integrators hold (anti-windup)
            return
        if self.have_velocity and self.mode == "walk" and settled:
            lim = p.velocity_integrator_limit_mps
            for i in (0, 1):
                val = self.v_integral[i] + p.velocity_integrator_gain * (self.v_xy[i] - self.v_meas_xy[i]) * dt
                self.v_integral[i] = min(max(val, -lim), lim)
            lim = p.yaw_integrator_limit_radps
            val = self.wz_integral + p.yaw_integrator_gain * (self.wz - self.wz_meas) * dt
            self.wz_integral = min(max(val, -lim), lim)
        elif self.mode == "stop":
            decay = 1.0 - min(1.0, 5.0 * dt)
            self.v_integral = [decay * v for v in self.v_integral]
            self.wz_integral *= decay

    def _gains(self, stance: tuple[bool, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) (12,) for a stance pattern (16 patterns, built once each)."""
        gains = self._gain_cache.get(stance)
        if gains is None:
            gains = (np.concatenate([self.kp[st] for st in stance]), np.concatenate([self.kd[st] for st in stance]))
            self._gain_cache[stance] = gains
        return gains

    def _joint_torques(self, q: np.ndarray, q_list: list, dq: np.ndarray, rot_hb: np.ndarray,
                       dt: float) -> np.ndarray:
        """IK of the foot targets, joint PD, stance-leg gravity feed-forward, motor limits."""
        p = self.params
        r = rot_hb.tolist()
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        # gravity feed-forward: each stance foot pushes m g / (4 duty) down while stepping
        # (on average 4 duty feet are planted), m g / n when all n are planted
        n_planted = sum(self.stance)
        n_support = 4.0 * self.scheduler.duty if self.mode == "walk" else max(1.0, float(n_planted))
        fz = p.gravity_feedforward * go2.TOTAL_MASS_KG * GRAVITY_MPS2 / n_support
        down = (-fz * r[2][0], -fz * r[2][1], -fz * r[2][2])  # world -z in base coordinates
        q_des = [0.0] * 12
        ff = [0.0] * 12
        kp, kd = self._gains(tuple(self.stance))
        for leg in range(4):
            hx, hy, hz = self.hips[leg]
            x, y, z = self.feet_h[leg]
            stance = self.stance[leg]
            if stance or not p.swing_measured_attitude:
                # planted: the commanded attitude (their PD pulls the base towards it), p_B = R_y(phi)^T p_H
                bx, by, bz = cp * x - sp * z, y, sp * x + cp * z
            else:
                # swinging: the measured attitude, so the foot lands where the heading frame says
                bx = r[0][0] * x + r[1][0] * y + r[2][0] * z
                by = r[0][1] * x + r[1][1] * y + r[2][1] * z
                bz = r[0][2] * x + r[1][2] * y + r[2][2] * z
            ly = self.thigh_offsets[leg]
            i = 3 * leg
            q_des[i:i + 3] = kinematics.leg_inverse(bx - hx, by - hy, bz - hz, ly)
            if stance:
                ff[i:i + 3] = kinematics.leg_force_torque(q_list[i], q_list[i + 1], q_list[i + 2], ly, *down)
        q_des = np.array(q_des)
        dq_des = (q_des - (q_des if self.q_des_prev is None else self.q_des_prev)) * (1.0 / dt)
        self.q_des_prev = q_des
        self.q_des = q_des
        tau = kp * (q_des - q) + kd * (dq_des - dq) + np.array(ff)
        return _clip(tau, -self.torque_limits, self.torque_limits, out=tau)
