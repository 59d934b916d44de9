"""The dataset as LeRobot 0.4.x writes it: tasks, episode columns, stats with quantiles, timestamps, fps,
and the --videos layout. No LeRobot here: scripts/lerobot_check.sh runs LeRobot's own code on it."""
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from more_ros.data.convert import convert
from more_ros.data.dataset import MoreDataset
from more_ros.data.lerobot import (IMAGE_KEY, QUANTILE_KEYS, QUANTILES, LeRobotWriter, channel_histograms,
                                   feature_stats, image_stats, task_texts)
from more_ros.data.synthetic_bags import write_synthetic_bag

STATS = ["min", "max", "mean", "std", "count", *QUANTILE_KEYS]
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return write_synthetic_bag(tmp_path_factory.mktemp("bag") / "bag", num_episodes=3, frames_per_episode=6)


@pytest.fixture(scope="module")
def png(bag, tmp_path_factory):
    root = tmp_path_factory.mktemp("png") / "ds"
    convert([bag], root, progress=False)
    return root


@pytest.fixture(scope="module")
def video(bag, tmp_path_factory):
    root = tmp_path_factory.mktemp("video") / "ds"
    convert([bag], root, progress=False, videos=True)
    return root


def info_of(root: Path) -> dict:
    return json.loads((root / "meta/info.json").read_text())


def test_tasks_parquet_keeps_the_texts_as_the_pandas_index(png):
    table = pq.read_table(png / "meta/tasks.parquet")
    assert table.column_names == ["task_index", "__index_level_0__"]
    pandas = json.loads(table.schema.metadata[b"pandas"])
    assert pandas["index_columns"] == ["__index_level_0__"]
    assert [c["field_name"] for c in pandas["columns"]] == ["task_index", "__index_level_0__"]
    assert table.column("task_index").to_pylist() == list(range(table.num_rows))
    texts = task_texts(table)
    assert texts == table.column("__index_level_0__").to_pylist()
    assert set(texts) == {"go to the red ball quickly", "go to the red ball slowly"}
    data = pq.read_table(png / "data/chunk-000/file-000.parquet")
    assert MoreDataset(png).instructions == [texts[i] for i in data.column("task_index").to_pylist()]


def test_episode_columns_are_lerobots_then_ours(png):
    info = info_of(png)
    table = pq.read_table(png / EPISODES_FILE)
    lerobot = (["episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                "dataset_to_index"]
               + [f"stats/{f}/{s}" for f in info["features"] for s in STATS]
               + ["meta/episodes/chunk_index", "meta/episodes/file_index"])
    assert table.column_names[:len(lerobot)] == lerobot
    assert table.column_names[len(lerobot):] == ["task_name", "seed", "instruction", "success", "terminated",
                                                 "reason", "policy", "quality", "source", "last_frame_time_s",
                                                 "executed_recorded"]
    types = {n: str(table.schema.field(n).type).replace("element:", "item:") for n in table.column_names}
    assert types["tasks"] == "list<item: string>"
    assert types["meta/episodes/chunk_index"] == types["meta/episodes/file_index"] == "int64"
    # the arrow types LeRobot's own writer gives them: min / max keep the feature's dtype
    assert types["stats/action/min"] == types["stats/action/q50"] == "list<item: double>"
    assert types["stats/action.tokens/min"] == types["stats/frame_index/max"] == "list<item: int64>"
    assert types["stats/action.tokens/mean"] == "list<item: double>"
    assert types["stats/next.done/min"] == "list<item: bool>"
    assert types["stats/next.done/q99"] == "list<item: double>"
    assert types[f"stats/{IMAGE_KEY}/std"] == "list<item: list<item: list<item: double>>>"
    assert all(types[f"stats/{f}/count"] == "list<item: int64>" for f in info["features"])
    rows = table.to_pylist()
    assert [r["meta/episodes/chunk_index"] for r in rows] == [0, 0, 0]
    assert [r[f"stats/{IMAGE_KEY}/count"] for r in rows] == [[6], [6], [6]]
    assert np.array(rows[0][f"stats/{IMAGE_KEY}/mean"]).shape == (3, 1, 1)


def test_feature_stats_on_a_known_array():
    values = np.array([[0.0, 10.0], [1.0, 20.0], [2.0, 20.0], [7.0, 50.0]], dtype=np.float32)
    st = feature_stats(values)
    assert list(st) == STATS
    assert st["min"].tolist() == [0.0, 10.0] and st["max"].tolist() == [7.0, 50.0]
    assert np.allclose(st["mean"], [2.5, 25.0]) and np.allclose(st["std"], values.astype(float).std(axis=0))
    assert st["count"].tolist() == [4]
    # numpy's linear quantiles: q50 of (0, 1, 2, 7) is 1.5; q10 = 0 + 0.3 * (1 - 0)
    assert np.allclose(st["q50"], [1.5, 20.0]) and np.allclose(st["q10"], [0.3, 13.0])
    for key, q in zip(QUANTILE_KEYS, QUANTILES):
        assert np.allclose(st[key], np.quantile(values.astype(float), q, axis=0))
    ints = feature_stats(np.array([3, 1, 2], dtype=np.int64))
    assert ints["min"].dtype == np.int64 and ints["min"].tolist() == [1] and ints["mean"].tolist() == [2.0]
    flags = feature_stats(np.array([False, False, True, True]))
    assert flags["max"].tolist() == [True] and flags["mean"].tolist() == [0.5] and flags["std"].tolist() == [0.5]


def test_image_stats_on_known_uint8_images():
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (5, 7, 9, 3), dtype=np.uint8)
    images[..., 2] = np.where(rng.random((5, 7, 9)) < 0.5, 200, 250)  # squares overflow uint8
    st = image_stats(channel_histograms(images), frames=5)
    assert list(st) == STATS and st["count"].tolist() == [5]
    assert all(st[k].shape == (3, 1, 1) for k in STATS if k != "count")
    pixels = images.reshape(-1, 3).astype(np.float64) / 255
    assert np.allclose(st["mean"].reshape(3), pixels.mean(axis=0), atol=1e-12)
    assert np.allclose(st["std"].reshape(3), pixels.std(axis=0), atol=1e-12)
    assert st["std"][2, 0, 0] == pytest.approx(25 / 255, rel=0.1)  # 200 / 250 half and half: std 25
    assert np.allclose(st["min"].reshape(3), pixels.min(axis=0)) and np.allclose(st["max"].reshape(3), pixels.max(0))
    for key, q in zip(QUANTILE_KEYS, QUANTILES):
        assert np.allclose(st[key].reshape(3), np.quantile(pixels, q, axis=0), atol=1e-12), key
    with pytest.raises(ValueError, match="uint8"):
        channel_histograms(images.astype(np.float32))


