"""One episode in-process: sim + gait controller + a 5 Hz policy, optionally recorded.

The fast collection path (``more-ros collect`` without ``--through-ros``) and
``more-ros eval --direct``. Per 2 ms physics tick the GaitController turns the
current command into torques; every ``1 / DECISION_HZ`` s the policy reads
``sim.privileged()`` and the camera renders; joint states and odometry are
recorded at ``STATE_HZ``; the task status is recorded when it changes.

The timing is the node graph's, so that the same seed gives the same episode
both ways (measured: 300 of 300 eval episodes identical to the tick): a command
decided on tick k's image drives the legs from tick k + 1 (through the graph it
arrives after the gait controller has answered tick k's joint state), it is
rounded to float32 as /more/command (Float32MultiArray) carries it, the
controller's velocity feedback is the base velocity of the last /odom tick
(``ODOM_RATE_HZ``), held in between, and its orientation is the IMU sensor's,
as gait_controller_node reads them.

When the sim decides the episode, a last frame (image + the policy's final
command, T = 1 for an expert that reached its goal) is recorded at the deciding tick.
With ``finish_s`` (collection), a success is instead followed for up to that long
while the policy still walks: an expert that stops inside the success radius
(go_to, go_avoid) is recorded walking on to its stop, the last frame its T = 1.
The result keeps the sim's decision (success, reason, the deciding time).

With a ``driver`` (DAgger): the driver, a VlaSession over a learned policy (as
the VLA node runs it), chooses from the camera image the command the robot
executes, while ``policy`` (the expert) labels every frame: the recorded
command is the expert's, in the states the driver leads to, and the command the
driver executed goes beside it (topics.COMMAND_EXECUTED), so that the episode
is also a transition of the MDP for offline RL.

Bag stamps are sim time plus ``t0_ns``, so episodes of one bag follow each other.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from more_ros import command as cmd
from more_ros import go2
from more_ros.experts.base import DECISION_HZ
from sim_bridge.bridge import ODOM_RATE_HZ

STATE_HZ = 50.0


@dataclass
class EpisodeResult:
    task: str
    seed: int
    instruction: str
    policy: str
    quality: str
    success: bool
    reason: str
    duration_s: float
    decisions: int
    end_ns: int


def run_episode(sim, controller, policy, task: str, seed: int, rng: np.random.Generator, writer=None,
                t0_ns: int = 0, driver=None, finish_s: float = 0.0) -> EpisodeResult:
    """Run ``policy`` on ``task``/``seed`` until the sim decides; record to ``writer`` (a RunWriter).

    ``driver`` (a more_ros.model.vla_session.VlaSession), if given, drives instead of ``policy``,
    which then only labels the frames; ``finish_s``: how long a success may be followed
    until the policy's T = 1 (see the module docstring).
    """
    info = sim.reset(task, seed)
    controller.reset()
    priv = sim.privileged()
    policy.reset(priv, rng)
    dt = go2.CONTROL_DT_S
    decide_every = max(1, round(1.0 / (DECISION_HZ * dt)))
    state_every = max(1, round(1.0 / (STATE_HZ * dt)))
    stamp = lambda: t0_ns + int(round(sim.time_s * 1e9))  # noqa: E731
    status = sim.task_status()
    if writer is not None:
        writer.status(stamp(), status)
        writer.instruction(stamp(), info.instruction)
    if driver is not None:
        driver.set_instruction(info.instruction)
    odom_every = max(1, round(1.0 / (ODOM_RATE_HZ * dt)))
    command = decided = velocity = None  # None: the controller keeps its command (it stands after reset)
    decisions = 0
    tick = 0
    outcome = decided_s = None  # the sim's decision and its time
    while True:
        if tick % state_every == 0 and writer is not None:
            _record_state(sim, writer, stamp())
        if tick % decide_every == 0:
            label = np.asarray(policy.act(sim.privileged()), dtype=np.float64)
            decisions += 1
            image = sim.render_camera() if writer is not None or driver is not None else None
            if writer is not None:
                writer.image(stamp(), image)
                writer.command(stamp(), label)
            if driver is None:
                decided = _as_sent(label)
            else:
                driven = driver.step(image)  # None once its T = 1 ended the episode: the last
                if driven is not None:       # command stays in force, as through the graph
                    decided = _as_sent(driven)
                executed = decided if decided is not None else command  # what the robot does from here on
                if writer is not None and executed is not None:
                    writer.executed_command(stamp(), executed)
        if tick % odom_every == 0:
            velocity = sim.base_linear_velocity_body()
        imu = sim.imu()
        torques = controller.step(command, sim.joint_positions(), sim.joint_velocities(), imu["quaternion"],
                                  imu["gyro"], velocity)
        command, decided = decided, None  # a decision drives the legs from the next tick on
        sim.step(torques)
        tick += 1
        if outcome is None:
            status = sim.task_status()
            if status["phase"] != "running":
                outcome, decided_s = status, sim.time_s
        if outcome is not None and not (outcome["success"] and sim.time_s - decided_s < finish_s
                                        and not cmd.is_terminal(label)):
            break
    final = np.asarray(policy.act(sim.privileged()), dtype=np.float64)
    if writer is not None:
        t = stamp()
        _record_state(sim, writer, t)
        writer.image(t, sim.render_camera())
        writer.command(t, final)
        if driver is not None and command is not None:
            writer.executed_command(t, command)
        writer.status(t, outcome)
    return EpisodeResult(task, int(seed), info.instruction, policy.name, policy.quality, bool(outcome["success"]),
                         str(outcome["reason"]), float(decided_s), decisions + 1, stamp())


def _as_sent(command: np.ndarray) -> np.ndarray:
    """The command as the gait controller receives it through the graph (float32 on the wire)."""
    return np.asarray(command, dtype=np.float32).astype(np.float64)


def _record_state(sim, writer, t_ns: int) -> None:
    writer.joint_state(t_ns, sim.joint_positions(), sim.joint_velocities())
    writer.odometry(t_ns, sim.base_position(), sim.base_quaternion(), sim.base_linear_velocity_body(),
                    sim.base_angular_velocity_body())
