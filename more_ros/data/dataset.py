"""The converted dataset as a torch Dataset, and ``more-ros dataset info DIR``.

    ds = MoreDataset("datasets/train", image_size=120)
    item = ds[0]   # dict, see MoreDataset

Reads the LeRobot v3 layout that ``more-ros bag2dataset`` writes
(more_ros.data.lerobot), with images as PNG or as video. PNG images stay
encoded in memory and are decoded per item, so a dataset of 100k frames costs
its compressed size in RAM; video frames are decoded per item from the MP4
files (PyAV: a seek to the keyframe before the frame, at most a keyframe
interval of frames decoded), each process opening its own files.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch
from PIL import Image
from torch.utils.data import Dataset as _TorchDataset

from more_ros import command as cmd
from more_ros.data.episodes import QUALITIES
from more_ros.data.lerobot import IMAGE_KEY, decode_png, task_texts


class DatasetError(ValueError):
    """A folder that is not a dataset of this command spec."""


def read_info(root: str | Path) -> dict:
    path = Path(root) / "meta" / "info.json"
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(f"{root}: not a dataset (no meta/info.json)") from None
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: not JSON: {exc}") from None
    if info.get("codebase_version") != "v3.0":
        raise DatasetError(f"{path}: codebase_version {info.get('codebase_version')!r}, expected 'v3.0'")
    return info


def read_parquet(path: Path, columns=None) -> pa.Table:
    """A parquet file's table, its page checksums verified; a broken file is refused by name."""
    try:
        return pq.read_table(path, columns=columns, page_checksum_verification=True)
    except (pa.ArrowException, OSError) as exc:
        raise DatasetError(f"{path}: unreadable parquet ({exc})") from None


