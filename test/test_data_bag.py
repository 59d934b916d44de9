"""Recording: the split MCAP writer, the recorder node, and bags that survive kill -9."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from more_ros import command as cmd
from more_ros import topics
from more_ros.data import schema
from more_ros.data.bagwriter import BagWriteError, RunWriter, SplitBagWriter
from more_ros.node_main import make_executor


def read_counts(path: Path) -> dict:
    counts = {}
    with AnyReader([path]) as reader:
        for conn, _, data in reader.messages():
            reader.deserialize(data, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def write_all_topics(out: RunWriter, stamp_ns: int, i: int = 0) -> None:
    out.image(stamp_ns, np.full((8, 10, 3), i % 255, dtype=np.uint8))
    out.instruction(stamp_ns, "go to the red ball")
    out.command(stamp_ns, cmd.make_command(vx=0.5))
    out.joint_state(stamp_ns, np.arange(12) * 0.1, np.ones(12))
    out.odometry(stamp_ns, [1.0, 2.0, 0.28], [1, 0, 0, 0], [0.5, 0, 0], [0, 0, 0.2])
    out.status(stamp_ns, {"task": "go_to", "seed": 1, "phase": "running"})


def test_split_writer_round_trip_holds_every_topic(tmp_path):
    bag = SplitBagWriter(tmp_path / "bag")
    out = RunWriter(bag)
    for i in range(5):
        write_all_topics(out, i * 200_000_000, i)
        if i == 2:
            bag.flush()
    bag.close()
    assert sorted(p.name for p in (tmp_path / "bag").glob("*.mcap")) == ["bag_0.mcap", "bag_1.mcap"]
    assert read_counts(tmp_path / "bag") == {t: 5 for t in schema.RECORDED_TOPICS}
    with AnyReader([tmp_path / "bag"]) as reader:
        msgs = {c.topic: reader.deserialize(d, c.msgtype) for c, _, d in reader.messages()}
    pos, vel = schema.joint_arrays(msgs[topics.JOINT_STATES])
    assert np.allclose(pos, np.arange(12) * 0.1)
    assert np.allclose(schema.command_array(msgs[topics.COMMAND]), cmd.make_command(vx=0.5), atol=1e-6)
    assert schema.image_array(msgs[topics.CAMERA_IMAGE]).shape == (8, 10, 3)
    assert schema.odometry_array(msgs[topics.ODOM])[:4].tolist() == [1.0, 2.0, 0.28, 1.0]


def test_writer_refuses_existing_path_and_foreign_topic(tmp_path):
    (tmp_path / "bag").mkdir()
    with pytest.raises(BagWriteError, match="exists"):
        SplitBagWriter(tmp_path / "bag")
    bag = SplitBagWriter(tmp_path / "other")
    with pytest.raises(BagWriteError, match="not in this bag's schema"):
        bag.write("/foo", 0, b"")
    bag.close()


KILLED_WRITER = """
import sys, numpy as np
from more_ros.data.bagwriter import RunWriter, SplitBagWriter
bag = SplitBagWriter(sys.argv[1]); out = RunWriter(bag)
i = 0
while True:
    out.image(i * 1000, np.zeros((4, 4, 3), np.uint8)); out.command(i * 1000, np.zeros(12))
    i += 1
    if i % 50 == 0:
        bag.flush(); print(i, flush=True)
