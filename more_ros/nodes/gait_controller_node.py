"""gait_controller_node: /more/command + robot state -> /joint_torques (more_ros.control.GaitController).

Subscribes /more/command (std_msgs/Float32MultiArray, 12 values in
more_ros.command.NAMES order), /joint_states, /imu and /odom; answers every
/joint_states with one /joint_torques (sensor_msgs/JointState, names =
go2.JOINT_NAMES, effort = N m) stamped with the state's stamp: the lockstep
protocol of sim_node, which also serves its real-time mode.

Safe behaviour (the node never dies on input; every refused message is counted
per kind in ``faults`` and logged at most once per kind per faults.FAULT_LOG_PERIOD_S):
* a malformed command (wrong length or layout, NaN / inf) is dropped; the last
  valid one stays in force; out-of-range values are clamped by the controller;
* IMU or odometry with NaN / inf or beyond what a Go2 can do (a quaternion far
  from unit length, MAX_GYRO_RADPS, MAX_SPEED_MPS) is dropped: one absurd
  velocity would wind up the controller's velocity filter for seconds;
* no command for ``command_timeout_s`` (node clock: sim time with use_sim_time)
  -> the last command with T = 1: the velocity ramps to zero and the robot stands
  (the warning is throttled as a fault of kind "command stale");
* a malformed joint state is answered with damping torques (-kd dq);
* no joint state for ``joint_state_timeout_s`` -> a watchdog publishes zero
  torque (limp legs on the motors' own damping: without a fresh joint velocity
  the node cannot damp actively), until states come back. Timed on the steady
  wall clock, or under use_sim_time on the sim's clock: a lockstep sim waits for
  this node's answer, so an executor busy with a slow inference is no dead
  stream, and a sim that stops also stops its robot;
* /odom older than ``odom_timeout_s`` -> no velocity feedback (feed-forward stepping).
A joint-state stamp that goes backwards (a sim reset) resets the controller.
"""
from __future__ import annotations

import math

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float32MultiArray

from more_ros import command as cmd
from more_ros import go2, msgs, topics
from more_ros.control.controller import NODE_NAME, GaitController, GaitParams
from more_ros.faults import FaultLog
from more_ros.node_main import spin

NODE_PARAMETERS = {
    "command_timeout_s": 0.5, "joint_state_timeout_s": 0.1, "odom_timeout_s": 0.2, "watchdog_rate_hz": 50.0,
    "command_topic": topics.COMMAND, "joint_states_topic": topics.JOINT_STATES, "imu_topic": topics.IMU,
    "odom_topic": topics.ODOM, "torques_topic": topics.JOINT_TORQUES,
}
PARAMETERS = {**GaitParams().as_dict(), **NODE_PARAMETERS}  # config/gait.yaml holds the same defaults
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
_INDEX = {name: i for i, name in enumerate(go2.JOINT_NAMES)}
MAX_GYRO_RADPS = 50.0  # plausibility bounds of /imu and /odom: far beyond any Go2 motion
MAX_SPEED_MPS = 20.0


def joint_state_arrays(msg) -> tuple[np.ndarray, np.ndarray]:
    """JointState -> (q, dq) (12,) in JOINT_NAMES order (by name; unnamed = already in order)."""
    pos, vel = np.asarray(msg.position, dtype=np.float64), np.asarray(msg.velocity, dtype=np.float64)
    if pos.shape != (go2.NUM_JOINTS,) or vel.shape != (go2.NUM_JOINTS,):
        raise msgs.MessageError(f"joint state has {pos.size} positions and {vel.size} velocities, expected "
                                f"{go2.NUM_JOINTS}", "joint state length")
    names = list(msg.name)
    if names and names != list(go2.JOINT_NAMES):
        if sorted(names) != sorted(go2.JOINT_NAMES):
            raise msgs.MessageError(f"joint state names {names} are not go2.JOINT_NAMES", "joint state names")
        order = [_INDEX[n] for n in names]
        pos[order], vel[order] = pos.copy(), vel.copy()
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
        raise msgs.MessageError("joint state has non-finite values", "joint state non-finite")
    return pos, vel


