"""Evaluation: suites through the node graph or in-process, probes, media, the ablation table."""

# The paper's column order (Table I), for every table and figure of task results.
TASK_ORDER = ("distinguish", "go_to", "go_avoid", "go_through", "crawl", "unload")
# The evaluation seeds: task scene seeds EVAL_SEED_BASE + 0..episodes-1, never in any training data
# the recipes collect; a selection among candidates uses another base (200000).
EVAL_SEED_BASE = 100_000


def task_rank(task: str) -> tuple[int, str]:
    """Sort key of a task name: the paper's order, then any other task by name."""
    return (TASK_ORDER.index(task) if task in TASK_ORDER else len(TASK_ORDER), task)
