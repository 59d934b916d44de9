"""``more-ros instruct "TEXT"``: give the running graph an instruction and follow its episode.

The ``ros2 topic pub /instruction`` equivalent for machines without the ROS 2 CLI. In order:

1. waits (on the DDS graph, not a fixed sleep) until /instruction has a subscriber
   (vla_node), and with ``--task`` until /sim/reset has one (sim_node);
2. with ``--task T [--seed S]``: publishes {"task": T, "seed": S} on /sim/reset and waits
   until /task/status shows that scene running; without: waits for a status and refuses an
   episode that is already decided (in real time a scene's clock runs from the reset on);
3. publishes the instruction (std_msgs/String) and waits until every subscriber acked it;
4. follows /task/status (JSON): a line per phase change, then the outcome, decided by the
   first status whose phase is not "running".

Exit status: 0 success, 1 failure, 2 no outcome (timeout, nobody listening, the scene
already decided or changed by someone else), 130 interrupted.
QoS as the nodes use it (sim_bridge/sim_node.py): /task/status and /sim/reset reliable,
/instruction reliable + transient-local like sim_node's own instruction publisher, which a
volatile subscriber such as vla_node's matches as well.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from more_ros import msgs, topics

EXIT_SUCCESS, EXIT_FAILURE, EXIT_NO_OUTCOME, EXIT_INTERRUPTED = 0, 1, 2, 130
DEFAULT_TIMEOUT_S = 60.0

EPILOG = """\
example (with `more-ros up` running):
  more-ros instruct "go to the yellow cylinder" --task go_to --seed 100000 --timeout 120
  more-ros instruct "crawl under the bar" --no-follow
  more-ros instruct "walk over to the red ball" --json | jq .success

The --timeout covers everything: discovery, the reset and the episode.
Exit status: 0 success, 1 failure, 2 no outcome (timeout, no subscriber, scene already
decided or reset by someone else), 130 interrupted.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Publish an instruction on /instruction (optionally after resetting the scene) and\n"
                          "follow /task/status until the episode is decided.")
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("instruction", help="the instruction text, e.g. \"go to the red ball\"")
    parser.add_argument("--task", default=None,
                        help="first reset sim_node to this task scene (go_to, go_avoid, go_through, crawl, "
                             "distinguish, unload; '' = the empty arena)")
    parser.add_argument("--seed", type=int, default=None, help="the reset's scene seed (needs --task; default 0)")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="SECONDS",
                        help=f"wall-clock limit for the whole run (default {DEFAULT_TIMEOUT_S:g})")
    parser.add_argument("--json", action="store_true", help="print only the final /task/status JSON")
    parser.add_argument("--no-follow", action="store_true", help="publish and exit, without following the episode")
    parser.add_argument("--domain-id", type=int, default=None, metavar="N",
                        help="ROS_DOMAIN_ID to join (default: the environment's)")


def episode_key(status: dict) -> tuple[str, int]:
    """(task, seed) of a status that on_status accepted ("" for the flat arena)."""
    task, seed = msgs.task_and_seed(status, "status")
    return task or "", seed


def _task_text(task) -> str:
    return task or "''"  # the empty arena, as a shell would need it


def _phase_line(status: dict) -> str:
    reason = f": {status['reason']}" if status.get("reason") else ""
    return f"[{float(status.get('time_s', 0.0)):7.2f} s] {status.get('phase')}{reason}"


