"""kill -9 of a node mid-run, with the others running as separate processes over DDS.

- the command source (vla_node's place) dies: the gait controller stands within its timeout;
- the gait controller dies: the sim's torque watchdog damps the joints, the sim goes on;
- the sim dies and comes back: the gait controller closes the loop with the new one;
- vla_node dies and is started again: it acts on the next instruction.

The recorder (test_data_bag.py) and the long jobs (test_data_collect.py, test_data_convert.py,
test_rl_trainer.py) have kill tests of their own.
"""
import os
import signal
import subprocess
import sys
import time

import pytest
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, String

from more_ros import topics
from more_ros.node_main import NODES
from more_ros.nodes.gait_controller_node import RELIABLE

pytestmark = [pytest.mark.ros, pytest.mark.slow]
DOMAIN = 200 + os.getpid() % 30
# sim_node in real time on the flat arena; the gait controller on the sim's clock
SIM = ("sim_node", ["-p", "mode:=realtime", "-p", "image_width:=64", "-p", "image_height:=64"])
GAIT = ("gait_controller_node", ["-p", "use_sim_time:=true"])
COMMANDER = """
import sys, rclpy
from std_msgs.msg import Float32MultiArray
from more_ros import command as cmd, msgs
rclpy.init(domain_id=int(sys.argv[1]))
node = rclpy.create_node("commander")
pub = node.create_publisher(Float32MultiArray, "/more/command", 10)
walk = msgs.command_to_multiarray(cmd.make_command(vx=0.4))
node.create_timer(0.1, lambda: pub.publish(walk))
rclpy.spin(node)
"""


def start(name: str, args: list[str]) -> subprocess.Popen:
    module, func = NODES[name].split(":")
    return subprocess.Popen([sys.executable, "-c", f"from {module} import {func}; {func}()", "--ros-args", *args],
                            env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)


class Watcher:
    """The test's own node: the latest /odom, the /joint_torques it saw, and a publisher of instructions."""

    def __init__(self):
        import rclpy

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = Node("kill_test", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.vx, self.z, self.torques, self.commands = None, None, 0, 0
        self.node.create_subscription(Odometry, topics.ODOM, self._odom, RELIABLE)
        self.node.create_subscription(JointState, topics.JOINT_TORQUES, self._torques, RELIABLE)
        self.node.create_subscription(Float32MultiArray, topics.COMMAND, self._command, RELIABLE)
        self.instruction = self.node.create_publisher(String, topics.INSTRUCTION, 10)

    def _odom(self, msg):
        self.vx, self.z = msg.twist.twist.linear.x, msg.pose.pose.position.z

    def _torques(self, msg):
        self.torques += 1

    def _command(self, msg):
        self.commands += 1

    def until(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def watcher():
    w = Watcher()
    yield w
    w.close()


@pytest.fixture
def procs():
    started: list[subprocess.Popen] = []
    yield started
    for proc in started:
        kill(proc)


def test_the_loop_survives_the_loss_of_each_of_its_nodes(watcher, procs):
    sim, gait = start(*SIM), start(*GAIT)
    commander = subprocess.Popen([sys.executable, "-c", COMMANDER, str(DOMAIN)])
    procs += [sim, gait, commander]
    assert watcher.until(lambda: watcher.vx is not None and watcher.vx > 0.25, 60), "the robot never walked"

    kill(commander)  # the command source dies: the controller ramps to a stand (0.5 s command timeout)
    assert watcher.until(lambda: abs(watcher.vx) < 0.05, 10), f"still walking at {watcher.vx} m/s"
    assert sim.poll() is None and gait.poll() is None

    kill(gait)  # the gait controller dies: no torques reach the sim, whose watchdog damps the joints
    standing = watcher.z
    assert watcher.until(lambda: watcher.z < standing - 0.08, 20), "the last torques stayed in force"
    before = watcher.torques
    watcher.until(lambda: False, 1.0)  # a second of spinning: no torques come, the sim goes on alone
    assert watcher.torques == before and sim.poll() is None

    kill(sim)  # and a sim started again closes the loop with a new gait controller
    sim, gait = start(*SIM), start(*GAIT)
    procs += [sim, gait]
    counted = watcher.torques
    assert watcher.until(lambda: watcher.torques > counted + 100, 60), "the new loop never closed"


def test_a_restarted_vla_node_acts_on_the_next_instruction(watcher, procs):
    sim = start("sim_node", [*SIM[1], "-p", "task:=go_to", "-p", "seed:=100000", "-p", "image_width:=120",
                             "-p", "image_height:=120", "-p", "publish_instruction:=false"])
    procs.append(sim)
    instruction = String(data="go to the yellow cylinder normally with a trotting gait")
    for attempt in range(2):  # the first vla_node is killed mid-episode, the second starts fresh
        vla = start("vla_node", ["-p", "use_sim_time:=true"])
        procs.append(vla)
        seen = watcher.commands
        deadline = time.monotonic() + 90
        # Instruct until it acts: DDS may still list the killed node's subscription for a while,
        # so a subscriber count cannot tell when the new one listens.
        while watcher.commands < seen + 3 and time.monotonic() < deadline:
            watcher.instruction.publish(instruction)
            watcher.until(lambda: watcher.commands >= seen + 3, 1.0)
        assert watcher.commands >= seen + 3, f"no commands (attempt {attempt})"
        kill(vla)
    assert sim.poll() is None
