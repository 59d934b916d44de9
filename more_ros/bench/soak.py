"""``more-ros bench soak``: the deployed graph for minutes on end, a new random scene every period.

    more-ros bench soak --minutes 30 --json

What runs: the node graph of ``more-ros up`` (config/graph.yaml; sim_node in ``realtime`` mode,
gait_controller_node, vla_node), each its own process, started and supervised with
:mod:`more_ros.deploy.up`'s Supervisor; and the soak driver, a separate process (this module
with ``--driver``) that talks to the graph over DDS only. Every ``--period-s`` the driver
draws a task and a seed of the suite (``--suite``, config/suite_train.yaml by default;
sim_node is given the same file), resets the scene on /sim/reset, reads the scene's
instruction from the /task/status that confirms the reset and sends it on /instruction:
:class:`more_ros.deploy.instruct.Instructor` does the reset, the waiting and the following.
The driver reports to this process as JSON lines on its stdout; everything else (node logs,
progress) goes to stderr, and ONE JSON object goes to stdout at the end.

The figures:

* ``instructions``: instructions sent and acknowledged by every /instruction subscriber.
  ``episodes``: those whose outcome /task/status reported; ``successes`` of them.
  ``episodes_cut``: still running when the next instruction was due (an episode gets
  ``--grace-s`` beyond its period to be decided, so that a 20 s time limit is not always
  cut by a 20 s period; the last one is usually cut by the end of the run);
  ``episodes_lost``: the scene changed under the episode (a restarted sim_node);
  ``driver_errors``: a reset that was not confirmed or an instruction not acknowledged.
  ``foreign_publishers_max``: the most publishers seen, at the start of a period, on /clock,
  /task/status, /more/command or /sim/reset beyond the graph's and the driver's own: another
  graph in the same ROS_DOMAIN_ID, whose resets and clock spoil every figure (then rerun
  with another ``--domain-id``).
* ``falls``: episodes whose outcome reason is ``fell`` (sim_node's own test: base below
  FALL_BASE_HEIGHT_M or tilted more than FALL_TILT_RAD). ``falls_odom``: periods in which
  /odom showed the same test at any time after the reset, including after the outcome
  (the robot stands on until the next reset); both are explained in ``fall_method``.
* ``node_restarts``: unexpected exits of a node, each restarted (after a back-off of
  ``RESTART_BACKOFF_S`` per earlier restart of that node, at most ``RESTART_BACKOFF_MAX_S``);
  ``crashes``: exits with a non-zero code or a signal, whether while running or when the
  bench stopped the node (SIGINT must end a node with code 0); ``exits`` lists both.
* ``rss_mb`` per node {start, end}: VmRSS from /proc/PID/status, sampled every
  ``SAMPLE_PERIOD_S`` once the graph is ready. ``rss_growth_mb``: the last sample minus the
  first sample at least ``WARMUP_S`` after start (``rss_growth_from`` says "warm-up"), or
  minus the first sample when less than another ``WARMUP_S`` follows that one ("first
  sample"). A restarted node's figures are those of its last process, from its own start.
  ``cpu_percent``: each node's CPU time over its sampled span (100 = one core);
  ``driver_cpu_percent``: the driver's own, over its life (the load the bench adds).
* ``command_age_ms_p50`` / ``p99``, method in ``command_age_method``: /more/command
  (std_msgs/Float32MultiArray) carries no stamp of the image it was decided on, so the
  driver pairs each command with the latest image the VLA could have used. From the DDS
  message info of every /more/command, /camera/image_raw and /clock sample it receives
  (source_timestamp: the publisher's wall clock at publish): the command's publish time is
  turned into sim time through /clock (the last /clock sim_node published before it: what
  a use_sim_time node reads as now), the image is the latest one published before the
  command and after the last reset, and the age is that sim time minus the image's header
  stamp. An image published while inference was running is one the VLA could not have
  used, so the figure is a lower bound whenever inference takes longer than the image
  period (it then stays near one image period, 200 ms, however late the command is);
  ``command_interval_ms_*`` below shows such stretches. ``vla_command_age_ms_p50`` / ``p99``:
  vla_node's own measure of the same age, one /more/command_age_ms per command (exact where
  the figure above is a bound: the node knows which image it decided on).
  ``vla_decision_ms_p50`` / ``p99``: the part of that age inside vla_node (image arrival to
  publish, /more/decision_ms: inference, mostly); the rest is the image's transport.
  ``command_delivery_ms_p50`` / ``p99``: command publish to arrival at the driver
  (received_timestamp - source_timestamp), so arrival-based ages are the sum.
  Where the middleware gives no source timestamp, arrival times stand in for it (the
  method says so). ``command_interval_ms_*``: sim time between consecutive commands of one
  scene; ``command_gaps_over_timeout``: how many of those exceeded gait_controller_node's
  command_timeout_s (0.5 s in config/gait.yaml), after which it ramps the robot to a stand.
* ``sim_realtime_factor``: sim seconds per wall second over the run, from /clock.
* ``load_avg``: os.getloadavg() at the end; ``load_avg_1m_mean`` / ``max`` over the samples.

Deadlines everywhere: the driver stops by itself at the end of the run (every wait of its
is bounded by that), this process gives it ``DRIVER_EXIT_S`` more, then stops every process
it started (SIGINT, SIGTERM, SIGKILL, as ``more-ros up`` does; each child also dies with
this process). A driver that dies early is restarted too (``driver_restarts``). Ctrl-C
stops the run early: the JSON still comes, with ``interrupted``, and the exit status is 130.
``--events FILE`` keeps every driver event (one JSON line per period: outcome, ages, ...).
"""
from __future__ import annotations

