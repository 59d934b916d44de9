"""Go2Sim: the MuJoCo Go2 in a flat arena or a task scene (no rclpy here).

One physics tick is ``go2.CONTROL_DT_S`` (0.002 s); joint torques are clipped
to the motor limits (``go2.TORQUE_LIMITS_NM``). ``reset(task, seed)`` builds
the task's scene from the seed (a new ``MjModel`` per task reset: hold no
reference to ``sim.model`` / ``sim.data`` across resets), the camera renders
only when asked, and the task's success / failure rules run after every tick.

    sim = Go2Sim(image_width=224, image_height=224)
    info = sim.reset("go_to", seed=3)      # info.instruction
    sim.step(torques)                      # (12,) N m in go2.JOINT_NAMES order
    rgb = sim.render_camera()              # (224, 224, 3) uint8
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from more_ros import go2
from sim_bridge import go2_model, tasks
from sim_bridge.suite import Suite

# Fall detection: the base below this height, or its up axis this far from vertical.
FALL_BASE_HEIGHT_M = 0.12  # crawling (commanded 0.17 m) stays above it; a collapsed Go2 rests at ~0.10 m
FALL_TILT_RAD = 1.0


def is_fallen(base_z_m: float, up_z: float) -> bool:
    """The fall test: base below FALL_BASE_HEIGHT_M, or its z axis tilted more than FALL_TILT_RAD
    (``up_z``: the world z component of the body's z axis)."""
    return bool(base_z_m < FALL_BASE_HEIGHT_M or up_z < math.cos(FALL_TILT_RAD))

# PD gains that hold the home pose where no gait controller runs (scene pictures, probes, benches)
HOLD_KP = 60.0
HOLD_KD = 4.0


@dataclass(frozen=True)
class TaskInfo:
    """What a reset produced: the task (None = flat arena), its seed and instruction."""
    task: str | None
    seed: int
    instruction: str
    speed: str = ""
    gait: str = ""


def yaw_quaternion(yaw_rad: float) -> np.ndarray:
    return np.array([np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)])


