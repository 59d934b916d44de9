"""The expert_node's core: which policy drives which episode (no rclpy here).

An episode is identified by the privileged state's (task, seed). The first
step of a new episode builds its policy: the one planned for it with
:meth:`ExpertSession.plan` (the collector does this before asking for the
reset), else the session's default policy, seeded from the episode.
"""
from __future__ import annotations

import numpy as np

from more_ros import command as cmd
from more_ros.experts.suboptimal import make_policy


class ExpertSession:
    def __init__(self, default_policy: str = "expert"):
        make_policy(default_policy, "go_to")  # fail early on an unknown name
        self.default_policy = default_policy
        self._planned: dict[tuple[str, int], tuple[str, object]] = {}
        self.episode: tuple[str, int] | None = None
        self.policy = None
        self.steps = 0

    def plan(self, task: str, seed: int, policy: str, rng_seed=None) -> None:
        """Use ``policy`` (seeded with ``rng_seed``, default the episode seed) for episode (task, seed)."""
        make_policy(policy, task)
        self._planned[(task, int(seed))] = (policy, rng_seed)

    def step(self, privileged: dict) -> np.ndarray | None:
        """The command for this decision step, or None outside a task episode (flat arena)."""
        task = privileged.get("task")
        if not task:
            return None
        key = (task, int(privileged.get("seed", 0)))
        if key != self.episode:
            name, rng_seed = self._planned.pop(key, (self.default_policy, None))
            self.policy = make_policy(name, task)
            self.policy.reset(privileged, np.random.default_rng(key[1] if rng_seed is None else rng_seed))
            self.episode, self.steps = key, 0
        self.steps += 1
        return cmd.validate(self.policy.act(privileged))
