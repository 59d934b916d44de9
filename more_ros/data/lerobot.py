"""Writing the LeRobot v3 dataset layout as LeRobot 0.4.x writes it, deterministically.

    meta/info.json                            LeRobot's keys in LeRobot's order (integer fps,
                                              features, totals, path templates), then ours: the
                                              12-D command spec and its spec_id
    meta/stats.json                           per feature (every one but strings): min, max, mean,
                                              std, count, q01, q10, q50, q90, q99
    meta/tasks.parquet                        the instruction texts as the (pandas) row index,
                                              one column task_index, as LeRobot keeps them
    meta/episodes/chunk-000/file-000.parquet  one row per episode: LeRobot's columns (tasks, length,
                                              data/ and videos/ file indices, dataset_from_index /
                                              dataset_to_index, stats/<feature>/<stat>,
                                              meta/episodes/chunk_index / file_index), then ours
                                              (task family, seed, success, quality, policy, source,
                                              last_frame_time_s, executed_recorded)
    data/chunk-000/file-000.parquet           one row per frame, one row group per episode (action:
                                              the recorded label; action.executed: what drove the
                                              robot, the same but in DAgger episodes)
    videos/observation.images.front/chunk-000/file-000.mp4   only with videos=True

Timestamps are on LeRobot's grid: frame k of an episode is at k / fps. The
frames are 1 / fps apart in the bag too, except the deciding frame of a decided
episode, kept however soon after the frame before it (more_ros.data.episodes);
its measured time since the episode's first frame is the episode's
``last_frame_time_s``.

Images are PNG bytes in the frame table (``observation.images.front``, the
struct {bytes, path} that LeRobot / HF ``datasets`` use for image columns), or
with ``videos=True`` frames of MP4 files in LeRobot's ``videos/`` layout,
encoded with PyAV as LeRobot encodes them (libsvtav1, yuv420p, keyframe every
2 frames, crf 30), all episodes one after the other in a file. The PNG encoder
is ours (Up filter + zlib level 1): about twice as fast as Pillow's and
byte-for-byte stable, so re-running a conversion reproduces the same files.
Nothing time- or host-dependent is written.

Statistics are exact: the mean and std in float64 (images per channel, in
[0, 1], from value histograms of every pixel, so uint8 pixels are never squared
in uint8), quantiles as ``numpy.quantile``'s default (linear interpolation
between order statistics) over the episode for its row, over the whole dataset
for stats.json. LeRobot estimates its quantiles from 5,000-bin histograms and
averages the episodes' quantiles for the dataset; its ``count`` of an image
feature is the number of frames, as here.
"""
from __future__ import annotations

import io
import json
import os
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

from more_ros import command as cmd
from more_ros.data import schema

CODEBASE_VERSION = "v3.0"
IMAGE_KEY = "observation.images.front"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CHUNKS_SIZE = 1000  # files per chunk folder
DATA_FILE_SIZE_MB = 100  # a data file is closed once it passes this size
VIDEO_FILE_SIZE_MB = 200  # a video file likewise (LeRobot's defaults, both)
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)  # q01 q10 q50 q90 q99
# LeRobot's encoder settings (lerobot.datasets.video_utils): codec -> PyAV options
VIDEO_CODECS = {
    "libsvtav1": {"g": "2", "crf": "30", "preset": "12"},
    "h264": {"g": "2", "crf": "30"},
    "hevc": {"g": "2", "crf": "30"},
}
VIDEO_PIX_FMT = "yuv420p"
# Episode columns that are ours, not LeRobot's (MoreDataset and `more-ros dataset info` read them)
EXTRA_EPISODE_COLUMNS = ("task_name", "seed", "instruction", "success", "terminated", "reason", "policy",
                         "quality", "source", "last_frame_time_s", "executed_recorded")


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
    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGB"))


# -- statistics ------------------------------------------------------------------------------

def feature_stats(values) -> dict[str, np.ndarray]:
    """LeRobot's statistics of a numeric feature over its frames: ``values`` (N,) or (N, D).

    min / max keep the feature's dtype (as LeRobot's do: ints stay ints, bools bools); mean,
    std and the quantiles are float64, computed exactly (two-pass std; quantiles by linear
    interpolation between order statistics, numpy's default). ``count`` is [N].
    """
    v = np.asarray(values)
    if v.ndim == 1:
        v = v[:, None]
    x = v.astype(np.float64)
    q = np.quantile(x, QUANTILES, axis=0)
    out = {"min": v.min(axis=0), "max": v.max(axis=0), "mean": x.mean(axis=0), "std": x.std(axis=0),
           "count": np.array([len(v)], dtype=np.int64)}
    out.update({key: q[i] for i, key in enumerate(QUANTILE_KEYS)})
    return out


