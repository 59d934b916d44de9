"""Unload: carry a ball in the tray on the back to the named traybox and tip it in.

The tray (``go2_model._tray_xml``) is open at the front and tilted nose-up by
``go2_model.TRAY_TILT_RAD`` (0.15 rad): walking keeps the ball against its
back wall; pitching the body nose-down (command phi of about 0.3-0.4 rad)
rolls it forward over the head, so the robot must stand facing the traybox,
its nose over or just before the near wall.

Success (QUART's rule, "the ball ends within 0.10 m of the tray"): the ball is
down (centre below the traybox rim) and horizontally inside the traybox's
inner square grown by ``success_margin_m``. Failure: the ball is down
anywhere else (dropped), or in a traybox of another colour.
"""
from __future__ import annotations

import mujoco
import numpy as np

from more_ros.geometry import to_local
from sim_bridge import go2_model
from sim_bridge import scene_objects as so
from sim_bridge.suite import TASK_PARAMS
from sim_bridge.tasks.base import Task

BALL_RGBA = (0.95, 0.95, 0.95, 1.0)
BALL_DOWN_HEIGHT_M = so.TRAYBOX_WALL_HEIGHT_M  # ball centre below the traybox rim: off the robot and down
# Measured: pitching a standing Go2 to 0.35 rad rolls the ball off the nose; it lands about this far
# ahead of the base centre (so the base should stop about this far short of the traybox centre or less).
BALL_LANDING_AHEAD_M = 0.35
# Measured with the gait controller: stopping with the base this far from the traybox centre, facing
# it, then commanding phi = 0.35 rad dropped the ball in on every seed tried (front feet just short
# of the near wall).
UNLOAD_STAND_OFF_M = 0.57
UNLOAD_PITCH_RAD = 0.35


class UnloadTask(Task):
    NAME = "unload"
    PARAMS = TASK_PARAMS[NAME]

    def layout(self) -> None:
        p, yaw0 = self.p, self.start_pose[2]
        self.with_tray = True
        self.colour_word = self.pick(self.config.colours)
        self.object_word = self.pick(self.config.objects)
        self.trayboxes = []
        colours = [self.colour_word]
        for _ in range(self.distractor_count()):
            colours.append(self.pick(self.config.colours, exclude=colours))
        for i, colour in enumerate(colours):
            keys = ("traybox_distance_m", "traybox_bearing_rad") if i == 0 else \
                ("distractor_distance_m", "distractor_bearing_rad")
            xy = self.placer.sample(self.start_xy, yaw0, p[keys[0]], p[keys[1]], 0.75)
            yaw = float(self.heading_to(xy) + self.rng.uniform(*p["traybox_yaw_jitter_rad"]))
            name = "traybox" if i == 0 else f"distractor{i - 1}"
            self.world.append(so.traybox_xml(name, self.rgba(colour), *xy, yaw))
            self.trayboxes.append({"colour": colour, "xy": xy.tolist(), "yaw": yaw, "target": i == 0})
        self.traybox_xy = np.array(self.trayboxes[0]["xy"])
        self.traybox_yaw = self.trayboxes[0]["yaw"]
        self.loose.append(so.payload_ball_xml("payload", BALL_RGBA))
        self.loose_qpos.extend([0, 0, 1, 1, 0, 0, 0])
        self.landmarks = [np.array(t["xy"]) for t in self.trayboxes]

    def goal_xy_m(self) -> np.ndarray:
        return self.traybox_xy

    def decoy_xys_m(self) -> list[np.ndarray]:
        return [np.array(t["xy"]) for t in self.trayboxes if not t["target"]]

    def on_compiled(self, model) -> None:
        self._ball_qadr = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "payload_joint")]
        self._ball_vadr = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "payload_joint")]
        self._tray_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, go2_model.TRAY_SITE)

    def initialise(self, model, data) -> None:
        """Put the ball in the tray, against its back wall, at rest."""
        mujoco.mj_kinematics(model, data)
        rot = data.site_xmat[self._tray_site].reshape(3, 3)
        hx = go2_model.TRAY_HALF_SIZE_M[0]
        r = so.PAYLOAD_BALL_RADIUS_M
        local = np.array([-hx + r + 0.004, 0.0, r + 0.002])
        data.qpos[self._ball_qadr:self._ball_qadr + 3] = data.site_xpos[self._tray_site] + rot @ local
        data.qpos[self._ball_qadr + 3:self._ball_qadr + 7] = (1, 0, 0, 0)
        data.qvel[self._ball_vadr:self._ball_vadr + 6] = 0

    def ball_position(self, sim) -> np.ndarray:
        return sim.data.qpos[self._ball_qadr:self._ball_qadr + 3].copy()

    def _in_traybox(self, ball_xy, box) -> bool:
        local = to_local(ball_xy, box["xy"], box["yaw"])
        return bool(np.all(np.abs(local) <= so.TRAYBOX_INNER_HALF_M + self.p["success_margin_m"]))

    def check(self, sim):
        ball = self.ball_position(sim)
        if ball[2] >= BALL_DOWN_HEIGHT_M:
            return None
        for box in self.trayboxes:
            if self._in_traybox(ball[:2], box):
                if box["target"]:
                    return "success", f"ball in the {self.colour_word} traybox"
                return "failure", f"ball in the {box['colour']} traybox"
        return "failure", "dropped the ball outside the traybox"

    def facts(self, sim) -> dict:
        ball = self.ball_position(sim)
        tray = sim.data.site_xpos[self._tray_site]
        return {"traybox_xy": self.traybox_xy.tolist(), "traybox_yaw": self.traybox_yaw,
                "traybox_inner_half_m": so.TRAYBOX_INNER_HALF_M, "traybox_rim_height_m": so.TRAYBOX_WALL_HEIGHT_M,
                "trayboxes": self.trayboxes, "ball_pos": ball.tolist(), "tray_pos": tray.tolist(),
                "ball_on_robot": bool(np.linalg.norm(ball - tray) < 0.25),
                "tray_tilt_rad": go2_model.TRAY_TILT_RAD, "ball_landing_ahead_m": BALL_LANDING_AHEAD_M,
                "stand_off_m": UNLOAD_STAND_OFF_M, "unload_pitch_rad": UNLOAD_PITCH_RAD,
                "success_margin_m": self.p["success_margin_m"]}
