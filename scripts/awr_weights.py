"""What outcome-weighted imitation (`awr_advantage: success`) makes of a dataset with a given critic.

For every ``--every``-th training frame (the episodes that `holdout_every: 40` keeps for training)
it computes the advantage A = outcome - V(s) (losses.critic_advantages, V the critic's first
dimension's best bin) and the weight exp(A / T) over the mean, capped at 8 (losses.advantage_weights,
as the trainer does per batch), and prints, per group of frames, their count, mean V, mean A, mean weight and
share of the total weight: by source (expert or sub-optimal) and outcome, by frames to the
episode's end, standing (|vx|, |vy|, |wz| < 0.05) or moving, and by the episode's policy. The
area under the ROC curve of V for success against failure frames says how well the critic tells
them apart (0.5: not at all).

    .venv/bin/python scripts/awr_weights.py runs/data/table2_ds runs/train/table2_more_sarsa
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from more_ros import command
from more_ros.data.dataset import MoreDataset
from more_ros.model import checkpoint as ckpt
from more_ros.model.tokens import patchify
from more_ros.rl.diagnostics import held_out, roc_auc
from more_ros.rl.losses import advantage_weights, critic_advantages
from more_ros.rl.trainer import TrainConfig

STAND_SPEED = 0.05  # |vx|, |vy| (m/s) and |wz| (rad/s) under this: a standing command
MAX_WEIGHT = TrainConfig.awr_max_weight  # the trainer's cap, as the row was trained


def outcome_advantages(critic, dataset: MoreDataset, frames: np.ndarray, batch: int = 64) -> np.ndarray:
    """A = the episode's outcome - V(s) per frame, as the trainer's ``awr_advantage: success``."""
    layout, advantages = critic.layout, []
    with torch.no_grad():
        for start in range(0, len(frames), batch):
            items = [dataset[int(i)] for i in frames[start:start + batch]]
            images = torch.stack([it["image"] for it in items])
            bins = torch.stack([it["executed_tokens"] for it in items])
            logits = critic(patchify(images, critic.cfg.patch_size),
                            layout.prefix_ids([it["instruction"] for it in items]), layout.action_ids(bins))
            outcome = torch.stack([it["success"] for it in items]).float()
            advantages.append(critic_advantages(logits, bins, layout, returns=outcome))
    return torch.cat(advantages).numpy()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", help="a converted dataset directory (more-ros bag2dataset)")
    parser.add_argument("critic", help="the critic's training run directory (its model.safetensors)")
    parser.add_argument("--temperature", type=float, default=0.3, help="T of exp(A / T) (default 0.3)")
    parser.add_argument("--every", type=int, default=16, help="every N-th frame (default 16)")
    parser.add_argument("--holdout-every", type=int, default=40, help="the run's holdout_every (default 40)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    critic, _ = ckpt.load_model(f"{args.critic}/model.safetensors")
    critic.eval()
    data = MoreDataset(args.dataset, critic.cfg.image_size, next_image=False)
    frames = np.arange(0, len(data), args.every)
    frames = frames[~held_out(data, args.holdout_every)[frames]]  # the frames the run trained on
    advantage = outcome_advantages(critic, data, frames)
    policy_of = {e["episode_index"]: e.get("policy") or "unknown" for e in data.episodes}
    success = data.successes[frames]  # every frame carries its episode's outcome
    value = success - advantage
    policy = np.array([policy_of[int(data.episode_index[i])] for i in frames])
    quality = np.array([data.qualities[i] for i in frames])
    to_end = data.steps_to_end[frames]
    speeds = np.abs(command.decode(data.executed_tokens[frames])[:, :3])
    stand = (speeds < STAND_SPEED).all(axis=1)
    weight = advantage_weights(torch.from_numpy(advantage), args.temperature, MAX_WEIGHT).numpy()
    groups = {}

    def group(name, mask):
        if mask.any():
            groups[name] = {"frames": int(mask.sum()), "V": round(float(value[mask].mean()), 3),
                            "A": round(float(advantage[mask].mean()), 3),
                            "weight": round(float(weight[mask].mean()), 3),
                            "share": round(float(weight[mask].sum() / weight.sum()), 3)}

    for q in sorted(set(quality)):
        for outcome, name in ((True, "success"), (False, "failure")):
            group(f"{q} {name}", (quality == q) & (success == outcome))
    for low, high in ((0, 10), (10, 50), (50, 150), (150, None)):
        span = (to_end >= low) & (to_end < (high or np.inf))
        group(f"success, {low}-{high or ''} frames to the end", success & span)
        group(f"failure, {low}-{high or ''} frames to the end", ~success & span)
    for moving, name in ((False, "standing"), (True, "moving")):
        group(f"{name}, success", (stand != moving) & success)
        group(f"{name}, failure", (stand != moving) & ~success)
    for p in sorted(set(policy)):
        group(f"policy {p}", policy == p)
        group(f"policy {p}, standing", (policy == p) & stand)
    result = {"frames": int(len(frames)), "temperature": args.temperature,
              "V_auc_success_vs_failure": round(roc_auc(value, success), 3),
              "standing_share": {"filtered_imitation": round(float((stand & success).sum() / max(1, success.sum())), 3),
                                 "weighted": round(float(weight[stand].sum() / weight.sum()), 3)},
              "groups": groups}
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
