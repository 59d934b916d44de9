"""The benchmarks, one module each (``more-ros bench NAME``): sim, gait, late, vla, convert, soak, fuyu8b.

:func:`report` is how every one prints: one JSON object with --json, else aligned lines;
:func:`median_seconds` and :func:`interleaved_seconds` are how they time a call.
"""
from __future__ import annotations

import json
import statistics
import time


def median_seconds(fn, repeats: int, warmup: int = 0) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls, after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def interleaved_seconds(fns: dict, repeats: int) -> dict[str, float]:
    """Median wall time of each of ``fns``, timed in turn (one call of each per round)."""
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(t) for name, t in times.items()}


def report(result: dict, as_json: bool) -> int:
    if as_json:
        print(json.dumps(result))
    else:
        width = max(len(k) for k in result) if result else 0
        for key, value in result.items():
            print(f"{key:>{width}}: {value}")
    return 0