class Go2Sim:
    """The simulated Go2 (the module docstring shows the API)."""

    def __init__(self, image_width: int = 224, image_height: int = 224, suite=None):
        if image_width <= 0 or image_height <= 0:
            raise ValueError(f"image size must be positive, got {image_width}x{image_height}")
        self.image_width, self.image_height = int(image_width), int(image_height)
        self._buffer_px = max(640, self.image_width, self.image_height)
        self.suite = suite
        self._renderer = None
        self._renderer_model = None
        self._flat_model = None
        self.task = None  # the live task object (sim_bridge.tasks.Task) or None
        self.info = TaskInfo(None, 0, "")
        self._phase, self._reason = "running", ""
        self.reset(None, 0)

    # ------------------------------------------------------------------ reset
    def reset(self, task: str | None = None, seed: int = 0) -> TaskInfo:
        """Start an episode: ``task`` None is the empty flat arena; else a task family name.

        A refused request (unknown task, bad suite) raises and leaves the current episode as it was.
        """
        seed = int(seed)
        if task is None:
            if self._flat_model is None:
                self._flat_model = go2_model.build_model(image_size_px=self._buffer_px)
            new_task, model, start = None, self._flat_model, (0.0, 0.0, 0.0)
            info = TaskInfo(None, seed, "")
        else:
            if self.suite is None:
                self.suite = Suite.default()
            new_task = tasks.make(task, seed, suite=self.suite)
            model = new_task.build_model(image_size_px=self._buffer_px)
            start = new_task.start_pose
            info = TaskInfo(task, seed, new_task.instruction, new_task.speed_word, new_task.gait_word)
        self.task, self.info = new_task, info
        self._bind(model)
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._home_key)
        x, y, yaw = start
        self.data.qpos[0:2] = (x, y)
        self.data.qpos[3:7] = yaw_quaternion(yaw)
        if self.task is not None:
            self.task.initialise(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self._phase, self._reason = "running", ""
        return self.info

    def _bind(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self._home_key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in go2.JOINT_NAMES]
        self._qadr = np.array([model.jnt_qposadr[j] for j in jid])
        self._vadr = np.array([model.jnt_dofadr[j] for j in jid])
        aid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{n}_motor") for n in go2.JOINT_NAMES]
        if aid != list(range(go2.NUM_JOINTS)):
            raise RuntimeError("actuators are not in go2.JOINT_NAMES order")
        self._base_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, go2_model.BASE_BODY)
        self._foot_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
                                   for g in go2_model.FOOT_GEOMS])
        self._camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, go2_model.CAMERA_NAME)
        self._sensor = {}
        for name in ("gyro", "accelerometer", "orientation"):
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
            adr, dim = model.sensor_adr[sid], model.sensor_dim[sid]
            self._sensor[name] = slice(adr, adr + dim)

    # ------------------------------------------------------------------ stepping
    def step(self, torques) -> None:
        """One physics tick with joint torques (12,) in JOINT_NAMES order, clipped to the limits."""
        tau = np.asarray(torques, dtype=np.float64).reshape(-1)
        # (a sum is finite only if every term is: one cheap check for NaN and inf)
        if tau.shape[0] != go2.NUM_JOINTS or not math.isfinite(tau.sum()):
            raise ValueError(f"torques must be {go2.NUM_JOINTS} finite values, got {tau.tolist()}")
        ctrl = self.data.ctrl
        np.minimum(tau, go2.TORQUE_LIMITS_NM, out=ctrl)
        np.maximum(ctrl, -go2.TORQUE_LIMITS_NM, out=ctrl)
        mujoco.mj_step(self.model, self.data)
        self._update_status()

    def hold_home_torques(self) -> np.ndarray:
        """PD torques (12,) towards the standing home pose."""
        return HOLD_KP * (go2.HOME_POSE - self.joint_positions()) - HOLD_KD * self.joint_velocities()

    def stand(self, seconds: float) -> None:
        """Hold the home pose for ``seconds`` of sim time, so the robot has settled on its feet."""
        for _ in range(int(round(seconds / go2.CONTROL_DT_S))):
            self.step(self.hold_home_torques())

    def _update_status(self) -> None:
        if self._phase != "running":
            return
        if self.task is None:
            if self.fallen:
                self._phase, self._reason = "failure", "fell"
            return
        phase, reason = self.task.evaluate(self)
        if phase != "running":
            self._phase, self._reason = phase, reason

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    # ------------------------------------------------------------------ state
    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._qadr].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self._vadr].copy()

    def base_position(self) -> np.ndarray:
        return self.data.qpos[0:3].copy()

    def base_quaternion(self) -> np.ndarray:
        """(w, x, y, z), world frame."""
        return self.data.qpos[3:7].copy()

    def base_rotation(self) -> np.ndarray:
        """3x3 body-to-world rotation."""
        return self.data.xmat[self._base_id].reshape(3, 3).copy()

    def base_yaw_rad(self) -> float:
        r = self.data.xmat[self._base_id]  # row-major 3x3: r[3] = R10, r[0] = R00
        return math.atan2(r[3], r[0])

    def base_linear_velocity_body(self) -> np.ndarray:
        return self.base_rotation().T @ self.data.qvel[0:3]

    def base_angular_velocity_body(self) -> np.ndarray:
        return self.data.qvel[3:6].copy()  # the free joint's angular velocity is in the body frame

    def imu(self) -> dict:
        s = self.data.sensordata
        return {"quaternion": s[self._sensor["orientation"]].copy(),
                "gyro": s[self._sensor["gyro"]].copy(),
                "accelerometer": s[self._sensor["accelerometer"]].copy()}

    def foot_positions_world(self) -> np.ndarray:
        """(4, 3) foot sphere centres in go2.LEGS order."""
        return self.data.geom_xpos[self._foot_ids].copy()

    @property
    def fallen(self) -> bool:
        """Base below FALL_BASE_HEIGHT_M or tilted more than FALL_TILT_RAD from upright."""
        return is_fallen(self.data.qpos[2], self.data.xmat[self._base_id][8])

    # ------------------------------------------------------------------ task
    def task_status(self) -> dict:
        return {"task": self.info.task, "instruction": self.info.instruction, "seed": self.info.seed,
                "phase": self._phase, "success": self._phase == "success", "reason": self._reason,
                "time_s": round(self.time_s, 4)}

    def privileged(self) -> dict:
        """Everything a scripted expert may read: robot pose plus the task's scene facts."""
        out = {"task": self.info.task, "seed": self.info.seed, "instruction": self.info.instruction,
               "speed": self.info.speed, "gait": self.info.gait,
               "robot_xy": self.base_position()[:2].tolist(), "robot_z": float(self.data.qpos[2]),
               "robot_yaw": self.base_yaw_rad(), "time_s": self.time_s}
        if self.task is not None:
            out.update(self.task.privileged(self))
        return out

    # ------------------------------------------------------------------ rendering
    def _ensure_renderer(self):
        # render sets MUJOCO_GL (and LP_NUM_THREADS) on import: only a sim that draws picks a GL backend
        from sim_bridge.render import SceneRenderer

        if self._renderer is None:
            self._renderer = SceneRenderer(self._buffer_px, self._buffer_px)
        if self._renderer_model is not self.model:
            self._renderer.bind(self.model)
            self._renderer_model = self.model
        return self._renderer

    def render_camera(self) -> np.ndarray:
        """The front camera, uint8 (image_height, image_width, 3) RGB."""
        return self._ensure_renderer().render_camera(self.data, self._camera_id, self.image_width,
                                                     self.image_height)

    def render_follow(self, width: int = 320, height: int = 240, distance_m: float = 1.4,
                      side_deg: float = 70.0, elevation_deg: float = -12.0) -> np.ndarray:
        """The robot from beside and a little behind it, following it: where a gait shows."""
        x, y, z = self.base_position()
        azimuth = np.degrees(self.base_yaw_rad()) + side_deg  # MuJoCo's azimuth: the direction looked along
        return self._ensure_renderer().render_free(self.data, (x, y, max(z - 0.1, 0.1)), distance_m, azimuth,
                                                   elevation_deg, width, height)

    def render_topdown(self, width: int = 480, height: int = 480) -> np.ndarray:
        """The scene from straight above (x right, y up), centred between robot and task area."""
        return self.render_topdown_with_extent(width, height)[0]

    def render_topdown_with_extent(self, width: int = 480, height: int = 480):
        """(picture, (x0, x1, y0, y1)): the top-down view and the floor area it covers, in metres.

        Column 0 is x0 and row 0 is y1 (``imshow(img, extent=..., origin="upper")``); the view is
        orthographic, so the mapping holds at every height.
        """
        if self.task is not None:
            centre, span = self.task.view_centre_span(self)
        else:
            centre, span = self.base_position()[:2], 3.0
        img = self._ensure_renderer().render_topdown(self.data, centre, span, width, height)
        half_y, half_x = span / 2, span / 2 * width / height
        extent = (float(centre[0] - half_x), float(centre[0] + half_x),
                  float(centre[1] - half_y), float(centre[1] + half_y))
        return img, extent

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
            self._renderer_model = None
