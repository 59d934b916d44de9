"""gait_controller_node over real DDS, in one in-process executor (either kind that node_main makes)."""
import math
import time

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray

from more_ros import command as cmd
from more_ros import go2, topics
from more_ros.config import config_path, load_params
from more_ros.control.controller import NODE_NAME
from more_ros.node_main import EXECUTOR_ENV, EXECUTORS, executor_kind
from more_ros.nodes.gait_controller_node import PARAMETERS, RELIABLE, GaitControllerNode
from more_ros.nodes.graph import GaitGraph


def test_declared_parameters_match_the_config_file(ros_context):
    node = GaitControllerNode(context=ros_context)
    section = load_params(config_path("gait.yaml"), NODE_NAME)
    for name, value in section.items():
        assert node.get_parameter(name).value == pytest.approx(value), name
    assert set(section) <= set(PARAMETERS)
    node.destroy_node()


@pytest.mark.parametrize("executor", EXECUTORS)
def test_walks_to_a_goal_through_the_nodes(ros_context, executor, monkeypatch):
    monkeypatch.setenv(EXECUTOR_ENV, executor)
    goal = np.array([2.0, 0.8])
    pose = {}

    def steer():
        if "xy" not in pose:
            return cmd.make_command(T=1.0)
        to_goal = goal - pose["xy"]
        heading_error = math.atan2(to_goal[1], to_goal[0]) - pose["yaw"]
        heading_error = (heading_error + math.pi) % (2 * math.pi) - math.pi
        if np.linalg.norm(to_goal) < 0.2:
            return cmd.make_command(T=1.0)
        return cmd.make_command(vx=0.6 if abs(heading_error) < 0.6 else 0.1,
                                wz=float(np.clip(2.0 * heading_error, -1.0, 1.0)))

    graph = GaitGraph(ros_context, steer)
    assert ("Events" in type(graph.executor).__name__) == (executor == "events")

    def on_odom(msg):
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        pose["xy"] = np.array([p.x, p.y])
        pose["yaw"] = math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y * o.y + o.z * o.z))

    graph.commander.create_subscription(Odometry, topics.ODOM, on_odom, RELIABLE)
    try:
        graph.begin()
        start = graph.sim.base_position()[:2].copy()
        graph.spin_sim(4.5, wall_limit_s=90.0)
        end = graph.sim.base_position()[:2]
        assert not graph.sim.fallen
        assert graph.sim.time_s > 4.0, "the lockstep loop stalled"
        progress = np.linalg.norm(goal - start) - np.linalg.norm(goal - end)
        assert progress >= 1.0
    finally:
        graph.close()


def test_an_unknown_executor_is_refused_by_name(monkeypatch):
    monkeypatch.setenv(EXECUTOR_ENV, "multi")
    with pytest.raises(ValueError, match="MORE_ROS_EXECUTOR='multi'"):
        executor_kind()
    monkeypatch.setenv(EXECUTOR_ENV, "")
    assert executor_kind() == "events"


def test_stale_command_stops_and_invalid_commands_are_dropped(ros_context):
    walk = cmd.make_command(vx=0.5)
    graph = GaitGraph(ros_context, lambda: walk if graph.sim.time_s < 2.0 else None)
    bad_pub = graph.commander.create_publisher(Float32MultiArray, topics.COMMAND, RELIABLE)
    try:
        graph.begin()
        graph.spin_sim(1.5, wall_limit_s=60.0)
        for bad in ([1.0] * 5, [float("nan")] * 12, [float("inf")] + [0.0] * 11):
            m = Float32MultiArray()
            m.data = bad
            bad_pub.publish(m)
        graph.spin_sim(0.3, wall_limit_s=30.0)
        ctl = graph.gait_node.ctl
        assert graph.gait_node.dropped_commands == 3
        assert np.allclose(ctl.command, walk, atol=1e-6)  # the last valid command stays in force
        assert ctl.mode == "walk" and graph.sim_node.sim.base_linear_velocity_body()[0] > 0.2
        # no command after sim t = 2 s: stale after command_timeout_s, then it stands
        graph.spin_sim(2.5, wall_limit_s=60.0)
        assert ctl.mode == "stand"
        assert abs(graph.sim.base_linear_velocity_body()[0]) < 0.1
        assert not graph.sim.fallen
    finally:
        graph.close()


class Prober(Node):
    def __init__(self, context):
        super().__init__("gait_prober", context=context)
        self.pub = self.create_publisher(JointState, topics.JOINT_STATES, RELIABLE)
        self.torques = []
        self.create_subscription(JointState, topics.JOINT_TORQUES, self.torques.append, RELIABLE)

    def state(self, sec, position, velocity, names=go2.JOINT_NAMES):
        m = JointState()
        m.header.stamp.sec = sec
        m.name = list(names)
        m.position, m.velocity = list(position), list(velocity)
        self.pub.publish(m)


