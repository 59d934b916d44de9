"""Both collection paths (in-process and the real node graph) write the same schema."""
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from rosbags.highlevel import AnyReader

from more_ros import cli
from more_ros.collect.in_process import collect_in_process
from more_ros.collect.plan import plan_episodes
from more_ros.data import schema
from more_ros.data.convert import convert

SUITE = str(Path(__file__).resolve().parent.parent / "config" / "suite_train.yaml")


def bag_schema(path: Path) -> dict:
    with AnyReader([path]) as reader:
        counts = {}
        for conn, _, data in reader.messages():
            reader.deserialize(data, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        return {c.topic: (c.msgtype, counts.get(c.topic, 0) > 0) for c in reader.connections}


@pytest.mark.ros
def test_in_process_and_through_ros_give_the_same_schema(tmp_path):
    from more_ros.collect.through_ros import collect_through_ros

    plan = plan_episodes(["go_to"], 0, 1, 0.0)
    fast = collect_in_process(plan, tmp_path / "fast", SUITE, image_size=32)
    ros = collect_through_ros(plan, tmp_path / "ros", SUITE, image_size=32)
    assert fast[0].success and ros[0].success
    expected = {topic: (msgtype, True) for topic, msgtype in schema.RECORDED_TOPICS.items()}
    assert bag_schema(tmp_path / "fast") == expected
    assert bag_schema(tmp_path / "ros") == expected
    infos = {}
    for name in ("fast", "ros"):
        info, errors = convert([tmp_path / name], tmp_path / f"ds_{name}", progress=False)
        assert errors == [] and info["total_episodes"] == 1 and info["total_frames"] > 5
        infos[name] = info
        episode = pq.read_table(tmp_path / f"ds_{name}/meta/episodes/chunk-000/file-000.parquet").to_pylist()[0]
        assert (episode["task_name"], episode["success"], episode["quality"]) == ("go_to", True, "expert")
    assert infos["fast"]["features"] == infos["ros"]["features"]
    schemas = [pq.read_schema(tmp_path / f"ds_{n}/data/chunk-000/file-000.parquet") for n in ("fast", "ros")]
    assert schemas[0].equals(schemas[1])
    meta = json.loads((tmp_path / "ds_ros/meta/info.json").read_text())
    assert meta["features"]["observation.images.front"]["shape"] == [32, 32, 3]


class _StandStill:
    """A learner that never walks (vx = vy = wz = 0, T = 0)."""

    def act(self, image, instruction):
        from more_ros import command as cmd

        return cmd.make_command(T=0.0)


def test_dagger_driver_moves_the_robot_while_the_expert_labels(tmp_path):
    import numpy as np

    from more_ros import command as cmd
    from more_ros.control.controller import GaitController
    from more_ros.data.bagwriter import RunWriter, SplitBagWriter
    from more_ros.episode import run_episode
    from more_ros.experts.scripted import make_expert
    from more_ros.model.vla_session import VlaSession
    from sim_bridge.sim import Go2Sim
    from sim_bridge.suite import Suite

    sim = Go2Sim(image_width=32, image_height=32, suite=Suite.load(SUITE))
    bag = SplitBagWriter(tmp_path / "bag", topics={**schema.RECORDED_TOPICS, **schema.OPTIONAL_TOPICS})
    try:
        result = run_episode(sim, GaitController(), make_expert("go_to"), "go_to", 0, np.random.default_rng(0),
                             RunWriter(bag), driver=VlaSession(_StandStill()))
    finally:
        bag.close()
        sim.close()
    assert not result.success  # standing still never reaches the target
    with AnyReader([tmp_path / "bag"]) as reader:
        def read(topic):
            conns = [c for c in reader.connections if c.topic == topic]
            return [reader.deserialize(d, c.msgtype) for c, _, d in reader.messages(connections=conns)]
        labels = np.array([m.data for m in read("/more/command")])
        executed = np.array([m.data for m in read("/more/command_executed")])
        xy = np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for m in read("/odom")])
    assert np.linalg.norm(xy[-1] - xy[0]) < 0.3  # the driver stood
    assert len(labels) == result.decisions
    assert (labels[:, cmd.INDEX["vx"]] > 0.1).mean() > 0.9  # while the expert kept asking to walk
    assert len(executed) == len(labels) and np.abs(executed[:, cmd.INDEX["vx"]]).max() == 0.0  # what it did


def test_dagger_collection_labels_its_episodes_relabelled(tmp_path):
    from more_ros.model.policy import DEFAULT_CHECKPOINT

    plan = plan_episodes(["go_to"], 0, 20, 0.5, dagger=True)
    policies = {p["policy"] for p in plan}
    assert "dagger" in policies and "expert" not in policies and len(policies) > 1  # sub-optimal ones stay
    plan = [p for p in plan if p["policy"] == "dagger"][:1]
    results = collect_in_process(plan, tmp_path / "bag", SUITE, image_size=120, dagger=str(DEFAULT_CHECKPOINT))
    assert (results[0].policy, results[0].quality) == ("dagger", "relabelled")
    info, errors = convert([tmp_path / "bag"], tmp_path / "ds", progress=False)
    assert errors == []
    episode = pq.read_table(tmp_path / "ds/meta/episodes/chunk-000/file-000.parquet").to_pylist()[0]
    assert (episode["policy"], episode["quality"]) == ("dagger", "relabelled") and episode["executed_recorded"]
    # the dataset holds both: the expert's labels and the learner's executed commands
    from more_ros.data.dataset import MoreDataset
    from more_ros.rl.trainer import training_indices

    ds = MoreDataset(tmp_path / "ds")
    assert ds.executed_known.all() and (ds.executed_tokens != ds.action_tokens).any()
    assert training_indices(ds, "all", "rl") == list(range(len(ds)))  # transitions the RL objective may use


KILLED_COLLECTION = """
import sys
from more_ros import cli
sys.exit(cli.main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_a_killed_collection_resumes_to_the_uninterrupted_result(tmp_path):
    """kill -9 inside the second bag, run again: the same dataset, byte for byte, and no half bag named as whole."""
    args = ["collect", "--suite", "suite_train.yaml", "--tasks", "go_to", "--episodes", "4", "--episodes-per-bag",
            "2", "--workers", "1", "--suboptimal-fraction", "0.5", "--max-episode-s", "6", "--no-progress"]
    assert cli.main(args + ["--out", str(tmp_path / "straight")]) == 0
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", KILLED_COLLECTION, *args, "--out", str(killed)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    second = killed / "part-000-00-001.partial"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (second / "metadata.yaml").exists():
        time.sleep(0.005)  # until the second bag's first episode is on disk (its second is being collected)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (killed / "part-000-00-000").is_dir() and second.is_dir(), "killed too late: nothing to resume"
    assert not (killed / "part-000-00-001").exists()
    other_plan = [a if a != "4" else "6" for a in args]  # 6 episodes: refused, the folder holds a 4-episode plan
    assert cli.main(other_plan + ["--out", str(killed)]) == 2
    assert cli.main(args + ["--out", str(killed)]) == 0  # the same arguments: it goes on
    assert sorted(p.name for p in killed.iterdir()) == sorted(p.name for p in (tmp_path / "straight").iterdir())
    for name in ("straight", "killed"):
        convert([tmp_path / name], tmp_path / f"{name}_ds", progress=False)
    for path in (tmp_path / "straight_ds").rglob("*"):
        if path.is_file():
            twin = tmp_path / "killed_ds" / path.relative_to(tmp_path / "straight_ds")
            assert path.read_bytes() == twin.read_bytes(), path