def test_stats_json_covers_every_feature_over_the_whole_dataset(png):
    info = info_of(png)
    stats = json.loads((png / "meta/stats.json").read_text())
    assert set(stats) == set(info["features"])
    assert all(sorted(s) == sorted(STATS) for s in stats.values())
    data = pq.read_table(png / "data/chunk-000/file-000.parquet").to_pydict()
    action = np.array(data["action"], dtype=np.float64)
    assert np.allclose(stats["action"]["mean"], action.mean(axis=0))
    assert np.allclose(stats["action"]["q90"], np.quantile(action, 0.9, axis=0))
    assert stats["index"]["count"] == [18] and stats["index"]["max"] == [17]
    assert stats["next.done"]["mean"] == [pytest.approx(3 / 18)]
    assert np.array(stats[IMAGE_KEY]["std"]).shape == (3, 1, 1)
    assert stats[IMAGE_KEY]["count"] == [18]


def test_timestamps_on_the_grid_and_integer_fps(png, tmp_path):
    info = info_of(png)
    assert info["fps"] == 5 and isinstance(info["fps"], int)
    assert isinstance(info["video_files_size_in_mb"], int) and info["video_files_size_in_mb"] > 0
    assert list(info)[:13] == ["codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks",
                               "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits",
                               "data_path", "video_path", "features"]
    data = pq.read_table(png / "data/chunk-000/file-000.parquet")
    ts = data.column("timestamp").to_numpy().astype(np.float64)
    assert np.abs(ts - data.column("frame_index").to_numpy() / 5).max() < 1e-4
    features = json.loads(data.schema.metadata[b"huggingface"])["info"]["features"]
    assert features[IMAGE_KEY] == {"_type": "Image"}
    assert features["action"] == {"feature": {"dtype": "float32", "_type": "Value"}, "length": 12, "_type": "List"}
    episodes = pq.read_table(png / EPISODES_FILE).to_pylist()
    assert all(e["last_frame_time_s"] == pytest.approx(1.0, abs=1e-6) for e in episodes)  # 6 frames at 5 Hz
    for fps in (5.5, 0, True):
        with pytest.raises(ValueError, match="fps"):
            LeRobotWriter(tmp_path / "x", fps=fps)


