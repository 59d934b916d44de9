"""sim_node over real DDS in an in-process executor, driven by a small PD responder node."""
import json
import math

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String

from more_ros import go2, msgs, topics
from more_ros.config import load_params
from sim_bridge.bridge import SimLoop, TorqueError, torques_by_name
from sim_bridge.sim_node import PARAMETERS, RELIABLE, SimNode

IMAGE_W, IMAGE_H = 64, 48


class PdResponder(Node):
    """Answers every joint state with PD-to-home torques stamped like the state (the lockstep contract)."""

    def __init__(self, context, shuffle_names=False):
        super().__init__("pd_responder", context=context)
        self.pub = self.create_publisher(JointState, topics.JOINT_TORQUES, RELIABLE)
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_state, RELIABLE)
        self.states = []
        self.shuffle_names = shuffle_names
        self.enabled = True

    def on_state(self, msg):
        self.states.append((msg.header.stamp.sec, msg.header.stamp.nanosec, list(msg.name),
                            np.array(msg.position), np.array(msg.velocity)))
        if not self.enabled:
            return
        q, dq = np.array(msg.position), np.array(msg.velocity)
        tau = 60.0 * (go2.HOME_POSE - q) - 4.0 * dq
        names = list(go2.JOINT_NAMES)
        order = list(range(12))[::-1] if self.shuffle_names else list(range(12))
        out = JointState()
        out.header.stamp = msg.header.stamp
        out.name = [names[i] for i in order]
        out.effort = [float(tau[i]) for i in order]
        self.pub.publish(out)


def make_sim_node(ctx, **overrides):
    params = {"image_width": IMAGE_W, "image_height": IMAGE_H, "publish_clock": True}
    params.update(overrides)
    return SimNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def spin_until(executor, predicate, max_spins=20000):
    for _ in range(max_spins):
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.01)
    return predicate()


@pytest.fixture
def graph(ros_context):
    nodes = []
    executor = SingleThreadedExecutor(context=ros_context)

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node

    yield executor, add
    executor.shutdown()
    for n in nodes:
        if isinstance(n, SimNode):
            n.sim.close()
        n.destroy_node()


def test_parameter_defaults_match_config_file():
    params = load_params("config/sim.yaml", "sim_node")
    for k, v in params.items():
        assert k in PARAMETERS, k
        assert type(v) is type(PARAMETERS[k]), k  # ROS refuses a type change at declare time


def test_images_joint_states_and_lockstep_stepping(ros_context, graph):
    executor, add = graph
    sim_node = add(make_sim_node(ros_context, image_rate_hz=50.0, status_rate_hz=20.0))
    images, infos, statuses = [], [], []
    listener = add(Node("listener", context=ros_context))
    listener.create_subscription(Image, topics.CAMERA_IMAGE, images.append, qos_profile_sensor_data)
    listener.create_subscription(CameraInfo, topics.CAMERA_INFO, infos.append, qos_profile_sensor_data)
    listener.create_subscription(String, topics.TASK_STATUS, statuses.append, RELIABLE)
    pd = add(PdResponder(ros_context))
    # the tick-0 state went out before anyone listened: the node re-sends it until torques come
    assert spin_until(executor, lambda: sim_node.loop.tick >= 100 and len(images) >= 3 and statuses)
    # joint states carry the 12 names in order, stamps advance one tick at a time
    stamps = [s + ns * 1e-9 for s, ns, *_ in pd.states]
    assert all(names == list(go2.JOINT_NAMES) for _, _, names, _, _ in pd.states)
    assert np.allclose(np.diff(stamps[-50:]), go2.CONTROL_DT_S)
    img = images[-1]
    assert (img.width, img.height, img.encoding, img.step) == (IMAGE_W, IMAGE_H, "rgb8", 3 * IMAGE_W)
    assert msgs.image_to_array(img).shape == (IMAGE_H, IMAGE_W, 3)
    assert infos and infos[-1].width == IMAGE_W and infos[-1].k[0] > 0
    assert statuses and json.loads(statuses[-1].data)["phase"] == "running"
    assert not sim_node.sim.fallen  # the PD torques really reached the sim


