"""What the VLA node does between messages, without rclpy (also used by eval --direct).

An instruction starts an episode; each step turns the latest camera image into
a 12-D command; T = 1 on ``terminal_confirmations`` consecutive steps ends the
episode and nothing more is produced until a new instruction arrives (the gait
controller then stands).

Why confirm: the policy decides from one frame, and frames that look like a
goal state made the shipped checkpoint stop for good far from its goal in 27
of its 52 time-limit failures on the train suite (MODEL_CARD). An unconfirmed
T = 1 is passed on with T = 0: the robot executes that step's command (the
policy's terminal command stands) and the next frames decide. A real goal
costs ``terminal_confirmations - 1`` steps (0.4 s at 5 Hz by default) to confirm.

The policy is given the instruction as more_ros.model.normalise says it again in the training
templates' words (``reading.text``), unless ``normalise_instructions`` is off: then as typed.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from more_ros import command as cmd
from more_ros.model.normalise import InstructionReading, normalise_instruction


class Policy(Protocol):
    def act(self, image: np.ndarray, instruction: str) -> np.ndarray: ...


TERMINAL_CONFIRMATIONS = 3  # consecutive T = 1 steps that end an episode (1: the first one does)


class VlaSession:
    def __init__(self, policy: Policy, terminal_confirmations: int = TERMINAL_CONFIRMATIONS,
                 normalise_instructions: bool = True):
        if int(terminal_confirmations) < 1:
            raise ValueError(f"terminal_confirmations must be at least 1, got {terminal_confirmations}")
        self.policy = policy
        self.terminal_confirmations = int(terminal_confirmations)
        self.normalise_instructions = bool(normalise_instructions)
        self.instruction: str | None = None
        self.reading: InstructionReading | None = None  # what the policy is given for the instruction
        self.ended = False
        self.steps = 0
        self.terminal_streak = 0

    def set_instruction(self, instruction: str) -> None:
        """A new instruction replaces the old one and starts a new episode."""
        self.instruction = instruction
        self.reading = normalise_instruction(instruction) if self.normalise_instructions \
            else InstructionReading(instruction, note="normalisation off")
        self.ended = False
        self.steps = 0
        self.terminal_streak = 0

    @property
    def active(self) -> bool:
        return self.instruction is not None and not self.ended

    def step(self, image: np.ndarray) -> np.ndarray | None:
        """The command for this image, or None when there is no active episode."""
        if not self.active:
            return None
        command = cmd.clamp(cmd.validate(self.policy.act(image, self.reading.text)))
        self.steps += 1
        if not cmd.is_terminal(command):
            self.terminal_streak = 0
            return command
        self.terminal_streak += 1
        if self.terminal_streak >= self.terminal_confirmations:
            self.ended = True
            return command
        command[cmd.INDEX["T"]] = 0.0  # not yet confirmed: the episode goes on (clamp made a copy)
        return command
