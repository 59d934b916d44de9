"""recorder_node: subscribe to topics as raw CDR and write them to a rosbag2 MCAP bag.

    recorder_node --ros-args -p bag_path:=bags/run1 -p use_sim_time:=true

Messages are never deserialized: the bytes DDS delivers go to the bag as they
are, stamped with the node clock (sim time under ``use_sim_time``). Every
``flush_period_s`` (wall clock) the current split is finished, so a killed
recorder leaves a bag that reads back up to its last flush
(more_ros.data.bagwriter). Whatever arrives is recorded (contents are the
converter's business); a callback that fails anyway (rclpy's /clock one, under
``use_sim_time``, refuses a negative time) is counted in ``faults`` and logged at
most once per faults.FAULT_LOG_PERIOD_S, and the node goes on.
"""
from __future__ import annotations

import importlib

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from more_ros import topics
from more_ros.data.recorder import Recorder, resolve_topics
from more_ros.faults import FaultLog
from more_ros.node_main import spin

PARAMETERS = {
    "bag_path": "bags/recording",
    "topics": list(topics.RECORDED_TOPICS),
    "types": [""],  # per topic; "" (or a list of one "") = the recorded schema's type
    "max_rates_hz": [-1.0],  # per topic (one value: all); 0 keeps all; < 0: DEFAULT_MAX_RATES_HZ
    "best_effort_topics": [topics.CAMERA_IMAGE],  # matched with any publisher; others reliable
    "flush_period_s": 2.0,
    "queue_depth": 1000,
    "compress": True,  # zstd MCAP chunks
}
DEFAULT_MAX_RATES_HZ = {topics.JOINT_STATES: 50.0, topics.ODOM: 50.0}


def message_class(msgtype: str):
    """'sensor_msgs/msg/Image' -> the rclpy message class."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _per_topic(values, names):
    values = list(values)
    if len(values) == 1 and len(names) != 1:
        values = values * len(names)
    if len(values) != len(names):
        raise ValueError(f"{len(values)} values for {len(names)} topics")
    return dict(zip(names, values))


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__("recorder_node", **kwargs)
        p = {name: self.declare_parameter(name, default).value for name, default in PARAMETERS.items()}
        names = list(p["topics"])
        types = list(p["types"]) if any(p["types"]) else []
        rates = {t: DEFAULT_MAX_RATES_HZ.get(t, 0.0) if r < 0 else r
                 for t, r in _per_topic(p["max_rates_hz"], names).items()}
        self.faults = FaultLog(self.get_logger())
        self.recorder = Recorder(p["bag_path"], resolve_topics(names, types), rates, compress=bool(p["compress"]))
        best_effort = set(p["best_effort_topics"])
        for topic, msgtype in self.recorder.topics.items():
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(p["queue_depth"]),
                             reliability=ReliabilityPolicy.BEST_EFFORT if topic in best_effort
                             else ReliabilityPolicy.RELIABLE)
            self.create_subscription(message_class(msgtype), topic, self._callback(topic), qos, raw=True)
        self.create_timer(float(p["flush_period_s"]), self.recorder.flush,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.faults.guard_subscriptions(self.subscriptions)
        self.get_logger().info(f"recording {', '.join(self.recorder.topics)} to {p['bag_path']}")

    def _callback(self, topic: str):
        def on_message(data: bytes) -> None:
            self.recorder.record(topic, self.get_clock().now().nanoseconds, data)
        return on_message

    def destroy_node(self):
        self.recorder.close()
        return super().destroy_node()


def main(args=None) -> None:
    spin(RecorderNode, args)
