"""Run LeRobot's own dataset code on datasets made by `more-ros bag2dataset` (scripts/lerobot_check.sh).

    python scripts/lerobot_check.py --png DIR [--video DIR]

Runs in the LeRobot virtual environment, not the project's: nothing of more_ros is imported,
the datasets are read through LeRobot only. Prints one ``PASS`` / ``FAIL`` line per operation
and exits 1 if any failed. Each operation works on its own copy of the dataset.

The torchvision stand-in. LeRobot 0.4.4 imports torchvision when its dataset modules load
(``from torchvision import transforms`` for ``ToTensor``; ``torchvision.set_video_backend`` and
``torchvision.io.VideoReader`` to decode video with the "pyav" backend, the one LeRobot uses
where torchcodec is absent). No torchvision build matches the CPU torch 2.13.0 installed here
(PyPI's fails to import beside it), so before LeRobot is imported a module named
``torchvision`` is put in ``sys.modules`` with just those three names, written here with
torch and PyAV: ``ToTensor`` turns an (H, W, C) uint8 picture into a (C, H, W) float tensor in
[0, 1]; ``VideoReader`` seeks with PyAV and yields ``{"data": (C, H, W) uint8 tensor, "pts":
seconds}`` frame by frame, as torchvision's pyav reader does. Nothing of LeRobot is patched.
"""
from __future__ import annotations

import argparse
import importlib.machinery
import io
import json
import logging
import os
import shutil
import sys
import tempfile
import time
import traceback
import types
import warnings
from pathlib import Path

import numpy as np

# -- the torchvision stand-in (see the module docstring) -----------------------------------------

def install_torchvision_stand_in() -> None:
    import av
    import torch

    def module(name):
        mod = types.ModuleType(name)
        mod.__spec__ = importlib.machinery.ModuleSpec(name, None)  # datasets asks find_spec("torchvision")
        sys.modules[name] = mod
        return mod

    class ToTensor:
        def __call__(self, picture):
            array = np.asarray(picture)
            if array.ndim == 2:
                array = array[:, :, None]
            tensor = torch.from_numpy(np.ascontiguousarray(array.transpose(2, 0, 1)))
            return tensor.float().div(255) if tensor.dtype == torch.uint8 else tensor

    class VideoReader:
        def __init__(self, path, stream="video"):
            self.container = av.open(str(path))
            self._stream = self.container.streams.video[0]
            self._frames = None

        def seek(self, t_s, keyframes_only=False):
            self.container.seek(int(t_s / self._stream.time_base), stream=self._stream, backward=True,
                                any_frame=not keyframes_only)
            self._frames = None
            return self

        def __iter__(self):
            return self

        def __next__(self):
            if self._frames is None:
                self._frames = self.container.decode(self._stream)
            frame = next(self._frames)
            data = torch.from_numpy(frame.to_ndarray(format="rgb24")).permute(2, 0, 1)
            return {"data": data, "pts": float(frame.pts * self._stream.time_base)}

    tv = module("torchvision")
    tv.__version__ = "0.0+stand-in"
    tv.transforms = module("torchvision.transforms")
    tv.transforms.ToTensor = ToTensor
    tv.io = module("torchvision.io")
    tv.io.VideoReader = VideoReader
    tv.set_video_backend = lambda backend: None


# -- checks --------------------------------------------------------------------------------------

RESULTS: list[tuple[str, bool, str]] = []


def check(name: str):
    def run(fn):
        start = time.perf_counter()
        try:
            detail = fn() or ""
            ok = True
        except Exception as exc:  # one failing operation must not hide the others
            detail = f"{type(exc).__name__}: {exc}"
            traceback.print_exc(file=sys.stderr)
            ok = False
        seconds = time.perf_counter() - start
        RESULTS.append((name, ok, detail))
        print(f"{'PASS' if ok else 'FAIL'}  {name}  ({seconds:.1f} s)  {detail}", flush=True)
        return fn
    return run


def expect(condition, message):
    if not condition:
        raise AssertionError(message)


def copy(src: Path, work: Path, name: str) -> Path:
    dst = work / name
    shutil.copytree(src, dst)
    return dst


def new_frame(ds, i: int, task: str) -> dict:
    """A frame with every feature of ``ds`` but LeRobot's own (index, timestamps, ...)."""
    from lerobot.datasets.utils import DEFAULT_FEATURES

    rng = np.random.default_rng(i)
    frame = {"task": task}
    for key, ft in ds.features.items():
        if key in DEFAULT_FEATURES:
            continue
        shape = tuple(ft["shape"])
        if ft["dtype"] in ("image", "video"):
            frame[key] = rng.integers(0, 256, shape, dtype=np.uint8)
        elif ft["dtype"] == "bool":
            frame[key] = np.array([i == 4] * shape[0])
        else:
            frame[key] = rng.random(shape).astype(ft["dtype"])
    return frame


