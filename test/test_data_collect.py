"""Both collection paths (in-process and the real node graph) write the same schema."""
import json
from pathlib import Path

import pyarrow.parquet as pq
from rosbags.highlevel import AnyReader

from more_ros.data import schema
from more_ros.data.collect import collect_in_process, plan_episodes
from more_ros.data.convert import convert

SUITE = str(Path(__file__).resolve().parent.parent / "config" / "suite_train.yaml")


def bag_schema(path: Path) -> dict:
    with AnyReader([path]) as reader:
        counts = {}
        for conn, _, data in reader.messages():
            reader.deserialize(data, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        return {c.topic: (c.msgtype, counts.get(c.topic, 0) > 0) for c in reader.connections}


def test_in_process_and_through_ros_give_the_same_schema(tmp_path):
    from more_ros.data.collect_ros import collect_through_ros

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
