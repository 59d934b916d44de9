"""The benchmarks, one module each (``more-ros bench NAME``): sim, gait, late, vla, convert, soak, fuyu8b.

:func:`report` is how every one prints: one JSON object with --json, else aligned lines;
:func:`median_seconds` and :func:`interleaved_seconds` are how they time a call;
:func:`machine` says what they ran on; ``SAMPLE_BAG`` is the recording they read.
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path

# the sample recording (a Distinguish episode), which the convert and vla benchmarks read
SAMPLE_BAG = Path(__file__).resolve().parents[2] / "bags" / "sample"
# the instruction sets that change these benchmarks' times (matmul width, bf16 support)
CPU_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16")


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


def machine() -> dict:
    """The CPU a figure was measured on: model name, cores, and which of CPU_FLAGS it has (Linux)."""
    name, flags = platform.processor() or platform.machine(), set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name":
                    name = value.strip()
                elif key.strip() == "flags":
                    flags = set(value.split())
                    break
    except OSError:  # not Linux: the flags stay unknown
        pass
    return {"cpu": name, "cpu_count": os.cpu_count(), "cpu_flags": [f for f in CPU_FLAGS if f in flags]}


def report(result: dict, as_json: bool) -> int:
    if as_json:
        print(json.dumps(result))
    else:
        width = max(len(k) for k in result) if result else 0
        for key, value in result.items():
            print(f"{key:>{width}}: {value}")
    return 0