def run_checks(kind: str, root: Path, work: Path) -> None:
    import torch
    from lerobot.datasets.aggregate import aggregate_datasets
    from lerobot.datasets.dataset_tools import delete_episodes
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    info = json.loads((root / "meta" / "info.json").read_text())
    fps = info["fps"]
    camera = next(k for k, ft in info["features"].items() if ft["dtype"] in ("image", "video"))
    h, w, c = info["features"][camera]["shape"]

    @check(f"{kind}: info.json (integer fps, positive video_files_size_in_mb)")
    def _():
        expect(isinstance(fps, int) and not isinstance(fps, bool), f"fps {fps!r}")
        expect(isinstance(info["video_files_size_in_mb"], int) and info["video_files_size_in_mb"] > 0,
               f"video_files_size_in_mb {info['video_files_size_in_mb']!r}")
        return f"fps {fps}, {info['total_episodes']} episodes, {info['total_frames']} frames"

    @check(f"{kind}: LeRobotDataset loads, items carry the task string")
    def _():
        ds = LeRobotDataset("more_ros/sample", root=root)
        expect(len(ds) == info["total_frames"] and ds.num_episodes == info["total_episodes"], "counts differ")
        item = ds[0]
        expect(isinstance(item["task"], str) and item["task"], f"task {item['task']!r}")
        expect(ds.meta.get_task_index(item["task"]) == int(item["task_index"]), "get_task_index disagrees")
        expect(tuple(item[camera].shape) == (c, h, w) and item[camera].dtype == torch.float32,
               f"image {tuple(item[camera].shape)} {item[camera].dtype}")
        expect(0.0 <= float(item[camera].min()) and float(item[camera].max()) <= 1.0, "image outside [0, 1]")
        return f"ds[0]['task'] = {item['task']!r}"

    @check(f"{kind}: timestamps at frame_index / fps (within 1e-4 s)")
    def _():
        ds = LeRobotDataset("more_ros/sample", root=root)
        ts = np.asarray(ds.hf_dataset.with_format(None)["timestamp"], dtype=np.float64)
        fi = np.asarray(ds.hf_dataset.with_format(None)["frame_index"], dtype=np.float64)
        worst = float(np.abs(ts - fi / fps).max())
        expect(worst <= 1e-4, f"worst {worst:.4f} s off the grid")
        return f"worst {worst:.1e} s"

    @check(f"{kind}: stats.json has every non-string feature with q01..q99")
    def _():
        ds = LeRobotDataset("more_ros/sample", root=root)
        wanted = {k for k, ft in ds.features.items() if ft["dtype"] != "string"}
        expect(set(ds.meta.stats) == wanted, f"missing {wanted - set(ds.meta.stats)}")
        keys = {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
        for key, st in ds.meta.stats.items():
            expect(set(st) == keys, f"{key}: {sorted(st)}")
        expect(ds.meta.stats[camera]["std"].shape == (3, 1, 1), "image stats not (3, 1, 1)")
        return f"{len(wanted)} features"

    @check(f"{kind}: DataLoader pass over every frame")
    def _():
        ds = LeRobotDataset("more_ros/sample", root=root)
        seen = 0
        for batch in torch.utils.data.DataLoader(ds, batch_size=64, shuffle=True,
                                                 generator=torch.Generator().manual_seed(0)):
            seen += len(batch["index"])
            expect(batch[camera].shape[1:] == (c, h, w), f"batch image {tuple(batch[camera].shape)}")
            expect(all(isinstance(t, str) for t in batch["task"]), "tasks not strings")
        expect(seen == len(ds), f"{seen} of {len(ds)} frames")
        return f"{seen} frames"

    @check(f"{kind}: delta_timestamps (previous / next frames, padding at the episode ends)")
    def _():
        step = 1 / fps
        deltas = {camera: [-step, 0.0], "action": [-step, 0.0, step], "observation.state": [-step, 0.0]}
        ds = LeRobotDataset("more_ros/sample", root=root, delta_timestamps=deltas)
        ep1 = ds.meta.episodes[1]
        item = ds[ep1["dataset_from_index"] + 1]
        expect(tuple(item[camera].shape) == (2, c, h, w), f"image {tuple(item[camera].shape)}")
        expect(tuple(item["action"].shape) == (3, info["features"]["action"]["shape"][0]), "action shape")
        expect(item["action_is_pad"].tolist() == [False, False, False], "padding inside the episode")
        first = ds[ep1["dataset_from_index"]]
        expect(first["action_is_pad"].tolist() == [True, False, False], "no padding before the first frame")
        plain = LeRobotDataset("more_ros/sample", root=root)
        expect(torch.equal(item["action"][0], plain[ep1["dataset_from_index"]]["action"]), "previous action")
        expect(torch.allclose(item[camera][0], plain[ep1["dataset_from_index"]][camera]), "previous frame")
        return "ok"

    @check(f"{kind}: add_frame / save_episode, then reopen")
    def _():
        path = copy(root, work, f"{kind}_added")
        ds = LeRobotDataset("more_ros/added", root=path)
        known = ds.meta.tasks.index[0]
        for i in range(5):
            ds.add_frame(new_frame(ds, i, "a task LeRobot added" if i < 3 else known))
        ds.save_episode()
        ds.finalize()
        again = LeRobotDataset("more_ros/added", root=path)
        expect(again.num_episodes == info["total_episodes"] + 1, f"{again.num_episodes} episodes")
        expect(len(again) == info["total_frames"] + 5, f"{len(again)} frames")
        expect(again[len(again) - 5]["task"] == "a task LeRobot added", "new task text")
        expect(again[len(again) - 1]["task"] == known, "known task text")
        expect(again.meta.get_task_index(known) == 0, "old task index moved")
        expect(again.meta.total_tasks == info["total_tasks"] + 1, f"{again.meta.total_tasks} tasks")
        expect(again[0]["task"] == LeRobotDataset("more_ros/sample", root=root)[0]["task"], "old frames changed")
        return f"{again.num_episodes} episodes, {len(again)} frames, {again.meta.total_tasks} tasks"

    @check(f"{kind}: the dataset LeRobot appended to: delete_episodes and aggregate_datasets")
    def _():
        added = LeRobotDataset("more_ros/added", root=work / f"{kind}_added")
        pruned = work / f"{kind}_added_deleted"
        delete_episodes(added, episode_indices=[0], output_dir=pruned, repo_id="more_ros/added_deleted")
        again = LeRobotDataset("more_ros/added_deleted", root=pruned)
        expect(again.num_episodes == added.num_episodes - 1, f"{again.num_episodes} episodes after delete")
        expect(again[len(again) - 1]["task"] == added[len(added) - 1]["task"], "appended episode kept")
        other = copy(root, work, f"{kind}_added_agg_b")
        out = work / f"{kind}_added_aggregated"
        aggregate_datasets(repo_ids=["more_ros/added", "more_ros/b"], aggr_repo_id="more_ros/added_aggregated",
                           roots=[work / f"{kind}_added", other], aggr_root=out)
        agg = LeRobotDataset("more_ros/added_aggregated", root=out)
        expect(agg.num_episodes == added.num_episodes + info["total_episodes"], f"{agg.num_episodes} episodes")
        expect(len(agg) == len(added) + info["total_frames"], f"{len(agg)} frames")
        return f"delete: {again.num_episodes} episodes; aggregate: {agg.num_episodes} episodes, {len(agg)} frames"

    @check(f"{kind}: dataset_tools.delete_episodes, then reopen")
    def _():
        src = LeRobotDataset("more_ros/sample", root=root)
        out = work / f"{kind}_deleted"
        gone = [0, 3]
        new = delete_episodes(src, episode_indices=gone, output_dir=out, repo_id="more_ros/deleted")
        again = LeRobotDataset("more_ros/deleted", root=out)
        lengths = [src.meta.episodes[i]["length"] for i in gone]
        expect(again.num_episodes == src.num_episodes - len(gone), f"{again.num_episodes} episodes")
        expect(len(again) == len(src) - sum(lengths) == len(new), f"{len(again)} frames")
        first_kept = src.meta.episodes[1]["dataset_from_index"]
        expect(again[0]["task"] == src[first_kept]["task"], "task of the first kept frame")
        expect(torch.equal(again[0]["action"], src[first_kept]["action"]), "action of the first kept frame")
        expect(set(again.meta.stats) == set(src.meta.stats), "stats features")
        return f"{again.num_episodes} episodes, {len(again)} frames"

    @check(f"{kind}: aggregate_datasets (two copies), then reopen")
    def _():
        a, b = copy(root, work, f"{kind}_agg_a"), copy(root, work, f"{kind}_agg_b")
        out = work / f"{kind}_aggregated"
        aggregate_datasets(repo_ids=["more_ros/a", "more_ros/b"], aggr_repo_id="more_ros/aggregated",
                           roots=[a, b], aggr_root=out)
        agg = LeRobotDataset("more_ros/aggregated", root=out)
        src = LeRobotDataset("more_ros/sample", root=root)
        expect(agg.num_episodes == 2 * src.num_episodes and len(agg) == 2 * len(src), "counts")
        expect(agg.meta.total_tasks == src.meta.total_tasks, f"{agg.meta.total_tasks} tasks")
        mid = len(src)
        expect(agg[mid]["task"] == src[0]["task"] and int(agg[mid]["episode_index"]) == src.num_episodes,
               "second copy's first frame")
        expect(torch.allclose(agg[mid][camera], src[0][camera]), "second copy's first image")
        return f"{agg.num_episodes} episodes, {len(agg)} frames"


def compare_with_lerobot_writer(root: Path, work: Path) -> None:
    """Write a small dataset with LeRobot's own writer (same features) and compare the files."""
    import pandas as pd
    import pyarrow.parquet as pq
    from lerobot.datasets.compute_stats import compute_episode_stats
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.datasets.utils import DEFAULT_FEATURES

    info = json.loads((root / "meta" / "info.json").read_text())
    features = {k: dict(ft, shape=tuple(ft["shape"])) for k, ft in info["features"].items()
                if k not in DEFAULT_FEATURES}
    ref_root = work / "written_by_lerobot"
    ref = LeRobotDataset.create("lerobot/reference", fps=info["fps"], features=features, root=ref_root,
                                robot_type=info["robot_type"], use_videos=False)
    for ep in range(2):
        for i in range(5):
            ref.add_frame(new_frame(ref, i + 10 * ep, f"task {ep}"))
        ref.save_episode()
    ref.finalize()
    ref_info = json.loads((ref_root / "meta" / "info.json").read_text())

    @check("png: files laid out as LeRobot's own writer lays them out")
    def _():
        ours_keys = list(info)
        expect(ours_keys[:len(ref_info)] == list(ref_info), f"info.json keys {ours_keys} vs {list(ref_info)}")
        expect(info["features"] == ref_info["features"], "features differ from LeRobot's for the same input")
        for rel in ("data/chunk-000/file-000.parquet", "meta/tasks.parquet"):
            ours, theirs = pq.read_schema(root / rel), pq.read_schema(ref_root / rel)
            expect(ours.remove_metadata().equals(theirs.remove_metadata()) or rel.endswith("tasks.parquet"),
                   f"{rel}: {ours} vs {theirs}")
        hf = lambda s: json.loads(s.metadata[b"huggingface"])["info"]["features"]  # noqa: E731
        expect(hf(pq.read_schema(root / "data/chunk-000/file-000.parquet"))
               == hf(pq.read_schema(ref_root / "data/chunk-000/file-000.parquet")), "huggingface features")
        tasks = pd.read_parquet(root / "meta/tasks.parquet")
        expect(list(tasks.columns) == ["task_index"] and all(isinstance(t, str) for t in tasks.index),
               f"tasks.parquet reads as {list(tasks.columns)}")
        rel = "meta/episodes/chunk-000/file-000.parquet"
        ours, theirs = pq.read_schema(root / rel), pq.read_schema(ref_root / rel)
        missing = [n for n in theirs.names if n not in ours.names]
        expect(not missing, f"episode columns missing: {missing}")
        expect(ours.names[:len(theirs.names)] == theirs.names, "LeRobot's episode columns out of order")
        wrong = [n for n in theirs.names if ours.field(n).type != theirs.field(n).type]
        expect(not wrong, f"episode column types differ: {wrong}")
        return f"{len(theirs.names)} LeRobot episode columns (+{len(ours.names) - len(theirs.names)} of ours)"

    @check("png: per-episode stats agree with LeRobot's compute_episode_stats (numeric features)")
    def _():
        ds = LeRobotDataset("more_ros/sample", root=root)
        ep = ds.meta.episodes[0]
        rows = ds.hf_dataset.with_format(None).select(range(ep["dataset_from_index"], ep["dataset_to_index"]))
        data = {k: np.asarray(rows[k]) for k in ds.features if ds.features[k]["dtype"] not in ("image", "video")}
        theirs = compute_episode_stats(data, {k: ds.features[k] for k in data})
        stored = pd.read_parquet(root / "meta/episodes/chunk-000/file-000.parquet").iloc[0]
        worst = [0.0]
        for key, st in theirs.items():
            for stat in ("min", "max", "mean", "std"):
                ours = np.asarray(stored[f"stats/{key}/{stat}"], dtype=np.float64)
                expect(np.allclose(ours, np.asarray(st[stat], dtype=np.float64), rtol=1e-5, atol=1e-6),
                       f"{key} {stat}")
            values = data[key].reshape(len(data[key]), -1).astype(np.float64)
            for q, level in zip(("q01", "q10", "q50", "q90", "q99"), (0.01, 0.10, 0.50, 0.90, 0.99)):
                # ours: numpy's exact quantiles; LeRobot's are estimated from 5,000-bin histograms
                ours = np.asarray(stored[f"stats/{key}/{q}"], dtype=np.float64)
                expect(np.allclose(ours, np.quantile(values, level, axis=0), rtol=1e-9, atol=1e-9), f"{key} {q}")
                span = np.maximum(np.asarray(st["max"], np.float64) - np.asarray(st["min"], np.float64), 1e-12)
                worst[0] = max(worst[0], float(np.max(np.abs(ours - st[q]) / span)))
        return (f"{len(theirs)} numeric features of episode 0: min, max, mean, std equal; quantiles exact "
                f"(LeRobot's estimates differ by up to {100 * worst[0]:.0f} % of the range)")

    @check("png: per-episode image stats agree with LeRobot's (but for its uint8 std)")
    def _():
        import PIL.Image

        ds = LeRobotDataset("more_ros/sample", root=root)
        camera = ds.meta.camera_keys[0]
        ep = ds.meta.episodes[0]
        rows = ds.hf_dataset.with_format(None).select(range(ep["dataset_from_index"], ep["dataset_to_index"]))
        folder = work / "episode0_png"
        folder.mkdir()
        paths, pixels = [], []
        for i, cell in enumerate(rows[camera]):
            image = cell if isinstance(cell, PIL.Image.Image) else PIL.Image.open(io.BytesIO(cell["bytes"]))
            paths.append(str(folder / f"frame-{i:06d}.png"))
            image.save(paths[-1])
            pixels.append(np.asarray(image.convert("RGB")))
        theirs = compute_episode_stats({camera: paths}, {camera: ds.features[camera]})[camera]
        stored = pd.read_parquet(root / "meta/episodes/chunk-000/file-000.parquet").iloc[0]
        ours = {k: np.array(stored[f"stats/{camera}/{k}"].tolist(), dtype=np.float64).reshape(3)
                for k in ("min", "max", "mean", "std")}
        for stat in ("min", "max", "mean"):
            expect(np.allclose(ours[stat], np.asarray(theirs[stat], np.float64).reshape(3), atol=1e-9), stat)
        exact = np.stack(pixels).reshape(-1, 3).astype(np.float64).std(axis=0) / 255
        expect(np.allclose(ours["std"], exact, atol=1e-9), "std differs from numpy's over every pixel")
        return (f"min, max, mean equal; std {np.round(ours['std'], 4).tolist()} = numpy's "
                f"(LeRobot 0.4.4's: {np.round(np.asarray(theirs['std']).reshape(3), 4).tolist()})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--png", type=Path, required=True, help="dataset converted with PNG images")
    parser.add_argument("--video", type=Path, help="dataset converted with --videos")
    args = parser.parse_args(argv)

    work = Path(tempfile.mkdtemp(prefix="lerobot-check-"))
    # LeRobot and HF datasets: local files only, caches in the scratch folder
    os.environ.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", HF_HOME=str(work / "hf"),
                      HF_LEROBOT_HOME=str(work / "lerobot_home"), HF_DATASETS_CACHE=str(work / "hf_datasets"))
    logging.basicConfig(level=logging.ERROR)
    warnings.filterwarnings("ignore")
    install_torchvision_stand_in()
    import datasets
    import lerobot

    datasets.disable_progress_bars()
    logging.getLogger().setLevel(logging.ERROR)
    print(f"LeRobot {lerobot.__version__}, datasets {datasets.__version__}, checking {args.png}"
          + (f" and {args.video}" if args.video else ""), flush=True)
    try:
        run_checks("png", args.png, work)
        compare_with_lerobot_writer(args.png, work)
        if args.video:
            run_checks("video", args.video, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    failed = [name for name, ok, _ in RESULTS if not ok]
    print(f"{len(RESULTS) - len(failed)} passed, {len(failed)} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
