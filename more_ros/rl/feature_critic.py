"""``more-ros critic``: a critic fitted on a trained policy's frozen features, for weighted imitation.

    more-ros critic --policy runs/train/table2_wo_rl/model.safetensors --data runs/data/table2_ds \\
        --out runs/train/table2_iql_critic

Not the paper's method (named so wherever it is used). The Q-functions that the objective "rl"
learns inside MoRE barely tell a successful episode's frames from a failed one's at this data
scale (ROC area 0.56-0.59 on the Table II data: docs/experiments.md): one pass over the data
(4,000 steps of 16) is little for value to travel back 100 decisions. Here the policy's network is
read once, every frame's state features cached (the final hidden state at the last prompt
position, the one the first action token is predicted from), and small networks on them are
fitted for many passes with implicit Q-learning (IQL, Kostrikov et al. 2022):

    V(s)    <- expectile_tau of Q'(s, a) over the data's actions       (never a max over bins)
    Q(s, a) <- r + gamma (1 - done) V(s')                              (two Q nets, the min used)

with a the executed 12-D command (its bins scaled to [-1, 1]) and the robot's joint state and
odometry beside the features. The advantage A(s, a) = Q(s, a) - V(s) of every frame, cross-fitted
(each frame scored by a critic fitted on the other folds' episodes: ``folds``), goes to
``advantages.npz``, which ``more-ros train`` (objective critic_weighted, awr_advantage "frame")
reads to weigh each frame's cross-entropy by exp(A / T), as AWR does.

Writes under --out: ``features.npy`` (a cache, keyed in ``features.json`` by the policy's sha256 and
the dataset: a killed run does not read the policy again),
``critic.pt``, ``critic.json`` (settings and diagnostics on the held-out episodes) and, last,
``advantages.npz``, the stage's output.
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm

from more_ros import command as cmd
from more_ros.config import parse_sets
from more_ros.data.dataset import MoreDataset
from more_ros.model import checkpoint as ckpt
from more_ros.model.tokens import patchify, prepare_images
from more_ros.rl.diagnostics import held_out, roc_auc, spearman
from more_ros.rl.losses import logged_return

ADVANTAGES = "advantages.npz"


@dataclass
class CriticConfig:
    gamma: float = 0.98
    expectile: float = 0.7        # IQL's tau: 0.5 is SARSA's mean, towards 1 the best action the data took
    steps: int = 10000            # per fold
    batch_size: int = 512
    lr: float = 3e-4
    weight_decay: float = 1e-4
    hidden: int = 256
    target_tau: float = 0.005     # Polyak rate of the Q nets' target copies
    state: bool = True            # the joint state and odometry beside the policy's features
    holdout_every: int = 40       # the trainer's held-out episodes: never fitted, the diagnostics' frames
    # cross-fitting: K critics, each fitted on the episodes of K - 1 folds (episode index % K) and
    # scoring the frames of the other, so that no frame's advantage comes from a critic that fitted
    # its episode (fitted there, V(s) has learnt Q(s, a) of the one action taken in s, and A = Q - V
    # shrinks towards 0); 1: one critic, scoring the frames it fitted
    folds: int = 2
    seed: int = 0
    feature_batch: int = 64

    def __post_init__(self):
        if not 0.5 <= self.expectile < 1.0:
            raise ValueError(f"expectile={self.expectile} must be in [0.5, 1)")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma={self.gamma} must be in (0, 1]")
        if self.steps < 1 or self.batch_size < 1 or self.hidden < 1 or self.folds < 1:
            raise ValueError("steps, batch_size, hidden and folds must be positive")


@torch.no_grad()
def policy_features(model, dataset: MoreDataset, batch: int = 64, progress: bool = True) -> np.ndarray:
    """(frames, d) float32: the policy's final hidden state at the last prompt position of every frame."""
    model.eval()
    out = np.zeros((len(dataset), model.cfg.hidden_size), dtype=np.float32)
    size, p = model.cfg.image_size, model.cfg.patch_size
    for start in tqdm(range(0, len(dataset), batch), desc="features", unit="batch", disable=not progress):
        rows = range(start, min(start + batch, len(dataset)))
        images = prepare_images(np.stack([dataset.image(i) for i in rows]), size)
        ids = model.layout.prefix_ids([dataset.instructions[i] for i in rows])
        h = model.decoder(model.embed(patchify(images, p), ids),
                          attended=model.layout.attended(ids), tail=1)
        out[start:start + len(rows)] = h[:, -1].float().numpy()
    return out


