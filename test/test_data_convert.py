"""bag2dataset: layout, alignment, rewards, tokens, bad input, atomic output, determinism."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from more_ros import command as cmd
from more_ros import topics
from more_ros.data import schema
from more_ros.data.bagwriter import RunWriter, SplitBagWriter
from more_ros.data.convert import ConversionError, convert
from more_ros.data.dataset import read_parquet
from more_ros.data.lerobot import task_texts
from more_ros.data.synthetic_bags import write_synthetic_bag


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    return {
        "good": write_synthetic_bag(root / "good", num_episodes=3, frames_per_episode=6),
        "good2": write_synthetic_bag(root / "good2", num_episodes=2, frames_per_episode=4),
        "empty_episode": write_synthetic_bag(root / "empty_episode", 3, 5, empty_episode=1),
        "missing_topic": write_synthetic_bag(root / "missing_topic", 2, 5, skip_topics=(topics.ODOM,)),
        "root": root,
    }


def data_table(root: Path):
    return pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")


def test_layout_counts_rewards_and_tokens(bags, tmp_path):
    info, errors = convert([bags["good"]], tmp_path / "ds", progress=False)
    assert errors == []
    root = tmp_path / "ds"
    for rel in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet",
                "meta/episodes/chunk-000/file-000.parquet", "data/chunk-000/file-000.parquet"):
        assert (root / rel).is_file(), rel
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 5 and isinstance(info["fps"], int)
    assert info["total_episodes"] == 3 and info["total_frames"] == 18
    assert info["command_spec_id"] == cmd.spec_id()
    assert info["features"]["action.tokens"]["shape"] == [cmd.NUM_DIMS]
    assert info["features"]["observation.state"]["names"] == list(schema.STATE_NAMES)
    t = data_table(root).to_pydict()
    reward, done, ep = np.array(t["next.reward"]), np.array(t["next.done"]), np.array(t["episode_index"])
    episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["success"] for e in episodes] == [True, False, True]  # synthetic: even episodes succeed
    for e in episodes:
        rows = ep == e["episode_index"]
        assert rows.sum() == e["length"] == 6
        assert done[rows].tolist() == [False] * 5 + [True]
        assert reward[rows].tolist() == [0.0] * 5 + [1.0 if e["success"] else 0.0]
    actions, tokens = np.array(t["action"]), np.array(t["action.tokens"])
    width = (cmd.HIGH - cmd.LOW) / (cmd.NUM_BINS - 1)
    assert np.all(np.abs(cmd.decode(tokens) - actions) <= width + 1e-6)
    # frame k of an episode carries the command published just after image k: vx = 0.3 + 0.01 k
    assert np.allclose(actions[:6, cmd.INDEX["vx"]], 0.3 + 0.01 * np.arange(6), atol=1e-6)
    assert actions[5, cmd.INDEX["T"]] == 1.0 and actions[4, cmd.INDEX["T"]] == 0.0
    assert [e["quality"] for e in episodes] == ["expert", "suboptimal", "expert"]
    assert set(task_texts(read_parquet(root / "meta/tasks.parquet"))) == {"go to the red ball quickly",
                                                                          "go to the red ball slowly"}


def test_bad_inputs_are_named_and_the_rest_converted(bags, tmp_path):
    root = bags["root"]
    truncated = write_synthetic_bag(root / "truncated", 2, 4)
    mcap = truncated / "truncated_1.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    garbage = root / "garbage.mcap"
    garbage.write_bytes(os.urandom(4096))
    wrong_type = root / "wrong_type"
    types = dict(schema.RECORDED_TOPICS, **{topics.CAMERA_IMAGE: "sensor_msgs/msg/CompressedImage"})
    with SplitBagWriter(wrong_type, types) as bag:
        RunWriter(bag).status(0, {"task": "go_to", "seed": 0, "phase": "running"})
    inputs = [bags["good"], truncated, garbage, wrong_type, bags["missing_topic"], bags["empty_episode"],
              root / "does_not_exist", bags["good2"]]
    info, errors = convert(inputs, tmp_path / "ds", progress=False)
    text = [str(e) for e in errors]
    expect = {truncated / "truncated_1.mcap": "unreadable split", garbage: "unreadable",
              wrong_type: "unknown message type",
              bags["missing_topic"]: "missing topic(s) /odom", bags["empty_episode"]: "empty episode",
              root / "does_not_exist": "no such file"}
    for path, problem in expect.items():
        assert any(m.startswith(str(path)) and problem in m for m in text), (path, problem, text)
    assert len(errors) == len(expect), text
    # good (3 x 6) + good2 (2 x 4) + the two intact episodes of empty_episode (2 x 5) + truncated's
    # intact first split (1 x 4): only the truncated split's episode is lost
    assert info["total_episodes"] == 8 and info["total_frames"] == 18 + 8 + 10 + 4


def test_cli_exit_status_and_message(bags, tmp_path, capsys):
    from more_ros.cli import main

    assert main(["bag2dataset", str(bags["good"]), "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    assert main(["bag2dataset", str(bags["good"]), "--out", str(tmp_path / "a"), "--no-progress"]) == 1
    assert "exists already" in capsys.readouterr().err
    assert main(["bag2dataset", str(bags["missing_topic"]), "--out", str(tmp_path / "b"), "--no-progress"]) == 1
    assert "missing topic" in capsys.readouterr().err and not (tmp_path / "b").exists()


def test_no_episode_raises_and_leaves_nothing(bags, tmp_path):
    with pytest.raises(ConversionError, match="no episode converted"):
        convert([bags["missing_topic"]], tmp_path / "ds", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_rerun_is_byte_identical(bags, tmp_path):
    convert([bags["good"], bags["good2"]], tmp_path / "a", progress=False)
    convert([bags["good"], bags["good2"]], tmp_path / "b", progress=False)
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert len(files) == 5
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    convert([bags["good2"]], tmp_path / "a", progress=False, overwrite=True)
    assert json.loads((tmp_path / "a/meta/info.json").read_text())["total_episodes"] == 2


KILLED_CONVERSION = """
import sys
from more_ros.data.convert import convert
convert(sys.argv[1:-1], sys.argv[-1], progress=False, workers=1)
"""


def test_killed_conversion_leaves_no_dataset(bags, tmp_path):
    out = tmp_path / "ds"
    proc = subprocess.Popen([sys.executable, "-c", KILLED_CONVERSION] + [str(bags["good"])] * 40 + [str(out)])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not list(tmp_path.glob(".ds.partial-*/data")):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert list(tmp_path.glob(".ds.partial-*")), "conversion finished before it could be killed"
    assert not out.exists()
