"""The sim_node's core without rclpy: torque validation, the tick schedule, lockstep stamps.

    loop = SimLoop(sim, image_rate_hz=5, odom_rate_hz=50, status_rate_hz=1)
    due = loop.advance(torques)     # one tick with valid torques (None: the fallback)
    due.image, due.odom, due.status # what to publish for the new state

Time is kept as an integer tick count, so the stamp of tick ``k`` is exactly
``k * CONTROL_DT_NS`` and lockstep replies are matched without float error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from more_ros import go2

CONTROL_DT_NS = int(round(go2.CONTROL_DT_S * 1e9))
ODOM_RATE_HZ = 50.0  # /odom, the gait controller's velocity feedback in the node graph
_INDEX = {name: i for i, name in enumerate(go2.JOINT_NAMES)}


class TorqueError(ValueError):
    """A torque message that is refused; ``kind`` says why ("torques length", "names" or "non-finite")."""

    def __init__(self, message: str, kind: str):
        super().__init__(message)
        self.kind = kind


def torques_by_name(names: Sequence[str], efforts: Sequence[float]) -> np.ndarray:
    """(names, efforts) of a JointState -> (12,) torques in go2.JOINT_NAMES order.

    Every joint must appear exactly once (any order); efforts must be finite.
    """
    names, efforts = list(names), list(efforts)
    if len(names) != go2.NUM_JOINTS or len(efforts) != go2.NUM_JOINTS:
        raise TorqueError(f"expected {go2.NUM_JOINTS} names and efforts, got {len(names)} names "
                          f"and {len(efforts)} efforts", "torques length")
    unknown = [n for n in names if n not in _INDEX]
    if unknown:
        raise TorqueError(f"unknown joint names {unknown}", "torques names")
    if len(set(names)) != len(names):
        raise TorqueError("duplicate joint names", "torques names")
    tau = np.empty(go2.NUM_JOINTS)
    for n, e in zip(names, efforts):
        tau[_INDEX[n]] = e
    if not np.all(np.isfinite(tau)):
        bad = [n for n, e in zip(names, efforts) if not math.isfinite(e)]
        raise TorqueError(f"non-finite efforts for {bad}", "torques non-finite")
    return tau


def split_ns(t_ns: int) -> tuple[int, int]:
    return t_ns // 1_000_000_000, t_ns % 1_000_000_000


@dataclass
class Due:
    """What the node should publish after a tick (joint states and IMU: always)."""
    image: bool = False
    odom: bool = False
    status: bool = False


class SimLoop:
    """Steps a Go2Sim one tick at a time and says which periodic outputs fall due.

    A periodic output of rate r falls due on the first tick at or after each
    multiple of 1/r (the image on tick 0 too, so a fresh episode has a frame).
    Without valid torques the legs get a joint damping command (-kd * qdot), also once the last
    valid torques are older than ``torque_timeout_s`` of sim time: a controller that died must
    not leave its last torques in force, as a motor driver's watchdog would not.

    Late answers (real-time mode): torques computed for the state of tick k and still in force
    at tick j > k are corrected by a motor-side PD on how the joints moved since k,
    ``tau + late_kp (q_k - q_j) + late_kd (dq_k - dq_j)``, as a motor driver's local position
    loop would; held unchanged, they are an open loop for as long as the controller's process
    waits for a core. An answer to the current tick (lockstep) is applied as it is, bit for bit.
    """

    def __init__(self, sim, image_rate_hz: float = 5.0, odom_rate_hz: float = ODOM_RATE_HZ,
                 status_rate_hz: float = 1.0, damping_kd: float = 2.0, torque_timeout_s: float = 0.1,
                 late_kp: float = 0.0, late_kd: float = 0.0):
        for name, rate in (("image_rate_hz", image_rate_hz), ("odom_rate_hz", odom_rate_hz),
                           ("status_rate_hz", status_rate_hz)):
            if not rate > 0:
                raise ValueError(f"{name} must be positive, got {rate}")
        self.sim = sim
        self.periods_ticks = {k: max(1, int(round(1.0 / (r * go2.CONTROL_DT_S))))
                              for k, r in (("image", image_rate_hz), ("odom", odom_rate_hz),
                                           ("status", status_rate_hz))}
        self.damping_kd = float(damping_kd)
        if not torque_timeout_s > 0:
            raise ValueError(f"torque_timeout_s must be positive, got {torque_timeout_s}")
        self.torque_timeout_ticks = max(1, int(round(torque_timeout_s / go2.CONTROL_DT_S)))
        if late_kp < 0 or late_kd < 0:
            raise ValueError(f"late_kp={late_kp} and late_kd={late_kd} must be >= 0")
        self.late_kp, self.late_kd = float(late_kp), float(late_kd)
        self.tick = 0
        self.last_torques: np.ndarray | None = None
        self._torques_tick = 0  # the tick the last valid torques arrived on
        self._answered: tuple[int, np.ndarray, np.ndarray] | None = None  # tick, q, dq of the state they answer
        self._states: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # tick -> (q, dq), the last few ticks
        self._last_status = None

    @property
    def stamp_ns(self) -> int:
        return self.tick * CONTROL_DT_NS

    def reset(self, task: str | None, seed: int) -> Due:
        self.sim.reset(task, seed)
        self.tick = 0
        self.last_torques = None
        self._answered = None
        self._states.clear()
        self._last_status = None
        return self._due()

    def set_torques(self, torques: np.ndarray, stamp_ns: int | None = None) -> None:
        """Valid torques (JOINT_NAMES order) that stay in force until newer ones or the timeout;
        ``stamp_ns``: the stamp of the state they answer (None: the current one)."""
        self.last_torques = np.asarray(torques, dtype=np.float64)
        self._torques_tick = self.tick
        answered = self.tick if stamp_ns is None else stamp_ns // CONTROL_DT_NS
        state = self._states.get(answered) if answered <= self.tick else None
        self._answered = None if state is None else (answered, *state)

    def fallback_torques(self) -> np.ndarray:
        if self.last_torques is None or self.tick - self._torques_tick > self.torque_timeout_ticks:
            return -self.damping_kd * self.sim.joint_velocities()
        if self._answered is None or self._answered[0] == self.tick:
            return self.last_torques
        _, q_k, dq_k = self._answered
        tau = (self.last_torques + self.late_kp * (q_k - self.sim.joint_positions())
               + self.late_kd * (dq_k - self.sim.joint_velocities()))
        return np.clip(tau, -go2.TORQUE_LIMITS_NM, go2.TORQUE_LIMITS_NM)

    def advance(self, torques: np.ndarray | None) -> Due:
        """One tick with ``torques`` (validated, JOINT_NAMES order) or, if None, the fallback."""
        if torques is not None:
            self.set_torques(torques)
        self.sim.step(self.fallback_torques())
        self.tick += 1
        return self._due()

    def _remember_state(self) -> None:
        """The state of this tick, for answers that arrive after it (late_kp, late_kd)."""
        if self.late_kp or self.late_kd:
            self._states[self.tick] = (self.sim.joint_positions(), self.sim.joint_velocities())
            self._states.pop(self.tick - self.torque_timeout_ticks - 1, None)

    def _due(self) -> Due:
        self._remember_state()
        p = self.periods_ticks
        status = self.sim.task_status()
        key = (status["phase"], status["task"], status["seed"])
        changed = key != self._last_status
        self._last_status = key
        return Due(image=self.tick % p["image"] == 0, odom=self.tick % p["odom"] == 0,
                   status=changed or self.tick % p["status"] == 0)
