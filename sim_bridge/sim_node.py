"""sim_node: the MuJoCo Go2 (sim_bridge.sim.Go2Sim) on ROS 2 topics.

Publishes, stamped with sim time: /imu and /joint_states every tick (500 Hz),
/odom at ``odom_rate_hz``, /camera/image_raw + /camera/camera_info at
``image_rate_hz``, /clock every tick, /task/status (JSON) on change and at
``status_rate_hz``. Subscribes /joint_torques (JointState, effort = N m,
matched by name) and the reset topic (String JSON {"task": ..., "seed": ...}).

Modes: ``lockstep`` steps one tick only when torques stamped with the current
state's time arrive (deterministic); ``realtime`` steps on a wall timer with
the latest valid torques, corrected by a motor-side PD (``late_torque_kp``,
``late_torque_kd``) for the joint motion since the state they answer
(SimLoop). Refused torque messages and reset requests are
counted per kind in ``faults`` and logged at most once per kind per
faults.FAULT_LOG_PERIOD_S; the last valid torques (or joint damping) stay in
force, and in lockstep a refused message for the current tick still advances it
so the loop never stalls. A refused reset leaves the episode as it was.

QoS: everything reliable, keep-last. The camera is reliable (depth 5) rather
than best-effort so that both sensor-data (best-effort) subscribers, such as
vla_node, and reliable ones, such as the recorder, are compatible with it.
"""
from __future__ import annotations

import json
import math
import time

from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, Imu, JointState
from std_msgs.msg import String

from more_ros import go2, msgs, topics
from more_ros.faults import FaultLog
from more_ros.node_main import spin
from sim_bridge import go2_model
from sim_bridge.bridge import ODOM_RATE_HZ, Due, SimLoop, TorqueError, split_ns, torques_by_name
from sim_bridge.sim import Go2Sim
from sim_bridge.suite import Suite, SuiteError

