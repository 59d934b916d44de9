"""``more-ros bench vla``: MoRE action latency, KV-cache speed-up, MoE overhead, training speed.

    more-ros bench vla --json

ms_per_action / action_hz: the default model (DEFAULT_CHECKPOINT if present,
else the default config with fresh adapters: same compute), one 120x120 image
and an instruction -> the full 12-D command through MorePolicy.act, on
``--threads`` CPU threads. kv_cache_speedup: decode without the KV cache over
with it. moe_overhead_ratio: "more" over "dense" (single LoRA), same backbone,
timed interleaved, both with their adapters fused for inference (lora.py);
fusion_speedup: the same MoRE policy unfused over fused. Every figure is a
median over repeats; the machine may be shared, so the 1-minute load average is
reported with them.
"""
from __future__ import annotations

import argparse
import copy
import os
import statistics
import tempfile
import time

import numpy as np
import torch
from transformers import FuyuConfig, FuyuForCausalLM

from more_ros.bench import report
from more_ros.model.more import ModelConfig, add_adapters
from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy
from more_ros.model.tokens import patchify
from more_ros.rl.synthetic_dataset import SyntheticDataset
from more_ros.rl.trainer import TrainConfig, Trainer

INSTRUCTION = "go to the red cube and avoid the obstacle"


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000.0 * statistics.median(times)


def _interleaved_ms(fns: dict, repeats: int) -> dict[str, float]:
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: 1000.0 * statistics.median(t) for name, t in times.items()}


def fuyu8b_params() -> dict[str, int]:
    """Parameter counts of the fuyu-8b-shaped MoRE (meta device: no memory, no weights)."""
    with torch.device("meta"):
        model = FuyuForCausalLM(FuyuConfig())
        base = sum(p.numel() for p in model.parameters())
        add_adapters(model, ModelConfig(variant="more"))
    total = sum(p.numel() for p in model.parameters())
    return {"backbone": base, "total": total, "trainable": sum(p.numel() for p in model.parameters() if p.requires_grad)}


def train_samples_per_s(steps: int, batch_size: int) -> float:
    with tempfile.TemporaryDirectory() as out:
        cfg = TrainConfig(steps=steps + 1, batch_size=batch_size, checkpoint_every=10 ** 9, log_every=10 ** 9)
        trainer = Trainer(cfg, SyntheticDataset(200), out, progress=False)
        trainer.train_step()  # warm-up
        start = time.perf_counter()
        for _ in range(steps):
            trainer.train_step()
        return steps * batch_size / (time.perf_counter() - start)


def measure(threads: int = 2, repeats: int = 30, checkpoint: str | None = None, train_steps: int = 5,
            train_batch: int = 8) -> dict:
    torch.set_num_threads(threads)
    load_before = os.getloadavg()[0]
    path = checkpoint or (DEFAULT_CHECKPOINT if DEFAULT_CHECKPOINT.exists() else None)
    policy = MorePolicy.from_checkpoint(path) if path else MorePolicy.from_config(ModelConfig())
    image = np.random.default_rng(0).integers(0, 256, (120, 120, 3), dtype=np.uint8)
    for _ in range(3):
        policy.act(image, INSTRUCTION)
    ms = _median_ms(lambda: policy.act(image, INSTRUCTION), repeats)

    model = policy.model
    patches = patchify(torch.from_numpy(image)[None], model.cfg.patch_size)
    prefix = model.layout.prefix_ids([INSTRUCTION])
    cache = _interleaved_ms({"cache": lambda: model.decode(patches, prefix, True),
                             "no_cache": lambda: model.decode(patches, prefix, False)}, max(5, repeats // 3))

    cfg = model.cfg
    same_base = {k: v for k, v in vars(cfg).items() if k != "variant"}
    more = policy if cfg.variant == "more" else MorePolicy.from_config(ModelConfig(**{**same_base, "variant": "more"}))
    dense = MorePolicy.from_config(ModelConfig(**{**same_base, "variant": "dense"}))
    unfused = copy.deepcopy(more)
    unfused.model.fuse_adapters(False)  # the training weights as they are: the fusion's baseline
    variants = _interleaved_ms({"more": lambda: more.act(image, INSTRUCTION),
                                "dense": lambda: dense.act(image, INSTRUCTION),
                                "more_unfused": lambda: unfused.act(image, INSTRUCTION)}, repeats)
    result = {
        "ms_per_action": round(ms, 2),
        "action_hz": round(1000.0 / ms, 1),
        "kv_cache_speedup": round(cache["no_cache"] / cache["cache"], 2),
        "moe_overhead_ratio": round(variants["more"] / variants["dense"], 3),
        "fusion_speedup": round(variants["more_unfused"] / variants["more"], 2),
        "train_samples_per_s": round(train_samples_per_s(train_steps, train_batch), 2),
        "params": model.param_counts(),
        "params_fuyu8b_more": fuyu8b_params(),
        "detail_ms": {"decode_cache": round(cache["cache"], 2), "decode_no_cache": round(cache["no_cache"], 2),
                      "act_more": round(variants["more"], 2), "act_dense": round(variants["dense"], 2),
                      "act_more_unfused": round(variants["more_unfused"], 2)},
        "model": {"checkpoint": str(path) if path else None, "variant": cfg.variant, "hidden_size": cfg.hidden_size,
                  "num_layers": cfg.num_layers, "prefix_tokens": model.layout.prefix_len},
        "threads": threads, "repeats": repeats, "train_batch": train_batch,
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "goals": {"action_hz": ">= 50", "kv_cache_speedup": ">= 3", "moe_overhead_ratio": "<= 1.3"},
    }
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    parser.add_argument("--repeats", type=int, default=30, help="timed repeats per figure (median)")
    parser.add_argument("--checkpoint", help="a MoRE checkpoint (default: DEFAULT_CHECKPOINT if it exists)")
    parser.add_argument("--train-steps", type=int, default=5, help="training steps timed for train_samples_per_s")


def run(args) -> int:
    result = measure(args.threads, args.repeats, args.checkpoint, args.train_steps)
    return report(result, args.json)
