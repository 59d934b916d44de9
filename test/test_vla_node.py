"""vla_node over real DDS: silent before an instruction, a 12-D command after, robust to bad images."""
import time

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Float32, Float32MultiArray, String

from more_ros import command as cmd
from more_ros import msgs, topics
from more_ros.model.vla_session import TERMINAL_CONFIRMATIONS, VlaSession
from more_ros.nodes.vla_node import VlaNode


class ScriptedPolicy:
    """Stands in for the network (the node's behaviour is under test here, not the model)."""

    def __init__(self, terminate_after=None, fail=False, delay_s=0.0):
        self.calls = 0
        self.terminate_after = terminate_after
        self.fail = fail
        self.delay_s = delay_s  # a decision's time, as inference would take it

    def act(self, image, instruction):
        self.calls += 1
        if self.fail:
            raise RuntimeError("boom")
        assert image.dtype == np.uint8 and image.shape[2] == 3
        time.sleep(self.delay_s)
        done = self.terminate_after is not None and self.calls >= self.terminate_after
        return cmd.make_command(vx=0.5, T=1.0 if done else 0.0)


def spin_for(executor, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)


@pytest.fixture
def graph(ros_context):
    built = []  # (executor, nodes): destroyed after the test, so no DDS entity outlives it

    def build(policy, **parameters):
        vla = VlaNode(policy=policy, context=ros_context,
                      parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()])
        user = Node("vla_test_user", context=ros_context)
        got = {"command": [], "twist": [], "age": [], "decision": []}
        user.create_subscription(Float32MultiArray, topics.COMMAND, lambda m: got["command"].append(m), 10)
        user.create_subscription(Twist, topics.CMD_VEL, lambda m: got["twist"].append(m), 10)
        user.create_subscription(Float32, topics.COMMAND_AGE, lambda m: got["age"].append(m.data), 10)
        user.create_subscription(Float32, topics.DECISION_TIME, lambda m: got["decision"].append(m.data), 10)
        pubs = {"image": user.create_publisher(Image, topics.CAMERA_IMAGE, 10),
                "instruction": user.create_publisher(String, topics.INSTRUCTION, 10)}
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(vla)
        executor.add_node(user)
        spin_for(executor, 0.5)  # discovery
        built.append((executor, (vla, user)))
        return executor, vla, pubs, got

    yield build
    for executor, nodes in built:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()


def _image(h=48, w=64):
    return msgs.array_to_image(np.full((h, w, 3), 128, dtype=np.uint8))


def _stream_images(executor, pub, seconds, make=_image):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(make())
        spin_for(executor, 0.05)


def test_nothing_before_instruction_then_12d_commands(graph):
    executor, vla, pubs, got = graph(ScriptedPolicy())
    _stream_images(executor, pubs["image"], 1.0)
    assert got["command"] == []  # no instruction yet: the robot stands
    pubs["instruction"].publish(String(data="go to the red ball"))
    _stream_images(executor, pubs["image"], 1.5)
    assert len(got["command"]) >= 3
    m = got["command"][-1]
    assert len(m.data) == cmd.NUM_DIMS and m.layout.dim[0].label == "command" and m.layout.dim[0].size == 12
    assert got["twist"] and got["twist"][-1].linear.x == pytest.approx(m.data[cmd.INDEX["vx"]])


def test_terminate_ends_episode_until_next_instruction(graph):
    executor, vla, pubs, got = graph(ScriptedPolicy(terminate_after=2))
    pubs["instruction"].publish(String(data="go to the red ball"))
    _stream_images(executor, pubs["image"], 1.5)
    # one plain step, then T = 1 on terminal_confirmations steps: only the last one ends the episode
    n = 1 + vla.session.terminal_confirmations
    assert vla.session.terminal_confirmations == TERMINAL_CONFIRMATIONS
    assert [m.data[cmd.INDEX["T"]] for m in got["command"]] == [0.0] * (n - 1) + [1.0]
    pubs["instruction"].publish(String(data="crawl under the bar"))  # a new instruction restarts
    _stream_images(executor, pubs["image"], 1.0)
    assert len(got["command"]) > n