"""


def test_killed_writer_leaves_bag_readable_to_last_flush(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(tmp_path / "bag")],
                            stdout=subprocess.PIPE, text=True)
    lines = [proc.stdout.readline() for _ in range(4)]  # the fourth line: it wrote on past a flush
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    flushed = int(lines[-1])
    counts = read_counts(tmp_path / "bag")
    assert counts[topics.CAMERA_IMAGE] >= flushed and counts[topics.COMMAND] == counts[topics.CAMERA_IMAGE]


PUBLISHER_TOPICS = (topics.CAMERA_IMAGE, topics.COMMAND, topics.TASK_STATUS, topics.INSTRUCTION,
                    topics.JOINT_STATES, topics.ODOM)


def _publishers(node):
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import Float32MultiArray, String

    from more_ros import go2, msgs

    js = JointState(name=list(go2.JOINT_NAMES), position=[0.0] * 12, velocity=[0.0] * 12, effort=[0.0] * 12)
    items = [
        (Image, topics.CAMERA_IMAGE, msgs.array_to_image(np.zeros((6, 6, 3), np.uint8))),
        (Float32MultiArray, topics.COMMAND, msgs.command_to_multiarray(cmd.make_command())),
        (String, topics.TASK_STATUS, String(data='{"task": "go_to", "phase": "running"}')),
        (String, topics.INSTRUCTION, String(data="go to the ball")),
        (JointState, topics.JOINT_STATES, js),
        (Odometry, topics.ODOM, Odometry()),
    ]
    from rclpy.qos import qos_profile_sensor_data

    return [(node.create_publisher(t, name, qos_profile_sensor_data if t is Image else 10), msg)
            for t, name, msg in items]


def _spin(executor, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)


def test_recorder_node_records_every_topic_raw(ros_context, tmp_path):
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from more_ros.nodes.recorder_node import RecorderNode

    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter("bag_path", value=str(tmp_path / "rec")), Parameter("max_rates_hz", value=[0.0])])
    source = Node("fake_sim", context=ros_context)
    pubs = _publishers(source)
    executor = make_executor(ros_context)
    executor.add_node(recorder)
    executor.add_node(source)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(p.get_subscription_count() == 0 for p, _ in pubs):
        _spin(executor, 0.05)
    for _ in range(5):
        for pub, msg in pubs:
            pub.publish(msg)
        _spin(executor, 0.05)
    deadline = time.monotonic() + 10  # until every message has arrived
    while time.monotonic() < deadline and sum(recorder.recorder.written.values()) < 5 * len(pubs):
        executor.spin_once(timeout_sec=0.01)
    recorder.destroy_node()
    source.destroy_node()
    assert read_counts(tmp_path / "rec") == {t: 5 for t in PUBLISHER_TOPICS}


RECORDER_PROCESS = "from more_ros.nodes.recorder_node import main; main()"


def test_killed_recorder_node_bag_reads_back_to_last_flush(ros_context, tmp_path):
    from rclpy.node import Node
    from ruamel.yaml import YAML

    bag = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", RECORDER_PROCESS, "--ros-args",
                             "-p", f"bag_path:={bag}", "-p", "flush_period_s:=0.3", "-p", "max_rates_hz:=[0.0]"],
                            env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        source = Node("fake_sim", context=ros_context)
        pubs = _publishers(source)
        executor = make_executor(ros_context)
        executor.add_node(source)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(p.get_subscription_count() == 0 for p, _ in pubs):
            _spin(executor, 0.05)
        assert all(p.get_subscription_count() for p, _ in pubs), "recorder never subscribed"
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            for pub, msg in pubs:
                pub.publish(msg)
            _spin(executor, 0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        source.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
    meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    listed = {e["topic_metadata"]["name"]: e["message_count"] for e in meta["topics_with_message_count"]}
    counts = read_counts(bag)
    assert counts == {t: n for t, n in listed.items() if n}  # exactly what the last flush published
    assert set(counts) == set(PUBLISHER_TOPICS) and min(counts.values()) > 5


def test_recorder_core_throttles_and_keeps_stamps_monotonic_across_resets(tmp_path):
    from more_ros.data.recorder import Recorder, RecorderError, resolve_topics

    with pytest.raises(RecorderError, match="unknown message type"):
        resolve_topics(["/x"], ["foo_msgs/msg/Bar"])
    with pytest.raises(RecorderError, match="no type given"):
        resolve_topics(["/x"])
    rec = Recorder(tmp_path / "bag", resolve_topics([topics.JOINT_STATES, topics.TASK_STATUS]),
                   {topics.JOINT_STATES: 50.0})
    js = schema.serialize(schema.joint_state_message(0, np.zeros(12), np.zeros(12)), "sensor_msgs/msg/JointState")
    written = [rec.record(topics.JOINT_STATES, k * 2_000_000, js) for k in range(100)]  # 500 Hz for 0.2 s
    assert sum(written) == 10  # thinned to 50 Hz
    last = rec.stamp(198_000_000)
    assert rec.stamp(0) > last  # the sim clock restarted (a reset): the bag clock carries on
    rec.close()
    with AnyReader([tmp_path / "bag"]) as reader:
        stamps = [t for _, t, _ in reader.messages()]
    assert stamps == sorted(stamps) and len(stamps) == 10
