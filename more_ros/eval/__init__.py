"""Evaluation: suites through the node graph or in-process, probes, media, the ablation table."""

# The paper's column order (Table I), for every table and figure of task results.
TASK_ORDER = ("distinguish", "go_to", "go_avoid", "go_through", "crawl", "unload")