def test_bad_images_and_inference_errors_do_not_stop_the_node(graph):
    executor, vla, pubs, got = graph(ScriptedPolicy())
    pubs["instruction"].publish(String(data="go to the red ball"))

    def bad():
        m = _image()
        m.encoding = "mono16"
        return m

    def short():
        m = _image()
        m.data = m.data[:100]
        return m

    _stream_images(executor, pubs["image"], 0.6, bad)
    _stream_images(executor, pubs["image"], 0.6, short)
    assert got["command"] == []
    _stream_images(executor, pubs["image"], 1.0)  # good images again: it acts
    assert got["command"]
    vla.session.policy.fail = True
    spin_for(executor, 0.3)  # let commands already in flight arrive
    before = len(got["command"])
    _stream_images(executor, pubs["image"], 0.6)
    assert len(got["command"]) == before  # errors logged, no command, node alive
    vla.session.policy.fail = False
    _stream_images(executor, pubs["image"], 0.8)
    assert len(got["command"]) > before


class RecordingPolicy(ScriptedPolicy):
    def act(self, image, instruction):
        self.last_image = image
        return super().act(image, instruction)


def test_compressed_images_on_the_compressed_topic_and_broken_ones_refused(graph):
    executor, vla, pubs, got = graph(RecordingPolicy(), image_transport="compressed")
    user = [n for n in executor.get_nodes() if n.get_name() == "vla_test_user"][0]
    compressed = user.create_publisher(CompressedImage, topics.CAMERA_IMAGE + "/compressed", 10)
    spin_for(executor, 0.5)  # discovery
    pubs["instruction"].publish(String(data="go to the red ball"))
    colour = np.array([200, 30, 60], np.uint8)
    _stream_images(executor, pubs["image"], 0.6)  # raw images are not what it listens to now
    assert got["command"] == []

    def broken():
        m = msgs.array_to_compressed_image(np.full((48, 64, 3), colour))
        m.data = m.data[:40]
        return m

    _stream_images(executor, compressed, 0.6, broken)
    assert got["command"] == []
    _stream_images(executor, compressed, 1.0, lambda: msgs.array_to_compressed_image(np.full((48, 64, 3), colour)))
    assert got["command"]
    image = vla.session.policy.last_image
    assert image.shape == (48, 64, 3) and np.abs(image.reshape(-1, 3).mean(0) - colour).max() < 3  # JPEG, in RGB
    with pytest.raises(ValueError, match="image_transport"):
        VlaNode(policy=ScriptedPolicy(), context=vla.context,
                parameter_overrides=[Parameter("image_transport", value="theora")])


def test_the_log_says_what_of_an_instruction_the_policy_reads(graph, capfd):
    class ReadingPolicy(ScriptedPolicy):
        def reading(self, text):
            return "the to go to the red ball", ["what", "action"]

    executor, vla, pubs, got = graph(ReadingPolicy())
    pubs["instruction"].publish(String(data="What action should the robot take to go to the red ball?"))
    spin_for(executor, 0.5)
    err = capfd.readouterr().err
    assert "read as 'go to the red ball normally with a trotting gait'" in err  # more_ros.model.normalise
    assert "too long for the model, read as 'the to go to the red ball'; words it does not know: what, action" in err


@pytest.mark.parametrize("normalise", [True, False])
def test_normalise_instructions_is_a_node_parameter(graph, capfd, normalise):
    class InstructionPolicy(ScriptedPolicy):
        def act(self, image, instruction):
            self.instruction = instruction
            return super().act(image, instruction)

    executor, vla, pubs, got = graph(InstructionPolicy(), normalise_instructions=normalise)
    pubs["instruction"].publish(String(data="Can you squeeze under the bar?"))
    _stream_images(executor, pubs["image"], 0.6)
    said = "crawl under the bar normally with a trotting gait"
    assert vla.session.policy.instruction == (said if normalise else "Can you squeeze under the bar?")
    assert ("read as typed (normalisation off)" in capfd.readouterr().err) != normalise


def test_session_replaces_instruction():
    s = VlaSession(ScriptedPolicy(terminate_after=1), terminal_confirmations=1)
    assert s.step(np.zeros((4, 4, 3), np.uint8)) is None
    s.set_instruction("a")
    assert cmd.is_terminal(s.step(np.zeros((4, 4, 3), np.uint8))) and not s.active
    s.set_instruction("b")
    assert s.active