def _mlp(inputs: int, hidden: int) -> nn.Module:
    return nn.Sequential(nn.Linear(inputs, hidden), nn.LayerNorm(hidden), nn.ReLU(),
                         nn.Linear(hidden, hidden), nn.LayerNorm(hidden), nn.ReLU(), nn.Linear(hidden, 1))


class FeatureCritic(nn.Module):
    """V(s) and two Q(s, a) on standardised state inputs; a: the 12 action bins scaled to [-1, 1]."""

    def __init__(self, state_dim: int, hidden: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(state_dim))
        self.register_buffer("scale", torch.ones(state_dim))
        self.v = _mlp(state_dim, hidden)
        self.q1 = _mlp(state_dim + cmd.NUM_DIMS, hidden)
        self.q2 = _mlp(state_dim + cmd.NUM_DIMS, hidden)

    def standardise(self, s: torch.Tensor) -> torch.Tensor:
        return (s - self.mean) / self.scale

    @staticmethod
    def action_input(bins: torch.Tensor) -> torch.Tensor:
        return bins.float() / (cmd.NUM_BINS - 1) * 2 - 1

    def value(self, s: torch.Tensor) -> torch.Tensor:
        return self.v(self.standardise(s)).squeeze(-1)

    def qs(self, s: torch.Tensor, bins: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([self.standardise(s), self.action_input(bins)], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


def expectile_loss(diff: torch.Tensor, tau: float) -> torch.Tensor:
    """IQL's asymmetric square: |tau - 1(diff < 0)| diff^2, diff = target - prediction."""
    return (torch.abs(tau - (diff < 0).float()) * diff.pow(2)).mean()


def transitions(dataset: MoreDataset) -> dict[str, np.ndarray]:
    """Per frame: the next frame's index (itself at an episode's end), the reward and whether it ends."""
    done = dataset.dones | (dataset.steps_to_end == 0)
    nxt = np.where(done, np.arange(len(dataset)), np.arange(len(dataset)) + 1)
    return {"next": nxt, "reward": dataset.rewards.astype(np.float32), "done": done}


def fit(states: np.ndarray, bins: np.ndarray, trans: dict[str, np.ndarray], train: np.ndarray,
        cfg: CriticConfig, progress: bool = True) -> tuple[FeatureCritic, list[dict]]:
    """IQL on cached states (frames, D) and executed bins (frames, 12); ``train``: the frames fitted."""
    torch.manual_seed(cfg.seed)
    s_all, a_all = torch.from_numpy(states), torch.from_numpy(bins).long()
    nxt, reward = torch.from_numpy(trans["next"]), torch.from_numpy(trans["reward"])
    live = torch.from_numpy(~trans["done"]).float()
    critic = FeatureCritic(states.shape[1], cfg.hidden)
    fitted = s_all[torch.from_numpy(train)]
    critic.mean.copy_(fitted.mean(0))
    critic.scale.copy_(fitted.std(0).clamp(min=1e-4))
    online = (critic.q1, critic.q2)
    slow = [copy.deepcopy(m).requires_grad_(False) for m in online]  # the Q nets' Polyak copies
    opt = torch.optim.AdamW(critic.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    frames = torch.from_numpy(np.flatnonzero(train))
    gen = torch.Generator().manual_seed(cfg.seed)
    log = []
    bar = tqdm(range(cfg.steps), desc="critic", unit="step", disable=not progress)
    for step in bar:
        idx = frames[torch.randint(len(frames), (cfg.batch_size,), generator=gen)]
        s, a = s_all[idx], a_all[idx]
        with torch.no_grad():
            x = torch.cat([critic.standardise(s), critic.action_input(a)], dim=-1)
            q_target = torch.minimum(slow[0](x), slow[1](x)).squeeze(-1)
            y = reward[idx] + cfg.gamma * live[idx] * critic.value(s_all[nxt[idx]])
        v_loss = expectile_loss(q_target - critic.value(s), cfg.expectile)
        q1, q2 = critic.qs(s, a)
        q_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        opt.zero_grad(set_to_none=True)
        (v_loss + q_loss).backward()
        opt.step()
        with torch.no_grad():
            for net, twin in zip(online, slow):
                for p, t in zip(net.parameters(), twin.parameters()):
                    t.lerp_(p, cfg.target_tau)
        if step % 500 == 0 or step == cfg.steps - 1:
            v, q = float(v_loss.detach()), float(q_loss.detach())
            log.append({"step": step, "v_loss": round(v, 6), "q_loss": round(q, 6)})
            bar.set_postfix(v=f"{v:.4f}", q=f"{q:.4f}")
    return critic.eval(), log


@torch.no_grad()
def evaluate(critic: FeatureCritic, states: np.ndarray, bins: np.ndarray) -> dict[str, np.ndarray]:
    """Per frame: V(s), Q(s, a) (the min of the two) and A = Q - V."""
    s, a = torch.from_numpy(states), torch.from_numpy(bins).long()
    v, (q1, q2) = critic.value(s), critic.qs(s, a)
    q = torch.minimum(q1, q2)
    return {"value": v.numpy(), "q": q.numpy(), "advantage": (q - v).numpy()}


def diagnostics(out: dict[str, np.ndarray], dataset: MoreDataset, frames: np.ndarray, gamma: float) -> dict:
    """How the critic sorts ``frames``: ROC areas for success against failure frames, rank correlation
    of V with the logged return, and the mean advantage by source and outcome."""
    success = dataset.successes[frames]
    quality = np.array([dataset.qualities[i] for i in frames])
    logged = logged_return(torch.from_numpy(success), torch.from_numpy(dataset.steps_to_end[frames]), gamma).numpy()
    result = {"frames": int(len(frames)),
              "V_auc_success_vs_failure": round(roc_auc(out["value"][frames], success), 3),
              "A_auc_success_vs_failure": round(roc_auc(out["advantage"][frames], success), 3),
              "V_spearman_logged_return": round(spearman(out["value"][frames], logged), 3),
              "advantage_std": round(float(out["advantage"][frames].std()), 4),
              "mean_advantage": {}}
    for q in sorted(set(quality)):
        for outcome, name in ((True, "success"), (False, "failure")):
            mask = (quality == q) & (success == outcome)
            if mask.any():
                result["mean_advantage"][f"{q} {name}"] = round(float(out["advantage"][frames][mask].mean()), 4)
    return result


def cross_fit(states: np.ndarray, bins: np.ndarray, trans: dict[str, np.ndarray], episodes: np.ndarray,
              fittable: np.ndarray, cfg: CriticConfig, progress: bool = True) -> tuple[list[FeatureCritic],
                                                                                       dict[str, np.ndarray], list]:
    """``cfg.folds`` critics (``fit``) and every frame's V, Q and A from the one whose fold holds its
    episode (only ``fittable`` frames are fitted); with one fold, a single critic scores every frame."""
    folds = cfg.folds
    fold = episodes % folds
    out = {key: np.zeros(len(states), np.float32) for key in ("value", "q", "advantage")}
    critics, logs = [], []
    for k in range(folds):
        fitted = fittable & (fold != k) if folds > 1 else fittable
        if not fitted.any():
            raise ValueError(f"fold {k} of {folds}: no episode left to fit")
        critic, log = fit(states, bins, trans, fitted, replace(cfg, seed=cfg.seed + k), progress)
        scored = fold == k
        for key, values in evaluate(critic, states[scored], bins[scored]).items():
            out[key][scored] = values
        critics.append(critic)
        logs.append(log)
    return critics, out, logs


def dataset_identity(dataset: MoreDataset) -> dict:
    return {"frames": len(dataset), "episodes": len(dataset.episodes), "root": str(dataset.root)}


def load_advantages(path: str | Path, dataset) -> np.ndarray:
    """The per-frame advantages of ``path`` (an advantages.npz), refused unless made from ``dataset``."""
    path = Path(path)
    if path.suffix != ".npz" or not path.is_file():
        raise FileNotFoundError(f"{path}: not an advantages file (more-ros critic writes {ADVANTAGES})")
    with np.load(path) as f:
        advantage, frames = f["advantage"], int(f["frames"])
    if frames != len(dataset) or len(advantage) != len(dataset):
        raise ValueError(f"{path}: advantages of {frames} frames, but the dataset has {len(dataset)}: "
                         f"it was made from another dataset")
    return advantage.astype(np.float32)


def cached_features(out: Path, model, meta: dict, dataset: MoreDataset, batch: int, progress: bool) -> np.ndarray:
    """``policy_features``, cached in out/features.npy and read back only for the same policy weights
    (a sha256 of its trained tensors, its backbone) and dataset; written whole or not at all."""
    cache, key_file = out / "features.npy", out / "features.json"
    key = {"policy_sha256": ckpt.tensors_digest(model.trainable_state()), "backbone": meta.get("backbone"),
           **dataset_identity(dataset)}
    if cache.is_file() and key_file.is_file() and json.loads(key_file.read_text()) == key:
        return np.load(cache)
    features = policy_features(model, dataset, batch, progress)
    with open(cache.with_suffix(".tmp"), "wb") as f:  # np.save on a handle: it keeps the name
        np.save(f, features)
    key_file.unlink(missing_ok=True)  # no key beside a cache being replaced
    cache.with_suffix(".tmp").replace(cache)
    key_file.write_text(json.dumps(key) + "\n")
    return features


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", required=True, metavar="CKPT",
                        help="a trained policy file (model.safetensors) whose frozen features the critic reads")
    parser.add_argument("--data", required=True, help="the dataset (more-ros bag2dataset) to fit and weigh")
    parser.add_argument("--out", required=True, help="output directory (advantages.npz, critic.json, ...)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help=f"a critic setting (repeatable): {', '.join(f.name for f in fields(CriticConfig))}")
    parser.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args) -> int:
    values = parse_sets(args.set, "more-ros critic")
    known = {f.name for f in fields(CriticConfig)}
    if set(values) - known:
        print(f"error: --set {', '.join(sorted(set(values) - known))}: not a critic setting "
              f"({', '.join(sorted(known))})", file=sys.stderr)
        return 2
    try:
        cfg = CriticConfig(**values)
    except (TypeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.threads:
        torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = not args.no_progress
    try:
        model, meta = ckpt.load_model(args.policy)
    except (ckpt.CheckpointError, FileNotFoundError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    dataset = MoreDataset(args.data, model.cfg.image_size, next_image=False)
    features = cached_features(out, model, meta, dataset, cfg.feature_batch, progress)
    states = np.concatenate([features, dataset.states], axis=1) if cfg.state else features
    bins = np.asarray(dataset.executed_tokens, dtype=np.int64)
    held = held_out(dataset, cfg.holdout_every)
    # a DAgger frame whose executed command was not recorded has no transition to fit (it is scored)
    fittable = ~held & dataset.executed_known
    if not fittable.any():
        print(f"error: {args.data}: no episode to fit (holdout_every {cfg.holdout_every} holds out every one, "
              f"or no executed command is recorded)", file=sys.stderr)
        return 2
    try:
        critics, values_out, logs = cross_fit(states, bins, transitions(dataset), dataset.episode_index, fittable,
                                              cfg, progress)
    except ValueError as exc:
        print(f"error: {args.data}: {exc}", file=sys.stderr)
        return 2
    # "train": the fitted episodes' frames, each scored out of fold (in sample with folds 1)
    report = {"config": asdict(cfg), "policy": str(args.policy), "dataset": dataset_identity(dataset),
              "log": logs,
              "held_out": diagnostics(values_out, dataset, np.flatnonzero(held), cfg.gamma) if held.any() else None,
              "train": diagnostics(values_out, dataset, np.flatnonzero(~held), cfg.gamma)}
    torch.save([critic.state_dict() for critic in critics], out / "critic.pt")
    (out / "critic.json").write_text(json.dumps(report, indent=1) + "\n")
    tmp = out / "advantages.tmp.npz"
    np.savez(tmp, frames=len(dataset), **values_out)
    tmp.replace(out / ADVANTAGES)
    print(json.dumps({k: report[k] for k in ("held_out", "train")}, indent=1))
    return 0
