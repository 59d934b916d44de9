"""The sample bag (bags/sample, made by `more-ros collect`, see bags/README.md) converts as expected,
and MoreDataset serves the item contract over it."""
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from more_ros import command as cmd
from more_ros.data.convert import convert
from more_ros.data.dataset import MoreDataset

SAMPLE = Path(__file__).resolve().parent.parent / "bags" / "sample"
EPISODES, FRAMES, SUCCESSES = 12, 504, 9  # of the committed sample (bags/README.md)


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("sample") / "ds"
    info, errors = convert([SAMPLE], root, progress=False)
    assert errors == []
    return root


def test_sample_bag_is_small():
    assert sum(p.stat().st_size for p in SAMPLE.rglob("*") if p.is_file()) <= 5 * 2**20


def test_sample_counts_rewards_and_tokens(dataset_root):
    info = json.loads((dataset_root / "meta/info.json").read_text())
    assert (info["total_episodes"], info["total_frames"]) == (EPISODES, FRAMES)
    episodes = pq.read_table(dataset_root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert sum(e["success"] for e in episodes) == SUCCESSES
    assert {e["task_name"] for e in episodes} == {"go_to", "go_avoid", "go_through", "crawl", "distinguish",
                                                   "unload"}
    t = pq.read_table(dataset_root / "data/chunk-000/file-000.parquet").to_pydict()
    reward, ep = np.array(t["next.reward"]), np.array(t["episode_index"])
    actions, tokens = np.array(t["action"]), np.array(t["action.tokens"])
    for e in episodes:
        rows = np.flatnonzero(ep == e["episode_index"])
        assert len(rows) == e["length"] == e["dataset_to_index"] - e["dataset_from_index"]
        expected = np.zeros(len(rows))
        expected[-1] = 1.0 if e["success"] else 0.0
        assert np.array_equal(reward[rows], expected)  # reward only on the success step
        if e["policy"] == "expert":
            assert cmd.is_terminal(actions[rows[-1]]) and not cmd.is_terminal(actions[rows[0]])
    width = (cmd.HIGH - cmd.LOW) / (cmd.NUM_BINS - 1)
    assert np.all(np.abs(cmd.decode(tokens) - actions) <= width + 1e-6)


def test_dataset_items_follow_the_contract(dataset_root):
    ds = MoreDataset(dataset_root)
    assert len(ds) == FRAMES
    item = ds[0]
    assert item["image"].dtype == torch.uint8 and item["image"].shape == (120, 120, 3)
    assert item["action"].dtype == torch.float32 and item["action"].shape == (12,)
    assert item["action_tokens"].dtype == torch.int64 and item["action_tokens"].shape == (12,)
    assert isinstance(item["instruction"], str) and item["quality"] in ("expert", "suboptimal")
    assert torch.equal(item["next_image"], ds[1]["image"])
    last = int(np.flatnonzero(ds.dones)[0])
    end = ds[last]
    assert bool(end["done"]) and int(end["steps_to_end"]) == 0 and torch.equal(end["next_image"], end["image"])
    assert int(ds[0]["steps_to_end"]) == last
    assert float(end["reward"]) == float(bool(end["success"]))
    assert sum(float(ds[i]["reward"]) for i in range(len(ds))) == SUCCESSES
    batch = next(iter(torch.utils.data.DataLoader(MoreDataset(dataset_root, image_size=64), batch_size=4)))
    assert batch["image"].shape == (4, 64, 64, 3) and batch["done"].dtype == torch.bool


def test_dataset_info_cli(dataset_root, capsys):
    from more_ros.cli import main

    assert main(["dataset", "info", str(dataset_root), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == EPISODES and summary["frames"] == FRAMES
    assert summary["success_fraction"] == round(SUCCESSES / EPISODES, 4)
    assert summary["quality"]["expert"]["success_fraction"] == 1.0
    assert main(["dataset", "info", str(dataset_root.parent / "nothing")]) == 1


def test_bench_convert_prints_the_json(capsys):
    from more_ros.cli import main

    assert main(["bench", "convert", "--json", "--bag", str(SAMPLE), "--repeats", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == FRAMES and result["frames_per_s"] > 0 and result["raw_read_frames_per_s"] > 0
    assert result["ratio"] == pytest.approx(result["frames_per_s"] / result["raw_read_frames_per_s"], rel=0.01)


def test_sample_timestamps_on_the_grid_and_the_deciding_frame_time_kept(dataset_root):
    t = pq.read_table(dataset_root / "data/chunk-000/file-000.parquet").to_pydict()
    ts, frame = np.array(t["timestamp"], dtype=np.float64), np.array(t["frame_index"])
    assert np.abs(ts - frame / 5).max() < 1e-4  # LeRobot's contract: frame k at k / fps
    episodes = pq.read_table(dataset_root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    grid = np.array([(e["length"] - 1) / 5 for e in episodes])
    measured = np.array([e["last_frame_time_s"] for e in episodes])
    # the deciding frame comes soon after the frame before it (up to 0.198 s before its grid time)
    assert np.all(measured <= grid + 1e-6) and np.all(measured > grid - 0.2) and np.any(measured < grid - 0.1)