class _TerminalAt:
    """T = 1 on the listed calls (1-based), T = 0 otherwise."""

    def __init__(self, calls):
        self.calls, self.terminal = 0, set(calls)

    def act(self, image, instruction):
        self.calls += 1
        return cmd.make_command(vx=0.5, T=1.0 if self.calls in self.terminal else 0.0)


def test_session_ends_only_on_confirmed_terminal():
    image = np.zeros((4, 4, 3), np.uint8)
    s = VlaSession(_TerminalAt({2, 4, 5, 6}), terminal_confirmations=3)
    s.set_instruction("a")
    flags = [s.step(image)[cmd.INDEX["T"]] for _ in range(6)]
    # a lone T = 1 (call 2) is passed on as T = 0 and the streak restarts; calls 4, 5, 6 confirm
    assert flags == [0.0, 0.0, 0.0, 0.0, 0.0, 1.0] and not s.active and s.step(image) is None
    s.set_instruction("b")  # a new instruction forgets the streak
    assert s.active and s.terminal_streak == 0
    with pytest.raises(ValueError, match="terminal_confirmations"):
        VlaSession(_TerminalAt(()), terminal_confirmations=0)


def test_terminal_confirmations_is_a_node_parameter(ros_context):
    vla = VlaNode(policy=ScriptedPolicy(), context=ros_context,
                  parameter_overrides=[Parameter("terminal_confirmations", value=1)])
    try:
        assert vla.session.terminal_confirmations == 1
    finally:
        vla.destroy_node()


def test_first_step_of_an_episode_does_not_wait_a_period(graph):
    executor, vla, pubs, got = graph(ScriptedPolicy(), rate_hz=0.2)  # a 5 s period

    def stamped():  # a camera stamps its images with the time of capture
        return msgs.array_to_image(np.full((48, 64, 3), 128, dtype=np.uint8), vla.get_clock().now().to_msg())

    pubs["instruction"].publish(String(data="go to the red ball"))
    _stream_images(executor, pubs["image"], 1.0, stamped)
    assert len(got["command"]) == 1  # acted on the first image; the next one is due a 5 s period later
    _stream_images(executor, pubs["image"], 0.3, stamped)  # a current image: a new instruction acts at once
    pubs["instruction"].publish(String(data="crawl under the bar"))
    spin_for(executor, 0.3)
    assert len(got["command"]) == 2


def test_acts_at_rate_hz_by_the_image_stamps_and_ages_every_command(graph):
    """20 Hz camera stamps, rate_hz 5: one command per 200 ms of stamps, each with its age and the
    node's own time on it (a policy that takes 30 ms)."""
    from builtin_interfaces.msg import Time

    executor, vla, pubs, got = graph(ScriptedPolicy(delay_s=0.03), rate_hz=5.0)
    pubs["instruction"].publish(String(data="go to the red ball"))
    spin_for(executor, 0.2)
    start_ns = vla.get_clock().now().nanoseconds - 3_000_000_000  # stamps 3 s in the past
    for k in range(40):  # 2 s of stamps, sent faster than real time
        t = start_ns + k * 50_000_000
        stamp = Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)
        pubs["image"].publish(msgs.array_to_image(np.full((48, 64, 3), 128, dtype=np.uint8), stamp, "camera"))
        spin_for(executor, 0.02)
    spin_for(executor, 0.3)
    commands, ages = got["command"], got["age"]
    # due at stamps 0, 150, 350, ..., 1950 ms: one period after the last due time, a quarter early
    assert len(commands) in (10, 11), len(commands)
    assert len(ages) == len(commands)
    # arrival minus stamp: 3 s at first, less as the stamps (50 ms apart) outrun the sending (about 20 ms)
    assert all(1000.0 < a < 4000.0 for a in ages), ages
    assert ages == sorted(ages, reverse=True)
    decisions = got["decision"]
    assert len(decisions) == len(commands)
    assert all(30.0 <= d < 500.0 for d in decisions), decisions  # the policy's 30 ms and a little more
    assert all(d < a for d, a in zip(decisions, ages))  # a part of the age: the 3 s before arrival are not in it