class GaitControllerNode(Node):
    def __init__(self, context=None, parameter_overrides=None, **kwargs):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides or [], **kwargs)
        p = {k: self.declare_parameter(k, v).value for k, v in PARAMETERS.items()}
        self.p = p
        self.ctl = GaitController(GaitParams.from_mapping({k: p[k] for k in GaitParams().as_dict()}))
        self.command = cmd.STAND_COMMAND.copy()  # the last valid command
        self.command_ns = None  # node-clock time of its arrival
        self.stale = True  # no fresh command: the controller gets it with T = 1
        self.quat, self.gyro = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        self.lin_vel, self.odom_ns = None, None
        self.last_state_time = None  # on _state_clock()
        self.last_stamp_ns = -1
        self.last_torques = None  # the answer to tick last_stamp_ns
        self.torque_msg = JointState()  # reused: rclpy serialises at publish
        self.torque_msg.name = list(go2.JOINT_NAMES)
        self.dropped_commands = 0
        self.faults = FaultLog(self.get_logger())  # refused messages, per kind
        # no QoS-event handlers: each is one more entity every executor wait scans, 500 times a second
        self.pub = self.create_publisher(JointState, p["torques_topic"], RELIABLE,
                                         event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        # Creation order is the order in which an executor serves messages that are ready together:
        # the sim publishes a tick's IMU and odometry before its joint state, so subscribing to them
        # first makes the torques of tick k use tick k's orientation and velocity, not tick k - 1's.
        for msg_type, topic, callback in ((Float32MultiArray, p["command_topic"], self.on_command),
                                          (Imu, p["imu_topic"], self.on_imu),
                                          (Odometry, p["odom_topic"], self.on_odom),
                                          (JointState, p["joint_states_topic"], self.on_joint_state)):
            self.create_subscription(msg_type, topic, callback, RELIABLE,
                                     event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / p["watchdog_rate_hz"], self.on_watchdog, clock=self.wall)
        self.faults.guard_subscriptions(self.subscriptions)  # with use_sim_time: rclpy's /clock one too

    # ------------------------------------------------------------ inputs
    def on_command(self, msg: Float32MultiArray) -> None:
        try:
            self.command = cmd.clamp(msgs.multiarray_to_command(msg))
        except msgs.CommandMessageError as exc:
            self.dropped_commands += 1
            self.faults.refused(exc, "command")
            return
        self.command_ns = self.get_clock().now().nanoseconds
        self.stale = False
        self.apply_command()

    def apply_command(self) -> None:
        """Hand the controller the last valid command, with T = 1 while it is stale."""
        command = self.command
        if self.stale:
            command = command.copy()
            command[cmd.INDEX["T"]] = 1.0
        self.ctl.set_command(command)

    def on_imu(self, msg: Imu) -> None:
        o, w = msg.orientation, msg.angular_velocity
        quat, gyro = (o.w, o.x, o.y, o.z), (w.x, w.y, w.z)
        if not all(math.isfinite(v) for v in quat + gyro):
            self.faults.add("imu non-finite", f"dropped IMU message with non-finite values: {quat + gyro}")
        elif not 0.5 < sum(v * v for v in quat) < 1.5 or max(abs(v) for v in gyro) > MAX_GYRO_RADPS:
            self.faults.add("imu implausible", f"dropped IMU message: quaternion {quat}, gyro {gyro} rad/s")
        else:
            self.quat, self.gyro = quat, gyro

    def on_odom(self, msg: Odometry) -> None:
        v = msg.twist.twist.linear  # child (base) frame
        lin = (v.x, v.y, v.z)
        if not all(math.isfinite(x) for x in lin):
            self.faults.add("odom non-finite", f"dropped odometry with non-finite velocity {lin}")
        elif max(abs(x) for x in lin) > MAX_SPEED_MPS:
            self.faults.add("odom implausible", f"dropped odometry with velocity {lin} m/s")
        else:
            self.lin_vel, self.odom_ns = lin, self.get_clock().now().nanoseconds

    def on_joint_state(self, msg: JointState) -> None:
        now_ns = self.get_clock().now().nanoseconds
        self.last_state_time = self._state_clock().now()
        stamp = msgs.stamp_to_ns(msg.header.stamp)
        if stamp == self.last_stamp_ns and self.last_torques is not None:
            # the same tick again (lockstep sim_node re-sends tick 0 until answered): the same answer,
            # without stepping the controller twice
            self.publish(self.last_torques, msg.header.stamp)
            return
        if stamp < self.last_stamp_ns:
            self.ctl.reset()  # the sim was reset: stand up again from wherever the legs are
            self.apply_command()
        self.last_stamp_ns = stamp
        try:
            q, dq = joint_state_arrays(msg)
        except msgs.MessageError as exc:
            self.faults.refused(exc, "joint state (legs in damping)")
            self.last_torques = self.ctl.damping_torques(np.asarray(msg.velocity) if len(msg.velocity) == 12
                                                         else np.zeros(12))
            self.publish(self.last_torques, msg.header.stamp)
            return
        stale = self.command_ns is None or (now_ns - self.command_ns) * 1e-9 > self.p["command_timeout_s"]
        if stale != self.stale:
            self.stale = stale
            self.apply_command()
            if stale:  # throttled too: a command stream that stutters would flip it every tick
                self.faults.add("command stale", "command stale: ramping to a stand")
        odom_fresh = self.odom_ns is not None and (now_ns - self.odom_ns) * 1e-9 <= self.p["odom_timeout_s"]
        try:
            tau = self.ctl.step(None, q, dq, self.quat, self.gyro, self.lin_vel if odom_fresh else None)
        except Exception as exc:  # never let a controller error take the node (and the robot) down
            self.faults.add("controller error", f"controller error, legs in damping: {exc!r}", error=True)
            tau = self.ctl.damping_torques(dq)
        self.last_torques = tau
        self.publish(tau, msg.header.stamp)

    def _state_clock(self) -> Clock:
        """What times the joint-state stream (module docstring): the sim's clock under use_sim_time."""
        clock = self.get_clock()
        return clock if clock.ros_time_is_active else self.wall

    def on_watchdog(self) -> None:
        now = self._state_clock().now()
        if self.last_state_time is None or now.clock_type != self.last_state_time.clock_type:
            return  # no state yet, or use_sim_time switched since the last one
        if (now - self.last_state_time).nanoseconds * 1e-9 > self.p["joint_state_timeout_s"]:
            self.faults.add("no joint states", "no joint states: legs in damping")
            self.publish(np.zeros(go2.NUM_JOINTS), self.get_clock().now().to_msg())

    # ------------------------------------------------------------ output
    def publish(self, tau: np.ndarray, stamp) -> None:
        out = self.torque_msg
        out.header.stamp = stamp
        out.effort = [float(t) if math.isfinite(t) else 0.0 for t in tau]
        self.pub.publish(out)


def main(args=None) -> None:
    spin(GaitControllerNode, args)