def test_bad_torque_messages_are_refused_and_node_keeps_running(ros_context, graph):
    executor, add = graph
    sim_node = add(make_sim_node(ros_context))
    sender = add(Node("bad_sender", context=ros_context))
    pub = sender.create_publisher(JointState, topics.JOINT_TORQUES, RELIABLE)
    spin_until(executor, lambda: pub.get_subscription_count() > 0, 500)
    names = list(go2.JOINT_NAMES)
    bad = [
        (names[:11], [0.0] * 11),  # too short
        (names[:11] + ["tail_joint"], [0.0] * 12),  # unknown name
        (names, [math.nan] + [0.0] * 11),  # NaN
        (names, [math.inf] * 12),  # inf
        (names, [1.0] * 5),  # efforts / names length mismatch
    ]
    for n, e in bad:
        msg = JointState(name=n, effort=e)
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0, 0
        pub.publish(msg)
    assert spin_until(executor, lambda: sim_node.refused >= len(bad), 2000)
    assert sim_node.loop.last_torques is None  # nothing bad got in: the damping fallback stays
    assert np.all(np.isfinite(sim_node.sim.data.qpos))
    # a good message (names in another order) still works afterwards
    good = JointState(name=names[::-1], effort=[0.5] * 12)
    tick = sim_node.loop.tick
    good.header.stamp.sec, good.header.stamp.nanosec = divmod(sim_node.loop.stamp_ns, 1_000_000_000)
    pub.publish(good)
    assert spin_until(executor, lambda: sim_node.loop.tick > tick, 2000)
    np.testing.assert_allclose(sim_node.loop.last_torques, 0.5)


def test_bad_reset_requests_are_refused(ros_context, graph):
    executor, add = graph
    sim_node = add(make_sim_node(ros_context))
    sender = add(Node("reset_sender", context=ros_context))
    pub = sender.create_publisher(String, topics.RESET, RELIABLE)
    spin_until(executor, lambda: pub.get_subscription_count() > 0, 500)
    for data in ("not json", json.dumps({"task": "fly_away", "seed": 1}), json.dumps({"task": "go_to", "seed": "x"})):
        pub.publish(String(data=data))
    pub.publish(String(data=json.dumps({"task": "go_to", "seed": 4})))
    assert spin_until(executor, lambda: sim_node.sim.info.task == "go_to", 2000)
    assert sim_node.sim.info.seed == 4 and sim_node.sim.info.instruction.endswith("gait")


def _run_lockstep(ros_context, executor, add, ticks, suffix):
    sim_node = add(make_sim_node(ros_context, task="go_to", seed=6))  # reset to seed 7 below
    pd = add(PdResponder(ros_context, shuffle_names=True))
    kicker = add(Node(f"kicker_{suffix}", context=ros_context))
    pub = kicker.create_publisher(String, topics.RESET, RELIABLE)
    spin_until(executor, lambda: pub.get_subscription_count() > 0 and
               sim_node.count_subscribers(topics.JOINT_TORQUES) > 0, 500)
    pub.publish(String(data=json.dumps({"task": "go_to", "seed": 7})))
    assert spin_until(executor, lambda: sim_node.loop.tick >= ticks and sim_node.sim.info.seed == 7)
    pd.enabled = False
    spin_until(executor, lambda: False, 20)
    states = [(s, ns, q) for s, ns, _, q, _ in pd.states]
    # the episode under test starts at the last tick-0 state (earlier ones: start-up, before the reset)
    first = max(i for i, (s, ns, _) in enumerate(states) if (s, ns) == (0, 0))
    return states[first:first + ticks]


def test_lockstep_is_deterministic(ros_context, graph):
    executor, add = graph
    a = _run_lockstep(ros_context, executor, add, 150, "a")
    for n in list(executor.get_nodes()):
        executor.remove_node(n)
    b = _run_lockstep(ros_context, executor, add, 150, "b")
    assert len(a) == len(b) == 150
    for (s1, n1, q1), (s2, n2, q2) in zip(a, b):
        assert (s1, n1) == (s2, n2)
        np.testing.assert_array_equal(q1, q2)


