"""Gait phase clock and per-foot contact schedule (as walk-these-ways times its feet).

A clock ``g`` in [0, 1) advances by ``dt * f`` each tick. The four foot phases
(in :data:`more_ros.go2.LEGS` order FL, FR, RL, RR) are

    FL = g + theta1 + theta2 + theta3,  FR = g + theta2,  RL = g + theta3,  RR = g + theta1

all modulo 1 (theta1 = "phase", theta2 = "offset", theta3 = "bound"). Within a
foot's cycle the first ``duty`` fraction is stance and the rest swing, so with
the presets of :data:`more_ros.command.GAIT_PRESETS` trot pairs FL+RR, pace the
two sides, bound front and rear, and pronk moves all four feet together.
"""
from __future__ import annotations

DEFAULT_DUTY = 0.5


def foot_phase_offsets(theta1: float, theta2: float, theta3: float) -> list[float]:
    """Per-foot phase offsets in FL, FR, RL, RR order, each in [0, 1)."""
    return [(theta1 + theta2 + theta3) % 1.0, theta2 % 1.0, theta3 % 1.0, theta1 % 1.0]


class GaitScheduler:
    """The phase clock plus the stance / swing schedule of each foot.

    After ``advance`` (or ``reset``) the per-foot lists ``phase``, ``in_stance``
    and ``progress`` hold the foot phase, whether the foot is scheduled in
    stance, and its progress through the current stance or swing, in [0, 1).
    """

    def __init__(self, duty: float = DEFAULT_DUTY):
        if not 0.0 < duty < 1.0:
            raise ValueError(f"duty must be in (0, 1), got {duty}")
        self.duty = float(duty)
        self.clock = 0.0
        self.offsets = foot_phase_offsets(0.5, 0.0, 0.0)
        self.phase = [0.0] * 4
        self.in_stance = [True] * 4
        self.progress = [0.0] * 4
        self._update()

    def reset(self, clock: float = 0.0) -> None:
        self.clock = float(clock) % 1.0
        self._update()

    def advance(self, dt_s: float, frequency_hz: float) -> None:
        """Move the clock by ``dt_s * frequency_hz`` cycles and refresh the schedule."""
        self.clock = (self.clock + dt_s * frequency_hz) % 1.0
        self._update()

    def _update(self) -> None:
        duty = self.duty
        for i in range(4):
            ph = (self.clock + self.offsets[i]) % 1.0
            self.phase[i] = ph
            stance = ph < duty
            self.in_stance[i] = stance
            self.progress[i] = ph / duty if stance else (ph - duty) / (1.0 - duty)

    def stance_duration_s(self, frequency_hz: float) -> float:
        return self.duty / frequency_hz
