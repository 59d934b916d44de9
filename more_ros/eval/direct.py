"""One episode in-process (``more-ros eval --direct``): the same sim, controller and VLA session
as the node graph, called directly in one loop (more_ros.episode)."""
from __future__ import annotations

import threading

import numpy as np

from more_ros import command as cmd
from more_ros.experts.base import Policy
from more_ros.model.vla_session import TERMINAL_CONFIRMATIONS, VlaSession


class VlaRolloutPolicy(Policy):
    """The VLA session as a 5 Hz rollout policy: renders the sim's camera at each decision."""

    name = "vla"
    quality = "eval"

    def __init__(self, sim, policy, record: bool = False, terminal_confirmations: int = TERMINAL_CONFIRMATIONS,
                 normalise_instructions: bool = True):
        self.sim = sim
        self.session = VlaSession(policy, terminal_confirmations, normalise_instructions)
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


class DecisionBatcher:
    """One MorePolicy shared by episodes that run in threads (``eval --direct --batch N``): their
    decisions are decoded together, one batch per round, in one process.

    Every thread holds a slot (``slot(k)``, a policy for its VlaSession) until it has no episode
    left (``leave(k)``). A decision waits until each slot still held has asked for one; the last
    to ask decodes them all and wakes the others. Between episodes a slot stays held, so the others
    wait for its next episode's first frame. Each slot keeps its own last bins as its guess
    (MorePolicy.draft), as its episodes would one at a time; the guess only decides how many
    passes a decode takes, never its bins.
    """

    def __init__(self, policy, slots: int):
        self.policy = policy
        self._cond = threading.Condition()
        self._held = set(range(slots))
        self._asked: dict[int, tuple[np.ndarray, str]] = {}
        self._answers: dict[int, np.ndarray] = {}
        self._drafts: dict[int, object] = {}
        self._error: BaseException | None = None
        self.rounds = 0
        self.decisions = 0

    def slot(self, k: int) -> "_SlotPolicy":
        return _SlotPolicy(self, k)

    def act(self, k: int, image: np.ndarray, instruction: str) -> np.ndarray:
        with self._cond:
            self._asked[k] = (np.asarray(image), instruction)
            if self._asked.keys() >= self._held:
                self._decode()
            else:
                self._cond.wait_for(lambda: k in self._answers or self._error is not None)
            if self._error is not None and k not in self._answers:
                raise RuntimeError("another episode's batched decode failed") from self._error
            return self._answers.pop(k)

    def leave(self, k: int) -> None:
        """Slot k asks for nothing more; a round waiting only for it is decoded now."""
        with self._cond:
            self._held.discard(k)
            if self._asked and self._asked.keys() >= self._held:
                self._decode()

    def _decode(self) -> None:  # holding the lock; every held slot has asked
        import torch  # heavy: `more-ros eval --help` imports this module without it

        slots = sorted(self._asked)
        images = np.stack([self._asked[k][0] for k in slots])
        texts = [self._asked[k][1] for k in slots]
        self._asked.clear()
        drafts = [self._drafts.get(k) for k in slots]
        self.policy.draft = None if any(d is None for d in drafts) else torch.stack(drafts)
        try:
            commands = self.policy.act_batch(images, texts)
        except BaseException as exc:
            self._error = exc
            self._cond.notify_all()
            raise
        for i, k in enumerate(slots):
            self._drafts[k] = self.policy.draft[i]
            self._answers[k] = commands[i]
        self.rounds += 1
        self.decisions += len(slots)
        self._cond.notify_all()


class _SlotPolicy:
    """The VlaSession policy of one DecisionBatcher slot."""

    def __init__(self, batcher: DecisionBatcher, k: int):
        self.batcher, self.k = batcher, k

    def act(self, image: np.ndarray, instruction: str) -> np.ndarray:
        return self.batcher.act(self.k, image, instruction)