def test_sample_style_deciding_frame_is_on_the_grid(tmp_path):
    """A deciding frame that comes 2 ms after the frame before it gets frame_index / fps;
    its measured time stays in the episode's last_frame_time_s."""
    from more_ros.data.episodes import Episode

    writer = LeRobotWriter(tmp_path / "ds", fps=5, workers=1)
    n = 4
    stamps = np.array([0.0, 0.2, 0.4, 0.402])
    writer.add_episode(Episode(source="bag", task="go_to", seed=1, instruction="go", success=True, terminated=True,
                               reason="", policy="expert", quality="expert", timestamps_s=stamps,
                               images=[np.full((4, 6, 3), i, np.uint8) for i in range(n)], instructions=["go"] * n,
                               actions=np.zeros((n, 12)), states=np.zeros((n, 37), np.float32)))
    writer.finish()
    data = pq.read_table(tmp_path / "ds/data/chunk-000/file-000.parquet").to_pydict()
    assert np.allclose(data["timestamp"], [0.0, 0.2, 0.4, 0.6])
    episode = pq.read_table(tmp_path / "ds" / EPISODES_FILE).to_pylist()[0]
    assert episode["last_frame_time_s"] == pytest.approx(0.402)
    assert episode["stats/timestamp/max"] == [pytest.approx(0.6)]


def test_videos_layout_and_moredataset_reads_it(png, video):
    info = info_of(video)
    feature = info["features"][IMAGE_KEY]
    assert feature["dtype"] == "video" and feature["shape"] == [120, 120, 3]
    assert feature["info"]["video.codec"] == "av1" and feature["info"]["video.fps"] == 5
    assert feature["info"]["video.pix_fmt"] == "yuv420p" and feature["info"]["has_audio"] is False
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    mp4 = video / "videos" / IMAGE_KEY / "chunk-000" / "file-000.mp4"
    assert mp4.is_file() and mp4.stat().st_size > 0
    data = pq.read_table(video / "data/chunk-000/file-000.parquet")
    assert IMAGE_KEY not in data.column_names
    assert IMAGE_KEY not in json.loads(data.schema.metadata[b"huggingface"])["info"]["features"]
    episodes = pq.read_table(video / EPISODES_FILE).to_pylist()
    key = f"videos/{IMAGE_KEY}"
    assert [(e[f"{key}/from_timestamp"], e[f"{key}/to_timestamp"]) for e in episodes] == [
        (0.0, 1.2), (1.2, 2.4), (2.4, 3.6)]
    assert [e[f"{key}/file_index"] for e in episodes] == [0, 0, 0]
    cols = pq.read_schema(video / EPISODES_FILE).names
    assert cols.index(f"{key}/to_timestamp") == cols.index("dataset_to_index") + 4
    # image stats come from the frames before encoding: as the PNG dataset's
    assert json.loads((video / "meta/stats.json").read_text())[IMAGE_KEY] == \
        json.loads((png / "meta/stats.json").read_text())[IMAGE_KEY]

    from_png, from_video = MoreDataset(png), MoreDataset(video)
    assert from_video.videos and not from_png.videos and len(from_video) == len(from_png) == 18
    for i in (0, 5, 6, 17, 3):  # across episodes, and back
        a, b = from_png[i], from_video[i]
        assert b["image"].dtype == torch.uint8 and b["image"].shape == a["image"].shape
        assert (a["image"].int() - b["image"].int()).abs().float().mean() < 6  # lossy, yuv420p
        assert b["instruction"] == a["instruction"] and torch.equal(b["action_tokens"], a["action_tokens"])
    assert torch.equal(from_video[2]["next_image"], from_video[3]["image"])
    batch = next(iter(torch.utils.data.DataLoader(MoreDataset(video, image_size=64), batch_size=4, num_workers=2)))
    assert batch["image"].shape == (4, 64, 64, 3)


def test_videos_rerun_is_byte_identical(bag, video, tmp_path):
    convert([bag], tmp_path / "again", progress=False, videos=True)
    files = sorted(p.relative_to(video) for p in video.rglob("*") if p.is_file())
    assert len(files) == 6
    for rel in files:
        assert (video / rel).read_bytes() == (tmp_path / "again" / rel).read_bytes(), rel


def test_bad_vcodec_and_fps_are_refused_by_the_cli(bag, tmp_path, capsys):
    from more_ros.cli import main

    with pytest.raises(SystemExit):
        main(["bag2dataset", str(bag), "--out", str(tmp_path / "a"), "--fps", "2.5"])
    assert "invalid int value" in capsys.readouterr().err
    assert main(["bag2dataset", str(bag), "--out", str(tmp_path / "b"), "--no-progress", "--fps", "0"]) == 1
    assert "fps must be a positive integer" in capsys.readouterr().err and not (tmp_path / "b").exists()
