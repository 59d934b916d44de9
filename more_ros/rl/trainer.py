"""``more-ros train``: offline RL (or IL) fine-tuning of MoRE from a dataset.

    more-ros train --config config/train_more.yaml --data DIR --out runs/NAME
    more-ros train --config config/train_more.yaml --synthetic 2000 --out runs/smoke
    torchrun --nproc_per_node 2 -m more_ros.rl.trainer --config ... --out ...   (DDP; gloo on CPU)

Writes under --out: metrics.csv, tensorboard/, checkpoints/step_NNNNNNN.safetensors
(trainable weights + header, see model/checkpoint.py) with a matching
.state.safetensors (Adam moments, the EMA target network, the step), and at the
end model.safetensors (the policy file). A run whose --out already holds
checkpoints resumes from the newest complete one. Batches are drawn with
replacement from a generator seeded by (seed, step), so a resumed run sees
exactly the batches the uninterrupted run would have. The learning rate is a
function of the step (constant, or linear warm-up then cosine decay), so a
resumed run follows the same schedule. ``--init-from CKPT`` starts a fresh run
from another run's policy weights (fine-tuning; resuming takes precedence).

One step (objective "rl", paper eqs. 7-10):
    logits   = model(s_t, a_t)               online, teacher forced with the executed action
    targets  = eq. 7 from the EMA target network on (s_t, a_t) and s_{t+1}
    L        = bellman + alpha * conservative + invalid_weight * invalid + beta * L_MoE
               [+ bc_weight * cross-entropy of the expert-labelled frames' labels: "MoRE + BC"]
    target  <- (1 - tau) target + tau online  (Polyak, trainable weights only)
Objective "il": L = cross-entropy(a_t) + beta * L_MoE, a_t the recorded label.
Objective "critic_weighted" (not the paper's; one-step offline RL): a Q-function trained before by
the objective "rl" (``critic``, frozen) weighs each logged action's cross-entropy by
exp(A / awr_temperature), A = Q(s, a) - max_a' Q(s, a'); the policy acts from its own logits.
With awr_advantage "frame" the advantages are read from a file instead (``more-ros critic``: a
critic fitted on another policy's frozen features, rl/feature_critic.py).
With holdout_every and diagnostic_every, rl/diagnostics.py measures the Q-function on
held-out episodes (metrics diag_*).
"""
from __future__ import annotations

import argparse
import copy
import csv
import ctypes
import functools
import json
import math
import os
import random
import re
import sys
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.distributed as dist
from torch.func import functional_call
from torch.utils.data import DataLoader
from torch.utils.data import Dataset as TorchDataset
from tqdm import tqdm

from more_ros import command as cmd
from more_ros.config import config_path, find, load_params, parse_sets
from more_ros.data.dataset import MoreDataset
from more_ros.data.episodes import QUALITIES
from more_ros.model import checkpoint as ckpt
from more_ros.model.colours import COLOUR_SRGB
from more_ros.model.more import ADDABLE_PARTS, ModelConfig, MoreModel
from more_ros.model.rephrase import insert_fillers, rephrase
from more_ros.model.tokens import patchify, prepare_images
from more_ros.rl.diagnostics import EXPERT_LABELLED, QDiagnostics, held_out
from more_ros.rl.feature_critic import load_advantages
from more_ros.rl.losses import (LossWeights, advantage_weighted_imitation_loss, bellman_targets,
                                conservative_q_loss, critic_advantages, imitation_loss, logged_return,
                                switch_load_balancing_loss)
from more_ros.rl.synthetic_dataset import SyntheticDataset

SECTION = "more_train"
OBJECTIVES = ("rl", "il", "critic_weighted")
AWR_ADVANTAGES = ("q", "return", "success", "per_dimension", "frame")
DATA_FILTERS = ("all", "expert", "success")
BACKUPS = ("max", "sarsa")  # rl.losses.bellman_targets
CHECKPOINT_RE = re.compile(r"step_(\d+)\.safetensors$")


