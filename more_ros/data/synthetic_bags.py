"""Synthetic recorded runs: bags in the recorded schema without running the simulator.

For the conversion benchmark and for the converter's bad-input tests. The
rates are the collector's: images and commands at 5 Hz, joint states and
odometry at 50 Hz, task status on change; episodes alternate success / failure.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from more_ros import command as cmd
from more_ros import go2, topics
from more_ros.data.bagwriter import RunWriter, SplitBagWriter
from more_ros.data.episodes import POLICIES_KEY

IMAGE_HZ = 5
STATE_HZ = 50


def synthetic_image(step: int, size: int = 120) -> np.ndarray:
    """A smooth scene-like picture that changes with ``step`` (compresses like a render)."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    img = np.stack([180 * x + 40 * np.sin(6 * y + 0.3 * step), 120 + 80 * y, 200 - 90 * x * y], -1)
    c = 20 + (5 * step) % (size - 40)
    img[size // 3: size // 3 + 24, c: c + 24] = (220, 40, 40)
    return np.clip(img, 0, 255).astype(np.uint8)


def write_synthetic_bag(path: str | Path, num_episodes: int = 3, frames_per_episode: int = 10,
                        image_size: int = 120, skip_topics=(), empty_episode: int | None = None) -> Path:
    """Write a bag of ``num_episodes``; ``skip_topics`` are left out, ``empty_episode`` gets no images."""
    rng = np.random.default_rng(0)
    bag = SplitBagWriter(path)
    out = RunWriter(bag)
    t_ns = 0
    tick_ns = int(1e9 / STATE_HZ)
    policies = {}
    for ep in range(num_episodes):
        task, seed = "go_to", ep
        instruction = f"go to the red ball {'slowly' if ep % 2 else 'quickly'}"
        success = ep % 2 == 0
        policies[f"{task}:{seed}"] = {"policy": "expert" if success else "noisy",
                                      "quality": "expert" if success else "suboptimal"}
        status = {"task": task, "seed": seed, "instruction": instruction, "phase": "running",
                  "success": False, "reason": "", "time_s": 0.0}
        if topics.TASK_STATUS not in skip_topics:
            out.status(t_ns, status)
        if topics.INSTRUCTION not in skip_topics:
            out.instruction(t_ns, instruction)
        ticks = frames_per_episode * STATE_HZ // IMAGE_HZ
        for k in range(ticks):
            stamp = t_ns + k * tick_ns
            q = go2.HOME_POSE + 0.1 * np.sin(0.2 * k + np.arange(12))
            if topics.JOINT_STATES not in skip_topics:
                out.joint_state(stamp, q, rng.normal(size=12))
            if topics.ODOM not in skip_topics:
                out.odometry(stamp, [0.02 * k, 0.0, 0.28], [1, 0, 0, 0], [0.5, 0, 0], [0, 0, 0.1])
            if k % (STATE_HZ // IMAGE_HZ) == 0:
                frame = k // (STATE_HZ // IMAGE_HZ)
                last = frame == frames_per_episode - 1
                if ep != empty_episode and topics.CAMERA_IMAGE not in skip_topics:
                    out.image(stamp, synthetic_image(frame + 7 * ep, image_size))
                if topics.COMMAND not in skip_topics:
                    command = cmd.make_command("trot", vx=0.3 + 0.01 * frame, wz=-0.2, T=1.0 if last else 0.0)
                    out.command(stamp + 1_000_000, command)
        end = t_ns + (ticks - 1) * tick_ns
        if topics.TASK_STATUS not in skip_topics:
            final = dict(status, phase="success" if success else "failure", success=success,
                         reason="reached" if success else "time limit 20 s", time_s=(ticks - 1) / STATE_HZ)
            out.status(end, final)
        bag.flush()
        t_ns = end + 10 * tick_ns
    bag.custom_data[POLICIES_KEY] = json.dumps(policies, sort_keys=True)
    bag.close()
    return Path(path)
