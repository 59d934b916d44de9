"""What a Q-function has learnt, measured on held-out episodes (the trainer's ``diag_*`` metrics).

A greedy policy over Q works only if Q ranks the actions of a state, not only the states. On a
fixed set of held-out frames (teacher forced with the logged tokens) it reports:

- ``diag_q_mc_spearman``: rank correlation between Q(s, a_data) of the whole action (the last
  dimension's Q) and the logged return success * gamma^steps_to_end;
- ``diag_agree`` and ``diag_agree_<dim>``: the share of expert frames whose greedy bin (argmax
  over the dimension's valid bins, given the logged earlier dimensions) is the expert's;
- ``diag_action_gap_median``: the median over frames and dimensions of the best bin's Q minus the
  second best's (the histogram goes to TensorBoard as ``diag/action_gap``);
- ``diag_q_success`` / ``diag_q_failure``: mean Q(s, a_data) on frames of successful and failed
  episodes.

For an imitation run the same figures use sigmoid(logit), which is then a score, not a value.
"""
from __future__ import annotations

import numpy as np
import torch

from more_ros import command
from more_ros.model.tokens import patchify, prepare_images

# Frames whose logged action was executed (the return follows from it); relabelled frames are not.
EXECUTED = ("expert", "suboptimal")
EXPERT_LABELLED = ("expert", "relabelled")


def _mean_or_nan(values: np.ndarray) -> float:
    return float(values.mean()) if len(values) else float("nan")


def average_ranks(v: np.ndarray) -> np.ndarray:
    """0-based ranks of v, ties sharing their average rank."""
    order = np.argsort(v, kind="stable")
    r = np.empty(len(v))
    r[order] = np.arange(len(v))
    _, inverse, counts = np.unique(v, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=r)
    return (sums / counts)[inverse]


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Rank correlation (average ranks for ties); nan when either side is constant."""
    if len(x) < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(np.corrcoef(average_ranks(np.asarray(x, float)), average_ranks(np.asarray(y, float)))[0, 1])


def held_out(dataset, holdout_every: int) -> np.ndarray:
    """(frames,) bool: the frames of episodes whose index % holdout_every == holdout_every - 1."""
    if holdout_every <= 0:
        return np.zeros(len(dataset), dtype=bool)
    episodes = getattr(dataset, "episode_index", None)
    if episodes is None:
        episodes = [int(dataset[i]["episode_index"]) for i in range(len(dataset))]
    return np.asarray(episodes, dtype=np.int64) % holdout_every == holdout_every - 1


def roc_auc(scores: np.ndarray, positive: np.ndarray) -> float:
    """P(score of a positive > score of a negative), ties counting half; nan without both kinds."""
    positive = np.asarray(positive, bool)
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if not (n_pos and n_neg):
        return float("nan")
    ranks = average_ranks(np.asarray(scores, float)) + 1
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


class QDiagnostics:
    """Held-out frames picked once (evenly spaced, deterministic), measured on demand."""

    def __init__(self, dataset, held_out: np.ndarray, max_frames: int, image_size: int, gamma: float,
                 batch_size: int = 32):
        qualities = getattr(dataset, "qualities", None) or [dataset[i]["quality"] for i in range(len(dataset))]
        candidates = [i for i in np.flatnonzero(held_out) if qualities[i] in EXECUTED or qualities[i] == "relabelled"]
        if not candidates:
            raise ValueError("no held-out frames for the Q diagnostics (raise holdout_every's share)")
        picks = np.linspace(0, len(candidates) - 1, min(max_frames, len(candidates))).round().astype(int)
        self.indices = [int(candidates[p]) for p in np.unique(picks)]
        self.dataset, self.image_size, self.gamma, self.batch_size = dataset, image_size, gamma, batch_size
        self._batches = None

    def batches(self) -> list[dict]:
        if self._batches is None:  # decoded once, at the first measurement
            self._batches = []
            for start in range(0, len(self.indices), self.batch_size):
                items = [self.dataset[i] for i in self.indices[start:start + self.batch_size]]
                self._batches.append({
                    "image": prepare_images(torch.stack([it["image"] for it in items]), self.image_size),
                    "instruction": [it["instruction"] for it in items],
                    "bins": torch.stack([torch.as_tensor(it["action_tokens"]) for it in items]).long(),
                    "mc": np.array([float(it["success"]) * self.gamma ** int(it["steps_to_end"]) for it in items]),
                    "success": np.array([bool(it["success"]) for it in items]),
                    "executed": np.array([it["quality"] in EXECUTED for it in items]),
                    "expert": np.array([it["quality"] in EXPERT_LABELLED for it in items]),
                })
        return self._batches

    @torch.no_grad()
    def measure(self, model, device, autocast) -> dict:
        was_training = model.training
        model.eval()
        layout, p = model.layout, model.cfg.patch_size
        q_taken, greedy, gaps, keep = [], [], [], {k: [] for k in ("mc", "success", "executed", "expert")}
        bins_all = []
        try:
            for b in self.batches():
                bins = b["bins"].to(device)
                with autocast:
                    logits = model(patchify(b["image"], p).to(device), layout.prefix_ids(b["instruction"]).to(device),
                                   layout.action_ids(bins))
                q = torch.sigmoid(layout.action_logits(logits).float())           # (B, 12, 256)
                q_taken.append(q.gather(-1, bins.unsqueeze(-1)).squeeze(-1)[:, -1].cpu().numpy())
                greedy.append(q.argmax(-1).cpu().numpy())
                top2 = q.topk(2, dim=-1).values
                gaps.append((top2[..., 0] - top2[..., 1]).cpu().numpy())
                bins_all.append(b["bins"].numpy())
                for k, values in keep.items():
                    values.append(b[k])
        finally:
            model.train(was_training)
        q_last, greedy, gaps, bins = (np.concatenate(v) for v in (q_taken, greedy, gaps, bins_all))
        mc, success, executed, expert = (np.concatenate(keep[k]) for k in ("mc", "success", "executed", "expert"))
        out = {"diag_q_mc_spearman": spearman(q_last[executed], mc[executed]),
               "diag_action_gap_median": float(np.median(gaps)),
               "diag_q_success": _mean_or_nan(q_last[executed & success]),
               "diag_q_failure": _mean_or_nan(q_last[executed & ~success]),
               "diag_frames": float(len(q_last)),
               "action_gaps": torch.from_numpy(gaps.reshape(-1))}
        agree = (greedy[expert] == bins[expert]) if expert.any() else np.full((0, command.NUM_DIMS), np.nan)
        per_dim = agree.mean(0) if len(agree) else np.full(command.NUM_DIMS, np.nan)
        out["diag_agree"] = float(np.mean(per_dim))
        for name, value in zip(command.NAMES, per_dim):
            out[f"diag_agree_{name}"] = float(value)
        return out