import argparse
import bisect
import json
import os
import random
import signal
import struct
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import rclpy
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from std_msgs.msg import Float32, Float32MultiArray

from more_ros import topics
from more_ros.bench import report
from more_ros.config import ConfigError, config_path, load_params
from more_ros.control.controller import NODE_NAME as GAIT_NODE
from more_ros.deploy import up
from more_ros.deploy.instruct import EXIT_FAILURE, EXIT_SUCCESS, Instructor, episode_key
from more_ros.nodes.graph import private_domain_id
from sim_bridge.sim import is_fallen
from sim_bridge.suite import Suite

SUITE = "suite_train.yaml"
DRIVER = "soak_driver"
EVENT = "@soak "  # marks the driver's report lines among its log lines
SAMPLE_PERIOD_S = 5.0
WARMUP_S = 60.0
PROGRESS_PERIOD_S = 60.0
READY_SETTLE_S = 5.0  # a restarted node is sampled from this long after its start
RESTART_BACKOFF_S, RESTART_BACKOFF_MAX_S = 1.0, 10.0
DRIVER_EXIT_S = 15.0  # after the end, how long the driver may take to report and exit
ACK_TIMEOUT_S = 5.0
AGE_SETTLE_S = 0.5  # a command is aged once every sample published before it has surely arrived
HISTORY_S = 10.0  # how much /clock and image history the driver keeps
INTERRUPTED = 130


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = ("The node graph (sim_node realtime, gait_controller_node, vla_node) for --minutes,\n"
                          "a random suite scene and its instruction every --period-s from a separate driver\n"
                          "process; falls, restarts, crashes, RSS growth, command age. Progress on stderr.")
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--minutes", type=float, default=30.0, help="length of the run (default 30)")
    parser.add_argument("--period-s", type=float, default=20.0, help="a new instruction this often (default 20)")
    parser.add_argument("--grace-s", type=float, default=3.0,
                        help="how much longer than its period an undecided episode may run (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the driver's task and scene draws")
    parser.add_argument("--suite", default=SUITE, metavar="SUITE_YAML",
                        help=f"the scenes and instructions drawn (default {SUITE}; suite_train_language.yaml "
                             "names every gait and speed)")
    parser.add_argument("--checkpoint", default=None, metavar="PATH", help="MoRE checkpoint for vla_node")
    parser.add_argument("--domain-id", type=int, default=None, metavar="N",
                        help="ROS_DOMAIN_ID of the run (default: $ROS_DOMAIN_ID, else one from the pid)")
    parser.add_argument("--config", default=None, metavar="GRAPH_YAML", help="the graph file (default "
                                                                                 "config/graph.yaml)")
    parser.add_argument("--events", default=None, metavar="JSONL",
                        help="also write the driver's events (each period's outcome, ages, ...) to this file")
    # the driver process (this module, started by the bench itself)
    parser.add_argument("--driver", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, default=None, help=argparse.SUPPRESS)


def run(args) -> int:
    if args.driver:
        return Driver.main(args)
    if args.minutes <= 0 or args.period_s <= 0 or args.grace_s < 0:
        print("more-ros bench soak: error: --minutes and --period-s must be positive, --grace-s not negative",
              file=sys.stderr)
        return 2
    result, code = Soak(args).run()
    if result is not None:
        report(result, args.json)
    return code


def gait_command_timeout_ms() -> float:
    """gait_controller_node's command_timeout_s (config/gait.yaml): a longer gap makes the robot stand."""
    return 1000.0 * float(load_params(config_path("gait.yaml"), GAIT_NODE)["command_timeout_s"])