def channel_histograms(images) -> np.ndarray:
    """(N, H, W, 3) uint8 -> (3, 256) int64: how many pixels of each channel have each value."""
    images = np.asarray(images)
    if images.dtype != np.uint8 or images.ndim != 4 or images.shape[-1] != 3:
        raise ValueError(f"images must be (N, H, W, 3) uint8, got {images.dtype} {images.shape}")
    return np.stack([np.bincount(images[..., c].reshape(-1), minlength=256) for c in range(3)]).astype(np.int64)


def _histogram_quantiles(hist: np.ndarray, quantiles) -> np.ndarray:
    """Per row of ``hist`` (counts of the values 0..255), numpy.quantile's linear quantiles
    of the values it counts -> (rows, len(quantiles))."""
    out = np.empty((hist.shape[0], len(quantiles)))
    for c, row in enumerate(hist):
        cum = np.cumsum(row)
        n = int(cum[-1])
        for j, q in enumerate(quantiles):
            pos = q * (n - 1)
            lo = int(np.floor(pos))
            value_lo = np.searchsorted(cum, lo, side="right")  # the lo-th smallest value (0-based)
            value_hi = np.searchsorted(cum, min(lo + 1, n - 1), side="right")
            out[c, j] = value_lo + (pos - lo) * (value_hi - value_lo)
    return out


def image_stats(hist: np.ndarray, frames: int) -> dict[str, np.ndarray]:
    """Per-channel statistics of uint8 images from their channel histograms, scaled to [0, 1]
    and shaped (3, 1, 1) as LeRobot's; ``count`` is [frames]. Exact, in float64."""
    hist = np.asarray(hist, dtype=np.int64)
    values = np.arange(256, dtype=np.float64)
    pixels = hist.sum(axis=1).astype(np.float64)
    mean = hist @ values / pixels
    var = (hist * (values[None, :] - mean[:, None]) ** 2).sum(axis=1) / pixels
    present = hist > 0
    lo = np.array([np.flatnonzero(row)[0] for row in present], dtype=np.float64)
    hi = np.array([np.flatnonzero(row)[-1] for row in present], dtype=np.float64)
    q = _histogram_quantiles(hist, QUANTILES)
    shape = lambda a: (np.asarray(a, dtype=np.float64) / 255.0).reshape(3, 1, 1)  # noqa: E731
    out = {"min": shape(lo), "max": shape(hi), "mean": shape(mean), "std": shape(np.sqrt(var)),
           "count": np.array([frames], dtype=np.int64)}
    out.update({key: shape(q[:, j]) for j, key in enumerate(QUANTILE_KEYS)})
    return out


def _jsonable(stats: dict) -> dict:
    return {k: v.tolist() for k, v in stats.items()}


# -- the file formats LeRobot's readers expect -------------------------------------------------

def hf_features(features: dict) -> dict:
    """LeRobot features -> HF ``datasets`` Features as ``datasets`` 4 serialises them (the
    ``huggingface`` schema metadata of a data file; video features have no column)."""
    out = {}
    for key, ft in features.items():
        if ft["dtype"] == "video":
            continue
        if ft["dtype"] == "image":
            out[key] = {"_type": "Image"}
        elif list(ft["shape"]) == [1]:
            out[key] = {"dtype": ft["dtype"], "_type": "Value"}
        elif len(ft["shape"]) == 1:
            out[key] = {"feature": {"dtype": ft["dtype"], "_type": "Value"}, "length": ft["shape"][0],
                        "_type": "List"}
        else:
            raise ValueError(f"feature {key}: shape {ft['shape']} is not written here")
    return out


def write_tasks(tasks: list[str], path: Path) -> None:
    """meta/tasks.parquet as pandas writes LeRobot's DataFrame({"task_index": ...}, index=tasks):
    the texts in the index column ``__index_level_0__``, described by the ``pandas`` schema
    metadata (so ``pd.read_parquet`` gives them back as the index; pandas itself is not needed)."""
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                            "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object",
             "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
    }
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()),
                      "__index_level_0__": pa.array(tasks, pa.string())})
    table = table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)})
    pq.write_table(table, path, write_page_checksum=True)


def task_texts(table: pa.Table) -> list[str]:
    """The table of meta/tasks.parquet -> the task texts by task_index."""
    index = json.loads((table.schema.metadata or {}).get(b"pandas", b"{}")).get("index_columns", [])
    name = index[0] if index and isinstance(index[0], str) else "task"
    rows = sorted(zip(table.column("task_index").to_pylist(), table.column(name).to_pylist()))
    return [text for _, text in rows]


