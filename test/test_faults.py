"""Malformed messages on every topic every node subscribes to: counted, logged sparsely, survived.

Each test drives one node (sim_node, gait_controller_node, vla_node, expert_node, recorder_node)
in one in-process executor (node_main.make_executor's) with seeded-random messages on each of the topics the node
subscribes to (checked against ``node.subscriptions``, so rclpy's own /clock subscription under
use_sim_time is fuzzed too). For volume, the bulk goes to the node's subscription callbacks
directly, as the deserialized message objects (the serialized bytes for the recorder's raw
subscriptions): what the executor would call them with. A smaller sample (a tenth, at least 20)
goes over DDS from a publisher node, one message at a time. Then the node must:

* have let no exception out of a callback (an escaped exception ends rclpy's spin: the node dies);
* have counted each refused message under the kind the test expected for it;
* have logged at most one line per fault kind per faults.FAULT_LOG_PERIOD_S (plus its normal lines);
* still do its normal job (walk, reset and step, answer an image, decide, record).

    pytest test/test_faults.py                               # 300 messages per node
    pytest test/test_faults.py --fuzz-messages 10000         # the long run
    pytest test/test_faults.py --fuzz-seed 7                 # other messages

Each test prints one line of figures (messages, kinds, log lines, crashes, wall time).
"""
from __future__ import annotations

import json
import math
import random
import re
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, Imu, JointState
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, String

from more_ros import command as cmd
from more_ros import go2, msgs, topics
from more_ros.faults import FaultLog
from more_ros.node_main import make_executor

pytestmark = pytest.mark.ros

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
ANY = "depends on the node's state"  # a message whose outcome the test does not predict
MIB = 1 << 20
TASKS = ("go_to", "go_avoid", "go_through", "crawl", "distinguish", "unload")
JOINTS = list(go2.JOINT_NAMES)
CLOCK_ERROR = "error in /clock callback"  # rclpy's TimeSource refuses a negative time
COMMAND_KINDS = {"command layout", "command length", "command non-finite"}


_OFF_THE_WIRE = re.compile("[\x00\ud800-\udfff]")


def _wire_ok(*texts) -> bool:
    """False if a string cannot cross DDS unchanged: a NUL ends a CDR string, a lone surrogate is no UTF-8."""
    return not any(_OFF_THE_WIRE.search(t) for t in texts)


@dataclass
class Case:
    topic: str
    msg: object
    kind: str | None  # the fault kind the node must count; None: a valid message; or ANY
    dds: bool = True  # False: would not cross DDS unchanged (see _wire_ok): always sent directly


@pytest.fixture
def fuzz(request):
    return request.config.getoption("--fuzz-messages"), request.config.getoption("--fuzz-seed")


# ---------------------------------------------------------------- message generators (rng -> msg, kind)

def _stamp(rng, header) -> None:
    header.stamp.sec = rng.choice([0, 1, rng.randrange(-2 ** 31, 2 ** 31), 2 ** 31 - 1, -1])
    header.stamp.nanosec = rng.choice([0, rng.randrange(10 ** 9), 2 ** 32 - 1])


def _floats(rng, n, bad_p=0.0):
    """n float64 values, finite and extreme ones; NaN / inf with probability bad_p each."""
    out = []
    for _ in range(n):
        r = rng.random()
        if r < bad_p:
            out.append(rng.choice([math.nan, math.inf, -math.inf]))
        else:
            out.append(rng.choice([0.0, rng.uniform(-1, 1), rng.uniform(-1e3, 1e3), 1e30, -1e300, 5e-324]))
    return out


def _text(rng, n) -> str:
    return "".join(rng.choice("abcdefghijklmnopqrstuvwxyz  _-.,ÄéΩ漢🙂") for _ in range(n))


def image_case(rng):
    msg = Image()
    _stamp(rng, msg.header)
    msg.is_bigendian = rng.randrange(2)
    h, w = rng.choice([(1, 1), (2, 3), (7, 5), (48, 64), (64, 48), (1, 200), (120, 160), (10, 1)])
    msg.encoding = rng.choice(sorted(msgs.IMAGE_ENCODINGS))
    channels = msgs.IMAGE_ENCODINGS[msg.encoding][0]
    step = channels * w + rng.choice([0, 0, 1, 5])
    r = rng.random()
    if r < 0.25:  # wrong encoding (every size, data right or not)
        msg.encoding = rng.choice(["mono8", "mono16", "RGB8", "yuv422", "", "rgb8 ", "8UC3", "rgba16",
                                   "rgb16", "rgb8\x00", "x" * 1000, "bayer_rggb8"])
        kind = "image encoding"
    elif r < 0.45:  # impossible size / step
        h, w, step = rng.choice([(0, w, step), (h, 0, 0), (h, w, rng.randrange(channels * w)),
                                 (2 ** 32 - 1, 2 ** 32 - 1, 2 ** 32 - 1), (h, 2 ** 31, 2 ** 32 - 1)])
        kind = "image size"
    elif r < 0.7:  # data of the wrong length
        if rng.random() < 0.1:
            h, w, step = 2 ** 32 - 1, 1, channels
        length = rng.choice([0, 1, step * h - 1, step * h + 1, 2 * step * h, 100])
        if length == step * h:
            length += 1
        msg.height, msg.width, msg.step = h, w, step
        msg.data = rng.randbytes(min(length, 4 * MIB))
        return msg, "image data length", True
    else:  # valid, at any size
        kind = None
    msg.height, msg.width, msg.step = h, w, step
    msg.data = rng.randbytes(step * h if step * h < MIB else rng.randrange(256))
    return msg, kind, _wire_ok(msg.encoding)


