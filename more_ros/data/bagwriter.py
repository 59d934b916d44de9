"""rosbag2 (MCAP) writing that survives being killed: one bag, many complete splits.

rosbags' MCAP writer keeps the chunk index and summary in memory and writes
them, with ``metadata.yaml``, only on close: a killed writer leaves a file no
reader opens. So :class:`SplitBagWriter` writes a bag the way ``ros2 bag
record --max-bag-duration`` does, as a sequence of split files
``NAME_0.mcap, NAME_1.mcap, ...`` in one bag directory. Each :meth:`flush`
closes the current split (a complete MCAP file written by rosbags into a
hidden staging folder), moves it into the bag directory, and atomically
rewrites ``metadata.yaml`` to list every finished split. Whatever happens
after, the bag reads back (``rosbags.highlevel.AnyReader``) up to the last
flush; messages written since are lost, and a leftover ``.staging`` folder is
ignored by readers.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from io import StringIO
from pathlib import Path

from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from ruamel.yaml import YAML

from more_ros import topics
from more_ros.data import schema

STAGING = ".staging"


class BagWriteError(RuntimeError):
    """The bag cannot be written (the path exists, unknown topic, closed writer)."""


class SplitBagWriter:
    """Append-only rosbag2 MCAP writer with crash-safe flushes.

    ``topics`` maps topic name -> rosbag2 type name (default: the recorded
    schema; DAgger collection adds schema.OPTIONAL_TOPICS). ``write(topic, stamp_ns, data)`` takes
    CDR bytes; ``write_message`` serializes a rosbags message first. ``custom_data`` (str -> str) lands in
    ``metadata.yaml`` at every flush. ``compress`` zstd-compresses the MCAP
    chunks (rosbag2's storage compression; readers decompress transparently).
    """

    def __init__(self, path: str | Path, topics: dict[str, str] | None = None, compress: bool = False):
        self.path = Path(path)
        self.compress = bool(compress)
        if self.path.exists():
            raise BagWriteError(f"{self.path} exists already, not overwriting")
        self.topics = dict(schema.RECORDED_TOPICS if topics is None else topics)
        self.custom_data: dict[str, str] = {}
        self.path.mkdir(parents=True)
        self._staging = self.path / STAGING
        self._splits: list[dict] = []  # metadata of finished splits
        self._split_sha256: dict[str, str] = {}  # split file -> sha256 of its bytes
        self._writer = None
        self._connections: dict[str, object] = {}
        self._pending = 0
        self._closed = False

    # -- writing ---------------------------------------------------------------------------
    def _open_split(self) -> None:
        if self._staging.exists():
            shutil.rmtree(self._staging)
        self._writer = Writer(self._staging, version=9, storage_plugin=StoragePlugin.MCAP)
        if self.compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        ts = schema.typestore()
        self._connections = {
            topic: self._writer.add_connection(topic, msgtype, typestore=ts)
            for topic, msgtype in self.topics.items()
        }

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        if self._closed:
            raise BagWriteError(f"{self.path}: writer is closed")
        if topic not in self.topics:
            raise BagWriteError(f"{self.path}: topic {topic!r} is not in this bag's schema")
        if self._writer is None:
            self._open_split()
        self._writer.write(self._connections[topic], int(stamp_ns), data)
        self._pending += 1

    def write_message(self, topic: str, stamp_ns: int, msg) -> None:
        self.write(topic, stamp_ns, schema.serialize(msg, self.topics[topic]))

    # -- flushing --------------------------------------------------------------------------
    def flush(self) -> None:
        """Finish the current split and publish it in metadata.yaml (no-op when empty)."""
        if self._writer is None or self._pending == 0:
            return
        self._writer.close()
        self._writer = None
        yaml = YAML(typ="safe")
        info = yaml.load((self._staging / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        name = f"{self.path.name}_{len(self._splits)}.mcap"
        os.replace(self._staging / f"{STAGING}.mcap", self.path / name)
        shutil.rmtree(self._staging)
        info["files"][0]["path"] = name
        # rosbags writes no MCAP chunk CRCs, so a flipped bit inside zstd data can read back as
        # other data: the split's hash lets a reader tell (schema.SPLIT_SHA256_KEY)
        self._split_sha256[name] = hashlib.sha256((self.path / name).read_bytes()).hexdigest()
        self._splits.append(info)
        self._pending = 0
        self._write_metadata()

    def _write_metadata(self) -> None:
        first = self._splits[0]
        counts: dict[str, int] = {}
        topic_meta: dict[str, dict] = {}
        for split in self._splits:
            for entry in split["topics_with_message_count"]:
                name = entry["topic_metadata"]["name"]
                topic_meta.setdefault(name, entry["topic_metadata"])
                counts[name] = counts.get(name, 0) + entry["message_count"]
        files = [f for split in self._splits for f in split["files"]]
        custom = {**self.custom_data, schema.SPLIT_SHA256_KEY: json.dumps(self._split_sha256, sort_keys=True)}
        start = min(f["starting_time"]["nanoseconds_since_epoch"] for f in files)
        end = max(f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"] for f in files)
        info = {
            "version": first["version"],
            "storage_identifier": first["storage_identifier"],
            "relative_file_paths": [f["path"] for f in files],
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(counts.values()),
            "topics_with_message_count": [
                {"topic_metadata": topic_meta[t], "message_count": counts[t]} for t in topic_meta
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": files,
            "custom_data": dict(sorted(custom.items())),
            "ros_distro": "rosbags",
        }
        yaml = YAML(typ="safe")
        yaml.default_flow_style = False
        text = StringIO()
        yaml.dump({"rosbag2_bagfile_information": info}, text)
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(text.getvalue())
        os.replace(tmp, self.path / "metadata.yaml")

    def close(self) -> None:
        """Flush and finish. A bag that never got a message is left with no metadata.yaml."""
        if self._closed:
            return
        self.flush()
        if self._splits:
            self._write_metadata()  # custom_data set after the last flush
        if self._staging.exists():
            shutil.rmtree(self._staging)
        self._closed = True

    def __enter__(self) -> "SplitBagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RunWriter:
    """Core-side recording: numpy state in, the recorded schema (schema.RECORDED_TOPICS) out.

    Timestamps are simulation time in nanoseconds, the same clock the
    recorder node stamps with (``use_sim_time``).
    """

    def __init__(self, bag: SplitBagWriter):
        self.bag = bag
        self._topics = topics

    def image(self, stamp_ns: int, rgb) -> None:
        self.bag.write_message(self._topics.CAMERA_IMAGE, stamp_ns, schema.image_message(rgb, stamp_ns))

    def instruction(self, stamp_ns: int, text: str) -> None:
        self.bag.write_message(self._topics.INSTRUCTION, stamp_ns, schema.string_message(text))

    def command(self, stamp_ns: int, command12) -> None:
        self.bag.write_message(self._topics.COMMAND, stamp_ns, schema.command_message(command12))

    def executed_command(self, stamp_ns: int, command12) -> None:
        """The command that drove the robot when /more/command holds another policy's label (DAgger)."""
        self.bag.write_message(self._topics.COMMAND_EXECUTED, stamp_ns, schema.command_message(command12))

    def joint_state(self, stamp_ns: int, positions, velocities, efforts=None) -> None:
        self.bag.write_message(self._topics.JOINT_STATES, stamp_ns,
                               schema.joint_state_message(stamp_ns, positions, velocities, efforts))

    def odometry(self, stamp_ns: int, position, quat_wxyz, lin_vel_body, ang_vel_body) -> None:
        self.bag.write_message(self._topics.ODOM, stamp_ns,
                               schema.odometry_message(stamp_ns, position, quat_wxyz, lin_vel_body,
                                                       ang_vel_body))

    def status(self, stamp_ns: int, status: dict) -> None:
        self.bag.write_message(self._topics.TASK_STATUS, stamp_ns, schema.status_message(status))
