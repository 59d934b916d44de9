"""One episode in-process (``more-ros eval --direct``): the same sim, controller and VLA session
as the node graph, called directly in one loop (more_ros.episode)."""
from __future__ import annotations

import numpy as np

from more_ros import command as cmd
from more_ros.experts.base import Policy
from more_ros.model.vla_session import TERMINAL_CONFIRMATIONS, VlaSession


class VlaRolloutPolicy(Policy):
    """The VLA session as a 5 Hz rollout policy: renders the sim's camera at each decision."""

    name = "vla"
    quality = "eval"

    def __init__(self, sim, policy, record: bool = False, terminal_confirmations: int = TERMINAL_CONFIRMATIONS):
        self.sim = sim
        self.session = VlaSession(policy, terminal_confirmations)
        self.record = record
        self.frames: list[np.ndarray] = []
        self.trajectory: list[tuple[float, float, float]] = []
        self.commands: list[np.ndarray] = []  # what the session returned, one per act that returned one
        self.last_act_commanded = False

    def reset(self, privileged: dict, rng: np.random.Generator) -> None:
        super().reset(privileged, rng)
        self.session.set_instruction(self.sim.info.instruction)
        self.last_command = cmd.STAND_COMMAND
        self.frames.clear()
        self.trajectory.clear()
        self.commands.clear()
        self.last_act_commanded = False

    def act(self, privileged: dict) -> np.ndarray:
        image = self.sim.render_camera()
        if self.record:
            self.frames.append(image)
        x, y, _ = self.sim.base_position()
        self.trajectory.append((self.sim.time_s, float(x), float(y)))
        command = self.session.step(image)
        self.last_act_commanded = command is not None
        if command is not None:  # once T = 1 ended the episode, vla_node publishes nothing more and
            self.last_command = command  # the gait controller keeps the last command
            self.commands.append(command)
        return self.last_command

    def published_commands(self) -> list[np.ndarray]:
        """The commands vla_node would have published in the episode just run: all but the answer
        to run_episode's last frame, taken at the deciding tick, when the graph's episode is over."""
        return self.commands[:-1] if self.last_act_commanded else list(self.commands)