def command_case(rng):
    msg = Float32MultiArray()
    r = rng.random()
    n = cmd.NUM_DIMS if r < 0.5 else rng.choice([0, 1, 2, 5, 11, 13, 24, 100, 1000])
    msg.data = _floats(rng, n, bad_p=0.1 if rng.random() < 0.5 else 0.0)
    layout = rng.random()
    if layout < 0.3:
        msg.layout.dim = [MultiArrayDimension(label="command", size=cmd.NUM_DIMS, stride=cmd.NUM_DIMS)]
    elif layout < 0.4:
        msg.layout.dim = [MultiArrayDimension(label="rows", size=3, stride=12),
                          MultiArrayDimension(label="cols", size=4, stride=4)]
    elif layout < 0.55:
        msg.layout.dim = [MultiArrayDimension(label=_text(rng, 5), size=rng.choice([0, 1, 11, 13, 2 ** 32 - 1]),
                                              stride=rng.randrange(2 ** 32))]
    elif layout < 0.65:
        msg.layout.data_offset = rng.choice([1, 3, 2 ** 32 - 1])
    sizes = [d.size for d in msg.layout.dim]
    values = np.asarray(msg.data, dtype=np.float64)  # as float32 made them: 1e30 stays, 1e300 is inf
    if (sizes and math.prod(sizes) != cmd.NUM_DIMS) or msg.layout.data_offset:
        return msg, "command layout"
    if values.size != cmd.NUM_DIMS:
        return msg, "command length"
    return msg, "command non-finite" if not np.all(np.isfinite(values)) else None


def _names(rng):
    """(names, counts as JOINT_NAMES?) of a joint message."""
    r = rng.random()
    if r < 0.4:
        return list(JOINTS), True
    if r < 0.55:
        return rng.sample(JOINTS, 12), True
    return rng.choice([
        JOINTS[:11], JOINTS + ["FL_hip_joint"], JOINTS[:11] + [JOINTS[0]], JOINTS[:11] + ["tail_joint"],
        [f"j{i}" for i in range(12)], [n.upper() for n in JOINTS], [""] * 12, JOINTS + ["extra"],
        [_text(rng, 8) for _ in range(12)], JOINTS[::2] * 2]), False


def torques_case(rng, current_stamp_ns):
    """sim_node's /joint_torques: names x efforts x stamps (half of them the tick sim_node waits for)."""
    msg = JointState()
    names, _ = _names(rng) if rng.random() < 0.9 else ([], False)
    n = 12 if rng.random() < 0.7 else rng.choice([0, 1, 11, 13, 100])
    msg.name = names
    msg.effort = _floats(rng, n, bad_p=0.08)
    if rng.random() < 0.3:
        msg.position = _floats(rng, rng.randrange(20), bad_p=0.3)  # not read: anything goes
    if rng.random() < 0.5:
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(current_stamp_ns, 10 ** 9)
    else:
        _stamp(rng, msg.header)
    if rng.random() < 0.02 and msg.name:
        msg.name = [msg.name[0] + rng.choice(["\udcff", "\x00"])] + list(msg.name[1:])
    ok = _wire_ok(*msg.name)
    if len(msg.name) != 12 or len(msg.effort) != 12:
        return msg, "torques length", ok
    if set(msg.name) != set(JOINTS):
        return msg, "torques names", ok
    return msg, "torques non-finite" if not all(map(math.isfinite, msg.effort)) else None, ok


def joint_state_case(rng, stamp_s):
    """gait_controller_node's /joint_states (stamp_s: a fresh stamp, so no state counts as a repeat)."""
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_s, rng.randrange(10 ** 9)
    r = rng.random()
    names, ok_names = _names(rng) if r < 0.85 else ([], True)  # no names: in JOINT_NAMES order
    msg.name = names
    npos = 12 if rng.random() < 0.8 else rng.choice([0, 6, 11, 13])
    nvel = 12 if rng.random() < 0.8 else rng.choice([0, 6, 11, 13])
    msg.position = _floats(rng, npos, bad_p=0.05) if rng.random() < 0.7 else list(go2.HOME_POSE[:npos] + 0.01)
    msg.velocity = _floats(rng, nvel, bad_p=0.05)
    msg.effort = _floats(rng, rng.randrange(14), bad_p=0.2)  # not read
    if len(msg.position) != 12 or len(msg.velocity) != 12:
        return msg, "joint state length"
    if names and sorted(names) != sorted(JOINTS):
        return msg, "joint state names"
    finite = all(map(math.isfinite, msg.position)) and all(map(math.isfinite, msg.velocity))
    return msg, None if finite else "joint state non-finite"


def imu_case(rng):
    msg = Imu()
    _stamp(rng, msg.header)
    q = rng.choice([(1.0, 0.0, 0.0, 0.0), (0.7071, 0.0, 0.0, 0.7071), (0.0, 0.0, 0.0, 0.0), (1e200, 0, 0, 0),
                    (2.0, 0.0, 0.0, 0.0), (0.9, 0.1, 0.1, 0.1), (math.nan, 0, 0, 1), (1.0, math.inf, 0, 0)])
    g = rng.choice([(0.0, 0.0, 0.0), (0.5, -0.2, 1.0), (1e38, 0, 0), (0, 0, -60.0), (math.nan, 0, 0),
                    (0, -math.inf, 0)])
    o, w = msg.orientation, msg.angular_velocity
    o.w, o.x, o.y, o.z = q
    w.x, w.y, w.z = g
    a = msg.linear_acceleration
    a.x, a.y, a.z = _floats(rng, 3, bad_p=0.3)  # not read
    msg.orientation_covariance = _floats(rng, 9, bad_p=0.3)
    if not all(map(math.isfinite, q + g)):
        return msg, "imu non-finite"
    if not 0.5 < sum(v * v for v in q) < 1.5 or max(abs(v) for v in g) > 50.0:
        return msg, "imu implausible"
    return msg, None