@dataclass
class TrainConfig:
    model_config: str = "model_small.yaml"  # file in config/ (or a path)
    variant: str = "more"                   # overrides the model config's variant
    objective: str = "rl"                   # "rl" (paper eq. 8) | "il" (cross-entropy, "w/o RL") | "critic_weighted"
    data_filter: str = "all"                # "all" | "expert" ("w/o sub-optimal data") | "success" (%BC)
    steps: int = 3000
    batch_size: int = 16                    # per process
    lr: float = 3e-4
    lr_schedule: str = "constant"           # "constant" | "cosine" (linear warm-up, then cosine to min_lr)
    warmup_steps: int = 0
    min_lr: float = 0.0
    init_from: str = ""                     # policy checkpoint whose weights start a fresh run (fine-tuning)
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    target_tau: float = 0.01                # Polyak rate of the EMA target network
    gamma: float = 0.98
    alpha: float = 0.5
    invalid_weight: float = 0.5
    beta: float = 0.002
    monte_carlo_bound: bool = True
    # Time-limit ends and cut-off records bootstrap (r + gamma max Q') instead of counting as
    # terminal: the state does not show the clock, so "the time ran out" is not its value.
    truncation_bootstrap: bool = False
    # the last dimension's backup spans this many frames (n-step return; 1: eq. 7's one-step backup)
    n_step: int = 1
    # "max": eq. 7's targets (the best bin of the next dimension / next state); "sarsa": the bin the
    # data took there, so the Q-function learnt is the behaviour policy's (not the paper's method)
    backup: str = "max"
    # > 0: the objective "rl" adds bc_weight x the imitation cross-entropy of the expert-labelled
    # frames' tokens (never a sub-optimal policy's). A combined objective ("MoRE + BC"), not the
    # paper's pure form.
    bc_weight: float = 0.0
    # Objective "critic_weighted": the Q-function (a policy file of an "rl" run on this data) whose
    # advantages weigh the imitation, the temperature of exp(A / T) and the cap of a frame's
    # weight after dividing by the batch mean. A departure from the paper, named so everywhere.
    critic: str = ""
    awr_temperature: float = 0.1
    awr_max_weight: float = 8.0
    # "q": A = Q(s, a) - V(s), both the critic's; "return": the logged return success * gamma^steps_to_end
    # in Q(s, a)'s place (AWR; a relabelled frame's label gets its episode's return, as if it had been
    # executed); "success": the episode's outcome undiscounted (1 reached the goal, 0 not) in its place,
    # so that a frame far from a successful end is not weighed as a failure (gamma^steps_to_end is
    # 0.13 at 100 frames); "per_dimension": each token weighted by what its bin adds to the Q of the bins
    # before it (losses.critic_advantages; with a SARSA critic, the advantage over the data's bin);
    # "frame": each frame's advantage as ``more-ros critic`` wrote it (critic: its advantages.npz; a
    # critic fitted on a policy's frozen features, rl/feature_critic.py), no critic network in the step
    awr_advantage: str = "q"
    # Q diagnostics (more_ros.rl.diagnostics) every diagnostic_every steps (0: never) on up to
    # diagnostic_frames frames of the held-out episodes: those whose index % holdout_every is
    # holdout_every - 1 (0: none held out), which are then never trained on.
    holdout_every: int = 0
    diagnostic_every: int = 0
    diagnostic_frames: int = 512
    checkpoint_every: int = 250
    keep_checkpoints: int = 3
    log_every: int = 10
    seed: int = 0
    mixed_precision: str = "auto"           # "auto" (bf16 on CUDA, off on CPU) | "bf16" | "off"
    threads: int = 0                        # torch CPU threads per process (0: torch's default)
    # Batches built ahead by this many DataLoader worker processes (0: on the training thread).
    # A batch is a function of the step alone (Trainer.batch), so the result is the same either way.
    data_workers: int = 0
    prefetch_batches: int = 2               # per worker
    # True: the last layer's FFN runs at every position, as before 2026-12-25; False: only at the
    # action positions, which the loss reads (MoreModel.decoder's tail): the same losses, less work.
    ffn_every_position: bool = False
    # True (on Linux with glibc): freed memory stays with the process for the next step's tensors
    # (keep_freed_memory), instead of going back to the system and faulting in again, page by page,
    # at every allocation of a large temporary. Same numbers; the process keeps its peak memory.
    keep_freed_memory: bool = True
    # Unseen-word noise (PromptLayout.unseen_word_noise): per text token, the chance that it is
    # replaced by, and that one is inserted before it, a word with a fresh random embedding.
    unseen_word_replace: float = 0.0
    unseen_word_insert: float = 0.0
    # The chance that a training instruction has its locomotion clause said another way
    # (more_ros.model.rephrase: the same speed, gait and style; another wording and place).
    rephrase: float = 0.0
    # Per word of a training instruction, the chance that a label-neutral vocabulary word is put
    # before it (more_ros.model.rephrase.insert_fillers: "go into and through the ... tunnel").
    filler_words: float = 0.0
    # Gait-balanced sampling: a frame is drawn with weight n_g ** -gait_balance, n_g the number of
    # training frames whose gait phases (theta1..3 bins) are its own. 0: every frame alike; 1: every
    # gait equally often. For data where one gait dominates (91 % of the language stage's frames
    # trot); docs/experiments.md, "Gait-balanced sampling", says what it did there.
    gait_balance: float = 0.0
    # Colour grounding (more_ros.model.colours): overrides the model config's colour_grounding
    # unless None. Fine-tuning an ungrounded checkpoint with it on fits the new colour map on
    # colour_fit_words, the colours that checkpoint was trained on (the train suite's
    # instructions name these four).
    colour_grounding: bool | None = None
    colour_fit_words: list = field(default_factory=lambda: ["red", "green", "blue", "yellow"])
    # Patch position embeddings and glyph affinity (MoreModel.embed) override the model
    # config's flags unless None; a fine-tune from a checkpoint without them adds them.
    patch_positions: bool | None = None
    glyph_affinity: bool | None = None

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective {self.objective!r} must be one of {', '.join(OBJECTIVES)}")
        if self.objective == "critic_weighted":
            if not self.critic:
                raise ValueError("objective 'critic_weighted' needs critic: the policy file of an 'rl' run "
                                 "(awr_advantage frame: an advantages.npz of more-ros critic)")
            if self.awr_advantage not in AWR_ADVANTAGES:
                raise ValueError(f"awr_advantage {self.awr_advantage!r} must be one of {', '.join(AWR_ADVANTAGES)}")
            if self.awr_temperature <= 0 or self.awr_max_weight < 1:
                raise ValueError(f"awr_temperature={self.awr_temperature} must be > 0 and "
                                 f"awr_max_weight={self.awr_max_weight} >= 1")
        if self.backup not in BACKUPS:
            raise ValueError(f"backup {self.backup!r} must be one of {', '.join(BACKUPS)}")
        if self.data_filter not in DATA_FILTERS:
            raise ValueError(f"data_filter {self.data_filter!r} must be one of {', '.join(DATA_FILTERS)}")
        if self.lr_schedule not in ("constant", "cosine"):
            raise ValueError(f"lr_schedule {self.lr_schedule!r} must be 'constant' or 'cosine'")
        unknown = [w for w in self.colour_fit_words if w not in COLOUR_SRGB]
        if unknown:
            raise ValueError(f"colour_fit_words {unknown} are not colour words of more_ros.model.colours")
        if self.bc_weight < 0:
            raise ValueError(f"bc_weight={self.bc_weight} must be >= 0")
        if self.diagnostic_every and not self.holdout_every:
            raise ValueError("diagnostic_every needs holdout_every > 0: the diagnostics read held-out episodes")
        if not 0.0 <= self.gait_balance <= 1.0:
            raise ValueError(f"gait_balance={self.gait_balance} must be in [0, 1]")
        for name in ("rephrase", "filler_words"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name}={getattr(self, name)} must be in [0, 1]")
        for name in ("unseen_word_replace", "unseen_word_insert"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"{name}={getattr(self, name)} must be in [0, 1)")

    def lr_at(self, step: int) -> float:
        """Learning rate of step ``step`` (0-based): a pure function of the step, so resuming is exact."""
        if step < self.warmup_steps:
            return self.lr * (step + 1) / self.warmup_steps
        if self.lr_schedule == "constant":
            return self.lr
        span = max(self.steps - self.warmup_steps, 1)
        progress = min((step - self.warmup_steps) / span, 1.0)
        return self.min_lr + 0.5 * (self.lr - self.min_lr) * (1.0 + math.cos(math.pi * progress))

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides) -> "TrainConfig":
        values = {**load_params(find(path), SECTION), **{k: v for k, v in overrides.items() if v is not None}}
        types = {f.name: f.type for f in fields(cls)}
        unknown = set(values) - set(types)
        if unknown:
            raise ValueError(f"{path}: unknown {SECTION} parameters {sorted(unknown)}")
        for name, value in values.items():  # YAML reads 1e-5 (no dot) as a string
            if types[name] == "float" and isinstance(value, (str, int)) and not isinstance(value, bool):
                try:
                    values[name] = float(value)
                except ValueError:
                    raise ValueError(f"{path}: {SECTION} parameter {name}={value!r} is not a number") from None
        return cls(**values)

    def model(self) -> ModelConfig:
        path = find(self.model_config)
        overrides = {flag: getattr(self, flag) for flag in ADDABLE_PARTS if getattr(self, flag) is not None}
        return ModelConfig.from_yaml(path, variant=self.variant, **overrides)

    def loss_weights(self) -> LossWeights:
        return LossWeights(gamma=self.gamma, alpha=self.alpha, invalid_weight=self.invalid_weight,
                           beta=self.beta, monte_carlo_bound=self.monte_carlo_bound)

    def objective_name(self) -> str:
        """What the run optimises, as tables and the model card name it."""
        if self.objective == "il":
            return "imitation (cross-entropy)"
        if self.objective == "critic_weighted":
            return "critic-weighted imitation (one-step offline RL, not the paper's)"
        return f"offline RL + {self.bc_weight:g} x BC (MoRE + BC)" if self.bc_weight else "offline RL (MoRE)"