PARAMETERS = {
    "mode": "lockstep", "image_rate_hz": 5.0, "image_width": 224, "image_height": 224,
    "odom_rate_hz": ODOM_RATE_HZ, "status_rate_hz": 1.0, "publish_clock": True, "publish_instruction": True,
    "realtime_factor": 1.0, "damping_kd": 2.0, "torque_timeout_s": 0.1,
    "late_torque_kp": 60.0, "late_torque_kd": 2.0, "task": "", "seed": 0, "suite": "",
    "base_frame": "base", "odom_frame": "odom", "camera_frame": go2_model.CAMERA_NAME,
    "image_topic": topics.CAMERA_IMAGE, "camera_info_topic": topics.CAMERA_INFO,
    "joint_states_topic": topics.JOINT_STATES, "imu_topic": topics.IMU, "odom_topic": topics.ODOM,
    "clock_topic": topics.CLOCK, "torques_topic": topics.JOINT_TORQUES, "status_topic": topics.TASK_STATUS,
    "reset_topic": topics.RESET, "instruction_topic": topics.INSTRUCTION,
    "publish_privileged": True, "privileged_topic": topics.PRIVILEGED,
}
# Lockstep: until the first torques of an episode arrive, the tick-0 state is re-sent at this wall
# period (a controller that subscribed after the first publication would otherwise never start).
STARTUP_REPUBLISH_S = 0.25
MAX_CATCH_UP_TICKS = 25  # real time: at most this many ticks per 10 ms timer callback
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
CAMERA_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def privileged_json(sim) -> str:
    """The scene state as JSON; numpy scalars and arrays (tasks keep some) become plain values."""
    return json.dumps(sim.privileged(), default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


class SimNode(Node):
    def __init__(self, context=None, parameter_overrides=None, **kwargs):
        super().__init__("sim_node", context=context, parameter_overrides=parameter_overrides or [], **kwargs)
        p = {k: self.declare_parameter(k, v).value for k, v in PARAMETERS.items()}
        if p["mode"] not in ("lockstep", "realtime"):
            raise ValueError(f"parameter mode: {p['mode']!r} is not 'lockstep' or 'realtime'")
        self.p = p
        suite = None
        if p["suite"]:
            suite = Suite.load(p["suite"])
        self.sim = Go2Sim(int(p["image_width"]), int(p["image_height"]), suite=suite)
        self.loop = SimLoop(self.sim, p["image_rate_hz"], p["odom_rate_hz"], p["status_rate_hz"], p["damping_kd"],
                            p["torque_timeout_s"], p["late_torque_kp"], p["late_torque_kd"])
        self.refused = 0  # torque messages refused so far
        self.faults = FaultLog(self.get_logger())  # refused messages, per kind
        # no QoS-event handlers: each is one more entity that every executor wait scans, 500 times a second
        quiet = PublisherEventCallbacks(use_default_callbacks=False)

        def pub(msg_type, topic, qos):
            return self.create_publisher(msg_type, topic, qos, event_callbacks=quiet)

        self.pub_image = pub(Image, p["image_topic"], CAMERA_QOS)
        self.pub_info = pub(CameraInfo, p["camera_info_topic"], CAMERA_QOS)
        self.pub_joints = pub(JointState, p["joint_states_topic"], RELIABLE)
        self.pub_imu = pub(Imu, p["imu_topic"], RELIABLE)
        self.pub_odom = pub(Odometry, p["odom_topic"], RELIABLE)
        self.pub_clock = pub(Clock, p["clock_topic"], RELIABLE) if p["publish_clock"] else None
        self.pub_status = pub(String, p["status_topic"], RELIABLE)
        self.pub_instruction = pub(String, p["instruction_topic"], LATCHED) if p["publish_instruction"] else None
        # for a standalone expert_node: the scene state, with each camera frame
        self.pub_privileged = pub(String, p["privileged_topic"], RELIABLE) if p["publish_privileged"] else None
        for msg_type, topic, callback in ((JointState, p["torques_topic"], self.on_torques),
                                          (String, p["reset_topic"], self.on_reset)):
            self.create_subscription(msg_type, topic, callback, RELIABLE,
                                     event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.faults.guard_subscriptions(self.subscriptions)
        if p["mode"] == "realtime":
            self._wall_start = time.monotonic()
            self.create_timer(0.01, self.on_timer)
        else:
            self.create_timer(STARTUP_REPUBLISH_S, self.on_startup_timer)
        self.reset(p["task"] or None, int(p["seed"]))

    def destroy_node(self):
        # the GL context goes while the node still owns it, not in the interpreter's exit, where
        # mujoco's atexit hook may already have terminated the EGL display under it
        self.sim.close()
        return super().destroy_node()

    # ------------------------------------------------------------ callbacks
    def on_torques(self, msg: JointState) -> None:
        try:
            torques = torques_by_name(msg.name, msg.effort)
        except TorqueError as exc:
            self.refused += 1
            self.faults.add(exc.kind, f"refused torques: {exc}")
            torques = None
        if self.p["mode"] == "realtime":
            if torques is not None:
                self.loop.set_torques(torques, msgs.stamp_to_ns(msg.header.stamp))
            return
        if msgs.stamp_to_ns(msg.header.stamp) != self.loop.stamp_ns:
            return  # an answer to an older tick (or another episode)
        self.publish(self.loop.advance(torques))

    def on_timer(self) -> None:
        if not self.context.ok():  # shutting down (SIGINT / SIGTERM)
            return
        wall_ticks = int((time.monotonic() - self._wall_start) * self.p["realtime_factor"] / go2.CONTROL_DT_S)
        behind = wall_ticks - self.loop.tick
        if behind > MAX_CATCH_UP_TICKS:  # too slow for real time: let the sim lag instead of sprinting later
            self._wall_start += (behind - MAX_CATCH_UP_TICKS) * go2.CONTROL_DT_S / self.p["realtime_factor"]
            behind = MAX_CATCH_UP_TICKS
        for _ in range(behind):
            self.publish(self.loop.advance(None))

    def on_startup_timer(self) -> None:
        if self.loop.tick == 0 and self.context.ok():
            self.publish(Due())

    def on_reset(self, msg: String) -> None:
        try:
            task, seed = msgs.reset_request(msg)
        except msgs.MessageError as exc:
            self.faults.refused(exc, "reset request")
            return
        try:
            self.reset(task, seed)
        except SuiteError as exc:  # an unknown task, or one not in the suite
            self.faults.add("reset task unknown", f"refused reset: {exc}")
        except Exception as exc:  # a task that cannot be built from this seed never takes the node down
            self.faults.add("reset failed", f"reset to task={task} seed={seed} failed: {exc!r}", error=True)

    # ------------------------------------------------------------ publishing
    def reset(self, task, seed: int) -> None:
        due = self.loop.reset(task, seed)
        self._wall_start = time.monotonic()
        self.get_logger().info(f"reset task={task} seed={seed}: {self.sim.info.instruction!r}")
        if self.pub_instruction is not None and self.sim.info.instruction:
            self.pub_instruction.publish(String(data=self.sim.info.instruction))
        self.publish(due)

    def publish(self, due) -> None:
        sec, nsec = split_ns(self.loop.stamp_ns)
        stamp = Time(sec=sec, nanosec=nsec)
        if self.pub_clock is not None:  # first, so use_sim_time nodes know the time of what follows
            self.pub_clock.publish(Clock(clock=stamp))
        if due.image:  # rendered before this tick's joint state goes out
            self.pub_image.publish(msgs.array_to_image(self.sim.render_camera(), stamp, self.p["camera_frame"]))
            self.pub_info.publish(self.camera_info(stamp))
            if self.pub_privileged is not None:
                self.pub_privileged.publish(String(data=privileged_json(self.sim)))
        imu = self.sim.imu()
        m = Imu()
        m.header.stamp, m.header.frame_id = stamp, self.p["base_frame"]
        q = imu["quaternion"]
        m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z = (float(v) for v in q)
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (float(v) for v in imu["gyro"])
        a = imu["accelerometer"]
        m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = (float(v) for v in a)
        self.pub_imu.publish(m)
        if due.odom:
            self.pub_odom.publish(self.odometry(stamp))
        js = JointState()
        js.header.stamp = stamp
        js.name = list(go2.JOINT_NAMES)
        js.position = self.sim.joint_positions().tolist()
        js.velocity = self.sim.joint_velocities().tolist()
        js.effort = self.sim.data.ctrl.tolist()  # torques applied in the tick that led here
        self.pub_joints.publish(js)
        if due.status:
            self.pub_status.publish(String(data=json.dumps(self.sim.task_status())))

    def odometry(self, stamp) -> Odometry:
        m = Odometry()
        m.header.stamp, m.header.frame_id, m.child_frame_id = stamp, self.p["odom_frame"], self.p["base_frame"]
        pos, q = self.sim.base_position(), self.sim.base_quaternion()
        m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = (float(v) for v in pos)
        o = m.pose.pose.orientation
        o.w, o.x, o.y, o.z = (float(v) for v in q)
        v, w = self.sim.base_linear_velocity_body(), self.sim.base_angular_velocity_body()  # child frame
        m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = (float(x) for x in v)
        m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z = (float(x) for x in w)
        return m

    def camera_info(self, stamp) -> CameraInfo:
        """Pinhole intrinsics of the front camera (MuJoCo: square pixels, vertical fovy)."""
        w, h = self.sim.image_width, self.sim.image_height
        f = 0.5 * h / math.tan(math.radians(go2_model.CAMERA_FOVY_DEG) / 2)
        m = CameraInfo()
        m.header.stamp, m.header.frame_id = stamp, self.p["camera_frame"]
        m.width, m.height, m.distortion_model = w, h, "plumb_bob"
        m.d = [0.0] * 5
        m.k = [f, 0.0, w / 2, 0.0, f, h / 2, 0.0, 0.0, 1.0]
        m.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        m.p = [f, 0.0, w / 2, 0.0, 0.0, f, h / 2, 0.0, 0.0, 0.0, 1.0, 0.0]
        return m


def main(args=None) -> None:
    spin(SimNode, args)