def odom_case(rng):
    msg = Odometry()
    _stamp(rng, msg.header)
    msg.child_frame_id = rng.choice(["base", "", _text(rng, 20)])
    v = rng.choice([(0.0, 0.0, 0.0), (0.5, 0.1, 0.0), (-1.0, 0.3, 0.05), (1e38, 0, 0), (0, -25.0, 0),
                    (math.nan, 0, 0), (0, 0, math.inf)])
    lin = msg.twist.twist.linear
    lin.x, lin.y, lin.z = v
    p = msg.pose.pose.position
    p.x, p.y, p.z = _floats(rng, 3, bad_p=0.3)  # not read
    ang = msg.twist.twist.angular
    ang.x, ang.y, ang.z = _floats(rng, 3, bad_p=0.3)
    if not all(map(math.isfinite, v)):
        return msg, "odom non-finite"
    return msg, "odom implausible" if max(map(abs, v)) > 20.0 else None


def clock_case(rng, max_sec=2 ** 31 - 1):
    msg = Clock()
    msg.clock.sec = rng.choice([0, 1, 30, rng.randrange(max_sec), max_sec, -1, -2 ** 31, rng.randrange(-100, 0)])
    msg.clock.nanosec = rng.choice([0, rng.randrange(10 ** 9), 10 ** 9, 2 ** 32 - 1])
    return msg, CLOCK_ERROR if msg.clock.sec < 0 else None


BAD_SEEDS = [-1, -2 ** 70, 1.5, 3.0, "7", "x", None, True, False, 2 ** 63, 2 ** 64, 10 ** 30, math.nan, math.inf,
             -math.inf, [1], {"seed": 1}]


def json_case(rng, what: str, valid_object, unknown_task: bool = False):
    """A std_msgs/String of JSON: not JSON, not an object, a bad task or seed, or ``valid_object(rng)``."""
    r = rng.random()
    if r < 0.25:
        data = rng.choice([
            "", "not json", "{", "{'task': 'go_to'}", '{"task": "go_to", "seed": 1', "[" * 5000,
            "[" * 100000 + "]" * 100000, "9" * 5000, _text(rng, 40), rng.randbytes(40).decode("latin-1"),
            "\x00\x01\x02", '{"task": "go_to"} trailing'] + (["{" * MIB] if rng.random() < 0.05 else []))
        kind = f"{what} not JSON"
    elif r < 0.4:
        data = rng.choice(["[]", "1", "null", "true", '"go_to"', '[{"task": "go_to"}]', "1e400", "NaN",
                           "-Infinity", "[" * 500 + "]" * 500])
        kind = f"{what} not an object"
    elif r < 0.55:
        data = json.dumps({"task": rng.choice([5, [], {}, True, 1.5, ["go_to"]]), "seed": 1})
        kind = f"{what} task"
    elif r < 0.78:
        data = json.dumps({"task": rng.choice(list(TASKS) + [None, "fly_away"]), "seed": rng.choice(BAD_SEEDS)})
        kind = f"{what} seed"
    elif unknown_task and r < 0.93:
        task = rng.choice(["fly_away", "GO_TO", " go_to", "go_to\x00", "x" * MIB if rng.random() < 0.05 else "xx",
                           _text(rng, 12), "go_to\udcff"])
        data = json.dumps({"task": task, "seed": rng.randrange(100)}, ensure_ascii=rng.random() < 0.5)
        kind = f"{what} task unknown"
    else:
        data, kind = json.dumps(valid_object(rng)), None
    if rng.random() < 0.03 and kind != f"{what} not JSON":  # the same, wrapped in control characters
        data = "\x1b[31m" + data if kind is None else data + "\x07"
        kind = f"{what} not JSON"
    return String(data=data), kind, _wire_ok(data)


def instruction_case(rng):
    r = rng.random()
    if r < 0.15:
        data, kind = rng.choice(["", " ", "\n\t  ", "\r\n"]), "instruction empty"
    elif r < 0.3:
        data = rng.choice(["go " * 400, "a" * 1001, ("go to the red ball " * 60000)[:MIB]])
        kind = "instruction too long"
    elif r < 0.55:
        data = rng.choice(["go to the red ball \udcff", "\udc80\udc81" * 10, "go to the \ufffd ball",
                           "\ufffd" + rng.randbytes(30).decode("utf-8", "replace"),
                           "stop " + "".join(chr(0xDC80 + rng.randrange(128)) for _ in range(20))])
        kind = "instruction not UTF-8"
    elif r < 0.97:
        data = rng.choice(["go\x00to the ball", "\x1b[2Jgo to the ball", "go to the\x7f ball", "go to \x85 ball",
                           "go to the ball\x07", "go\x0bto", "crawl\x0cunder", "\x01\x02\x03 go",
                           "go to the " + rng.randbytes(8).decode("latin-1") + "\x07"])
        kind = "instruction control character"
    else:
        data = rng.choice(["go to the red ball", "Gehe zum roten Ball 🙂", "crawl\tunder the bar\n", "x" * 1000])
        kind = None
    return String(data=data), kind, _wire_ok(data)