def training_indices(dataset, data_filter: str, objective: str, holdout_every: int = 0) -> list[int]:
    """The frames a run trains on.

    data_filter "expert" keeps the frames whose action an expert chose (expert and
    relabelled episodes); "success" the frames of episodes that reached their goal, whoever
    drove (imitation of them is filtered behaviour cloning, "%BC"); "all" keeps every frame.
    The RL objective never takes
    relabelled frames whose executed command is unknown (nor does critic-weighted
    imitation, which learns executed actions): their recorded action is
    the expert's label, not the action that produced the next state, so without the
    executed one (datasets of DAgger bags recorded before it was) they are no
    transitions of the MDP. ``holdout_every``: the held-out episodes (``held_out``)
    are left out.
    """
    qualities = getattr(dataset, "qualities", None)
    if qualities is None:
        qualities = [dataset[i]["quality"] for i in range(len(dataset))]
    known = getattr(dataset, "executed_known", None)
    if known is None:
        known = [q != "relabelled" for q in qualities]
    keep = {"expert", "relabelled"} if data_filter == "expert" else set(QUALITIES)
    reached = np.ones(len(qualities), dtype=bool)
    if data_filter == "success":
        reached = getattr(dataset, "successes", None)  # the episode's outcome, on each of its frames
        if reached is None:
            reached = [bool(dataset[i]["success"]) for i in range(len(dataset))]
    out = held_out(dataset, holdout_every)
    return [i for i, q in enumerate(qualities)
            if q in keep and reached[i] and not out[i] and (objective == "il" or known[i])]


def gait_weights(dataset, indices: list[int], balance: float) -> np.ndarray | None:
    """Sampling weight of each of ``indices`` (gait_balance), normalised to sum 1; None when uniform."""
    if not balance or not indices:
        return None
    tokens = getattr(dataset, "action_tokens", None)
    if tokens is None:
        theta = np.stack([np.asarray(dataset[i]["action_tokens"])[cmd.GAIT_INDICES] for i in indices])
    else:
        theta = np.asarray(tokens)[np.asarray(indices)][:, cmd.GAIT_INDICES]
    _, group, counts = np.unique(theta, axis=0, return_inverse=True, return_counts=True)
    weights = counts[group.reshape(-1)].astype(np.float64) ** -balance
    return weights / weights.sum()


