"""Recording core behind ``recorder_node``: serialized messages in, a crash-safe bag out.

No rclpy here: the node hands over ``(topic, stamp_ns, cdr_bytes)``; this
throttles each topic to its maximum rate (in the stamp clock, i.e. sim time
under ``use_sim_time``) and appends to a :class:`SplitBagWriter`, which a
periodic :meth:`flush` makes durable.

Bag stamps never go back: the simulator restarts its clock at 0 on every
reset, so when the clock jumps back the recorder adds an offset that carries
the stamps on from the last one (plus ``RESET_GAP_NS``). Within an episode
the stamps are the sim time plus a constant.
"""
from __future__ import annotations

from pathlib import Path

from more_ros.data import schema
from more_ros.data.bagwriter import SplitBagWriter

RESET_GAP_NS = 1_000_000


class RecorderError(ValueError):
    """A recorder configuration that cannot work (unknown type, mismatched lists)."""


def resolve_topics(topic_names, type_names=()) -> dict[str, str]:
    """Topic -> rosbag2 type name; types default to schema.RECORDED_TOPICS and must be known."""
    topic_names, type_names = list(topic_names), list(type_names)
    if type_names and len(type_names) != len(topic_names):
        raise RecorderError(f"{len(type_names)} types given for {len(topic_names)} topics")
    known = schema.typestore().types
    resolved = {}
    for i, topic in enumerate(topic_names):
        msgtype = type_names[i] if type_names and type_names[i] else schema.RECORDED_TOPICS.get(topic)
        if not msgtype:
            raise RecorderError(f"topic {topic!r}: no type given and not in the recorded schema")
        if msgtype not in known:
            raise RecorderError(f"topic {topic!r}: unknown message type {msgtype!r}")
        resolved[topic] = msgtype
    return resolved


class Recorder:
    """Throttled, flushable bag recording. ``max_rates_hz[topic] <= 0`` keeps every message."""

    def __init__(self, bag_path: str | Path, topics: dict[str, str],
                 max_rates_hz: dict[str, float] | None = None, compress: bool = False):
        self.topics = dict(topics)
        self.bag = SplitBagWriter(bag_path, self.topics, compress=compress)
        self._min_gap_ns = {t: int(1e9 / r) for t, r in (max_rates_hz or {}).items() if r and r > 0}
        self._last_ns: dict[str, int] = {}
        self._offset_ns = 0
        self._last_clock_ns = None
        self.received = {t: 0 for t in self.topics}
        self.written = {t: 0 for t in self.topics}

    def stamp(self, clock_ns: int) -> int:
        """Bag stamp for a message received at ``clock_ns`` (monotonic across clock resets)."""
        if self._last_clock_ns is not None and clock_ns < self._last_clock_ns:
            self._offset_ns += self._last_clock_ns - clock_ns + RESET_GAP_NS
        self._last_clock_ns = clock_ns
        return clock_ns + self._offset_ns

    def record(self, topic: str, clock_ns: int, data: bytes) -> bool:
        """Append one message unless its topic's rate limit drops it; True if written."""
        stamp_ns = self.stamp(clock_ns)
        self.received[topic] += 1
        gap = self._min_gap_ns.get(topic)
        last = self._last_ns.get(topic)
        if gap is not None and last is not None and 0 <= stamp_ns - last < gap:
            return False
        self._last_ns[topic] = stamp_ns
        self.bag.write(topic, stamp_ns, data)
        self.written[topic] += 1
        return True

    def flush(self) -> None:
        self.bag.flush()

    def close(self) -> None:
        self.bag.close()