def read_episodes(root: str | Path) -> list[dict]:
    files = sorted((Path(root) / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    rows = []
    for f in files:  # the per-episode stats/... columns are LeRobot's business, not read here
        try:
            names = [n for n in pq.read_schema(f).names if not n.startswith("stats/")]
        except (pa.ArrowException, OSError) as exc:
            raise DatasetError(f"{f}: unreadable parquet ({exc})") from None
        rows.extend(read_parquet(f, columns=names).to_pylist())
    return sorted(rows, key=lambda r: r["episode_index"])


def episode_truncated(row: dict) -> bool:
    """Whether an episode row ended without a terminal state: by the task's time limit (the
    sim's reason "time limit ..."), or cut off before any outcome. Rows without the columns
    (appended by LeRobot's own tools) count as terminal."""
    if "terminated" in row and row["terminated"] is False:
        return True
    return str(row.get("reason") or "").startswith("time limit")


def _rgb(frame) -> np.ndarray:
    """A decoded frame as RGB, converted without swscale's thread pool: a pool made before a fork
    (DataLoader workers) deadlocks the children's conversions."""
    try:
        return frame.to_ndarray(format="rgb24", threads=1)
    except TypeError:  # a PyAV without the threads option converts in one thread anyway
        return frame.to_ndarray(format="rgb24")


class VideoFrames:
    """Frames of MP4 files by time, decoded with PyAV; files open lazily, per process."""

    def __init__(self, tolerance_s: float = 1e-4):
        self.tolerance_s = tolerance_s
        self._pid, self._open, self._ahead = None, {}, {}

    def _container(self, path: Path):
        import av  # PyAV only for video datasets

        if self._pid != os.getpid():  # a forked DataLoader worker must not share the parent's decoders
            self._pid, self._open, self._ahead = os.getpid(), {}, {}
        if path not in self._open:
            self._open[path] = av.open(str(path))
        return self._open[path]

    def frame(self, path: Path, t_s: float) -> np.ndarray:
        """The RGB frame of ``path`` at ``t_s`` seconds (within tolerance_s), uint8 (H, W, 3)."""
        container = self._container(path)
        stream = container.streams.video[0]
        key = (path, round(t_s / self.tolerance_s))
        if key in self._ahead:  # decoded just after the frame asked for last
            return self._ahead.pop(key)
        self._ahead.clear()
        container.seek(max(0, int(t_s / stream.time_base) - 1), stream=stream, backward=True)
        found = None
        for frame in container.decode(stream):
            t = float(frame.pts * stream.time_base)
            if found is not None:  # keep the next frame: items also want the following one
                self._ahead[(path, round(t / self.tolerance_s))] = _rgb(frame)
                break
            if t > t_s + self.tolerance_s:
                break
            if abs(t - t_s) <= self.tolerance_s:
                found = _rgb(frame)
        if found is None:
            raise DatasetError(f"{path}: no frame at {t_s:.4f} s")
        return found

    def __getstate__(self):
        return {"tolerance_s": self.tolerance_s}

    def __setstate__(self, state):
        self.__init__(**state)


class MoreDataset(_TorchDataset):
    """Frames of a converted dataset. Each item is a dict:

    - ``image``: uint8 tensor (H, W, 3); ``next_image``: the frame ``n_step`` frames on in the
      episode (the following one by default), or its last frame if that comes sooner (the same
      frame on the last one)
    - ``instruction``: str
    - ``action``: float32 (12,) continuous command (more_ros.command.NAMES order)
    - ``action_tokens``: int64 (12,) bins of ``action`` (more_ros.command.encode)
    - ``executed_tokens``: int64 (12,) bins of the command that drove the robot: ``action_tokens``
      but in DAgger episodes, where ``action`` is the expert's label; ``executed_known``: bool
      scalar, whether that is known (False for relabelled frames of datasets without the column);
      ``next_executed_tokens``: the same of the ``next_image`` frame
    - ``reward``: float32 scalar, 1.0 only on the success step
    - ``done``: bool scalar, the episode's last frame; ``success``: bool scalar, the episode's
    - ``truncated``: bool scalar, the last frame of an episode that ended by its time limit or
      was cut off (the bag ended): not a terminal state of the task, only the end of the record
    - ``steps_to_end``: int64 scalar, frames until the episode's last frame
    - ``last_reward``: float32 scalar, the reward of the episode's last frame;
      ``episode_truncated``: bool scalar, whether the episode ended as ``truncated`` says
    - ``episode_index``, ``frame_index``: int64 scalars
    - ``quality``: "expert" | "suboptimal" | "relabelled" (learner-driven, expert-labelled),
      or "unknown" for an episode that LeRobot's own tools appended (no such column)
    - ``state``: float32 (37,) observation.state (more_ros.data.schema.STATE_NAMES)

    ``image_size`` (int or (H, W)) resizes images on load (bilinear); None keeps them.
    ``next_image=False``: the frame itself stands in for the following one, which is then never
    decoded (for objectives that do not read it: imitation). ``n_step`` > 1 (n-step backups,
    rl.losses.bellman_targets) needs the rewards on episodes' last frames only, as
    more-ros bag2dataset writes them; a dataset with others is refused.
    """

    def __init__(self, root: str | Path, image_size=None, next_image: bool = True, n_step: int = 1):
        self.root = Path(root)
        self.next_image = bool(next_image)
        if int(n_step) < 1:
            raise ValueError(f"n_step must be at least 1, got {n_step}")
        self.n_step = int(n_step)
        self.info = read_info(self.root)
        if "command_spec_id" not in self.info:
            raise DatasetError(f"{self.root}: meta/info.json has no command_spec_id (LeRobot's dataset_tools and "
                               "aggregate_datasets write info.json anew without it: copy command_spec_id and "
                               "command_spec over from the source dataset's)")
        if self.info.get("command_spec_id") != cmd.spec_id():
            raise DatasetError(f"{self.root}: command spec {self.info.get('command_spec_id')} differs from "
                               f"this code's {cmd.spec_id()} (tokens would mean other values)")
        files = sorted(self.root.glob("data/chunk-*/file-*.parquet"))
        if not files:
            raise DatasetError(f"{self.root}: no data/chunk-*/file-*.parquet")
        table = pa.concat_tables([read_parquet(f) for f in files]).sort_by("index")
        feature = self.info.get("features", {}).get(IMAGE_KEY, {})
        self.videos = feature.get("dtype") == "video"
        self.episodes = read_episodes(self.root)
        by_episode = {e["episode_index"]: e for e in self.episodes}
        if self.videos:
            self._images, self._video = None, VideoFrames()
            self._frame_paths, self._frame_times = [], np.zeros(len(table))
            template, fps = self.info["video_path"], self.info["fps"]
            key = f"videos/{IMAGE_KEY}"
            for row, (e, k) in enumerate(zip(table.column("episode_index").to_pylist(),
                                             table.column("frame_index").to_pylist())):
                ep = by_episode[e]
                self._frame_paths.append(self.root / template.format(
                    video_key=IMAGE_KEY, chunk_index=ep[f"{key}/chunk_index"], file_index=ep[f"{key}/file_index"]))
                self._frame_times[row] = ep[f"{key}/from_timestamp"] + k / fps
        elif feature.get("dtype", "image") == "image":
            self._images = table.column(IMAGE_KEY).combine_chunks().field("bytes")
        else:
            raise DatasetError(f"{self.root}: {IMAGE_KEY} is stored as {feature.get('dtype')!r}, "
                               "not as image or video")

        def matrix(name, dtype):
            col = table.column(name).combine_chunks()
            return np.asarray(col.flatten(), dtype=dtype).reshape(len(table), -1)

        self.actions = matrix("action", np.float32)
        self.action_tokens = matrix("action.tokens", np.int64)
        names = table.column_names
        self.states = matrix("observation.state", np.float32)
        self.rewards = table.column("next.reward").to_numpy().astype(np.float32)
        self.dones = table.column("next.done").to_numpy(zero_copy_only=False).astype(bool)
        self.successes = table.column("next.success").to_numpy(zero_copy_only=False).astype(bool)
        self.episode_index = table.column("episode_index").to_numpy().astype(np.int64)
        self.frame_index = table.column("frame_index").to_numpy().astype(np.int64)
        task_index = table.column("task_index").to_numpy().astype(np.int64)
        task_text = task_texts(read_parquet(self.root / "meta" / "tasks.parquet"))
        self.instructions = [task_text[int(i)] for i in task_index]
        # an episode appended by LeRobot's own tools has no quality: "unknown" (no training filter keeps it)
        self.qualities = [by_episode[int(e)].get("quality") or "unknown" for e in self.episode_index]
        lengths = np.array([by_episode[int(e)]["length"] for e in self.episode_index], dtype=np.int64)
        self.steps_to_end = lengths - 1 - self.frame_index
        if "action.executed" in names:
            executed = matrix("action.executed", np.float32)
            same = (executed == self.actions).all(axis=1, keepdims=True)
            # the label's own tokens where it was executed (encoding the float32 copy could round a bin)
            self.executed_tokens = np.where(same, self.action_tokens, cmd.encode(executed.astype(np.float64)))
            known = {e: bool(row.get("executed_recorded", row.get("quality") != "relabelled"))
                     for e, row in by_episode.items()}
        else:  # written before the column existed: a relabelled frame's executed command is unknown
            self.executed_tokens = self.action_tokens
            known = {e: row.get("quality") != "relabelled" for e, row in by_episode.items()}
        self.executed_known = np.array([known[int(e)] for e in self.episode_index], dtype=bool)
        cut = {e: episode_truncated(row) for e, row in by_episode.items()}
        self.episode_truncated = np.array([cut[int(e)] for e in self.episode_index], dtype=bool)
        self.truncated = self.dones & self.episode_truncated
        self.last_rewards = self.rewards[np.arange(len(table)) + self.steps_to_end]
        if self.n_step > 1 and (self.rewards[~self.dones] != 0).any():
            raise DatasetError(f"{self.root}: rewards before an episode's last frame; n_step {self.n_step} "
                               "backups read the last frame's only")
        if isinstance(image_size, int):
            image_size = (image_size, image_size)
        self.image_size = tuple(image_size) if image_size is not None else None

    def __len__(self) -> int:
        return len(self.actions)

    def image(self, index: int) -> np.ndarray:
        if self.videos:
            rgb = self._video.frame(self._frame_paths[index], float(self._frame_times[index]))
        else:
            try:
                rgb = decode_png(self._images[index].as_py())
            except (OSError, ValueError) as exc:  # a PNG that does not decode: refuse it, never guess
                raise DatasetError(f"{self.root}: frame {index}'s image does not decode ({exc})") from None
        if self.image_size is not None and rgb.shape[:2] != self.image_size:
            h, w = self.image_size
            rgb = np.asarray(Image.fromarray(rgb).resize((w, h), Image.BILINEAR))
        return rgb

    def __getitem__(self, index: int) -> dict:
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(f"frame {index} outside [0, {len(self)})")
        image = self.image(index)
        ahead = min(self.n_step, int(self.steps_to_end[index])) if self.next_image else 0
        nxt = self.image(index + ahead) if ahead else image
        return {
            "image": torch.from_numpy(np.array(image, dtype=np.uint8)),
            "next_image": torch.from_numpy(np.array(nxt, dtype=np.uint8)),
            "instruction": self.instructions[index],
            "action": torch.from_numpy(self.actions[index].copy()),
            "action_tokens": torch.from_numpy(self.action_tokens[index].copy()),
            "executed_tokens": torch.from_numpy(np.asarray(self.executed_tokens[index], dtype=np.int64).copy()),
            "executed_known": torch.tensor(bool(self.executed_known[index])),
            "next_executed_tokens": torch.from_numpy(
                np.asarray(self.executed_tokens[index + ahead], dtype=np.int64).copy()),
            "reward": torch.tensor(self.rewards[index], dtype=torch.float32),
            "done": torch.tensor(bool(self.dones[index])),
            "success": torch.tensor(bool(self.successes[index])),
            "truncated": torch.tensor(bool(self.truncated[index])),
            "steps_to_end": torch.tensor(int(self.steps_to_end[index]), dtype=torch.int64),
            "last_reward": torch.tensor(self.last_rewards[index], dtype=torch.float32),
            "episode_truncated": torch.tensor(bool(self.episode_truncated[index])),
            "episode_index": torch.tensor(int(self.episode_index[index]), dtype=torch.int64),
            "frame_index": torch.tensor(int(self.frame_index[index]), dtype=torch.int64),
            "quality": self.qualities[index],
            "state": torch.from_numpy(self.states[index].copy()),
        }


def summary(root: str | Path) -> dict:
    """Episodes, frames, tasks, success fraction and quality split of a dataset."""
    info = read_info(root)
    # episodes that LeRobot's own tools appended lack our columns: "unknown", not a success
    eps = [dict(r, task_name=r.get("task_name") or "unknown", policy=r.get("policy") or "unknown",
                quality=r.get("quality") or "unknown", success=bool(r.get("success"))) for r in read_episodes(root)]

    def split(rows):
        n = len(rows)
        return {"episodes": n, "frames": sum(r["length"] for r in rows),
                "success_fraction": round(sum(r["success"] for r in rows) / n, 4) if n else 0.0}

    families = sorted({r["task_name"] for r in eps})
    return {
        "root": str(root), "fps": info["fps"], "command_spec_id": info.get("command_spec_id"),
        "episodes": len(eps), "frames": info["total_frames"], "instructions": info["total_tasks"],
        "success_fraction": split(eps)["success_fraction"],
        "tasks": {f: split([r for r in eps if r["task_name"] == f]) for f in families},
        "quality": {q: split([r for r in eps if r["quality"] == q]) for q in QUALITIES},
        "policies": {p: split([r for r in eps if r["policy"] == p]) for p in sorted({r["policy"] for r in eps})},
    }


def _print_summary(s: dict) -> None:
    print(f"dataset {s['root']}  (LeRobot v3, {s['fps']:g} Hz, command spec {s['command_spec_id']})")
    print(f"episodes {s['episodes']}  frames {s['frames']}  instructions {s['instructions']}  "
          f"success {100 * s['success_fraction']:.1f} %")
    for title, rows in (("task", s["tasks"]), ("quality", s["quality"]), ("policy", s["policies"])):
        print(f"\n{title:<14}{'episodes':>9}{'frames':>9}{'success %':>11}")
        for name, r in rows.items():
            print(f"{name:<14}{r['episodes']:>9}{r['frames']:>9}{100 * r['success_fraction']:>11.1f}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True)
    info = sub.add_parser("info", help="episodes, frames, tasks, success fraction, quality split")
    info.add_argument("root", metavar="DIR")
    info.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    try:
        s = summary(args.root)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(s))
    else:
        _print_summary(s)
    return 0
