"""The node graph in one process: the harness that evaluation, collection and benchmarks share.

Lockstep runs put every node in one single-threaded executor of one rclpy
context (``node_main.make_executor``: rclpy's EventsExecutor unless
MORE_ROS_EXECUTOR says otherwise): the nodes still talk over DDS exactly as
separate processes would, and one thread is the fast way here (a
``MultiThreadedExecutor`` was measured about 1000x slower for the 500 Hz
lockstep loop, the EventsExecutor 1.6-1.9x faster than the SingleThreadedExecutor).

    with InProcessGraph.start() as graph:               # own context, private DDS domain
        sim = graph.add(SimNode(context=graph.context, parameter_overrides=params(mode="lockstep")))
        ...
        graph.wait_linked([(sim.pub_joints, 1), (sim.pub_image, 1)])
        graph.spin_until(lambda: monitor.decided, timeout_s=300)

:class:`GaitGraph` is the smallest closed loop (sim_node + gait_controller_node
+ a command publisher), for the gait benchmark and the node tests.
"""
from __future__ import annotations

import os
import time

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float32MultiArray

from more_ros import msgs, topics
from more_ros.node_main import make_executor
from more_ros.nodes.gait_controller_node import RELIABLE, GaitControllerNode
from sim_bridge.sim_node import SimNode

DISCOVERY_TIMEOUT_S = 30.0


def params(**values) -> list[Parameter]:
    """Keyword arguments as rclpy parameter overrides."""
    return [Parameter(k, value=v) for k, v in values.items()]


def private_domain_id() -> int:
    """The DDS domain for a graph of this process: $ROS_DOMAIN_ID if set, else one drawn from the pid.

    A domain of its own keeps other ROS processes on this machine (and other collection or
    evaluation workers) from cross-talking into the run.
    """
    env = os.environ.get("ROS_DOMAIN_ID")
    return int(env) if env else 101 + os.getpid() % 100


class InProcessGraph:
    """Nodes in one executor; waits on conditions (discovery, an episode's end), never on the clock."""

    def __init__(self, context, owns_context: bool = False):
        self.context = context
        self.owns_context = owns_context
        self.nodes: list[Node] = []
        self.executor = make_executor(context)

    @classmethod
    def start(cls, domain_id: int | None = None) -> "InProcessGraph":
        """A graph on a fresh rclpy context (``domain_id`` None: :func:`private_domain_id`)."""
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=private_domain_id() if domain_id is None else int(domain_id))
        return cls(context, owns_context=True)

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str) -> Node:
        """A bare node of the graph (for the run's own publishers and subscriptions)."""
        return self.add(Node(name, context=self.context))

    def spin_until(self, predicate, timeout_s: float, period_s: float = 0.01) -> bool:
        """Spin until ``predicate()`` holds; False if ``timeout_s`` of wall time passed first."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=period_s)
        return True

    def spin_for(self, seconds: float, period_s: float = 0.005) -> None:
        """Spin for ``seconds`` of wall time (to let in-flight messages arrive)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=period_s)

    def wait_linked(self, endpoints, timeout_s: float = DISCOVERY_TIMEOUT_S) -> None:
        """Spin until each publisher of ``[(publisher, n), ...]`` has at least n subscribers.

        Runs start only once every link is matched, so no message is lost to DDS discovery.
        """
        def linked():
            return all(pub.get_subscription_count() >= n for pub, n in endpoints)

        if not self.spin_until(linked, timeout_s, period_s=0.01):
            missing = [pub.topic_name for pub, n in endpoints if pub.get_subscription_count() < n]
            raise RuntimeError(f"node graph incomplete after {timeout_s:g} s: too few subscribers on {missing}")

    def close(self) -> None:
        self.executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()
        self.nodes.clear()
        if self.owns_context:
            self.context.try_shutdown()

    def __enter__(self) -> "InProcessGraph":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class GaitGraph(InProcessGraph):
    """sim_node (lockstep) + gait_controller_node + a /more/command publisher.

    ``command_fn()`` gives the command the publisher sends every ``command_period_s``
    of wall time (None: send nothing). The controller runs on sim time
    (use_sim_time, from sim_node's /clock), so command staleness is judged in
    sim seconds; the publisher's wall timer keeps commands fresh up to a graph
    speed of command_timeout_s / command_period_s (25x real time).
    """

    def __init__(self, context, command_fn, command_period_s: float = 0.02, sim_overrides=None,
                 gait_overrides=None):
        super().__init__(context)
        sim_params = {"mode": "lockstep", "image_width": 64, "image_height": 64, **(sim_overrides or {})}
        self.sim_node = self.add(SimNode(context=context, parameter_overrides=params(**sim_params)))
        self.gait_node = self.add(GaitControllerNode(
            context=context, parameter_overrides=params(use_sim_time=True, **(gait_overrides or {}))))
        self.commander = commander = self.node("gait_commander")
        self.command_fn = command_fn
        self.command_pub = commander.create_publisher(Float32MultiArray, topics.COMMAND, RELIABLE)
        commander.create_timer(command_period_s, self._publish_command)

    @property
    def sim(self):
        return self.sim_node.sim

    def _publish_command(self) -> None:
        command = self.command_fn()
        if command is not None:
            self.command_pub.publish(msgs.command_to_multiarray(command))

    def begin(self, timeout_s: float = 10.0) -> None:
        """Wait until the nodes see each other, then reset the sim so tick 0 reaches the controller."""
        self.wait_linked([(self.sim_node.pub_joints, 1), (self.gait_node.pub, 1), (self.command_pub, 1)],
                         timeout_s)
        self.sim_node.reset(None, 0)

    def spin_sim(self, sim_seconds: float, wall_limit_s: float = 60.0) -> float:
        """Spin until ``sim_seconds`` more sim time passed; returns the wall seconds it took."""
        end = self.sim.time_s + sim_seconds
        start = time.monotonic()
        self.spin_until(lambda: self.sim.time_s >= end - 1e-9, wall_limit_s, period_s=0.05)
        return time.monotonic() - start