def test_torques_by_name_and_loop_schedule():
    names = list(go2.JOINT_NAMES)
    tau = torques_by_name(names[::-1], list(range(12))[::-1])
    np.testing.assert_array_equal(tau, np.arange(12))
    with pytest.raises(TorqueError):
        torques_by_name(names[:-1] + [names[0]], [0.0] * 12)  # duplicate

    from sim_bridge.sim import Go2Sim

    sim = Go2Sim(32, 32)
    loop = SimLoop(sim, image_rate_hz=5.0, odom_rate_hz=50.0, status_rate_hz=1.0)
    first = loop.reset(None, 0)
    assert first.image and first.odom and first.status
    dues = [loop.advance(60.0 * (go2.HOME_POSE - sim.joint_positions()) - 4.0 * sim.joint_velocities())
            for _ in range(500)]
    assert sum(d.image for d in dues) == 5 and sum(d.odom for d in dues) == 50
    assert sum(d.status for d in dues) == 1  # standing, no phase change: only the 1 Hz beat
    held = loop.fallback_torques().copy()
    for _ in range(loop.torque_timeout_ticks - 1):  # the last torques stay in force until the timeout
        loop.advance(None)
        np.testing.assert_array_equal(loop.fallback_torques(), held)
    assert not sim.fallen
    loop.advance(None)  # then the joint damping: a controller that died leaves no torques behind
    np.testing.assert_allclose(loop.fallback_torques(), -loop.damping_kd * sim.joint_velocities())
    dues = [loop.advance(None) for _ in range(1000)]  # damped only: the robot sinks, status goes out at once
    assert sim.fallen and sim.task_status()["reason"] == "fell"
    assert sum(d.status for d in dues) == 3
    sim.close()


def test_late_torques_get_the_motor_side_pd_on_the_motion_since_their_state():
    from sim_bridge.sim import Go2Sim  # the sim is built in the tests that need it (MuJoCo, EGL)

    sim = Go2Sim(32, 32)
    loop = SimLoop(sim, late_kp=40.0, late_kd=1.5)
    loop.reset(None, 0)
    hold = lambda: 60.0 * (go2.HOME_POSE - sim.joint_positions()) - 4.0 * sim.joint_velocities()  # noqa: E731
    for _ in range(5):
        loop.advance(hold())
    q5, dq5, stamp5 = sim.joint_positions(), sim.joint_velocities(), loop.stamp_ns
    tau = hold() + 3.0  # a push that moves every joint
    loop.set_torques(tau, stamp5)  # an answer to the current state (lockstep): applied as it is
    np.testing.assert_array_equal(loop.fallback_torques(), tau)
    for _ in range(3):  # the answer stays in force while the joints move on
        loop.advance(None)
    want = np.clip(tau + 40.0 * (q5 - sim.joint_positions()) + 1.5 * (dq5 - sim.joint_velocities()),
                   -go2.TORQUE_LIMITS_NM, go2.TORQUE_LIMITS_NM)
    np.testing.assert_allclose(loop.fallback_torques(), want)
    assert np.abs(want - tau).min() > 0.01
    loop.set_torques(tau, stamp5)  # the same answer arriving three ticks late: corrected the same way
    np.testing.assert_allclose(loop.fallback_torques(), want)
    loop.set_torques(tau, stamp5 + 10**9)  # a stamp that is no tick of this episode: held as it came
    np.testing.assert_array_equal(loop.fallback_torques(), tau)
    plain = SimLoop(sim)  # late_kp = late_kd = 0: held as they came
    plain.reset(None, 0)
    plain.advance(None)
    plain.set_torques(tau, 0)
    np.testing.assert_array_equal(plain.fallback_torques(), tau)
    with pytest.raises(ValueError, match="late_kp"):
        SimLoop(sim, late_kp=-1.0)
    sim.close()


def test_realtime_mode_steps_on_the_wall_clock_with_latest_torques(ros_context, graph):
    import time

    executor, add = graph
    sim_node = add(make_sim_node(ros_context, mode="realtime"))
    pd = add(PdResponder(ros_context))
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.6:
        executor.spin_once(timeout_sec=0.01)
    assert sim_node.loop.tick > 50  # it advanced without lockstep replies being required
    assert len(pd.states) > 20  # bursts may overwrite queued states: real time keeps only the latest
    assert sim_node.loop.last_torques is not None  # the responder's torques were taken up