# ================================================================ the driver (its own process)
def _stamp_ns(raw: bytes) -> int:
    """The leading builtin_interfaces/Time of a serialized message (Clock, Image's header)."""
    order = "<" if raw[1] & 1 else ">"  # CDR encapsulation: 0x0001 little-endian, 0x0000 big-endian
    sec, nanosec = struct.unpack_from(order + "iI", raw, 4)
    return sec * 1_000_000_000 + nanosec


class Timeline:
    """(publish wall ns, value) pairs of one topic, in arrival order, trimmed to HISTORY_S."""

    def __init__(self):
        self.wall: list[int] = []
        self.value: list[int] = []

    def add(self, wall_ns: int, value: int) -> None:
        self.wall.append(wall_ns)
        self.value.append(value)
        if len(self.wall) > 8192 and self.wall[-1] - self.wall[0] > HISTORY_S * 1e9:
            keep = bisect.bisect_left(self.wall, self.wall[-1] - int(HISTORY_S * 1e9))
            del self.wall[:keep], self.value[:keep]

    def last_before(self, wall_ns: int) -> int | None:
        """Index of the last entry published at or before ``wall_ns``."""
        i = bisect.bisect_right(self.wall, wall_ns) - 1
        return i if i >= 0 else None


class Driver:
    """Resets, instructs and measures; one JSON line per event on stdout (see :meth:`emit`)."""

    def __init__(self, context, args):
        self.args = args
        self.end = time.monotonic() + float(args.seconds)
        self.rng = random.Random(args.seed)
        self.suite = Suite.load(args.suite)
        self.tasks = sorted(self.suite.tasks)
        # the Instructor's own options: its reset and follow steps read them
        options = argparse.Namespace(instruction="", task="", seed=0, timeout=args.period_s, json=True,
                                     no_follow=False, domain_id=args.domain_id)
        self.ins = Instructor(context, options, out=sys.stderr, err=sys.stderr)
        node = self.ins.node
        fast = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        # raw: only the stamps are needed, so 500 Hz /clock and the images are not deserialized
        node.create_subscription(Clock, topics.CLOCK, self.on_clock, fast, raw=True)
        node.create_subscription(Image, topics.CAMERA_IMAGE, self.on_image, qos_profile_sensor_data, raw=True)
        node.create_subscription(Float32MultiArray, topics.COMMAND, self.on_command, reliable, raw=True)
        node.create_subscription(Odometry, topics.ODOM, self.on_odom, reliable)
        node.create_subscription(Float32, topics.COMMAND_AGE, lambda m: self.node_ages_ms.append(float(m.data)),
                                 reliable)
        node.create_subscription(Float32, topics.DECISION_TIME, lambda m: self.decision_ms.append(float(m.data)),
                                 reliable)
        self.clock, self.images = Timeline(), Timeline()
        self.resets: list[int] = []  # publish wall ns of each /clock that went back (a reset)
        self.clock_last = None  # (wall ns, sim ns) of the last /clock
        self.sim_ns = self.wall_ns = 0  # sim and wall time covered by /clock, summed over scenes
        self.wall_source = "source_timestamp"
        self.pending: deque = deque()  # commands not aged yet: (publish ns, arrival ns)
        self.ages_ms: list[float] = []
        self.node_ages_ms: list[float] = []  # vla_node's own measure, from /more/command_age_ms
        self.decision_ms: list[float] = []  # the part of it inside vla_node, from /more/decision_ms
        self.delivery_ms: list[float] = []
        self.intervals_ms: list[float] = []  # between consecutive commands of one scene, in sim time
        self.last_command = None  # (scene start wall ns, sim ns) of the last aged command
        self.unpaired = 0  # commands with no image of their scene before them
        self.window_fell_odom = False
        self.window_scene_seen = False  # an /odom of the new scene (sim time restarted) arrived
        self.current: dict | None = None  # the period under way, for a report when stopped early
        # aged as they settle, whatever step the driver is in (the /clock history is short)
        node.create_timer(0.25, self.age_commands)

    # -------------------------------------------------------- subscriptions
    def _wall(self, info) -> int:
        src = int(info.get("source_timestamp") or 0)
        if src:
            return src
        self.wall_source = "received_timestamp"
        return int(info.get("received_timestamp") or time.time_ns())

    def on_clock(self, raw, info) -> None:
        wall, sim = self._wall(info), _stamp_ns(raw)
        last = self.clock_last
        if last is not None:
            if sim < last[1]:
                self.resets.append(wall)
            elif wall > last[0]:
                self.sim_ns += sim - last[1]
                self.wall_ns += wall - last[0]
        self.clock_last = (wall, sim)
        self.clock.add(wall, sim)

    def on_image(self, raw, info) -> None:
        self.images.add(self._wall(info), _stamp_ns(raw))

    def on_command(self, _raw, info) -> None:
        wall = self._wall(info)
        self.pending.append((wall, int(info.get("received_timestamp") or time.time_ns())))

    def on_odom(self, msg) -> None:
        stamp_s = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if not self.window_scene_seen:  # /odom of the scene before the reset may still be on its way
            self.window_scene_seen = stamp_s < 1.0
            if not self.window_scene_seen:
                return
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        if is_fallen(p.z, 1.0 - 2.0 * (q.x * q.x + q.y * q.y)):  # sim_node's own test; up_z from the quaternion
            self.window_fell_odom = True

    # -------------------------------------------------------- command age
    def age_commands(self, final: bool = False) -> None:
        settled = time.time_ns() - int(AGE_SETTLE_S * 1e9)
        while self.pending and (final or self.pending[0][1] <= settled):
            wall, arrived = self.pending.popleft()
            self.delivery_ms.append((arrived - wall) / 1e6)
            c, i = self.clock.last_before(wall), self.images.last_before(wall)
            r = bisect.bisect_right(self.resets, wall) - 1
            scene_from = self.resets[r] if r >= 0 else 0
            if c is None or i is None or self.images.wall[i] < scene_from or self.clock.wall[c] < scene_from:
                self.unpaired += 1
                continue
            age_ns = self.clock.value[c] - self.images.value[i]
            if age_ns < 0:  # cannot happen within one scene; a stale sample
                self.unpaired += 1
                continue
            self.ages_ms.append(age_ns / 1e6)
            if self.last_command is not None and self.last_command[0] == scene_from:
                self.intervals_ms.append((self.clock.value[c] - self.last_command[1]) / 1e6)
            self.last_command = (scene_from, self.clock.value[c])

    # -------------------------------------------------------- reporting
    def emit(self, event: str, **fields) -> None:
        sys.stdout.write(EVENT + json.dumps({"event": event, **fields}) + "\n")  # one write: one line
        sys.stdout.flush()

    def emit_window(self, **fields) -> None:
        self.current = None
        self.age_commands()
        self.emit("period", fell_odom=self.window_fell_odom, ages_ms=[round(a, 2) for a in self.ages_ms],
                  node_ages_ms=[round(a, 2) for a in self.node_ages_ms],
                  decision_ms=[round(a, 2) for a in self.decision_ms],
                  delivery_ms=[round(d, 2) for d in self.delivery_ms],
                  intervals_ms=[round(d, 2) for d in self.intervals_ms], unpaired=self.unpaired,
                  sim_s=self.sim_ns / 1e9, wall_s=self.wall_ns / 1e9, wall_source=self.wall_source, **fields)
        self.ages_ms, self.node_ages_ms, self.decision_ms, self.delivery_ms, self.intervals_ms = [], [], [], [], []
        self.unpaired = 0
        self.sim_ns = self.wall_ns = 0

    # -------------------------------------------------------- the run
    def wait(self, until: float) -> None:
        """Spin (measuring) until the monotonic time ``until`` or the end of the run."""
        self.ins.deadline = min(until, self.end)
        self.ins.spin_until(lambda: False)

    def others(self) -> int:
        """Publishers beyond the graph's own (one each) on the topics the figures come from."""
        node = self.ins.node
        own = {topics.CLOCK: 1, topics.TASK_STATUS: 1, topics.COMMAND: 1, topics.RESET: 1}  # RESET: ours
        return sum(max(0, node.count_publishers(t) - n) for t, n in own.items())

    def ready(self) -> bool:
        ins = self.ins
        ins.deadline = self.end
        pubs = (ins.instruction_pub, ins.reset_pub)
        return ins.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs)
                              and ins.status_sub.get_publisher_count() > 0)

    def episode(self, k: int) -> None:
        """One period: reset, instruct, follow; then wait out the period."""
        ins = self.ins
        task, seed = self.rng.choice(self.tasks), self.rng.choice(self.suite.seeds())
        start = time.monotonic()
        due = start + self.args.period_s
        if len(ins.statuses) > 1000:
            del ins.statuses[:-10]
        ins.args.task, ins.args.seed, ins.args.timeout = task, seed, self.args.period_s
        ins.deadline = min(due, self.end)
        first = len(ins.statuses)
        self.window_fell_odom, self.window_scene_seen = False, False
        base = dict(k=k, task=task, seed=seed, others=self.others())
        self.current = base
        if ins.reset() is not None:
            self.wait(due)
            self.emit_window(outcome="error", reason="reset not confirmed", **base)
            return
        confirm = next(i for i in range(first, len(ins.statuses))
                       if episode_key(ins.statuses[i]) == (task, seed) and ins.statuses[i].get("phase") == "running")
        instruction = ins.statuses[confirm].get("instruction") or ""
        ins.args.instruction = instruction
        ins.instruction_pub.publish(ins.String(data=instruction))
        left = max(0.1, min(ACK_TIMEOUT_S, self.end - time.monotonic()))
        if not ins.instruction_pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
            self.wait(due)
            self.emit_window(outcome="error", reason="instruction not acknowledged", instruction=instruction, **base)
            return
        self.emit("instruction", instruction=instruction, **base)
        self.current = dict(base, instruction=instruction)
        window = self.args.period_s + self.args.grace_s
        ins.args.timeout = window
        ins.deadline = min(start + window, self.end)
        decided = [s for s in ins.statuses[confirm:] if episode_key(s) == (task, seed) and s.get("phase") != "running"]
        code = EXIT_SUCCESS if decided else ins.follow()  # decided before following began: nothing to follow
        outcome = {"outcome": "cut", "reason": "undecided when the next instruction was due"}
        if code in (EXIT_SUCCESS, EXIT_FAILURE):
            status = decided[0] if decided else next(
                s for s in ins.statuses[confirm:] if episode_key(s) == (task, seed) and s.get("phase") != "running")
            outcome = {"outcome": "success" if status.get("success") else "failure",
                       "reason": status.get("reason") or status.get("phase"),
                       "episode_sim_s": float(status.get("time_s", 0.0))}
        elif time.monotonic() < ins.deadline:  # follow gave up early: the scene changed under it
            outcome = {"outcome": "lost", "reason": "the scene changed (a restarted sim_node?)"}
        elif ins.deadline >= self.end:
            outcome["reason"] = "undecided at the end of the run"
        self.wait(due)
        self.emit_window(instruction=instruction, **outcome, **base)

    def loop(self) -> None:
        self.emit("started", seconds=self.args.seconds)
        if not self.ready():
            self.emit("not_ready")
            return
        self.emit("ready")
        k = 0
        while time.monotonic() < self.end:
            self.episode(k)
            k += 1

    @staticmethod
    def main(args) -> int:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=args.domain_id)
        driver = None
        try:
            driver = Driver(context, args)
            driver.loop()
        except (KeyboardInterrupt, ExternalShutdownException):  # stopped early by the bench
            if driver is not None and driver.current is not None:
                driver.age_commands(final=True)
                driver.emit_window(outcome="interrupted", reason="the run was stopped", **driver.current)
        finally:
            if driver is not None:
                driver.ins.close()
            context.try_shutdown()
        return 0


