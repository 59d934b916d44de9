"""``more-ros bag2dataset BAG... --out DIR``: recorded runs -> a LeRobot-v3-layout dataset.

    more-ros bag2dataset bags/train_0 bags/train_1 --out datasets/train [--videos]

Each bag is read with rosbags' AnyReader and cut into episodes of 5 Hz frames
(more_ros.data.episodes); the frames go to DIR in the LeRobot v3 layout
(more_ros.data.lerobot), images as PNG in the frame table or, with
``--videos``, as MP4 files under ``videos/`` (LeRobot's two layouts). A bag that cannot be read (corrupt, truncated, a
missing topic, a topic of an unexpected message type) or an empty episode is
reported as ``error: FILE: PROBLEM`` on stderr and skipped; the others are
converted, and the exit status is 1. The dataset is built in a temporary
folder beside DIR and renamed to DIR only when complete, so a killed
conversion leaves no partial dataset. Output is deterministic: the same bags
in the same order give byte-identical files.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

from tqdm import tqdm

from more_ros.data.episodes import QUALITIES, BagError, episodes, read_bag
from more_ros.data.lerobot import VIDEO_CODECS, LeRobotWriter, check_options


def expand_bags(paths) -> list[Path]:
    """Each path as given, except a folder of bags (as ``more-ros collect`` writes) -> its bags, sorted."""
    out = []
    for path in map(Path, paths):
        if path.is_dir() and not (path / "metadata.yaml").exists():
            # NAME.partial: a bag an interrupted `more-ros collect` has not finished (it redoes it)
            inner = sorted(p for p in path.iterdir() if (p / "metadata.yaml").exists() and p.suffix != ".partial")
            if inner:
                out.extend(inner)
                continue
        out.append(path)
    return out


class ConversionError(RuntimeError):
    """No dataset could be produced (no bag converted, or the output exists)."""


def convert(bags, out: str | Path, fps: int = 5, overwrite: bool = False, default_quality: str = "expert",
            workers: int = 2, progress: bool = True, videos: bool = False,
            vcodec: str = "libsvtav1") -> tuple[dict, list[BagError]]:
    """Convert ``bags`` into the dataset ``out``; returns (info.json dict, errors of skipped input)."""
    out = Path(out)
    bags = expand_bags(bags)
    fps = check_options(fps, videos, vcodec)  # before any work
    writer_args = dict(fps=fps, workers=workers, videos=videos, vcodec=vcodec)
    if out.exists() and not overwrite:
        raise ConversionError(f"{out} exists already (use --overwrite to replace it)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    errors: list[BagError] = []
    try:
        writer = LeRobotWriter(tmp, **writer_args)
        converted = 0
        bar = tqdm(total=len(bags), unit="bag", desc="bag2dataset", disable=not progress, file=sys.stderr)
        for bag in bags:
            bar.set_postfix_str(Path(bag).name)
            try:
                recording = read_bag(bag)
                errors.extend(BagError(Path(bag) / name, f"unreadable split, skipped ({problem})")
                              for name, problem, _, _ in recording.bad_splits)
                for ep in episodes(recording, fps=fps, default_quality=default_quality, errors=errors):
                    try:
                        writer.add_episode(ep)
                    except ValueError as exc:  # e.g. an image size that differs from the dataset's
                        errors.append(BagError(bag, f"episode {ep.task} seed {ep.seed}: {exc}"))
                        continue
                    converted += 1
            except BagError as err:
                errors.append(err)
            bar.update(1)
        bar.close()
        if converted == 0:
            raise ConversionError("no episode converted: " + "; ".join(str(e) for e in errors))
        info = writer.finish()
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old)
        else:
            os.replace(tmp, out)
        return info, errors
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bags", nargs="+", help="rosbag2 directories, .mcap files, or folders of bags")
    parser.add_argument("--out", required=True, help="dataset folder to create")
    parser.add_argument("--fps", type=int, default=5, help="frame rate of the dataset, an integer (default 5)")
    parser.add_argument("--overwrite", action="store_true", help="replace DIR if it exists")
    parser.add_argument("--default-quality", choices=QUALITIES, default="expert",
                        help="quality of episodes whose bag does not label them (default expert)")
    parser.add_argument("--workers", type=int, default=2, help="threads encoding PNG (default 2)")
    parser.add_argument("--videos", action="store_true",
                        help="store the images as MP4 under videos/ (LeRobot's video layout) instead of PNG")
    parser.add_argument("--vcodec", choices=sorted(VIDEO_CODECS), default="libsvtav1",
                        help="video codec with --videos (default libsvtav1, as LeRobot)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    try:
        info, errors = convert(args.bags, args.out, fps=args.fps, overwrite=args.overwrite,
                               default_quality=args.default_quality, workers=args.workers,
                               progress=not args.no_progress, videos=args.videos, vcodec=args.vcodec)
    except (ConversionError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    for err in errors:
        print(f"error: {err}", file=sys.stderr)
    print(f"wrote {args.out}: {info['total_episodes']} episodes, {info['total_frames']} frames, "
          f"{info['total_tasks']} tasks ({len(errors)} problem(s) skipped)")
    return 1 if errors else 0
