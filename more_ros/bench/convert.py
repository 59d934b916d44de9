"""``more-ros bench convert [--json]``: bag-to-dataset speed against a bare rosbags read.

``raw_read_frames_per_s`` is the bag's frame count over the time rosbags
takes to read and deserialize every message of the bag (no processing);
``frames_per_s`` is the same count over the time of a full ``bag2dataset``
(alignment, PNG encoding, parquet, stats, meta). ``ratio`` = the first /
the second; the goal is >= 0.5. Without ``--bag`` it measures the sample
bag (bags/sample, collected by ``more-ros collect``) if the source tree has
it, else a synthetic bag (more_ros.data.synthetic_bags) of the collector's rates.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from rosbags.highlevel import AnyReader

from more_ros.bench import SAMPLE_BAG, report
from more_ros.data.convert import convert, expand_bags
from more_ros.data.synthetic_bags import write_synthetic_bag


def raw_read_seconds(bags: list[Path]) -> tuple[float, int]:
    start = time.perf_counter()
    count = 0
    for bag in bags:
        with AnyReader([bag]) as reader:
            for conn, _, data in reader.messages():
                reader.deserialize(data, conn.msgtype)
                count += 1
    return time.perf_counter() - start, count


def convert_seconds(bags: list[Path], workers: int) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        info, errors = convert(bags, Path(tmp) / "ds", workers=workers, progress=False)
        elapsed = time.perf_counter() - start
    if errors:
        raise RuntimeError(f"conversion reported problems: {errors}")
    return elapsed, info["total_frames"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", help="bag (or folder of bags) to measure (default: bags/sample, else synthetic)")
    parser.add_argument("--synthetic", action="store_true", help="measure a synthetic bag")
    parser.add_argument("--episodes", type=int, default=20, help="synthetic bag: episodes (default 20)")
    parser.add_argument("--frames", type=int, default=50, help="synthetic bag: frames per episode (default 50)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each (median reported)")
    parser.add_argument("--workers", type=int, default=2, help="PNG encoding threads (default 2)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        if args.bag or (SAMPLE_BAG.exists() and not args.synthetic):
            source = args.bag or str(SAMPLE_BAG)
            bags = expand_bags([source])
        else:
            bags = [write_synthetic_bag(Path(tmp) / "bench", args.episodes, args.frames)]
            source = f"synthetic ({args.episodes} episodes x {args.frames} frames, 120x120)"
        raw_read_seconds(bags)  # warm the page cache and the typestore
        convert_seconds(bags, args.workers)  # and the imports of the conversion
        raws, convs = [], []
        for _ in range(max(1, args.repeats)):
            seconds, messages = raw_read_seconds(bags)
            raws.append(seconds)
            seconds, frames = convert_seconds(bags, args.workers)
            convs.append(seconds)
    raw_s, conv_s = statistics.median(raws), statistics.median(convs)
    result = {
        "bench": "convert", "bag": source, "frames": frames, "messages": messages,
        "frames_per_s": round(frames / conv_s, 1), "raw_read_frames_per_s": round(frames / raw_s, 1),
        "ratio": round(raw_s / conv_s, 3), "workers": args.workers, "repeats": len(raws),
    }
    return report(result, args.json)