# ================================================================ the bench (supervisor)
def _proc_status_rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return None


def _proc_cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime
    except (OSError, ValueError, IndexError):
        return None


def _percentile(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 2) if values else None


class Process:
    """What the bench keeps of one node: its samples (last process only) and its exits."""

    def __init__(self, child):
        self.child = child
        self.started = 0.0  # monotonic start of its current process
        self.restarts = 0
        self.restart_at: float | None = None
        self.first_rss_mb: float | None = None  # first sample of the first process, for rss_mb.start
        self.samples: list[tuple[float, float, float]] = []  # (monotonic, rss MB, cpu s) of this process


class Soak:
    def __init__(self, args):
        self.args = args
        self.events: list[dict] = []
        self.exits: list[dict] = []
        self.driver_restarts = 0
        self.ready_at: float | None = None
        self.stopped: set[str] = set()
        self.events_file = None
        self.driver_cpu: float | None = None
        self.driver_started = 0.0
        self.driver_dead_since: float | None = None
        self.load: list[float] = []
        self.t0 = time.monotonic()

    # -------------------------------------------------------- the graph
    def build(self):
        domain = self.args.domain_id if self.args.domain_id is not None else private_domain_id()
        options = argparse.Namespace(config=self.args.config, task=None, seed=None, record=None, no_vla=False,
                                     checkpoint=self.args.checkpoint, domain_id=domain)
        graph, children = up.build(options)  # the graph as `more-ros up` would start it
        sim = graph.node(up.SIM, "soak")
        sim.parameters.update(mode="realtime", suite=self.args.suite)  # the scenes the driver draws from
        if not graph.node(up.VLA, "soak").enabled:
            raise up.GraphError(f"{graph.path}: vla_node is not enabled")
        children = [up.Child(spec.name, up.node_command(spec)) for spec in graph.nodes.values() if spec.enabled]
        env = up.child_env(graph, domain, colour=False)
        return domain, children, env

    def driver_child(self, seconds: float):
        argv = [sys.executable, "-m", "more_ros.bench.soak", "--driver", "--seconds", f"{seconds:.3f}",
                "--period-s", str(self.args.period_s), "--grace-s", str(self.args.grace_s),
                "--seed", str(self.args.seed + 1000 * self.driver_restarts), "--domain-id", str(self.domain),
                "--suite", str(self.args.suite)]
        return up.Child(DRIVER, argv)

    def say(self, line: str) -> None:
        print(f"[soak] {line}", file=sys.stderr, flush=True)

    def on_event(self, event: dict) -> None:
        self.events.append(event)
        if event.get("others"):
            self.say(f"another graph shares ROS_DOMAIN_ID {self.domain}: {event['others']} foreign publishers")
        if self.events_file is not None:
            self.events_file.write(json.dumps({"at_s": round(time.monotonic() - self.t0, 2), **event}) + "\n")
            self.events_file.flush()
        kind = event.get("event")
        if kind == "ready" and self.ready_at is None:
            self.ready_at = time.monotonic()
            self.say(f"graph ready after {self.ready_at - self.t0:.1f} s")
        elif kind == "instruction":
            self.say(f"#{event['k']} {event['task']} seed {event['seed']}: {event['instruction']!r}")
        elif kind == "period":
            self.say(f"#{event['k']} {event['outcome']}: {event.get('reason')}"
                     + (" (odom: fell)" if event.get("fell_odom") else ""))
        elif kind == "not_ready":
            self.say("the graph never became ready (no /instruction or /sim/reset subscriber, no /task/status)")

    # -------------------------------------------------------- sampling
    def sample(self, now: float) -> None:
        self.load.append(os.getloadavg()[0])
        cpu_s = _proc_cpu_s(self.driver.proc.pid) if self.driver.alive() else None
        if cpu_s is not None and now > self.driver_started:
            self.driver_cpu = round(100.0 * cpu_s / (now - self.driver_started), 1)
        if self.ready_at is None:
            return
        for p in self.nodes:
            if not p.child.alive() or now - p.started < READY_SETTLE_S:
                continue
            rss, cpu = _proc_status_rss_mb(p.child.proc.pid), _proc_cpu_s(p.child.proc.pid)
            if rss is None or cpu is None:
                continue
            p.samples.append((now, rss, cpu))
            if p.first_rss_mb is None:
                p.first_rss_mb = rss

    def progress(self, now: float) -> None:
        periods = [e for e in self.events if e.get("event") == "period"]
        done = [e for e in periods if e["outcome"] in ("success", "failure")]
        rss = ", ".join(f"{p.child.name} {p.samples[-1][1]:.0f}" for p in self.nodes if p.samples)
        self.say(f"{(now - self.t0) / 60:.1f}/{self.args.minutes:g} min: {self.count('instruction')} instructions, "
                 f"{len(done)} episodes ({sum(e['outcome'] == 'success' for e in done)} successes, "
                 f"{sum(e.get('reason') == 'fell' for e in done)} falls), "
                 f"{sum(p.restarts for p in self.nodes)} restarts; RSS MB {rss or '-'}; "
                 f"load {os.getloadavg()[0]:.2f}")

    def count(self, kind: str) -> int:
        return sum(e.get("event") == kind for e in self.events)

    # -------------------------------------------------------- the run
    def run(self) -> tuple[dict | None, int]:
        try:
            self.domain, children, env = self.build()
        except (up.GraphError, ConfigError) as exc:
            print(f"more-ros bench soak: error: {exc}", file=sys.stderr)
            return None, 2
        soak = self

        class Supervisor(up.Supervisor):
            def emit(self, name, line):  # the driver's report lines are events, the rest is log
                if name == DRIVER and line.startswith(EVENT):
                    try:
                        soak.on_event(json.loads(line[len(EVENT):]))
                        return
                    except ValueError:
                        pass
                super().emit(name, line)

        self.nodes = [Process(c) for c in children]
        self.driver = self.driver_child(60.0 * self.args.minutes)
        self.sup = Supervisor(children + [self.driver], env, out=sys.stderr)
        self.say(f"{self.args.minutes:g} min, a new instruction every {self.args.period_s:g} s "
                 f"(ROS_DOMAIN_ID {self.domain})")
        if self.args.events:
            self.events_file = open(self.args.events, "w")
        self.sup.open()
        interrupted = False
        try:
            interrupted = self.supervise()
            self.finish()
        finally:
            self.sup.close()
            if self.events_file is not None:
                self.events_file.close()
        for p in self.nodes:
            code = p.child.proc.returncode
            if p.child.name in self.stopped and code != 0:
                self.exits.append({"node": p.child.name, "at_s": round(time.monotonic() - self.t0, 1),
                                   "exit": up.describe_exit(code), "when": "stopped by the bench"})
        result = self.result(interrupted)
        return result, INTERRUPTED if interrupted else 0

    def supervise(self) -> bool:
        """Start, watch, restart; True when interrupted by a signal."""
        end = self.t0 + 60.0 * self.args.minutes
        for p in self.nodes:
            self.sup.start(p.child)
            p.started = time.monotonic()
        self.sup.start(self.driver)
        self.driver_started = time.monotonic()
        next_sample = time.monotonic() + SAMPLE_PERIOD_S
        next_progress = self.t0 + PROGRESS_PERIOD_S
        while True:
            now = time.monotonic()
            if self.sup.signals:
                self.say(f"{signal.Signals(self.sup.signals[0]).name}: stopping early")
                return True
            if now >= end + DRIVER_EXIT_S or (now >= end and not self.driver.alive()):
                return False
            for p in self.nodes:
                if p.restart_at is None and not p.child.alive():
                    self.sup.drain()
                    code = p.child.proc.returncode
                    self.exits.append({"node": p.child.name, "at_s": round(now - self.t0, 1),
                                       "exit": up.describe_exit(code), "when": "while running"})
                    p.restart_at = now + min(RESTART_BACKOFF_MAX_S, RESTART_BACKOFF_S * (1 + p.restarts))
                    self.say(f"{p.child.name} exited with {up.describe_exit(code)}; restarting it")
                if p.restart_at is not None and now >= p.restart_at and now < end:
                    p.restart_at = None
                    p.restarts += 1
                    p.samples = []
                    try:
                        self.sup.restart(p.child)
                    except OSError as exc:  # tried again after the next back-off
                        self.say(f"cannot restart {p.child.name}: {exc}")
                    p.started = time.monotonic()
            if self.driver.alive():
                self.driver_dead_since = None
            elif self.driver_dead_since is None:
                self.driver_dead_since = now
            backoff = min(RESTART_BACKOFF_MAX_S, RESTART_BACKOFF_S * (1 + self.driver_restarts))
            if self.driver_dead_since is not None and now - self.driver_dead_since >= backoff and now < end - 1.0:
                self.sup.drain()
                self.driver_restarts += 1
                self.say(f"the driver exited with {up.describe_exit(self.driver.proc.returncode)} before the end; "
                         "restarting it")
                self.driver.argv = self.driver_child(end - now).argv  # the time left, a fresh seed
                self.sup.restart(self.driver)
                self.driver_started = time.monotonic()
            if now >= next_sample:
                self.sample(now)
                next_sample += SAMPLE_PERIOD_S
            if now >= next_progress:
                self.progress(now)
                next_progress += PROGRESS_PERIOD_S
            self.sup.pump(0.2)

    def finish(self) -> None:
        now = time.monotonic()
        self.sample(now)  # the end sample, before anything is stopped
        self.duration_s = now - self.t0
        self.load_end = os.getloadavg()
        if self.driver.alive():  # first the driver, so that it reports what it has
            self.driver.signal(signal.SIGINT)
            deadline = time.monotonic() + 3.0
            while self.driver.alive() and time.monotonic() < deadline:
                self.sup.pump(0.1)
        self.stopped = {p.child.name for p in self.nodes if p.child.alive()}  # the others' exits are counted
        self.say("stopping the graph")
        self.sup.stop()

    # -------------------------------------------------------- the JSON
    def result(self, interrupted: bool) -> dict:
        periods = [e for e in self.events if e.get("event") == "period"]
        done = [e for e in periods if e["outcome"] in ("success", "failure")]
        ages = [a for e in periods for a in e.get("ages_ms", [])]
        node_ages = [a for e in periods for a in e.get("node_ages_ms", [])]
        decisions = [a for e in periods for a in e.get("decision_ms", [])]
        delivery = [d for e in periods for d in e.get("delivery_ms", [])]
        intervals = [d for e in periods for d in e.get("intervals_ms", [])]
        sim_s, wall_s = sum(e.get("sim_s", 0.0) for e in periods), sum(e.get("wall_s", 0.0) for e in periods)
        source = "received_timestamp" if any(e.get("wall_source") == "received_timestamp" for e in periods) \
            else "source_timestamp"
        rss_mb, growth, growth_from, cpu = {}, {}, {}, {}
        for p in self.nodes:
            name, s = p.child.name, p.samples
            rss_mb[name] = {"start": round(p.first_rss_mb, 1) if p.first_rss_mb is not None else None,
                            "end": round(s[-1][1], 1) if s else None}
            warm = next((x for x in s if x[0] - p.started >= WARMUP_S), None)
            if warm is not None and s[-1][0] - warm[0] < WARMUP_S:  # too little after it to say anything
                warm = None
            base = warm or (s[0] if s else None)
            growth[name] = round(s[-1][1] - base[1], 1) if s else None
            growth_from[name] = "warm-up" if warm is not None else "first sample"
            cpu[name] = round(100.0 * (s[-1][2] - s[0][2]) / (s[-1][0] - s[0][0]), 1) \
                if len(s) > 1 and s[-1][0] > s[0][0] else None
        timeout_ms = gait_command_timeout_ms()
        return {
            "minutes": round(self.duration_s / 60.0, 2),
            "period_s": self.args.period_s,
            "suite": str(self.args.suite),
            "instructions": self.count("instruction"),
            "episodes": len(done),
            "successes": sum(e["outcome"] == "success" for e in done),
            "episodes_cut": sum(e["outcome"] == "cut" for e in periods),
            "episodes_lost": sum(e["outcome"] == "lost" for e in periods),
            "driver_errors": sum(e["outcome"] == "error" for e in periods),
            "foreign_publishers_max": max((e.get("others", 0) for e in periods), default=0),
            "falls": sum(e.get("reason") == "fell" for e in done),
            "falls_odom": sum(bool(e.get("fell_odom")) for e in periods),
            "fall_method": ("falls: episodes whose /task/status outcome reason is 'fell' (sim_node: base below "
                            "FALL_BASE_HEIGHT_M or tilt over FALL_TILT_RAD); falls_odom: periods in which /odom "
                            "met the same test at any time after the reset, outcome or not"),
            "node_restarts": sum(p.restarts for p in self.nodes),
            "crashes": sum(1 for x in self.exits if x["exit"] != "code 0"),
            "exits": self.exits,
            "driver_restarts": self.driver_restarts,
            "rss_mb": rss_mb,
            "rss_growth_mb": growth,
            "rss_growth_from": growth_from,
            "cpu_percent": cpu,
            "driver_cpu_percent": self.driver_cpu,
            "command_age_ms_p50": _percentile(ages, 50),
            "command_age_ms_p99": _percentile(ages, 99),
            "command_age_ms_max": round(max(ages), 2) if ages else None,
            "commands_aged": len(ages),
            "commands_unpaired": sum(e.get("unpaired", 0) for e in periods),
            "command_age_method": (
                f"/more/command carries no image stamp: per command, sim time at its publish (DDS {source} "
                "mapped to sim time through the last /clock published before it) minus the header stamp of "
                "the latest /camera/image_raw published before it and after the last reset; a lower bound "
                "when inference outlasts an image period"),
            "vla_command_age_ms_p50": _percentile(node_ages, 50),
            "vla_command_age_ms_p99": _percentile(node_ages, 99),
            "vla_command_age_ms_max": round(max(node_ages), 2) if node_ages else None,
            "vla_commands_aged": len(node_ages),
            # the part of the age inside vla_node (arrival to publish; the rest is the image's transport)
            "vla_decision_ms_p50": _percentile(decisions, 50),
            "vla_decision_ms_p99": _percentile(decisions, 99),
            "vla_command_age_method": ("vla_node's own measure (/more/command_age_ms): per command, its node clock "
                                       "at the image's arrival minus the image's header stamp, plus the steady "
                                       "time from arrival to publish"),
            "command_delivery_ms_p50": _percentile(delivery, 50),
            "command_delivery_ms_p99": _percentile(delivery, 99),
            "command_interval_ms_p50": _percentile(intervals, 50),
            "command_interval_ms_p99": _percentile(intervals, 99),
            "command_interval_ms_max": round(max(intervals), 2) if intervals else None,
            "command_gaps_over_timeout": sum(d > timeout_ms for d in intervals),
            "sim_realtime_factor": round(sim_s / wall_s, 3) if wall_s > 0 else None,
            "ready_s": round(self.ready_at - self.t0, 1) if self.ready_at is not None else None,
            "load_avg": [round(x, 2) for x in self.load_end],
            "load_avg_1m_mean": round(sum(self.load) / len(self.load), 2) if self.load else None,
            "load_avg_1m_max": round(max(self.load), 2) if self.load else None,
            "cpu_count": os.cpu_count(),
            "interrupted": interrupted,
        }


if __name__ == "__main__":  # the driver: `python -m more_ros.bench.soak --driver ...` (the bench starts it)
    _parser = argparse.ArgumentParser(prog="more_ros.bench.soak")
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