# ---------------------------------------------------------------- the driver

LOG_LINE = re.compile(r"^\[(DEBUG|INFO|WARN|ERROR|FATAL)\] \[[\d.]+\] \[([^\]]+)\]: ")


class Drive:
    """Feeds cases to one node: the bulk to its callbacks, a sample over DDS; keeps the figures."""

    def __init__(self, node, executor, capfd, raw: bool = False):
        self.node, self.executor, self.capfd, self.raw = node, executor, capfd, raw
        self.start = time.monotonic()
        self.arrived = Counter()
        self.callbacks = {}
        for sub in node.subscriptions:  # outermost: count arrivals (the node's guard is inside)
            def counted(*args, inner=sub.callback, topic=sub.topic_name):
                self.arrived[topic] += 1
                inner(*args)
            sub.callback = counted
            self.callbacks[sub.topic_name] = counted
        self.user = Node(f"fuzzer_{node.get_name()}", context=node.context)
        executor.add_node(self.user)
        self.pubs = {}
        self.expected = Counter()  # kind -> messages the node must have counted
        self.sent_direct = self.sent_dds = self.lost = 0
        self.valid = Counter()  # topic -> valid messages sent
        self.crashes: list[str] = []

    def publisher(self, msg_type, topic):
        self.pubs[topic] = self.user.create_publisher(msg_type, topic, RELIABLE)
        return self.pubs[topic]

    def linked(self, timeout_s=10.0):
        """Wait for discovery; the fuzzer must publish on every topic the node subscribes to."""
        assert set(self.pubs) == set(self.callbacks), (sorted(self.pubs), sorted(self.callbacks))
        deadline = time.monotonic() + timeout_s
        while any(p.get_subscription_count() == 0 for p in self.pubs.values()):
            assert time.monotonic() < deadline, "fuzzer and node did not discover each other"
            self.executor.spin_once(timeout_sec=0.01)

    def direct(self, case: Case, spin: bool = False) -> None:
        msg = case.msg
        if self.raw and case.topic != topics.CLOCK:
            msg = msg if isinstance(msg, bytes) else serialize_message(msg)
        try:
            self.callbacks[case.topic](msg)
        except Exception as exc:  # what rclpy's spin would have died of
            self.crashes.append(f"{case.topic}: {exc!r}")
        self._count(case)
        self.sent_direct += 1
        if spin:
            self.spin_once(0.0)

    def over_dds(self, case: Case, wait_s: float = 2.0) -> None:
        """Publish, and spin until something arrives on the topic (so no burst overflows a queue)."""
        before = self.arrived[case.topic]
        self.pubs[case.topic].publish(case.msg)
        self.sent_dds += 1
        self._count(case)
        deadline = time.monotonic() + wait_s
        while self.arrived[case.topic] == before and time.monotonic() < deadline:
            self.spin_once(0.01)

    def spin_once(self, timeout_s: float) -> None:
        try:
            self.executor.spin_once(timeout_sec=timeout_s)
        except Exception as exc:
            self.crashes.append(f"spin: {exc!r}")

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin_once(0.005)

    def spin_until(self, predicate, timeout_s: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.spin_once(0.01)
        return True

    def _count(self, case: Case) -> None:
        if case.kind is None:
            self.valid[case.topic] += 1
        elif case.kind is not ANY:
            self.expected[case.kind] += 1

    def run(self, make_case, n: int, spin_every: int = 1) -> None:
        """n messages from ``make_case()``: n - max(20, n // 10) direct, the rest over DDS."""
        n_dds = min(n, max(20, n // 10))
        for i in range(n - n_dds):
            self.direct(make_case(), spin=(i % spin_every == 0))
        self.check_counts()
        arrived, direct, dds = sum(self.arrived.values()), self.sent_direct, self.sent_dds
        for _ in range(n_dds):
            case = make_case()
            if case.dds and case.topic in self.pubs:
                self.over_dds(case)
            else:
                self.direct(case)

        def dds_arrived():
            return sum(self.arrived.values()) - arrived - (self.sent_direct - direct)

        self.spin_until(lambda: dds_arrived() >= self.sent_dds - dds, 30.0)
        self.lost = self.sent_dds - dds - dds_arrived()  # best-effort subscriptions (camera, /clock) may drop
        self.check_counts(tolerance=self.lost)

    def check_counts(self, tolerance: int = 0) -> None:
        """Every fault the test predicted was counted, under its kind (less what DDS may have dropped)."""
        counts = self.node.faults.counts
        for kind, n in self.expected.items():
            assert n - tolerance <= counts[kind] <= n, (kind, counts[kind], n, dict(counts))

    def report(self, allowed_kinds, normal_lines: int) -> dict:
        """Check the crash count and the log volume; print and return the figures."""
        wall = time.monotonic() - self.start
        out = self.capfd.readouterr()
        name = self.node.get_logger().name
        lines = [ln for ln in (out.err + out.out).splitlines() if (m := LOG_LINE.match(ln)) and m.group(2) == name]
        faults = self.node.faults
        kinds = {k for k, v in faults.counts.items() if v}
        figures = {"node": self.node.get_name(), "messages": self.sent_direct + self.sent_dds,
                   "direct": self.sent_direct, "dds": self.sent_dds, "lost": self.lost, "kinds": len(kinds),
                   "faults": sum(faults.counts.values()), "log_lines": len(lines), "fault_lines": faults.lines,
                   "crashes": len(self.crashes), "wall_s": round(wall, 1)}
        with self.capfd.disabled():
            print(f"\nfuzz {figures['node']}: {figures['messages']} messages ({self.sent_direct} direct, "
                  f"{self.sent_dds} over DDS, {self.lost} lost), {len(kinds)} kinds, {figures['faults']} faults, "
                  f"{len(lines)} log lines ({faults.lines} fault lines), {len(self.crashes)} crashes, "
                  f"{wall:.1f} s; counts {dict(sorted(faults.counts.items()))}")
        assert self.crashes == [], self.crashes[:5]
        assert kinds <= set(allowed_kinds), kinds - set(allowed_kinds)
        # one line per kind per period: the FaultLog's promise, and what reached the console
        bound = sum(1 + int(wall / faults.period_s) for _ in kinds)
        assert faults.lines <= bound, (faults.lines, bound)
        assert len(lines) <= bound + normal_lines, (len(lines), bound, normal_lines, lines[-20:])
        assert max((len(ln) for ln in lines), default=0) < 2 * msgs.MAX_INSTRUCTION_CHARS  # no 1 MB line
        return figures


# ---------------------------------------------------------------- the nodes

def _executor(ctx, node):
    executor = make_executor(ctx)  # the kind the node processes spin
    executor.add_node(node)
    return executor


@pytest.mark.parametrize("encoding", sorted(msgs.IMAGE_ENCODINGS))
def test_every_colour_encoding_reads_as_the_same_rgb(encoding):
    rgb = np.random.default_rng(0).integers(0, 256, (4, 5, 3), dtype=np.uint8)
    channels, reversed_order = msgs.IMAGE_ENCODINGS[encoding]
    pixels = rgb[..., ::-1] if reversed_order else rgb
    if channels == 4:
        pixels = np.concatenate([pixels, np.full((4, 5, 1), 9, np.uint8)], axis=-1)
    msg = Image(encoding=encoding, height=4, width=5, step=5 * channels + 3)  # rows padded, as drivers may
    msg.data = np.concatenate([pixels.reshape(4, -1), np.zeros((4, 3), np.uint8)], axis=1).tobytes()
    assert np.array_equal(msgs.image_to_array(msg), rgb)


def test_broken_compressed_images_are_refused_never_raised():
    rng = random.Random(0)
    image = np.random.default_rng(0).integers(0, 256, (24, 32, 3), dtype=np.uint8)
    files = [msgs.array_to_compressed_image(image, fmt=fmt).data for fmt in ("jpeg", "png")]
    for i in range(400):
        data = bytearray(rng.choice(files))
        r = rng.random()
        if r < 0.3:
            data = data[:rng.randrange(len(data))]  # cut short
        elif r < 0.7:
            for _ in range(rng.randint(1, 8)):  # bits flipped
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        else:
            data = bytearray(rng.randbytes(rng.randrange(1, 300)))
        msg = type("Msg", (), {"data": bytes(data)})()
        try:
            out = msgs.compressed_image_to_array(msg)
        except msgs.MessageError as exc:
            assert exc.kind.startswith("compressed image")
        else:
            assert out.dtype == np.uint8 and out.ndim == 3 and out.shape[2] == 3


def test_sim_node_survives_fuzzed_torques_and_resets(ros_context, fuzz, capfd):
    from sim_bridge.sim_node import SimNode

    n, seed = fuzz
    rng = random.Random(seed)
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter("image_width", value=32), Parameter("image_height", value=24), Parameter("mode", value="lockstep")])
    executor = _executor(ros_context, sim)
    drive = Drive(sim, executor, capfd)
    drive.publisher(JointState, topics.JOINT_TORQUES)
    drive.publisher(String, topics.RESET)
    try:
        drive.linked()

        def valid_reset(r):
            return {"task": r.choice(list(TASKS) + [None, ""]),
                    "seed": r.choice([0, 1, r.randrange(10 ** 6), 2 ** 63 - 1]),
                    **({"extra": [1, 2]} if r.random() < 0.3 else {})}

        def make_case():
            if rng.random() < 0.6:
                return Case(topics.JOINT_TORQUES, *torques_case(rng, sim.loop.stamp_ns))
            msg, kind, ok = json_case(rng, "reset", valid_reset, unknown_task=True)
            return Case(topics.RESET, msg, kind, ok)

        drive.run(make_case, n, spin_every=25)
        assert np.all(np.isfinite(sim.sim.data.qpos))
        # normal behaviour: a good reset over DDS, then good torques step the episode
        drive.pubs[topics.RESET].publish(String(data=json.dumps({"task": "go_to", "seed": 3})))
        assert drive.spin_until(lambda: sim.sim.info.task == "go_to" and sim.sim.info.seed == 3)
        assert sim.loop.tick == 0
        for _ in range(50):
            tick = sim.loop.tick
            q, dq = sim.sim.joint_positions(), sim.sim.joint_velocities()
            good = JointState(name=JOINTS[::-1], effort=(60.0 * (go2.HOME_POSE - q) - 4.0 * dq)[::-1].tolist())
            good.header.stamp.sec, good.header.stamp.nanosec = divmod(sim.loop.stamp_ns, 10 ** 9)
            drive.pubs[topics.JOINT_TORQUES].publish(good)
            assert drive.spin_until(lambda: sim.loop.tick == tick + 1, 5.0)
        assert sim.loop.tick == 50 and not sim.sim.fallen
        assert sim.refused == sum(v for k, v in sim.faults.counts.items() if k.startswith("torques"))
        allowed = {"torques length", "torques names", "torques non-finite", "reset not JSON", "reset not an object",
                   "reset task", "reset seed", "reset task unknown"}
        drive.report(allowed, normal_lines=2 + drive.valid[topics.RESET])  # a line per reset
    finally:
        executor.shutdown()
        sim.sim.close()
        sim.destroy_node()
        drive.user.destroy_node()


def test_gait_controller_node_survives_fuzz_then_walks(ros_context, fuzz, capfd):
    """The controller alone (under use_sim_time, as in the node graph) takes the fuzz; then a sim_node
    and a command publisher join its executor, and a good command walks the robot."""
    from more_ros.nodes.gait_controller_node import GaitControllerNode
    from more_ros.nodes.graph import InProcessGraph
    from sim_bridge.sim_node import SimNode

    n, seed = fuzz
    rng = random.Random(seed)
    graph = InProcessGraph(ros_context)
    gait = graph.add(GaitControllerNode(context=ros_context,
                                        parameter_overrides=[Parameter("use_sim_time", value=True)]))
    drive = Drive(gait, graph.executor, capfd)
    for msg_type, topic in ((Float32MultiArray, topics.COMMAND), (Imu, topics.IMU), (Odometry, topics.ODOM),
                            (JointState, topics.JOINT_STATES), (Clock, topics.CLOCK)):
        drive.publisher(msg_type, topic)
    try:
        drive.linked()
        stamps = iter(rng.sample(range(100, 2 ** 31), n))  # fresh stamps: no state is a lockstep repeat

        def make_case():
            topic = rng.choice((topics.COMMAND, topics.IMU, topics.ODOM, topics.JOINT_STATES, topics.CLOCK))
            make = {topics.COMMAND: command_case, topics.IMU: imu_case, topics.ODOM: odom_case,
                    topics.CLOCK: clock_case, topics.JOINT_STATES: lambda r: joint_state_case(r, next(stamps))}[topic]
            return Case(topic, *make(rng))

        drive.run(make_case, n, spin_every=10)
        assert gait.dropped_commands == sum(gait.faults.counts[k] for k in COMMAND_KINDS)
        # normal behaviour: a sim joins, and a good command walks the robot
        sim = graph.add(SimNode(context=ros_context, parameter_overrides=[
            Parameter("image_width", value=32), Parameter("image_height", value=24)]))
        walk = cmd.make_command(vx=0.5)
        commander = drive.pubs[topics.COMMAND]
        # every 20 ms of wall time: fresh (command_timeout_s 0.5) up to 25x real time, and the
        # lockstep graph runs at several times real time
        drive.user.create_timer(0.02, lambda: commander.publish(msgs.command_to_multiarray(walk)))
        graph.wait_linked([(sim.pub_joints, 1), (gait.pub, 1)])
        sim.reset(None, 0)
        assert graph.spin_until(lambda: sim.sim.time_s >= 3.0, timeout_s=60.0, period_s=0.05), \
            f"the lockstep loop stalled at tick {sim.loop.tick}: {dict(gait.faults.counts)}"
        assert gait.ctl.mode == "walk" and np.allclose(gait.ctl.command, walk, atol=1e-6)
        assert sim.sim.base_linear_velocity_body()[0] > 0.2 and not sim.sim.fallen
        assert dict(sim.faults.counts) == {}  # whatever came in, the torques that went out were valid
        allowed = COMMAND_KINDS | {"imu non-finite", "imu implausible", "odom non-finite", "odom implausible",
                                   "joint state length", "joint state names", "joint state non-finite",
                                   "command stale", "no joint states", CLOCK_ERROR}
        drive.report(allowed, normal_lines=0)
    finally:
        graph.close()
        drive.user.destroy_node()


class FuzzPolicy:
    """Stands in for the network: checks what the node hands it; some images give a NaN command."""

    def __init__(self):
        self.calls, self.violations = 0, []

    def act(self, image, instruction):
        self.calls += 1
        if not (isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3
                and image.shape[2] == 3 and image.size > 0):
            self.violations.append(f"image {getattr(image, 'shape', type(image))}")
        try:
            msgs.instruction_text(String(data=instruction))
        except msgs.MessageError as exc:
            self.violations.append(f"instruction: {exc}")
        if image.shape[0] == 7:  # a misbehaving model: the node must drop the step, not the episode
            return np.full(cmd.NUM_DIMS, np.nan)
        return cmd.make_command(vx=0.3)


def test_vla_node_survives_fuzzed_images_and_instructions(ros_context, fuzz, capfd):
    from more_ros.nodes.vla_node import VlaNode

    n, seed = fuzz
    rng = random.Random(seed)
    policy = FuzzPolicy()
    vla = VlaNode(policy=policy, context=ros_context, parameter_overrides=[Parameter("rate_hz", value=500.0)])
    executor = _executor(ros_context, vla)
    drive = Drive(vla, executor, capfd)
    drive.publisher(Image, topics.CAMERA_IMAGE)
    drive.publisher(String, topics.INSTRUCTION)
    commands = []
    drive.user.create_subscription(Float32MultiArray, topics.COMMAND, commands.append, 10)
    try:
        drive.linked()
        drive.direct(Case(topics.INSTRUCTION, String(data="go to the red ball"), None))  # an episode to disturb

        def make_case():
            if rng.random() < 0.6:
                return Case(topics.CAMERA_IMAGE, *image_case(rng))
            return Case(topics.INSTRUCTION, *instruction_case(rng))

        drive.run(make_case, n, spin_every=1)  # the 500 Hz timer acts on the images between messages
        assert policy.calls > 0 and policy.violations == []
        # normal behaviour: a new instruction and a good image give a command
        drive.spin_for(0.2)
        commands.clear()
        drive.pubs[topics.INSTRUCTION].publish(String(data="go to the blue box"))
        assert drive.spin_until(lambda: vla.session.instruction == "go to the blue box")
        image = msgs.array_to_image(np.full((48, 64, 3), 9, np.uint8))
        for _ in range(40):  # best-effort camera subscription: until one is taken
            drive.pubs[topics.CAMERA_IMAGE].publish(image)
            if drive.spin_until(lambda: len(commands) > 0, 0.05):
                break
        assert commands
        assert len(commands[-1].data) == cmd.NUM_DIMS and commands[-1].data[cmd.INDEX["vx"]] == pytest.approx(0.3)
        allowed = {"image encoding", "image size", "image data length", "instruction empty", "instruction too long",
                   "instruction not UTF-8", "instruction control character", "inference failure"}
        drive.report(allowed, normal_lines=3 + drive.valid[topics.INSTRUCTION])  # a line per instruction
    finally:
        executor.shutdown()
        vla.destroy_node()
        drive.user.destroy_node()


def _privileged(task, seed):
    from sim_bridge.sim import Go2Sim
    from sim_bridge.sim_node import privileged_json

    sim = Go2Sim(16, 16)
    sim.reset(task, seed)
    try:
        return json.loads(privileged_json(sim))
    finally:
        sim.close()


def test_expert_node_survives_fuzzed_privileged_status_and_images(ros_context, fuzz, capfd):
    from more_ros.nodes.expert_node import ExpertNode

    n, seed = fuzz
    rng = random.Random(seed)
    real = _privileged("go_to", 2)
    expert = ExpertNode(context=ros_context)
    executor = _executor(ros_context, expert)
    drive = Drive(expert, executor, capfd)
    for msg_type, topic in ((Image, topics.CAMERA_IMAGE), (String, topics.TASK_STATUS), (String, topics.PRIVILEGED)):
        drive.publisher(msg_type, topic)
    commands = []
    drive.user.create_subscription(Float32MultiArray, topics.COMMAND, commands.append, RELIABLE)

    def valid_privileged(r):
        state = dict(real, seed=r.randrange(1000) if r.random() < 0.5 else real["seed"])
        for key in r.sample(sorted(state), r.randrange(3)):  # fields missing or of the wrong type
            if r.random() < 0.5:
                del state[key]
            elif key not in ("task", "seed"):
                state[key] = r.choice([None, "x", math.nan, [], {}, 1e308, [math.inf, 0.0]])
        return state

    def valid_status(r):
        return {"task": r.choice(list(TASKS) + [None]), "seed": r.randrange(1000),
                "phase": r.choice(["running", "success", "failure", 5, None])}

    try:
        drive.linked()

        def make_case():
            r = rng.random()
            if r < 0.35:
                image, _, ok = image_case(rng)  # any image is a decision tick: its contents are not read
                return Case(topics.CAMERA_IMAGE, image, ANY, ok)
            if r < 0.7:
                return Case(topics.PRIVILEGED, *json_case(rng, "privileged state", valid_privileged))
            return Case(topics.TASK_STATUS, *json_case(rng, "status", valid_status))

        drive.run(make_case, n, spin_every=10)
        # normal behaviour: a fresh episode's state and a camera tick give its command; its end, a last one
        good = _privileged("go_to", 10 ** 6 + 1)  # a seed no fuzzed state or status had
        drive.spin_for(0.2)
        commands.clear()
        drive.pubs[topics.PRIVILEGED].publish(String(data=json.dumps(good)))
        assert drive.spin_until(lambda: expert.latest_privileged == good)
        drive.pubs[topics.CAMERA_IMAGE].publish(msgs.array_to_image(np.zeros((4, 4, 3), np.uint8)))
        assert drive.spin_until(lambda: len(commands) == 1)
        assert expert.session.episode == ("go_to", 10 ** 6 + 1) and len(commands[0].data) == cmd.NUM_DIMS
        status = {"task": "go_to", "seed": 10 ** 6 + 1, "phase": "success"}
        drive.pubs[topics.TASK_STATUS].publish(String(data=json.dumps(status)))
        assert drive.spin_until(lambda: len(commands) == 2)
        allowed = {f"{what} {k}" for what in ("privileged state", "status") for k in
                   ("not JSON", "not an object", "task", "seed")} | {"no privileged state", "policy failure"}
        drive.report(allowed, normal_lines=0)
    finally:
        executor.shutdown()
        expert.destroy_node()
        drive.user.destroy_node()


def test_recorder_node_records_whatever_arrives(ros_context, fuzz, capfd, tmp_path):
    from rosbags.highlevel import AnyReader

    from more_ros.nodes.recorder_node import RecorderNode

    n, seed = fuzz
    rng = random.Random(seed)
    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter("bag_path", value=str(tmp_path / "bag")), Parameter("max_rates_hz", value=[0.0]),
        Parameter("use_sim_time", value=True), Parameter("flush_period_s", value=0.5)])
    executor = _executor(ros_context, recorder)
    drive = Drive(recorder, executor, capfd, raw=True)
    types = {topics.CAMERA_IMAGE: Image, topics.INSTRUCTION: String, topics.COMMAND: Float32MultiArray,
             topics.JOINT_STATES: JointState, topics.ODOM: Odometry, topics.TASK_STATUS: String, topics.CLOCK: Clock}
    for topic, msg_type in types.items():
        drive.publisher(msg_type, topic)
    stamps = iter(range(1, 10 ** 9))

    def status(r):
        return {"task": "go_to", "seed": r.randrange(9), "phase": "running"}

    makers = {
        topics.CAMERA_IMAGE: lambda: image_case(rng)[::2],
        topics.INSTRUCTION: lambda: instruction_case(rng)[::2],
        topics.COMMAND: lambda: command_case(rng)[:1] + (True,),
        topics.JOINT_STATES: lambda: joint_state_case(rng, next(stamps))[:1] + (True,),
        topics.ODOM: lambda: odom_case(rng)[:1] + (True,),
        topics.TASK_STATUS: lambda: json_case(rng, "status", status)[::2],
    }

    def make_case():
        topic = rng.choice(list(types))
        if topic == topics.CLOCK:
            # at most 10^6 s: each jump back adds its size to the bag's stamp offset (more_ros.data.recorder),
            # and a few jumps back from 2^31 s overflow the MCAP's uint64 log time
            return Case(topic, *clock_case(rng, max_sec=10 ** 6))
        if rng.random() < 0.1:  # not even CDR: raw subscriptions hand the bytes on unread
            return Case(topic, rng.randbytes(rng.randrange(64)), None)
        msg, ok = makers[topic]()
        return Case(topic, msg if ok else types[topic](), None)  # a lone surrogate does not serialize

    try:
        drive.linked()
        drive.run(make_case, n, spin_every=20)
        # normal behaviour: good messages are still recorded, and the bag reads back
        good = {topics.INSTRUCTION: String(data="go to the red ball"),
                topics.COMMAND: msgs.command_to_multiarray(cmd.make_command(vx=0.5)),
                topics.CAMERA_IMAGE: msgs.array_to_image(np.zeros((4, 4, 3), np.uint8))}
        written = dict(recorder.recorder.written)
        for topic, msg in good.items():
            drive.over_dds(Case(topic, msg, None))
        assert drive.spin_until(lambda: all(recorder.recorder.written[t] == written[t] + 1 for t in good))
        received = dict(recorder.recorder.received)
        assert received == dict(recorder.recorder.written)  # max_rates_hz 0: every message is kept
        assert sum(received.values()) == sum(v for t, v in drive.arrived.items() if t != topics.CLOCK)
        drive.report({CLOCK_ERROR}, normal_lines=1)
        recorder.destroy_node()  # closes the bag
        recorder = None
        with AnyReader([tmp_path / "bag"]) as reader:
            counts, last = Counter(), {}
            for conn, _, data in reader.messages():  # not deserialized: much of it is not even CDR
                counts[conn.topic] += 1
                last[conn.topic] = (conn, data)
            assert dict(counts) == {t: c for t, c in received.items() if c}
            for topic, msg in good.items():  # the last of each topic: the good message, intact
                conn, data = last[topic]
                assert list(reader.deserialize(data, conn.msgtype).data) == list(msg.data)
    finally:
        executor.shutdown()
        if recorder is not None:
            recorder.destroy_node()
        drive.user.destroy_node()