class StepBatches(TorchDataset):
    """Step number -> that step's batch: frames drawn from a generator seeded by (seed, step), the
    rank's share of them decoded and collated. A pure function of the step, so DataLoader workers
    can build batches ahead and a resumed run draws what the uninterrupted one would have."""

    def __init__(self, dataset, indices: list[int], seed: int, batch_size: int, world: int, rank: int,
                 image_size: int, weights: np.ndarray | None = None,
                 letter_table: Callable[[torch.Tensor], torch.Tensor] | None = None):
        """``weights``: per index, its chance of being drawn (None: uniform). ``letter_table``: prepared
        images (B, H, W, 3) -> their glyph features' every-letter scores, put in the batch as
        ``letter_table`` (and ``next_letter_table`` where the dataset reads next frames)."""
        self.dataset, self.indices, self.seed = dataset, indices, seed
        self.batch_size, self.world, self.rank, self.image_size = batch_size, world, rank, image_size
        self.weights = None if weights is None else torch.as_tensor(weights, dtype=torch.float64)
        self.letter_table = letter_table

    def __getitem__(self, step: int) -> dict:
        gen = torch.Generator().manual_seed(self.seed * 1_000_003 + step)
        n = self.batch_size * self.world
        picks = (torch.randint(len(self.indices), (n,), generator=gen) if self.weights is None
                 else torch.multinomial(self.weights, n, replacement=True, generator=gen))
        mine = picks[self.rank * self.batch_size:(self.rank + 1) * self.batch_size]
        frames = [self.indices[int(i)] for i in mine]
        batch = collate([self.dataset[i] for i in frames], self.image_size)
        batch["index"] = torch.tensor(frames, dtype=torch.int64)  # the dataset's frame numbers
        if self.letter_table is not None:
            batch["letter_table"] = self.letter_table(batch["image"])
            if getattr(self.dataset, "next_image", True):
                batch["next_letter_table"] = self.letter_table(batch["next_image"])
        return batch