class _VideoFile:
    """One MP4 being written: frames appended with PyAV at pts = frame number, time base 1 / fps."""

    def __init__(self, path: Path, fps: int, vcodec: str, width: int, height: int):
        import av  # PyAV only for video datasets

        os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its whole configuration otherwise
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._container = av.open(str(path), "w")
        self._stream = self._container.add_stream(vcodec, rate=fps, options=dict(VIDEO_CODECS[vcodec]))
        self._stream.width, self._stream.height, self._stream.pix_fmt = width, height, VIDEO_PIX_FMT
        self.frames = 0
        self.bytes = 0

    def add(self, rgb: np.ndarray) -> None:
        import av  # PyAV only for video datasets

        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb, dtype=np.uint8), format="rgb24")
        frame.pts = self.frames
        self._mux(self._stream.encode(frame))
        self.frames += 1

    def _mux(self, packets) -> None:
        for packet in packets:
            self.bytes += packet.size
            self._container.mux(packet)

    def close(self) -> None:
        self._mux(self._stream.encode())
        self._container.close()


def video_info(path: Path) -> dict:
    """A feature's ``info`` as LeRobot reads it off its first video file (get_video_info)."""
    import av  # PyAV only for video datasets

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        info = {"video.height": stream.height, "video.width": stream.width,
                "video.codec": stream.codec.canonical_name, "video.pix_fmt": stream.pix_fmt,
                "video.is_depth_map": False, "video.fps": int(stream.base_rate), "video.channels": 3}
        info["has_audio"] = len(container.streams.audio) > 0
    return info


def check_options(fps, videos: bool = False, vcodec: str = "libsvtav1") -> int:
    """The writer's options, checked (ValueError names the bad one); returns fps as an int."""
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer)) or int(fps) != fps or fps <= 0:
        raise ValueError(f"fps must be a positive integer (LeRobot's is), got {fps!r}")
    if videos and vcodec not in VIDEO_CODECS:
        raise ValueError(f"vcodec {vcodec!r}: expected one of {', '.join(VIDEO_CODECS)}")
    return int(fps)