# ---------------------------------------------------------------- the FaultLog itself

class _Logger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(("warning", text))

    def error(self, text):
        self.lines.append(("error", text))


def test_fault_log_throttles_per_kind_and_counts_what_it_did_not_log():
    now = [100.0]
    logger = _Logger()
    log = FaultLog(logger, period_s=5.0, clock=lambda: now[0])
    for i in range(1280):
        log.add("a", f"bad a {i}")
        log.add("b", "bad b", error=True)
        now[0] += 1 / 128  # 10 s in all
    assert log.counts == {"a": 1280, "b": 1280}
    assert [line for _, line in logger.lines if line.startswith("bad a")] == [
        "bad a 0", "bad a 640 [and 639 more 'a' in 5 s]"]
    assert [level for level, line in logger.lines if line.startswith("bad b")] == ["error", "error"]
    assert log.lines == len(logger.lines) == 4
    log.add("c", "x" * 10 ** 6 + "\x1b[2J\udcff")
    assert len(logger.lines[-1][1]) < 400 and "\x1b" not in logger.lines[-1][1]


@pytest.mark.parametrize("request_json, expected", [
    ('{"task": "go_to", "seed": 3}', ("go_to", 3)), ('{"seed": 5}', (None, 5)), ('{"task": ""}', (None, 0)),
    ('{"task": "crawl", "seed": 9223372036854775807, "x": 1}', ("crawl", 2 ** 63 - 1)),
    ('{"task": "go_to", "seed": -1}', "reset seed"), ('{"task": "go_to", "seed": 1.0}', "reset seed"),
    ('{"task": "go_to", "seed": "3"}', "reset seed"), ('{"task": "go_to", "seed": true}', "reset seed"),
    ('{"task": "go_to", "seed": Infinity}', "reset seed"), ('{"task": 3}', "reset task"),
    ("[1]", "reset not an object"), ("[" * 100000, "reset not JSON"), ("", "reset not JSON")])
def test_reset_request_reader(request_json, expected):
    if isinstance(expected, tuple):
        assert msgs.reset_request(String(data=request_json)) == expected
    else:
        with pytest.raises(msgs.MessageError) as err:
            msgs.reset_request(String(data=request_json))
        assert err.value.kind == expected
