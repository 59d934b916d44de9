"""The six task families (the paper's six task families), one class each, and ``make(name, seed, suite)``."""
from __future__ import annotations

from sim_bridge.suite import Suite
from sim_bridge.tasks.base import Task
from sim_bridge.tasks.distinguish import DistinguishTask
from sim_bridge.tasks.navigation import CrawlTask, GoAvoidTask, GoThroughTask, GoToTask
from sim_bridge.tasks.unload import UnloadTask

TASK_CLASSES: dict[str, type[Task]] = {
    cls.NAME: cls for cls in (GoToTask, GoAvoidTask, GoThroughTask, CrawlTask, DistinguishTask, UnloadTask)
}


def make(name: str, seed: int, suite=None) -> Task:
    """Task ``name`` of ``suite`` (None: config/suite_train.yaml) drawn from ``seed``.

    Raises SuiteError for a task name that is unknown or not in the suite.
    """
    suite = suite if suite is not None else Suite.default()
    config = suite.task(name)
    return TASK_CLASSES[config.name](config, suite, seed)


__all__ = ["TASK_CLASSES", "Task", "make"]
