"""Writing the LeRobot v3 dataset layout (FACTS §8), deterministically.

    meta/info.json                            schema: fps, features, totals, path templates,
                                              the 12-D command spec and its spec_id
    meta/stats.json                           per-feature min / max / mean / std / count
    meta/tasks.parquet                        task_index -> task (the instruction text)
    meta/episodes/chunk-000/file-000.parquet  one row per episode (length, index range,
                                              task family, seed, success, quality, policy, source)
    data/chunk-000/file-000.parquet           one row per 5 Hz frame

Images are PNG bytes in the frame table (``observation.images.front``, the
struct {bytes, path} that LeRobot / HF ``datasets`` use for image columns).
The PNG encoder is ours (Up filter + zlib level 1): about twice as fast as
Pillow's and byte-for-byte stable, so re-running a conversion reproduces the
same files. Nothing time- or host-dependent is written.
"""
from __future__ import annotations

import json
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from more_ros import command as cmd
from more_ros.data import schema

CODEBASE_VERSION = "v3.0"
IMAGE_KEY = "observation.images.front"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CHUNKS_SIZE = 1000  # files per chunk folder
DATA_FILE_SIZE_MB = 100  # a data file is closed once it passes this size


def encode_png(rgb: np.ndarray, level: int = 1) -> bytes:
    """uint8 (H, W, 3) -> PNG bytes (8-bit RGB, Up filter on every row but the first)."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, _ = rgb.shape
    rows = np.empty((h, 3 * w + 1), dtype=np.uint8)
    rows[:, 0] = 2  # filter type Up
    rows[0, 0] = 0
    flat = rgb.reshape(h, 3 * w)
    rows[0, 1:] = flat[0]
    rows[1:, 1:] = flat[1:] - flat[:-1]  # uint8 arithmetic wraps modulo 256, as PNG wants

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + chunk(b"IEND", b""))


def decode_png(data: bytes) -> np.ndarray:
    import io

    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGB"))


class _Stats:
    """Streaming min / max / mean / std per feature dimension (float64 sums)."""

    def __init__(self):
        self.count, self.sum, self.sumsq, self.min, self.max = 0, None, None, None, None

    def add(self, values: np.ndarray, count: int | None = None) -> None:
        v = np.asarray(values, dtype=np.float64)
        n = v.shape[0] if count is None else count
        s, sq = v.sum(axis=0), (v * v).sum(axis=0)
        lo, hi = v.min(axis=0), v.max(axis=0)
        if self.sum is None:
            self.sum, self.sumsq, self.min, self.max = s, sq, lo, hi
        else:
            self.sum, self.sumsq = self.sum + s, self.sumsq + sq
            self.min, self.max = np.minimum(self.min, lo), np.maximum(self.max, hi)
        self.count += n

    def add_image_channels(self, images: np.ndarray) -> None:
        """(N, H, W, 3) uint8 -> per-channel stats in [0, 1] from value histograms.

        Counted per frame, as LeRobot does. The histograms sample every other pixel
        row and column (a quarter of the pixels), which keeps them cheap.
        """
        sample = images[:, ::2, ::2]
        hist = np.stack([np.bincount(sample[..., c].reshape(-1), minlength=256) for c in range(3)])
        self.hist = hist if getattr(self, "hist", None) is None else self.hist + hist
        self.count += images.shape[0]
        values = np.arange(256, dtype=np.float64) / 255.0
        pixels = self.hist.sum(axis=1)
        mean = self.hist @ values / pixels
        per_frame = pixels / self.count
        self.sum = mean * self.count
        self.sumsq = (self.hist @ (values * values)) / per_frame
        present = self.hist > 0
        self.min = np.array([values[np.flatnonzero(row)[0]] for row in present])
        self.max = np.array([values[np.flatnonzero(row)[-1]] for row in present])

    def as_dict(self, image: bool = False) -> dict:
        mean = self.sum / self.count
        std = np.sqrt(np.maximum(self.sumsq / self.count - mean * mean, 0.0))

        def fmt(a):
            a = [round(float(x), 9) for x in np.atleast_1d(a)]
            return [[[x]] for x in a] if image else a

        return {"min": fmt(self.min), "max": fmt(self.max), "mean": fmt(mean), "std": fmt(std),
                "count": [int(self.count)]}


class LeRobotWriter:
    """Append episodes, then :meth:`finish` writes meta/. Writes into ``root`` (a fresh folder)."""

    def __init__(self, root: str | Path, fps: float, robot_type: str = "unitree_go2",
                 png_level: int = 1, workers: int = 2):
        import pyarrow as pa

        self.root = Path(root)
        self.fps = fps
        self.robot_type = robot_type
        self.png_level = png_level
        self._pool = ThreadPoolExecutor(max(1, workers)) if workers > 1 else None
        self._tasks: dict[str, int] = {}
        self._episodes: list[dict] = []
        self._frames = 0
        self._file_index = 0
        self._writer = None
        self._image_shape = None
        self._stats = {k: _Stats() for k in ("observation.state", "action", "action.tokens", "next.reward",
                                             "timestamp", IMAGE_KEY)}
        self._schema = pa.schema([
            (IMAGE_KEY, pa.struct([("bytes", pa.binary()), ("path", pa.string())])),
            ("observation.state", pa.list_(pa.float32(), schema.STATE_DIM)),
            ("action", pa.list_(pa.float32(), cmd.NUM_DIMS)),
            ("action.tokens", pa.list_(pa.int64(), cmd.NUM_DIMS)),
            ("next.reward", pa.float32()),
            ("next.done", pa.bool_()),
            ("next.success", pa.bool_()),
            ("timestamp", pa.float32()),
            ("frame_index", pa.int64()),
            ("episode_index", pa.int64()),
            ("index", pa.int64()),
            ("task_index", pa.int64()),
        ])

    # -- frames ----------------------------------------------------------------------------
    def _data_file(self, file_index: int) -> Path:
        return self.root / DATA_PATH.format(chunk_index=file_index // CHUNKS_SIZE,
                                            file_index=file_index % CHUNKS_SIZE)

    def _open_writer(self):
        import pyarrow.parquet as pq

        path = self._data_file(self._file_index)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = pq.ParquetWriter(path, self._schema, compression="snappy")

    def add_episode(self, ep) -> None:
        """Append one episodes.Episode (its frames become rows of the current data file)."""
        import pyarrow as pa

        n = ep.length
        images = np.stack(ep.images)
        if self._image_shape is None:
            self._image_shape = list(images.shape[1:])
        elif list(images.shape[1:]) != self._image_shape:
            raise ValueError(f"image size {list(images.shape[1:])} differs from the dataset's {self._image_shape}")
        encode = lambda im: encode_png(im, self.png_level)  # noqa: E731
        pngs = list(self._pool.map(encode, ep.images)) if self._pool else [encode(im) for im in ep.images]
        actions = np.asarray(ep.actions, dtype=np.float64)
        tokens = cmd.encode(actions)
        reward = np.zeros(n, dtype=np.float32)
        if ep.success:
            reward[-1] = 1.0
        done = np.zeros(n, dtype=bool)
        done[-1] = True
        task_index = []
        for text in ep.instructions:
            task_index.append(self._tasks.setdefault(text, len(self._tasks)))
        episode_index = len(self._episodes)
        start = self._frames
        table = pa.table({
            IMAGE_KEY: pa.array([{"bytes": b, "path": None} for b in pngs], type=self._schema.field(IMAGE_KEY).type),
            "observation.state": pa.FixedSizeListArray.from_arrays(
                pa.array(np.asarray(ep.states, dtype=np.float32).reshape(-1)), schema.STATE_DIM),
            "action": pa.FixedSizeListArray.from_arrays(pa.array(actions.astype(np.float32).reshape(-1)),
                                                        cmd.NUM_DIMS),
            "action.tokens": pa.FixedSizeListArray.from_arrays(pa.array(tokens.reshape(-1)), cmd.NUM_DIMS),
            "next.reward": pa.array(reward),
            "next.done": pa.array(done),
            "next.success": pa.array(np.full(n, bool(ep.success))),
            "timestamp": pa.array(np.asarray(ep.timestamps_s, dtype=np.float32)),
            "frame_index": pa.array(np.arange(n, dtype=np.int64)),
            "episode_index": pa.array(np.full(n, episode_index, dtype=np.int64)),
            "index": pa.array(np.arange(start, start + n, dtype=np.int64)),
            "task_index": pa.array(np.asarray(task_index, dtype=np.int64)),
        }, schema=self._schema)
        if self._writer is None:
            self._open_writer()
        self._writer.write_table(table)
        self._episodes.append({
            "episode_index": episode_index,
            "tasks": sorted(set(ep.instructions)),
            "length": n,
            "data/chunk_index": self._file_index // CHUNKS_SIZE,
            "data/file_index": self._file_index % CHUNKS_SIZE,
            "dataset_from_index": start,
            "dataset_to_index": start + n,
            "task_name": ep.task,
            "seed": ep.seed,
            "instruction": ep.instruction,
            "success": bool(ep.success),
            "terminated": bool(ep.terminated),
            "reason": ep.reason,
            "policy": ep.policy,
            "quality": ep.quality,
            "source": ep.source,
        })
        self._frames += n
        self._stats["observation.state"].add(ep.states)
        self._stats["action"].add(actions)
        self._stats["action.tokens"].add(tokens)
        self._stats["next.reward"].add(reward[:, None])
        self._stats["timestamp"].add(np.asarray(ep.timestamps_s)[:, None])
        self._stats[IMAGE_KEY].add_image_channels(images)
        if self._data_file(self._file_index).stat().st_size > DATA_FILE_SIZE_MB * 2**20:
            self._writer.close()
            self._writer = None
            self._file_index += 1

    # -- meta ------------------------------------------------------------------------------
    def features(self) -> dict:
        scalar = lambda dtype: {"dtype": dtype, "shape": [1], "names": None}  # noqa: E731
        return {
            IMAGE_KEY: {"dtype": "image", "shape": self._image_shape or [0, 0, 3],
                        "names": ["height", "width", "channel"]},
            "observation.state": {"dtype": "float32", "shape": [schema.STATE_DIM], "names": list(schema.STATE_NAMES)},
            "action": {"dtype": "float32", "shape": [cmd.NUM_DIMS], "names": list(cmd.NAMES)},
            "action.tokens": {"dtype": "int64", "shape": [cmd.NUM_DIMS], "names": list(cmd.NAMES)},
            "next.reward": scalar("float32"),
            "next.done": scalar("bool"),
            "next.success": scalar("bool"),
            "timestamp": scalar("float32"),
            "frame_index": scalar("int64"),
            "episode_index": scalar("int64"),
            "index": scalar("int64"),
            "task_index": scalar("int64"),
        }

    def finish(self) -> dict:
        """Close the data file and write meta/; returns info.json's content."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._pool is not None:
            self._pool.shutdown()
        meta = self.root / "meta"
        (meta / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
        tasks = sorted(self._tasks.items(), key=lambda kv: kv[1])
        pq.write_table(pa.table({"task_index": pa.array([i for _, i in tasks], pa.int64()),
                                 "task": pa.array([t for t, _ in tasks], pa.string())}),
                       meta / "tasks.parquet")
        columns = {k: [e[k] for e in self._episodes] for k in (self._episodes[0] if self._episodes else {})}
        pq.write_table(pa.table(columns), self.root / EPISODES_PATH.format(chunk_index=0, file_index=0))
        stats = {k: s.as_dict(image=(k == IMAGE_KEY)) for k, s in self._stats.items() if s.count}
        (meta / "stats.json").write_text(json.dumps(stats, indent=2, sort_keys=True) + "\n")
        n_eps = len(self._episodes)
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": self.robot_type,
            "fps": self.fps,
            "total_episodes": n_eps,
            "total_frames": self._frames,
            "total_tasks": len(tasks),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": DATA_FILE_SIZE_MB,
            "video_files_size_in_mb": 0,
            "data_path": DATA_PATH,
            "video_path": None,
            "features": self.features(),
            "splits": {"train": f"0:{n_eps}"},
            "command_spec_id": cmd.spec_id(),
            "command_spec": cmd.spec_dict(),
            "image_encoding": "png",
            "total_success_episodes": sum(e["success"] for e in self._episodes),
        }
        (meta / "info.json").write_text(json.dumps(info, indent=2) + "\n")
        return info