def keep_freed_memory() -> bool:
    """Have glibc's malloc keep freed memory for reuse (process-wide; False where it is not glibc).

    By default a block of 128 KB or more (the threshold adapts up to 32 MB) is its own mapping,
    returned to the system when freed, and the top of the heap is trimmed likewise: each large
    temporary of a training step is then new pages, zeroed by the kernel on first touch: a
    (3232, 1024) float product took 2.0-4.0 ms, against 1.1-1.3 ms in memory kept (one CPU
    thread). With the mapping threshold at 1 GB (32 MB, glibc's cap, where it refuses that) and
    trimming only past 2 GB free, the blocks are reused.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (macOS, musl): its allocator as it is
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's <malloc.h>
    mapped = mallopt(m_mmap_threshold, 1 << 30) or mallopt(m_mmap_threshold, 32 << 20)
    return bool(mapped) and bool(mallopt(m_trim_threshold, (1 << 31) - 1))


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _letter_table(glyphs, patch_size: int, images: torch.Tensor) -> torch.Tensor:
    return glyphs.letter_table(patchify(images, patch_size))


def _one_thread_per_worker(_worker_id: int) -> None:
    torch.set_num_threads(1)  # decoding is per frame; the training process keeps the cores' threads


def collate(items: list[dict], image_size: int) -> dict:
    stack = lambda key: torch.stack([torch.as_tensor(it[key]) for it in items])  # noqa: E731
    return {
        "image": prepare_images(stack("image"), image_size),
        "next_image": prepare_images(stack("next_image"), image_size),
        "instruction": [it["instruction"] for it in items],
        "action_tokens": stack("action_tokens").long(),
        "success": stack("success").bool().reshape(-1),
        "expert": torch.tensor([it["quality"] in EXPERT_LABELLED for it in items]),
        "executed_tokens": stack("executed_tokens").long(),
        "next_executed_tokens": stack("next_executed_tokens").long(),
        "steps_to_end": stack("steps_to_end").long().reshape(-1),
        "last_reward": stack("last_reward").float().reshape(-1),
        "episode_truncated": stack("episode_truncated").bool().reshape(-1),
    }


class Trainer:
    """One training run in ``out_dir``; resumable; DDP when launched by torchrun."""

    def __init__(self, cfg: TrainConfig, dataset, out_dir: str | Path, model_cfg: ModelConfig | None = None,
                 progress: bool = True, model: MoreModel | None = None):
        """``model``: one already built from ``model_cfg`` (e.g. on the GPU: MoreModel(cfg, device=...)),
        instead of building it on the CPU from the seed and moving it."""
        self.cfg, self.out = cfg, Path(out_dir)
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.device = torch.device(f"cuda:{os.environ.get('LOCAL_RANK', '0')}" if torch.cuda.is_available() else "cpu")
        if self.device.type == "cuda":
            torch.cuda.set_device(self.device)
        if self.world > 1 and not dist.is_initialized():
            dist.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        if cfg.keep_freed_memory and self.device.type == "cpu":
            keep_freed_memory()
        torch.manual_seed(cfg.seed)
        self.dataset = dataset
        self.indices = training_indices(dataset, cfg.data_filter, cfg.objective, cfg.holdout_every)
        if not self.indices:
            raise ValueError(f"no training frames (data_filter={cfg.data_filter!r}, {len(dataset)} frames)")
        self.model_cfg = model_cfg or cfg.model()
        self.model = (model or MoreModel(self.model_cfg)).to(self.device)
        # Where the DataLoader workers have cores of their own, the batches they build carry the
        # glyph features' scores for every letter (the step picks the one its instruction names,
        # after any rewording): a tenth of a step's time moved off its thread. Where they share the
        # training threads' cores, matching the named letter alone in the step is cheaper
        # (docs/experiments.md, "The training step: MixLoRA's sum grouped by expert").
        glyphs = self.model.glyph_affinity
        spare_cores = cfg.data_workers > 0 and _usable_cores() - torch.get_num_threads() >= cfg.data_workers
        letter_table = None if glyphs is None or not spare_cores else \
            functools.partial(_letter_table, copy.deepcopy(glyphs).cpu(), self.model_cfg.patch_size)
        self.step_batches = StepBatches(dataset, self.indices, cfg.seed, cfg.batch_size, self.world, self.rank,
                                        self.model_cfg.image_size,
                                        gait_weights(dataset, self.indices, cfg.gait_balance), letter_table)
        self.names = sorted(self.model.trainable_state())
        params = dict(self.model.named_parameters())
        self.params = [params[n] for n in self.names]
        self.optimizer = torch.optim.AdamW(self.params, lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.target = {n: p.detach().clone() for n, p in zip(self.names, self.params)}
        self.net = self.model
        if self.world > 1:
            self.net = torch.nn.parallel.DistributedDataParallel(
                self.model, device_ids=[self.device.index] if self.device.type == "cuda" else None)
        use_bf16 = cfg.mixed_precision == "bf16" or (cfg.mixed_precision == "auto" and self.device.type == "cuda")
        self.autocast = torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=use_bf16)
        self.weights = cfg.loss_weights()
        self.critic, self.frame_advantage = None, None
        if cfg.objective == "critic_weighted" and cfg.awr_advantage == "frame":
            self.frame_advantage = torch.from_numpy(load_advantages(cfg.critic, dataset))
        elif cfg.objective == "critic_weighted":
            self.critic = self._load_critic(cfg.critic)
        self.diagnostics = None
        if cfg.diagnostic_every and self.rank == 0:
            out = held_out(dataset, cfg.holdout_every)
            if out.any():
                self.diagnostics = QDiagnostics(dataset, out, cfg.diagnostic_frames, self.model_cfg.image_size,
                                                cfg.gamma)
            else:  # a dataset with fewer than holdout_every episodes (a toy run): nothing to measure on
                print(f"no episode is held out (holdout_every={cfg.holdout_every}, {len(dataset)} frames): "
                      "no Q diagnostics", file=sys.stderr)
        self.step = 0
        self.progress = progress and self.rank == 0
        self.resumed_from = self._resume()
        self.initialised_from = None if self.resumed_from or not cfg.init_from else self._init_from(cfg.init_from)

    # -- data ---------------------------------------------------------------------
    def batch(self, step: int) -> dict:
        return self.step_batches[step]

    def batches(self):
        """The batches of steps self.step .. cfg.steps - 1, in order: built on this thread, or ahead by
        ``cfg.data_workers`` DataLoader workers (the same batches; a resumed run starts at its step)."""
        steps = range(self.step, self.cfg.steps)
        if self.cfg.data_workers <= 0:
            return (self.batch(s) for s in steps)
        return iter(DataLoader(self.step_batches, batch_size=None, sampler=steps,
                               num_workers=self.cfg.data_workers, prefetch_factor=self.cfg.prefetch_batches,
                               worker_init_fn=_one_thread_per_worker))

    def _step_seed(self) -> int:
        """The seed of this step's text augmentation draws: a function of (seed, step, rank)."""
        return (self.cfg.seed * 1_000_003 + self.step) * 64 + self.rank + 1

    def noisy_prefix(self, instructions: list[str]) -> tuple[torch.Tensor, tuple | None]:
        """The batch's prefix ids (instructions rephrased with chance ``rephrase``, filler words put in
        with chance ``filler_words``) and, with unseen-word noise on, its (mask, random embeddings):
        drawn from generators seeded by (seed, step, rank), so a resumed run draws the same."""
        layout, cfg = self.model.layout, self.cfg
        rng = random.Random(self._step_seed())
        if cfg.rephrase:
            instructions = [rephrase(t, rng) if rng.random() < cfg.rephrase else t for t in instructions]
        if cfg.filler_words:
            instructions = [insert_fillers(t, rng, cfg.filler_words, layout.text_room(t)) for t in instructions]
        prefix = layout.prefix_ids(instructions)
        if not (cfg.unseen_word_replace or cfg.unseen_word_insert):
            return prefix.to(self.device), None
        gen = torch.Generator().manual_seed(self._step_seed())
        prefix, mask = layout.unseen_word_noise(prefix, gen, cfg.unseen_word_replace, cfg.unseen_word_insert,
                                                self.model.grounded_token_ids)
        embed = self.model.backbone.model.language_model.embed_tokens.weight
        vectors = torch.randn(*prefix.shape, embed.shape[1], generator=gen) * float(embed.detach().std())
        return prefix.to(self.device), (mask.to(self.device), vectors.to(self.device))

    # -- one step ------------------------------------------------------------------
    def losses(self, batch: dict) -> dict[str, torch.Tensor]:
        layout, dev, p = self.model.layout, self.device, self.model_cfg.patch_size
        patches = patchify(batch["image"], p).to(dev)
        prefix, unseen = self.noisy_prefix(batch["instruction"])
        # Imitation learns the recorded labels; the RL objective the executed actions (they differ
        # only in DAgger episodes: the expert's label beside the learner's command).
        labels = batch["action_tokens"].to(dev)
        bins = labels if self.cfg.objective == "il" else batch["executed_tokens"].to(dev)
        action_ids = layout.action_ids(bins)
        # The added cross-entropy (bc_weight) learns expert labels. Where a label is not what was
        # executed (relabelled DAgger frames), its frame goes through the model a second time,
        # teacher forced with the label: extra rows of the one forward pass (one pass for DDP).
        # Critic-weighted imitation learns both, each weighted by its own advantage.
        expert = batch["expert"].to(dev)
        wants_labels = self.cfg.objective == "critic_weighted" or (self.cfg.objective == "rl" and self.cfg.bc_weight)
        extra = (expert & (labels != bins).any(-1)) if wants_labels else None
        table = batch.get("letter_table")  # the glyph features' scores, where a worker built the batch
        table = None if table is None else table.to(dev)
        rows = (patches, prefix, action_ids, unseen, table)
        if extra is not None and extra.any():
            rows = (torch.cat([patches, patches[extra]]), torch.cat([prefix, prefix[extra]]),
                    torch.cat([action_ids, layout.action_ids(labels[extra])]),
                    None if unseen is None else tuple(torch.cat([u, u[extra]]) for u in unseen),
                    None if table is None else torch.cat([table, table[extra]]))
        with self.autocast:
            logits_all = self.net(*rows[:3], unseen=rows[3], every_position=self.cfg.ffn_every_position,
                                  letter_table=rows[4])
        logits, label_logits = logits_all[:len(bins)], logits_all[len(bins):]
        out = {"il": imitation_loss(logits, action_ids),
               "moe": switch_load_balancing_loss(self.model.router_probs()).to(dev),
               "accuracy": (layout.action_logits(logits.detach()).argmax(-1) == bins).float().mean()}
        if self.cfg.objective == "il":
            out["loss"] = out["il"] + self.weights.beta * out["moe"]
            return out
        if self.cfg.objective == "critic_weighted":
            def with_labels(x):  # a frame's row, then the rows of the labels that differ (as in ``rows``)
                return torch.cat([x, x[extra]])
            if self.frame_advantage is not None:  # a label that differs gets its frame's advantage
                advantages = with_labels(self.frame_advantage[batch["index"]].to(dev))
            else:
                row_bins = torch.cat([bins, labels[extra]])
                # the critic reads the recorded instruction, not this step's rewording or noise
                clean = self.critic.layout.prefix_ids(batch["instruction"]).to(dev)
                with torch.no_grad(), self.autocast:
                    critic_logits = self.critic(rows[0], with_labels(clean), rows[2],
                                                every_position=self.cfg.ffn_every_position)
                returns = None
                if self.cfg.awr_advantage in ("return", "success"):
                    gamma = self.weights.gamma if self.cfg.awr_advantage == "return" else 1.0
                    returns = with_labels(logged_return(batch["success"].to(dev), batch["steps_to_end"].to(dev),
                                                        gamma))
                advantages = critic_advantages(critic_logits, row_bins, layout, returns,
                                               per_dimension=self.cfg.awr_advantage == "per_dimension")
            out["awr"], weights = advantage_weighted_imitation_loss(
                logits_all, rows[2], advantages, self.cfg.awr_temperature, self.cfg.awr_max_weight)
            out["loss"] = out["awr"] + self.weights.beta * out["moe"]
            out["advantage"], out["advantage_std"] = advantages.mean(), advantages.std()
            # what the weighting does with the sub-optimal policies' actions: their mean weight (1: as imitation)
            suboptimal = torch.cat([~expert, expert.new_zeros(int(extra.sum()))])
            if suboptimal.any():
                out["awr_weight_suboptimal"] = weights[suboptimal].mean()
            # the share of the batch (of its tokens, per dimension) that carries the step: (sum w)^2 / (n sum w^2)
            out["awr_effective_share"] = weights.sum().pow(2) / (weights.numel() * weights.pow(2).sum())
            return out
        with torch.no_grad(), self.autocast:
            options = {"unseen": unseen, "every_position": self.cfg.ffn_every_position}
            target_logits = functional_call(self.model, self.target, (patches, prefix, action_ids),
                                            {**options, "letter_table": table})
            next_patches = patchify(batch["next_image"], p).to(dev)
            next_table = batch.get("next_letter_table")
            next_first = functional_call(self.model, self.target, (next_patches, prefix), {
                **options, "letter_table": None if next_table is None else next_table.to(dev)})[:, 0]
        w = self.weights
        truncated = batch["episode_truncated"].to(dev) if self.cfg.truncation_bootstrap else None
        sarsa = (bins, batch["next_executed_tokens"][:, 0].to(dev)) if self.cfg.backup == "sarsa" else None
        targets = bellman_targets(target_logits, next_first, layout, batch["last_reward"].to(dev),
                                  batch["success"].to(dev), batch["steps_to_end"].to(dev), w.gamma,
                                  w.monte_carlo_bound, truncated=truncated, n_step=self.cfg.n_step, sarsa=sarsa)
        out.update(conservative_q_loss(logits, bins, targets, layout))
        out["loss"] = (out["bellman"] + w.alpha * out["conservative"] + w.invalid_weight * out["invalid"]
                       + w.beta * out["moe"])
        if self.cfg.bc_weight:
            same = expert & ~extra
            bc_logits = torch.cat([logits[same], label_logits])
            bc_ids = layout.action_ids(torch.cat([labels[same], labels[extra]]))
            out["bc"] = imitation_loss(bc_logits, bc_ids) if len(bc_ids) else logits.sum() * 0.0
            out["loss"] = out["loss"] + self.cfg.bc_weight * out["bc"]
        return out

    def train_step(self, batch: dict | None = None) -> dict[str, float]:
        """One update on ``batch`` (default: this step's, built here)."""
        self.model.train()
        lr = self.cfg.lr_at(self.step)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        out = self.losses(self.batch(self.step) if batch is None else batch)
        self.optimizer.zero_grad(set_to_none=True)
        out["loss"].backward()
        if self.cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.params, self.cfg.grad_clip)
        self.optimizer.step()
        with torch.no_grad():
            for n, p in zip(self.names, self.params):
                self.target[n].lerp_(p.detach(), self.cfg.target_tau)
        self.step += 1
        return {"lr": lr, **{k: float(v.detach()) for k, v in out.items()}}

    # -- the loop ------------------------------------------------------------------
    def fit(self, on_step=None) -> list[dict]:
        """Train up to cfg.steps; ``on_step(trainer, metrics)`` after each step (may raise to stop)."""
        history, writer, rows = [], None, None
        if self.rank == 0:
            writer, rows = self._open_logs()
        bar = tqdm(total=self.cfg.steps, initial=self.step, disable=not self.progress, desc="train", unit="step")
        window_start, window_samples = time.perf_counter(), 0
        batches = self.batches()
        try:
            for batch in batches:
                metrics = self.train_step(batch)
                window_samples += self.cfg.batch_size * self.world
                metrics["step"] = self.step
                history.append(metrics)
                diagnose = self.diagnostics is not None and (self.step % self.cfg.diagnostic_every == 0
                                                             or self.step == self.cfg.steps)
                if diagnose or self.step % self.cfg.log_every == 0 or self.step == self.cfg.steps:
                    now = time.perf_counter()
                    metrics["samples_per_s"] = window_samples / max(now - window_start, 1e-9)
                    if diagnose:
                        found = self.diagnostics.measure(self.model, self.device, self.autocast)
                        writer.add_histogram("diag/action_gap", found.pop("action_gaps"), self.step)
                        metrics.update(found)
                    if self.rank == 0:
                        self._log(writer, rows, metrics)
                    bar.set_postfix(loss=f"{metrics['loss']:.4f}", acc=f"{metrics['accuracy']:.2f}")
                    window_start, window_samples = time.perf_counter(), 0
                bar.update(1)
                if self.step % self.cfg.checkpoint_every == 0 or self.step == self.cfg.steps:
                    self.save_checkpoint()
                if on_step is not None:
                    on_step(self, metrics)
        finally:
            bar.close()
            if writer is not None:
                writer.close()
        if self.rank == 0:
            ckpt.save_model(self.model, self.out / "model.safetensors", self.step,
                            {"train": asdict(self.cfg), "frames": len(self.indices)})
        return history

    # -- checkpoints ---------------------------------------------------------------
    def checkpoint_dir(self) -> Path:
        return self.out / "checkpoints"

    def save_checkpoint(self) -> None:
        if self.rank != 0:
            return
        d = self.checkpoint_dir()
        stem = d / f"step_{self.step:07d}"
        state, meta = {}, {"step": str(self.step), "model_config": self.model_cfg.to_json()}
        for n, p in zip(self.names, self.params):
            s = self.optimizer.state.get(p, {})
            state[f"target.{n}"] = self.target[n]
            for key in ("exp_avg", "exp_avg_sq"):
                if key in s:
                    state[f"adam.{key}.{n}"] = s[key]
            if "step" in s:
                state[f"adam.step.{n}"] = torch.as_tensor(s["step"], dtype=torch.float32).reshape(1)
        ckpt.atomic_save(state, stem.with_suffix(".state.safetensors"), meta)
        ckpt.save_model(self.model, stem.with_suffix(".safetensors"), self.step, {"train": asdict(self.cfg)})
        done = sorted(self._checkpoints())
        for step, path in done[:-self.cfg.keep_checkpoints]:
            path.unlink(missing_ok=True)
            path.with_suffix(".state.safetensors").unlink(missing_ok=True)

    def _checkpoints(self) -> list[tuple[int, Path]]:
        found = []
        for path in self.checkpoint_dir().glob("step_*.safetensors"):
            m = CHECKPOINT_RE.search(path.name)
            if m and path.with_suffix(".state.safetensors").is_file():
                found.append((int(m.group(1)), path))
        return found

    def _resume(self) -> Path | None:
        found = sorted(self._checkpoints()) if self.checkpoint_dir().is_dir() else []
        if not found:
            return None
        step, path = found[-1]
        self._load_weights(path, "resume")
        state, _ = ckpt.read(path.with_suffix(".state.safetensors"))
        with torch.no_grad():
            for n, p in zip(self.names, self.params):
                self.target[n].copy_(state[f"target.{n}"])
                if f"adam.exp_avg.{n}" in state:
                    self.optimizer.state[p] = {
                        "step": state[f"adam.step.{n}"].reshape(()).clone(),
                        "exp_avg": state[f"adam.exp_avg.{n}"].to(p.device).clone(),
                        "exp_avg_sq": state[f"adam.exp_avg_sq.{n}"].to(p.device).clone(),
                    }
        self.step = step
        if self.rank == 0:
            print(f"resuming from {path} (step {step})", file=sys.stderr)
        return path

    def _load_weights(self, path: Path, purpose: str, add_parts: bool = False) -> dict:
        """Load a checkpoint of this run's exact architecture into the model; -> its metadata.

        ``add_parts``: the checkpoint may also be this architecture without some of its
        ADDABLE_PARTS; those keep their initial values, and a new colour map is fitted on
        ``colour_fit_words``.
        """
        tensors, meta, config = ckpt.header(path)
        source = ModelConfig.from_dict(config)
        added = [flag for flag in ADDABLE_PARTS
                 if add_parts and getattr(self.model_cfg, flag) and not getattr(source, flag)]
        if replace(source, **{flag: True for flag in added}) != self.model_cfg:
            raise ckpt.CheckpointError(f"{path}: cannot {purpose}: its model config differs from this run's")
        ckpt.load_weights(self.model, tensors, meta, str(path), absent_ok=tuple(ADDABLE_PARTS[f] for f in added))
        if added and self.rank == 0:
            print(f"{path} has no {', '.join(added)}: added", file=sys.stderr)
        if "colour_grounding" in added:
            self.model.fit_colour_map(list(self.cfg.colour_fit_words))
            if self.rank == 0:
                print(f"its colour map is fitted on {', '.join(self.cfg.colour_fit_words)}", file=sys.stderr)
        return meta

    def _init_from(self, path: str) -> Path:
        """Start from another run's policy weights (same architecture, or the same without some
        ADDABLE_PARTS); the target network copies them."""
        path = Path(path)
        meta = self._load_weights(path, "initialise from it", add_parts=True)
        with torch.no_grad():
            for n, p in zip(self.names, self.params):
                self.target[n].copy_(p)
        if self.rank == 0:
            print(f"initialised from {path} (its step {meta.get('step')})", file=sys.stderr)
        return path

    def _load_critic(self, path: str) -> MoreModel:
        """The frozen Q-function of critic-weighted imitation: a policy file of an "rl" run that reads
        this run's prompts (the same backbone and vocabulary)."""
        critic, meta = ckpt.load_model(path)
        objective = json.loads(meta.get("extra", "{}")).get("train", {}).get("objective")
        if objective != "rl":
            raise ckpt.CheckpointError(f"{path}: a critic must be trained with the objective 'rl', "
                                       f"not {objective!r}: its logits are no Q-values")
        if critic.backbone_identity != self.model.backbone_identity:
            raise ckpt.CheckpointError(f"{path}: the critic's backbone differs from this run's")
        if self.rank == 0:
            print(f"critic {path} (its step {meta.get('step')})", file=sys.stderr)
        return critic.to(self.device).eval().requires_grad_(False)

    # -- logs ----------------------------------------------------------------------
    def _open_logs(self):
        from torch.utils.tensorboard import SummaryWriter  # heavy (tensorboard): only rank 0 writes logs

        self.out.mkdir(parents=True, exist_ok=True)
        path = self.out / "metrics.csv"
        kept = []
        if path.is_file():  # drop rows a killed run logged after its last checkpoint
            with path.open() as f:
                kept = [r for r in csv.DictReader(f) if int(r["step"]) <= self.step]
        rows = {"path": path, "rows": kept}
        writer = SummaryWriter(str(self.out / "tensorboard"), purge_step=self.step + 1 if self.step else None)
        return writer, rows

    def _log(self, writer, rows, metrics: dict) -> None:
        for key, value in metrics.items():
            if key != "step":
                writer.add_scalar(f"train/{key}", value, metrics["step"])
        rows["rows"].append({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in metrics.items()})
        keys = sorted({k for r in rows["rows"] for k in r}, key=lambda k: (k != "step", k))
        tmp = rows["path"].with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(rows["rows"])
        os.replace(tmp, rows["path"])


