"""What the VLA node does between messages, without rclpy (also used by eval --direct).

An instruction starts an episode; each step turns the latest camera image into
a 12-D command; a command with T = 1 ends the episode and nothing more is
produced until a new instruction arrives (the gait controller then stands).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from more_ros import command as cmd


class Policy(Protocol):
    def act(self, image: np.ndarray, instruction: str) -> np.ndarray: ...


class VlaSession:
    def __init__(self, policy: Policy):
        self.policy = policy
        self.instruction: str | None = None
        self.ended = False
        self.steps = 0

    def set_instruction(self, instruction: str) -> None:
        """A new instruction replaces the old one and starts a new episode."""
        self.instruction = instruction
        self.ended = False
        self.steps = 0

    @property
    def active(self) -> bool:
        return self.instruction is not None and not self.ended

    def step(self, image: np.ndarray) -> np.ndarray | None:
        """The command for this image, or None when there is no active episode."""
        if not self.active:
            return None
        command = cmd.clamp(cmd.validate(self.policy.act(image, self.instruction)))
        self.steps += 1
        if cmd.is_terminal(command):
            self.ended = True
        return command