class Instructor:
    """One instruction: the node, its endpoints, and the steps of the module docstring."""

    def __init__(self, context, args, out=sys.stdout, err=sys.stderr):
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.args, self.out, self.err, self.String = args, out, err, String
        self.deadline = time.monotonic() + float(args.timeout)
        self.started = time.monotonic()
        self.node = Node(f"more_ros_instruct_{os.getpid()}", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.statuses: list[dict] = []
        self.resetting = args.task is not None
        self.following = not args.no_follow
        self.status_sub = None
        if self.following or self.resetting:
            self.status_sub = self.node.create_subscription(String, topics.TASK_STATUS, self.on_status, reliable)
        self.instruction_pub = self.node.create_publisher(String, topics.INSTRUCTION, latched)
        self.reset_pub = self.node.create_publisher(String, topics.RESET, reliable) if self.resetting else None
        domain = os.environ.get("ROS_DOMAIN_ID", "0") if args.domain_id is None else args.domain_id
        self.where = f"ROS_DOMAIN_ID {domain}"

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()

    # -------------------------------------------------------- plumbing
    def on_status(self, msg) -> None:
        try:  # the readers the nodes use: a status a node would refuse is not followed either
            status = msgs.json_object(msg, "status")
            msgs.task_and_seed(status, "status")
        except msgs.MessageError:
            return
        if "phase" in status:
            self.statuses.append(status)

    def spin_until(self, predicate) -> bool:
        """Spin until ``predicate()`` holds; False once the --timeout deadline passed."""
        while not predicate():
            left = self.deadline - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(0.1, left))
        return True

    def say(self, line: str) -> None:
        if not self.args.json:
            print(line, file=self.out, flush=True)

    def fail(self, line: str, code: int = EXIT_NO_OUTCOME) -> int:
        print(f"more-ros instruct: {line}", file=self.err, flush=True)
        return code

    def finish(self, code: int) -> int:
        if self.args.json:
            print(json.dumps(self.statuses[-1] if self.statuses else {}), file=self.out, flush=True)
        return code

    # -------------------------------------------------------- steps
    def run(self) -> int:
        code = self._run()
        return self.finish(code)

    def _run(self) -> int:
        timeout = f"{float(self.args.timeout):g} s"
        needed = [self.instruction_pub] + ([self.reset_pub] if self.reset_pub else [])
        if not self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in needed)):
            missing = [p.topic_name for p in needed if p.get_subscription_count() == 0]
            return self.fail(f"no subscriber on {', '.join(missing)} within {timeout}: is `more-ros up` running "
                             f"(with vla_node), in {self.where}?")
        if self.status_sub is not None and not self.spin_until(lambda: self.status_sub.get_publisher_count() > 0):
            return self.fail(f"nobody publishes {topics.TASK_STATUS} (sim_node) within {timeout} in {self.where}")
        if self.resetting:
            code = self.reset()
            if code is not None:
                return code
        elif self.following:
            if not self.spin_until(lambda: self.statuses):
                return self.fail(f"no {topics.TASK_STATUS} within {timeout}")
            current = self.statuses[-1]
            if current.get("phase") != "running":
                return self.fail(f"the scene's episode is already over ({current.get('phase')}: "
                                 f"{current.get('reason')}); start a fresh one with --task "
                                 f"{_task_text(current.get('task'))} --seed {current.get('seed', 0)}")
        self.instruction_pub.publish(self.String(data=self.args.instruction))
        left = max(0.1, self.deadline - time.monotonic())
        acked = self.instruction_pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        subscribers = self.instruction_pub.get_subscription_count()
        if not acked:
            return self.fail(f"{topics.INSTRUCTION}: not every subscriber acknowledged the instruction in time")
        self.say(f"instruction {self.args.instruction!r} -> {topics.INSTRUCTION} ({subscribers} subscriber"
                 f"{'s' if subscribers != 1 else ''})")
        if not self.following:
            return EXIT_SUCCESS
        return self.follow()

    def reset(self) -> int | None:
        task, seed = self.args.task, int(self.args.seed or 0)
        first = len(self.statuses)
        self.reset_pub.publish(self.String(data=json.dumps({"task": task, "seed": seed})))

        # Statuses from one publisher arrive in order, so the first running status of the requested
        # scene after this point belongs to the new episode, except when the scene was already that
        # one and running: then it may predate the reset by a moment, which is harmless (the reset
        # is on its way; the outcome still comes from a later status).
        def confirmed():
            return any(episode_key(s) == (task, seed) and s.get("phase") == "running" for s in self.statuses[first:])

        if not self.spin_until(confirmed):
            return self.fail(f"sim_node did not confirm the reset to task {_task_text(task)} seed {seed} within "
                             f"{float(self.args.timeout):g} s (an unknown task? sim_node's log says why)")
        status = next(s for s in self.statuses[first:]
                      if episode_key(s) == (task, seed) and s.get("phase") == "running")
        self.say(f"reset: task {_task_text(task)} seed {seed}" +
                 (f" (the scene's own instruction: {status['instruction']!r})" if status.get("instruction") else ""))
        return None

    def follow(self) -> int:
        current = self.statuses[-1]
        episode, phase = episode_key(current), current.get("phase")
        self.say(_phase_line(current))
        seen = len(self.statuses)
        while True:
            if not self.spin_until(lambda: len(self.statuses) > seen):
                return self.fail(f"no outcome within {float(self.args.timeout):g} s (last: phase {phase} at "
                                 f"{float(self.statuses[-1].get('time_s', 0.0)):.1f} s sim time)")
            for status in self.statuses[seen:]:
                seen += 1
                if episode_key(status) != episode:
                    return self.fail(f"the scene changed to task {status.get('task')} seed {status.get('seed')} "
                                     f"before the episode was decided (someone else reset it)")
                if status.get("phase") == phase:
                    continue
                phase = status.get("phase")
                self.say(_phase_line(status))
                if phase != "running":
                    success = bool(status.get("success")) or phase == "success"
                    wall = time.monotonic() - self.started
                    self.say(f"result: {'SUCCESS' if success else 'FAILURE'} ({status.get('reason') or phase}) "
                             f"after {float(status.get('time_s', 0.0)):.1f} s sim time, {wall:.1f} s wall time: "
                             f"{self.args.instruction!r}")
                    return EXIT_SUCCESS if success else EXIT_FAILURE


def run(args) -> int:
    if args.seed is not None and args.task is None:
        print("more-ros instruct: error: --seed needs --task (a reset names both)", file=sys.stderr)
        return EXIT_NO_OUTCOME
    if args.timeout <= 0:
        print("more-ros instruct: error: --timeout must be positive", file=sys.stderr)
        return EXIT_NO_OUTCOME
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=args.domain_id)
    instructor = None
    try:
        instructor = Instructor(context, args)
        return instructor.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        print("more-ros instruct: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if instructor is not None:
            instructor.close()
        context.try_shutdown()