def spin_until(executor, predicate, wall_s=10.0):
    deadline = time.monotonic() + wall_s
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.01)
    return predicate()


def _probe(ros_context, gait):
    """A Prober and ``gait`` in one executor, once they hear each other."""
    prober = Prober(ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(gait)
    executor.add_node(prober)
    assert spin_until(executor, lambda: prober.pub.get_subscription_count() > 0
                      and gait.pub.get_subscription_count() > 0)
    return prober, executor


def test_bad_or_missing_joint_states_put_the_legs_in_damping(ros_context):
    gait = GaitControllerNode(context=ros_context,
                              parameter_overrides=[Parameter("joint_state_timeout_s", value=0.1)])
    prober, executor = _probe(ros_context, gait)
    # a good state is answered with the state's stamp and the joint names
    prober.state(1, go2.HOME_POSE, np.zeros(12))
    assert spin_until(executor, lambda: len(prober.torques) >= 1)
    first = prober.torques[0]
    assert first.header.stamp.sec == 1 and list(first.name) == list(go2.JOINT_NAMES)
    # malformed states (NaN, wrong length, unknown names) are still answered: damping torques
    velocity = np.full(12, 1.0)
    prober.state(2, [float("nan")] * 12, velocity)
    prober.state(3, go2.HOME_POSE[:6], velocity[:6])
    prober.state(4, go2.HOME_POSE, velocity, names=[f"j{i}" for i in range(12)])
    assert spin_until(executor, lambda: {m.header.stamp.sec for m in prober.torques} >= {2, 3, 4})
    for m in prober.torques[1:4]:
        effort = np.array(m.effort)
        assert np.all(np.isfinite(effort)) and np.all(effort <= 0.0)  # -kd * dq with dq >= 0
    assert np.allclose(prober.torques[1].effort, -gait.ctl.params.damping_kd * velocity)
    # then silence: the watchdog sends zero torque (limp legs) until states come back
    count = len(prober.torques)
    assert spin_until(executor, lambda: len(prober.torques) > count + 2, wall_s=5.0)
    assert all(not any(m.effort) for m in prober.torques[count:])
    executor.shutdown()
    gait.destroy_node()
    prober.destroy_node()


def test_under_sim_time_the_watchdog_waits_for_the_sims_clock(ros_context):
    """A lockstep sim waits for the answer; a wall-clock pause (a busy executor) is no dead stream.
    Only sim time passing without joint states puts the legs in damping."""
    from rosgraph_msgs.msg import Clock

    gait = GaitControllerNode(context=ros_context, parameter_overrides=[
        Parameter("use_sim_time", value=True), Parameter("joint_state_timeout_s", value=0.1)])
    prober, executor = _probe(ros_context, gait)
    clock_pub = prober.create_publisher(Clock, "/clock", RELIABLE)
    assert spin_until(executor, lambda: clock_pub.get_subscription_count() > 0)

    def set_clock(sec):
        m = Clock()
        m.clock.sec = sec
        clock_pub.publish(m)
        assert spin_until(executor, lambda: gait.get_clock().now().nanoseconds == sec * 10 ** 9)

    set_clock(1)
    prober.state(1, go2.HOME_POSE, np.zeros(12))
    assert spin_until(executor, lambda: len(prober.torques) == 1)
    spin_until(executor, lambda: len(prober.torques) > 1, wall_s=0.6)  # 6 timeouts of wall time
    assert len(prober.torques) == 1
    set_clock(2)  # a second of sim time, no joint state
    assert spin_until(executor, lambda: len(prober.torques) > 1)
    assert not any(prober.torques[-1].effort)
    executor.shutdown()
    gait.destroy_node()
    prober.destroy_node()


def test_a_repeated_tick_gets_the_same_answer_and_an_earlier_one_resets(ros_context):
    """Lockstep sim_node re-sends tick 0 until it is answered: the controller must step once per tick
    (else the node graph and `eval --direct` drift apart), and a reset to an earlier tick restarts it."""
    gait = GaitControllerNode(context=ros_context)
    prober, executor = _probe(ros_context, gait)
    crouched = np.asarray(go2.HOME_POSE) + 0.05
    for sec, n in ((1, 1), (1, 2), (2, 3)):
        prober.state(sec, crouched, np.zeros(12))
        assert spin_until(executor, lambda: len(prober.torques) >= n)
    first, again, second = (np.array(m.effort) for m in prober.torques)
    assert np.array_equal(first, again) and gait.ctl.time_s == pytest.approx(2 * go2.CONTROL_DT_S)
    assert not np.array_equal(first, second)  # the stand-up ramp moved on
    prober.state(1, crouched, np.zeros(12))  # back to an earlier tick: a new episode
    assert spin_until(executor, lambda: len(prober.torques) >= 4)
    assert np.allclose(prober.torques[3].effort, first) and gait.ctl.time_s == pytest.approx(go2.CONTROL_DT_S)
    executor.shutdown()
    gait.destroy_node()
    prober.destroy_node()
