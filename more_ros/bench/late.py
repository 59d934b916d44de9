"""``more-ros bench late``: falls when the gait controller's torques arrive late, as in real-time mode.

In sim_node's real-time mode the sim steps five 2 ms ticks per 10 ms timer callback and the gait
controller, in another process, answers each tick's joint state; its answers reach the sim after
the batch, and after a longer wait whenever its process waits for a core (a loaded 2-core
machine). This benchmark replays that timing without ROS, on sim_bridge.SimLoop and
GaitController, so that a change to either can be judged in numbers:

* the controller answers every state, in order, at the end of each 5-tick batch;
* after a batch, with chance ``--stall-chance`` it stalls for ``--stall-ms`` (its states queue up
  and are answered together when it wakes; the sim keeps stepping on the last answer);
* the command walks (trot, pace, bound; 0.33, 0.67, 1.0 m/s), turns (wz = 0.6 sin t) and every
  ``--toggle-s`` stands for 0.1 s (T = 1), as a command stream with gaps does.

Each run is ``--seconds`` of sim time from a stand; ``falls`` counts the runs that fell, for
late torques held as they came (late_torque_kp = late_torque_kd = 0) and with the motor-side
PD of config/sim.yaml (or ``--kp``/``--kd``). Runs are seeded: the same arguments give the same
stalls for every row.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np
from tqdm import tqdm

from more_ros import command as cmd
from more_ros import go2
from more_ros.bench import report
from more_ros.config import find, load_params
from more_ros.control.controller import GaitController, GaitParams
from sim_bridge.bridge import SimLoop
from sim_bridge.sim import Go2Sim

BATCH_TICKS = 5  # sim_node: a 10 ms timer, 2 ms ticks
STAND_S = 0.1
RUN_GAITS = ("trot", "trot", "pace", "bound")
RUN_SPEEDS = (0.33, 0.67, 1.0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--runs", type=int, default=32, help="runs per row (seeds 0 .. RUNS-1)")
    parser.add_argument("--seconds", type=float, default=6.0, help="sim seconds per run")
    parser.add_argument("--stall-chance", type=float, default=0.05,
                        help="chance per 10 ms batch that the controller then stalls")
    parser.add_argument("--stall-ms", type=float, default=100.0, help="length of a stall (ms)")
    parser.add_argument("--toggle-s", type=float, default=0.3,
                        help="every TOGGLE_S the command stands for 0.1 s (0: never)")
    parser.add_argument("--kp", type=float, default=None, help="late_torque_kp of the second row "
                        "(default: config/sim.yaml's)")
    parser.add_argument("--kd", type=float, default=None, help="late_torque_kd of the second row")


def command_at(base: np.ndarray, t_s: float, toggle_s: float) -> np.ndarray:
    c = base.copy()
    c[cmd.INDEX["wz"]] = 0.6 * np.sin(t_s)
    if toggle_s > 0 and t_s % toggle_s >= toggle_s - STAND_S:
        c[cmd.INDEX["T"]] = 1.0
    return c


def late_run(seed: int, kp: float, kd: float, args) -> bool:
    """One run; whether the robot fell."""
    rng = np.random.default_rng(seed)
    sim = Go2Sim(image_width=32, image_height=32)
    try:
        loop = SimLoop(sim, late_kp=kp, late_kd=kd)
        loop.reset(None, seed)
        ctl = GaitController(GaitParams.from_config())
        base = cmd.make_command(RUN_GAITS[seed % len(RUN_GAITS)])
        base[cmd.INDEX["vx"]] = RUN_SPEEDS[seed % len(RUN_SPEEDS)]
        stall_ticks = int(round(args.stall_ms * 1e-3 / go2.CONTROL_DT_S))
        queue, stalled = [], 0
        for k in range(int(round(args.seconds / go2.CONTROL_DT_S))):
            queue.append((sim.joint_positions(), sim.joint_velocities(), sim.base_quaternion(),
                          sim.base_angular_velocity_body(), sim.base_linear_velocity_body(), loop.stamp_ns,
                          sim.time_s))
            if k == 0 or (k % BATCH_TICKS == BATCH_TICKS - 1 and stalled <= 0):
                for q, dq, quat, gyro, lin, stamp, t_s in queue:
                    ctl.set_command(command_at(base, t_s, args.toggle_s))
                    tau = ctl.step(None, q, dq, quat, gyro, lin)
                loop.set_torques(tau, stamp)  # the newest answer is the one in force
                queue = []
                if rng.random() < args.stall_chance:
                    stalled = stall_ticks
            stalled -= 1
            loop.advance(None)
            if sim.fallen:
                return True
        return False
    finally:
        sim.close()


def run(args) -> int:
    sim_params = load_params(find("sim.yaml"), "sim_node")
    kp = sim_params["late_torque_kp"] if args.kp is None else args.kp
    kd = sim_params["late_torque_kd"] if args.kd is None else args.kd
    rows = {"held": (0.0, 0.0), "motor_pd": (kp, kd)}
    progress = tqdm(total=len(rows) * args.runs, file=sys.stderr, desc="bench late")
    result = {}
    for name, (row_kp, row_kd) in rows.items():
        falls = 0
        for seed in range(args.runs):
            falls += late_run(seed, row_kp, row_kd, args)
            progress.update()
        result[name] = {"late_torque_kp": row_kp, "late_torque_kd": row_kd, "falls": falls, "runs": args.runs}
    progress.close()
    stands = f"stand for {STAND_S:g} s every {args.toggle_s:g} s" if args.toggle_s > 0 else "no stands"
    result["timing"] = (f"answers after each {BATCH_TICKS}-tick batch; stalls of {args.stall_ms:g} ms with chance "
                        f"{args.stall_chance:g} per batch; {stands}; {args.seconds:g} s runs")
    return report(result, args.json)