def load_dataset(args, image_size: int, objective: str, n_step: int = 1):
    if args.synthetic:
        return SyntheticDataset(args.synthetic, seed=args.seed or 0, image_size=image_size, n_step=n_step)
    if not args.data:
        raise SystemExit("more-ros train: give --data DIR (a converted dataset) or --synthetic N")
    # only the Bellman backup reads the next frame
    return MoreDataset(args.data, image_size=image_size, next_image=objective == "rl", n_step=n_step)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=str(config_path("train_more.yaml")), help="train_*.yaml")
    parser.add_argument("--data", help="dataset directory (more-ros bag2dataset output)")
    parser.add_argument("--synthetic", type=int, default=0, metavar="N", help="train on N synthetic frames instead")
    parser.add_argument("--out", required=True, help="run directory (resumed if it holds checkpoints)")
    parser.add_argument("--steps", type=int, help="override the config's steps")
    parser.add_argument("--batch-size", type=int, help="override the config's batch_size (per process)")
    parser.add_argument("--seed", type=int, help="override the config's seed")
    parser.add_argument("--lr", type=float, help="override the config's (peak) learning rate")
    parser.add_argument("--init-from", metavar="CKPT",
                        help="start a fresh run from this policy checkpoint's weights (e.g. the shipped default)")
    parser.add_argument("--critic", metavar="CKPT",
                        help="objective critic_weighted: the policy file of an 'rl' run whose Q-values weigh "
                             "the imitation (awr_advantage frame: the advantages.npz of more-ros critic)")
    parser.add_argument("--threads", type=int, help="torch CPU threads per process")
    parser.add_argument("--data-workers", type=int, metavar="N",
                        help="override data_workers: DataLoader processes that build batches ahead (0: none)")
    parser.add_argument("--unseen-word-replace", type=float, metavar="P",
                        help="override unseen_word_replace: chance that a text token becomes an unseen word")
    parser.add_argument("--unseen-word-insert", type=float, metavar="P",
                        help="override unseen_word_insert: chance that an unseen word is inserted before a token")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override any more_train parameter (VALUE read as JSON, else as YAML), e.g. "
                             "--set alpha=255 --set truncation_bootstrap=true; repeatable")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def train_config(args) -> TrainConfig:
    """The run's settings: the config file, then ``--set``, then the flags that were given."""
    flags = {"steps": args.steps, "batch_size": args.batch_size, "seed": args.seed, "threads": args.threads,
             "init_from": args.init_from, "critic": args.critic, "lr": args.lr, "data_workers": args.data_workers,
             "unseen_word_replace": args.unseen_word_replace, "unseen_word_insert": args.unseen_word_insert}
    given = {name: value for name, value in flags.items() if value is not None}  # an absent flag leaves --set be
    return TrainConfig.from_yaml(args.config, **{**parse_sets(args.set, "more-ros train"), **given})


def run(args) -> int:
    cfg = train_config(args)
    model_cfg = cfg.model()
    dataset = load_dataset(args, model_cfg.image_size, cfg.objective, cfg.n_step)
    trainer = Trainer(cfg, dataset, args.out, model_cfg, progress=not args.no_progress)
    history = trainer.fit()
    if trainer.rank == 0:
        last = history[-1] if history else {}
        print(json.dumps({"out": str(args.out), "step": trainer.step, "world_size": trainer.world,
                          "frames": len(trainer.indices),
                          "loss": last.get("loss"), "accuracy": last.get("accuracy"),
                          "params": trainer.model.param_counts()}))
    if dist.is_initialized():
        # Leave together: rank 0 writes the final files after the others have finished, and a
        # rank already gone from the store can stall the teardown of the rest (seen once in CI).
        dist.barrier()
        dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="more_ros.rl.trainer")
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