class LeRobotWriter:
    """Append episodes, then :meth:`finish` writes meta/. Writes into ``root`` (a fresh folder).

    ``fps`` is an integer (LeRobot's ``fps`` is). ``videos=True`` stores the images as MP4
    (``vcodec``: one of VIDEO_CODECS) instead of PNG bytes in the frame table.
    """

    def __init__(self, root: str | Path, fps: int, robot_type: str = "unitree_go2",
                 png_level: int = 1, workers: int = 2, videos: bool = False, vcodec: str = "libsvtav1"):
        self.fps = check_options(fps, videos, vcodec)
        self.root = Path(root)
        self.robot_type = robot_type
        self.png_level = png_level
        self.videos = videos
        self.vcodec = vcodec
        self._pool = ThreadPoolExecutor(max(1, workers)) if workers > 1 and not videos else None
        self._tasks: dict[str, int] = {}
        self._episodes: list[dict] = []
        self._frames = 0
        self._file_index = 0
        self._writer = None
        self._video: _VideoFile | None = None
        self._video_file_index = 0
        self._first_video: Path | None = None
        self._image_shape = None
        self._pa_schema = None
        self._values: dict[str, list[np.ndarray]] = {}  # feature -> per-episode arrays (dataset stats)
        self._image_hist = np.zeros((3, 256), dtype=np.int64)
        columns = [] if videos else [(IMAGE_KEY, pa.struct([("bytes", pa.binary()), ("path", pa.string())]))]
        self._columns = columns + [
            ("observation.state", pa.list_(pa.float32(), schema.STATE_DIM)),
            ("action", pa.list_(pa.float32(), cmd.NUM_DIMS)),
            ("action.tokens", pa.list_(pa.int64(), cmd.NUM_DIMS)),
            ("action.executed", pa.list_(pa.float32(), cmd.NUM_DIMS)),
            ("next.reward", pa.float32()),
            ("next.done", pa.bool_()),
            ("next.success", pa.bool_()),
            ("timestamp", pa.float32()),
            ("frame_index", pa.int64()),
            ("episode_index", pa.int64()),
            ("index", pa.int64()),
            ("task_index", pa.int64()),
        ]

    # -- frames ----------------------------------------------------------------------------
    @staticmethod
    def _file(template: str, file_index: int, **keys) -> str:
        return template.format(chunk_index=file_index // CHUNKS_SIZE, file_index=file_index % CHUNKS_SIZE, **keys)

    def _schema(self):
        if self._pa_schema is None:  # once the image size is known
            meta = {"huggingface": json.dumps({"info": {"features": hf_features(self.features())}})}
            self._pa_schema = pa.schema(self._columns, metadata=meta)
        return self._pa_schema

    def add_episode(self, ep) -> None:
        """Append one episodes.Episode (its frames become rows of the current data file)."""
        n = ep.length
        images = np.stack(ep.images)
        if self._image_shape is None:
            self._image_shape = list(images.shape[1:])
        elif list(images.shape[1:]) != self._image_shape:
            raise ValueError(f"image size {list(images.shape[1:])} differs from the dataset's {self._image_shape}")
        actions = np.asarray(ep.actions, dtype=np.float64)
        tokens = cmd.encode(actions)
        reward = np.zeros(n, dtype=np.float32)
        if ep.success:
            reward[-1] = 1.0
        done = np.zeros(n, dtype=bool)
        done[-1] = True
        task_index = np.array([self._tasks.setdefault(text, len(self._tasks)) for text in ep.instructions],
                              dtype=np.int64)
        episode_index = len(self._episodes)
        start = self._frames
        frame_index = np.arange(n, dtype=np.int64)
        columns = {
            "observation.state": np.asarray(ep.states, dtype=np.float32),
            "action": actions.astype(np.float32),
            "action.tokens": tokens.astype(np.int64),
            # the command that drove the robot: the recorded one, except where that is a label (DAgger)
            "action.executed": (actions if ep.executed is None else np.asarray(ep.executed)).astype(np.float32),
            "next.reward": reward,
            "next.done": done,
            "next.success": np.full(n, bool(ep.success)),
            "timestamp": (frame_index / self.fps).astype(np.float32),  # LeRobot's grid
            "frame_index": frame_index,
            "episode_index": np.full(n, episode_index, dtype=np.int64),
            "index": np.arange(start, start + n, dtype=np.int64),
            "task_index": task_index,
        }
        arrays = {}
        if not self.videos:
            encode = lambda im: encode_png(im, self.png_level)  # noqa: E731
            pngs = list(self._pool.map(encode, ep.images)) if self._pool else [encode(im) for im in ep.images]
            arrays[IMAGE_KEY] = pa.array([{"bytes": b, "path": None} for b in pngs], type=self._columns[0][1])
        for name, values in columns.items():
            if values.ndim == 2:
                arrays[name] = pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])
            else:
                arrays[name] = pa.array(values)
        if self._writer is None:
            path = self.root / self._file(DATA_PATH, self._file_index)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(path, self._schema(), compression="snappy", write_page_checksum=True)
        self._writer.write_table(pa.table(arrays, schema=self._schema()))

        row = {"episode_index": episode_index, "tasks": sorted(set(ep.instructions)), "length": n,
               "data/chunk_index": self._file_index // CHUNKS_SIZE,
               "data/file_index": self._file_index % CHUNKS_SIZE,
               "dataset_from_index": start, "dataset_to_index": start + n}
        if self.videos:
            row.update(self._add_video(images))
        hist = channel_histograms(images)
        self._image_hist += hist
        row.update({f"stats/{IMAGE_KEY}/{k}": v.tolist() for k, v in image_stats(hist, n).items()})
        for name, values in columns.items():
            self._values.setdefault(name, []).append(values)
            row.update({f"stats/{name}/{k}": v.tolist() for k, v in feature_stats(values).items()})
        row["meta/episodes/chunk_index"] = 0
        row["meta/episodes/file_index"] = 0
        stamps = np.asarray(ep.timestamps_s, dtype=np.float64)
        row.update({"task_name": ep.task, "seed": ep.seed, "instruction": ep.instruction,
                    "success": bool(ep.success), "terminated": bool(ep.terminated), "reason": ep.reason,
                    "policy": ep.policy, "quality": ep.quality, "source": ep.source,
                    "last_frame_time_s": float(stamps[-1] - stamps[0]),
                    # whether action.executed is what drove the robot: recorded, or the action itself
                    "executed_recorded": ep.executed is not None or ep.quality != "relabelled"})
        self._episodes.append(row)
        self._frames += n
        data_file = self.root / self._file(DATA_PATH, self._file_index)
        if data_file.stat().st_size > DATA_FILE_SIZE_MB * 2**20:
            self._writer.close()
            self._writer = None
            self._file_index += 1

    def _add_video(self, images: np.ndarray) -> dict:
        """Append the episode's frames to the current video file; its columns of the episode row."""
        if self._video is not None and self._video.bytes > VIDEO_FILE_SIZE_MB * 2**20:
            self._video.close()
            self._video = None
            self._video_file_index += 1
        if self._video is None:
            path = self.root / self._file(VIDEO_PATH, self._video_file_index, video_key=IMAGE_KEY)
            h, w = images.shape[1:3]
            if h % 2 or w % 2:
                raise ValueError(f"video frames need an even width and height ({VIDEO_PIX_FMT}), got {w}x{h}")
            self._video = _VideoFile(path, self.fps, self.vcodec, w, h)
            self._first_video = self._first_video or path
        first = self._video.frames
        for rgb in images:
            self._video.add(rgb)
        key = f"videos/{IMAGE_KEY}"
        return {f"{key}/chunk_index": self._video_file_index // CHUNKS_SIZE,
                f"{key}/file_index": self._video_file_index % CHUNKS_SIZE,
                f"{key}/from_timestamp": first / self.fps, f"{key}/to_timestamp": self._video.frames / self.fps}

    # -- meta ------------------------------------------------------------------------------
    def features(self) -> dict:
        scalar = lambda dtype: {"dtype": dtype, "shape": [1], "names": None}  # noqa: E731
        image = {"dtype": "video" if self.videos else "image", "shape": self._image_shape or [0, 0, 3],
                 "names": ["height", "width", "channels"]}
        if self.videos and self._first_video is not None and self._first_video.exists() and self._video is None:
            image["info"] = video_info(self._first_video)
        return {
            IMAGE_KEY: image,
            "observation.state": {"dtype": "float32", "shape": [schema.STATE_DIM], "names": list(schema.STATE_NAMES)},
            "action": {"dtype": "float32", "shape": [cmd.NUM_DIMS], "names": list(cmd.NAMES)},
            "action.tokens": {"dtype": "int64", "shape": [cmd.NUM_DIMS], "names": list(cmd.NAMES)},
            "action.executed": {"dtype": "float32", "shape": [cmd.NUM_DIMS], "names": list(cmd.NAMES)},
            "next.reward": scalar("float32"),
            "next.done": scalar("bool"),
            "next.success": scalar("bool"),
            "timestamp": scalar("float32"),
            "frame_index": scalar("int64"),
            "episode_index": scalar("int64"),
            "index": scalar("int64"),
            "task_index": scalar("int64"),
        }

    def stats(self) -> dict:
        """stats.json's content: every feature over the whole dataset."""
        out = {IMAGE_KEY: _jsonable(image_stats(self._image_hist, self._frames))}
        for name, parts in self._values.items():
            out[name] = _jsonable(feature_stats(np.concatenate(parts)))
        return out

    def finish(self) -> dict:
        """Close the data (and video) file and write meta/; returns info.json's content."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._video is not None:
            self._video.close()
            self._video = None
        if self._pool is not None:
            self._pool.shutdown()
        meta = self.root / "meta"
        episodes_file = self.root / EPISODES_PATH.format(chunk_index=0, file_index=0)
        episodes_file.parent.mkdir(parents=True, exist_ok=True)
        tasks = sorted(self._tasks, key=self._tasks.get)
        write_tasks(tasks, meta / "tasks.parquet")
        columns = {k: [e[k] for e in self._episodes] for k in (self._episodes[0] if self._episodes else {})}
        pq.write_table(pa.Table.from_pydict(columns), episodes_file, compression="snappy", write_page_checksum=True)
        stats = self.stats() if self._episodes else {}
        (meta / "stats.json").write_text(json.dumps(stats, indent=4, sort_keys=True) + "\n")
        n_eps = len(self._episodes)
        info = {  # LeRobot's keys, in its order (lerobot.datasets.utils.create_empty_dataset_info)
            "codebase_version": CODEBASE_VERSION,
            "robot_type": self.robot_type,
            "total_episodes": n_eps,
            "total_frames": self._frames,
            "total_tasks": len(tasks),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": DATA_FILE_SIZE_MB,
            "video_files_size_in_mb": VIDEO_FILE_SIZE_MB,
            "fps": self.fps,
            "splits": {"train": f"0:{n_eps}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.videos else None,
            "features": self.features(),
            # ours
            "command_spec_id": cmd.spec_id(),
            "command_spec": cmd.spec_dict(),
            "image_encoding": f"video ({self.vcodec})" if self.videos else "png",
            "total_success_episodes": sum(e["success"] for e in self._episodes),
        }
        (meta / "info.json").write_text(json.dumps(info, indent=4, ensure_ascii=False) + "\n")
        return info
