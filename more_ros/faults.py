"""A node's refused messages: a count per kind and a throttled log (no rclpy here).

Every node keeps one ``FaultLog``: each malformed message is counted under its kind (the
``kind`` of a ``more_ros.msgs.MessageError``, say) and a flood of bad input costs one log line
per kind per ``FAULT_LOG_PERIOD_S``, never one per message. ``guard_subscriptions`` wraps the
callbacks so that no exception ends the node's spin.
"""
from __future__ import annotations

import time
import traceback
from collections import Counter

FAULT_LOG_PERIOD_S = 5.0


class FaultLog:
    """A node's refused messages (and failed steps): a count per kind and a throttled log.

    The first fault of a kind is logged at once; later ones of that kind are counted only, until
    ``period_s`` (steady clock) has passed, and the next line says how many went unlogged. A flood
    of bad input so costs a line per kind per period, never one per message.
    """

    def __init__(self, logger, period_s: float = FAULT_LOG_PERIOD_S, clock=time.monotonic):
        self.logger = logger  # a node's get_logger() (anything with .warning and .error)
        self.period_s = float(period_s)
        self.clock = clock
        self.counts: Counter = Counter()  # kind -> faults so far
        self.lines = 0  # lines logged
        self._last_line: dict[str, float] = {}
        self._unlogged: Counter = Counter()

    def add(self, kind: str, text: str, error: bool = False) -> None:
        """Count a fault of ``kind``; log ``text`` (a warning, or an error) unless throttled."""
        self.counts[kind] += 1
        now = self.clock()
        last = self._last_line.get(kind)
        if last is not None and now - last < self.period_s:
            self._unlogged[kind] += 1
            return
        self._last_line[kind] = now
        unlogged = self._unlogged.pop(kind, 0)
        more = f" [and {unlogged} more '{kind}' in {now - last:.0f} s]" if unlogged else ""
        self.lines += 1
        line = clip(text, 300) + more
        if error:  # two call sites: rclpy's logger refuses one call site with two severities
            self.logger.error(line)
        else:
            self.logger.warning(line)

    def refused(self, exc, what: str = "message") -> None:
        """Count a refused message by its error's ``kind`` (a ``MessageError``, a ``TorqueError``)."""
        self.add(exc.kind, f"dropped {what}: {exc}")

    def guarded(self, callback, topic: str):
        """``callback`` that never raises: an exception is a fault of kind "error in <topic> callback"."""
        kind = f"error in {topic} callback"

        def guarded_callback(*args):
            try:
                callback(*args)
            except Exception as exc:  # an exception out of a callback ends rclpy's spin: the node dies
                where = traceback.extract_tb(exc.__traceback__)[-1]
                self.add(kind, f"dropped message: {exc!r} in the {topic} callback ({where.filename}:{where.lineno})")

        guarded_callback.fault_log = self
        return guarded_callback

    def guard_subscriptions(self, subscriptions) -> None:
        """Guard every subscription's callback (rclpy's own too: /clock under use_sim_time)."""
        for sub in subscriptions:
            if getattr(sub.callback, "fault_log", None) is not self:
                sub.callback = self.guarded(sub.callback, sub.topic_name)


def clip(text: str, limit: int = 200) -> str:
    """``text`` fit for one log line: at most ``limit`` characters, non-printables escaped."""
    if len(text) > limit:
        text = f"{text[:limit]}... ({len(text)} characters)"
    return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text)
