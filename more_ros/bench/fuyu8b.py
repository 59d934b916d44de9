"""``more-ros bench fuyu8b``: the fuyu-8b-shaped MoRE on a CUDA GPU, random weights, bf16.

    more-ros bench fuyu8b --json          # scripts/gpu_check.sh runs this

The sizes of config/model_fuyu8b.yaml (hidden 4096, 36 layers, 64 heads, FFN 16384, 240x240
images in 30x30 patches, 8 LoRA experts per layer) with a random backbone built on the GPU
(the small model's word vocabulary instead of fuyu-8b's 262,144 tokens: the decoder is the
same size, the embedding and head are smaller), and the paper's adapters on it:

* one training step of each objective (imitation and the Q-function), bf16 autocast, a batch
  of ``--batch-size`` synthetic frames: seconds per step and samples per second;
* the policy in bf16 (adapters fused): ms per action (the full 12-D command for one image);
* peak GPU memory of each part (torch.cuda.max_memory_allocated).

Refuses to run without CUDA (exit 2): the CPU path is ``bench vla``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time

import numpy as np
import torch

from more_ros.bench import report
from more_ros.config import config_path
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.policy import MorePolicy
from more_ros.rl.synthetic_dataset import SyntheticDataset
from more_ros.rl.trainer import TrainConfig, Trainer

INSTRUCTION = "go to the red cube and avoid the obstacle normally with a trotting gait"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--batch-size", type=int, default=4, help="training batch (default 4)")
    parser.add_argument("--repeats", type=int, default=10, help="timed actions (median)")


def _gib(nbytes: int) -> float:
    return round(nbytes / 2 ** 30, 2)


def _synchronized_s(fn) -> float:
    torch.cuda.synchronize()
    start = time.perf_counter()
    fn()
    torch.cuda.synchronize()
    return time.perf_counter() - start


def measure(batch_size: int, repeats: int) -> dict:
    cfg = ModelConfig.from_yaml(config_path("model_fuyu8b.yaml"), backbone_dir="")
    result = {"device": torch.cuda.get_device_name(0), "model": {"hidden_size": cfg.hidden_size,
                                                                "num_layers": cfg.num_layers,
                                                                "image_size": cfg.image_size}}
    data = SyntheticDataset(64, seed=0, image_size=cfg.image_size)
    for objective in ("il", "rl"):
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()
        with tempfile.TemporaryDirectory() as out:
            train = TrainConfig(objective=objective, steps=2, batch_size=batch_size, checkpoint_every=10 ** 9,
                                log_every=10 ** 9, mixed_precision="bf16")
            trainer = Trainer(train, data, out, cfg, progress=False, model=MoreModel(cfg, device="cuda"))
            first = _synchronized_s(trainer.train_step)  # includes the kernels' first-use cost
            second = _synchronized_s(trainer.train_step)
            result[f"train_{objective}"] = {"first_step_s": round(first, 2), "step_s": round(second, 3),
                                            "samples_per_s": round(batch_size / second, 2),
                                            "peak_gib": _gib(torch.cuda.max_memory_allocated())}
            params = trainer.model.param_counts()
            del trainer
    result["params"] = params
    torch.cuda.empty_cache()
    torch.cuda.reset_peak_memory_stats()
    policy = MorePolicy(MoreModel(cfg, device="cuda").to(torch.bfloat16))
    image = np.random.default_rng(0).integers(0, 256, (cfg.image_size, cfg.image_size, 3), dtype=np.uint8)
    for _ in range(2):
        policy.act(image, INSTRUCTION)
    times = [_synchronized_s(lambda: policy.act(image, INSTRUCTION)) for _ in range(repeats)]
    ms = 1000.0 * statistics.median(times)
    result["inference_bf16"] = {"ms_per_action": round(ms, 2), "action_hz": round(1000.0 / ms, 1),
                                "peak_gib": _gib(torch.cuda.max_memory_allocated())}
    return result


def run(args) -> int:
    if not torch.cuda.is_available():
        print("more-ros bench fuyu8b: error: no CUDA device (this benchmark is for a GPU; "
              "`more-ros bench vla` measures the CPU path)", file=sys.stderr)
        return 2
    return report(measure(args.batch_size, args.repeats), args.json)
