"""``more-ros bench vla``: MoRE action latency against the machine's roofline, KV cache, MoE, training.

    more-ros bench vla --json            # one process: latency, roofline, breakdown, training speed
    more-ros bench vla --graph --json    # through real DDS: the command age in the running graph

ms_per_action / action_hz: the default model (DEFAULT_CHECKPOINT if present,
else the default config with fresh adapters: same compute) -> the full 12-D command through
MorePolicy.act with ``--engine`` (onnx, as vla_node runs it), on ``--threads`` CPU threads,
over the sample recording's camera frames in their order with its episode's instruction
(``recorded_frames``): the decode checks the last action as its guess (more.speculative_decode),
so a benchmark of one image repeated would time right guesses only. Beside it, interleaved in
the same run: eager torch (engine_speedup) and eager torch decoding step by step
(ms_per_action_stepwise, speculative_speedup); decode_passes_mean is the engine's mean decoder
passes per action (1 when the guess is right, 12 at most). ms_per_action_paced: the engine
again, one action per period of vla_node's 5 Hz and idle in between, as deployed (an action
after idle time is slower: paced_slowdown is its ratio to back to back). ``roofline``
(more_ros.bench.roofline): FLOPs per action (of the step-by-step decode, the least an action
needs; a recheck pass adds about the decode steps' FLOPs), this machine's matmul GFLOP/s at the
model's shapes in the same run, ``compute_bound_ms``, ``roofline_ratio`` = ms_per_action /
compute_bound_ms, and where the time goes (phases as eager torch runs them step by step);
``onnx_graph_ms``: one call of each of the ONNX engine's graphs, where the engine's time goes.
kv_cache_speedup: decode without the KV cache over with it. moe_overhead_ratio: "more"
over "dense" (single LoRA), same backbone, timed interleaved, both with their adapters fused
for inference (lora.py); fusion_speedup: the same MoRE policy unfused over fused. Every figure
is a median over repeats; the machine may be shared, so the 1-minute load average is reported
with them.

``--graph``: the graph of ``more-ros up`` (sim_node realtime, gait_controller_node, vla_node,
each its own process) for ``--graph-minutes``, a new suite scene and instruction every 20 s
(the soak bench's machinery, more_ros.bench.soak); reports vla_node's own command age (image
header stamp to publish, /more/command_age_ms) p50 / p99 and the soak's figures beside it.
"""
from __future__ import annotations

import argparse
import copy
import io
import itertools
import multiprocessing
import os
import resource
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch
from PIL import Image
from transformers import FuyuConfig, FuyuForCausalLM

from more_ros import command
from more_ros.bench import SAMPLE_BAG, interleaved_seconds, machine, median_seconds, report, roofline
from more_ros.data.convert import convert
from more_ros.data.dataset import MoreDataset
from more_ros.data.lerobot import task_texts
from more_ros.model.more import ModelConfig, add_adapters
from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy
from more_ros.model.tokens import patchify
from more_ros.rl.trainer import TrainConfig, Trainer

# a suite instruction: its "a" names a letter, so the glyph features are computed (the costly case)
INSTRUCTION = "go to the red cube and avoid the obstacle normally with a trotting gait"
PACED_RATE_HZ = 5.0  # vla_node's rate_hz (config/vla.yaml)


def recorded_frames(workdir: Path) -> tuple[list[np.ndarray], list[str]]:
    """The sample recording's camera frames (uint8 RGB) in order and each one's episode instruction."""
    root = workdir / "sample"
    convert([SAMPLE_BAG], root, progress=False)
    data = pq.read_table(root / "data/chunk-000/file-000.parquet").to_pydict()
    texts = task_texts(pq.read_table(root / "meta/tasks.parquet"))
    images = [np.asarray(Image.open(io.BytesIO(cell["bytes"])).convert("RGB"))
              for cell in data["observation.images.front"]]
    return images, [texts[int(task)] for task in data["task_index"]]


def in_turn(policy: MorePolicy, images: list[np.ndarray], texts: list[str]):
    """A call that acts on the next recorded frame each time (cycling), as a policy acts in an episode."""
    frames = itertools.cycle(zip(images, texts))
    return lambda: policy.act(*next(frames))


def onnx_graph_ms(decoder, patches: torch.Tensor, ids: torch.Tensor, repeats: int) -> dict[str, float]:
    """Median ms of one call of each of the ONNX engine's graphs on these inputs (any guess)."""
    sessions = decoder.graphs(patches.shape[0])
    feeds = {"patches": patches.numpy(), "ids": ids.numpy(),
             "guess": np.zeros((patches.shape[0], command.NUM_DIMS), dtype=np.int64)}
    keys_values = dict(zip(decoder.kv_names, sessions["guess"].run(None, feeds)[1:]))
    calls = {name: (lambda session: lambda: session.run(None, feeds))(sessions[name])
             for name in ("guess", "guess_glyphs") if name in sessions}
    calls["recheck"] = lambda: sessions["recheck"].run(None, {"guess": feeds["guess"], **keys_values})
    return {name: round(ms, 2) for name, ms in interleaved_ms(calls, repeats).items()}


def interleaved_ms(fns: dict, repeats: int) -> dict[str, float]:
    return {name: 1000.0 * s for name, s in interleaved_seconds(fns, repeats).items()}


def paced_ms(fn, repeats: int, rate_hz: float) -> float:
    """Median ms of ``fn()`` called once per period of ``rate_hz``, idle in between, as vla_node acts.

    After a period asleep a call is slower than back to back (1.15-1.5x on a 2-core machine:
    what the last call left warm in the caches is gone); reading every weight just before does
    not buy it back (docs/experiments.md, "Where a command's age goes through the graph")."""
    period, times = 1.0 / rate_hz, []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        elapsed = time.perf_counter() - start
        times.append(elapsed)
        time.sleep(max(0.0, period - elapsed))
    return 1000.0 * float(np.median(times))


def fuyu8b_params() -> dict[str, int]:
    """Parameter counts of the fuyu-8b-shaped MoRE (meta device: no memory, no weights)."""
    with torch.device("meta"):
        model = FuyuForCausalLM(FuyuConfig())
        base = sum(p.numel() for p in model.parameters())
        add_adapters(model, ModelConfig(variant="more"))
    total = sum(p.numel() for p in model.parameters())
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    return {"backbone": base, "total": total, "trainable": trainable}


def bf16_is_fast() -> bool:
    """Whether this CPU has bf16 matmul instructions (AVX512-BF16 or AMX), which oneDNN uses under autocast."""
    return torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported()


def train_samples_per_s(steps: int, batch_size: int, model_cfg: ModelConfig) -> dict:
    """Imitation training on the sample recording's PNG frames, as the default is trained:
    the old path (batches built on the training thread with every next frame decoded, the last
    layer's FFN at every position, the MixLoRA sum dense in rank through autograd, the allocator
    returning freed memory to the system) against today's (one DataLoader worker building the
    batches ahead, imitation decoding no next frame, the last FFN only at the action positions,
    the sum grouped by expert with its backward written out, freed memory kept), today's with the
    FFN at every position (what the FFN's tail alone gives), and on a CPU with bf16 instructions
    today's under bf16 autocast (``mixed_precision: bf16``, not the recipe's setting). Each runs
    in its own process (the allocator's setting is the process's), timed in lock step, a step of
    each in turn, after one warm-up step each. Also each process's peak RSS (MB)."""
    cfg = TrainConfig(objective="il", steps=steps + 1, batch_size=batch_size, checkpoint_every=10 ** 9,
                      log_every=10 ** 9, data_workers=1)
    old = replace(cfg, data_workers=0, ffn_every_position=True, keep_freed_memory=False)
    runs = {"inline": (old, True, False), "loader": (cfg, False, True),
            "loader_every_position": (replace(cfg, ffn_every_position=True), False, True)}
    if bf16_is_fast():
        runs["bf16"] = (replace(cfg, mixed_precision="bf16"), False, True)
    spawn = multiprocessing.get_context("spawn")  # a fresh allocator per process, no forked torch threads
    with tempfile.TemporaryDirectory() as tmp:
        convert([SAMPLE_BAG], Path(tmp) / "ds", progress=False)
        workers = {}
        for name, (run_cfg, next_image, written) in runs.items():
            ours, theirs = spawn.Pipe()
            process = spawn.Process(target=_train_steps, args=(theirs, Path(tmp) / "ds", Path(tmp) / name, run_cfg,
                                                               model_cfg, next_image, written, torch.get_num_threads()))
            process.start()
            workers[name] = (process, ours)
        seconds = {name: 0.0 for name in workers}
        try:
            for _, conn in workers.values():
                conn.recv()  # built
            for step in range(steps + 1):
                for name, (_, conn) in workers.items():
                    conn.send(True)
                    took = conn.recv()
                    if step > 0:
                        seconds[name] += took
            peak = {}
            for name, (process, conn) in workers.items():
                conn.send(False)
                peak[name] = conn.recv()
        finally:
            for process, _ in workers.values():
                process.join(timeout=30)
                if process.is_alive():
                    process.kill()
    result = {name: steps * batch_size / s for name, s in seconds.items()}
    return {**result, "peak_rss_mb": peak}


def _train_steps(conn, dataset_dir: Path, out_dir: Path, cfg: TrainConfig, model_cfg: ModelConfig,
                 next_image: bool, written_backward: bool, threads: int) -> None:
    """train_samples_per_s's process: one step per True received, its seconds sent back; on False,
    its peak RSS (MB)."""
    torch.set_num_threads(threads)
    trainer = Trainer(cfg, MoreDataset(dataset_dir, model_cfg.image_size, next_image=next_image), out_dir,
                      model_cfg, progress=False)
    for ffn in trainer.model.moe_layers():
        ffn.written_backward = ffn.written_backward and written_backward
    batches = trainer.batches()
    conn.send("built")
    while conn.recv():
        start = time.perf_counter()
        trainer.train_step(next(batches))
        conn.send(time.perf_counter() - start)
    del batches  # the DataLoader worker goes with its iterator
    conn.send(round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1))


def measure(threads: int = 2, repeats: int = 30, checkpoint: str | None = None, train_steps: int = 10,
            train_batch: int = 16, engine: str = "onnx") -> dict:
    torch.set_num_threads(threads)
    load_before = os.getloadavg()[0]
    path = checkpoint or (DEFAULT_CHECKPOINT if DEFAULT_CHECKPOINT.exists() else None)
    eager = MorePolicy.from_checkpoint(path) if path else MorePolicy.from_config(ModelConfig())
    policy = eager if engine == "torch" else MorePolicy(eager.model, eager.metadata, engine)
    stepwise = MorePolicy(eager.model, eager.metadata, speculative=False)
    image = np.random.default_rng(0).integers(0, 256, (120, 120, 3), dtype=np.uint8)
    with tempfile.TemporaryDirectory() as tmp:
        images, texts = recorded_frames(Path(tmp))
    # the deploy engine against eager torch with and without the guess, interleaved in this process,
    # each over the recording from its start (3 warm-up frames first)
    calls = {"engine": in_turn(policy, images, texts), "torch": in_turn(eager, images, texts),
             "stepwise": in_turn(stepwise, images, texts)}
    if engine == "torch":
        del calls["torch"]
    for _ in range(3):
        for call in calls.values():
            call()
    passes = []
    calls["engine"] = (lambda act: lambda: (act(), passes.append(policy.last_passes)))(calls["engine"])
    timed = interleaved_ms(calls, repeats)
    ms = timed["engine"]
    paced = paced_ms(calls["engine"], repeats, PACED_RATE_HZ)
    torch_ms = timed.get("torch", ms)
    decoder_ms, graph_ms = None, None
    if policy.onnx_decoder is not None:
        inputs = policy.model_inputs(image[None], [INSTRUCTION])
        decoder_ms = 1000.0 * median_seconds(lambda: policy.onnx_decoder(*inputs, None), repeats)
        graph_ms = onnx_graph_ms(policy.onnx_decoder, *inputs, repeats)

    model = policy.model
    patches = patchify(torch.from_numpy(image)[None], model.cfg.patch_size)
    prefix = model.layout.prefix_ids([INSTRUCTION])
    cache = interleaved_ms({"cache": lambda: model.decode(patches, prefix, True),
                            "no_cache": lambda: model.decode(patches, prefix, False)}, max(5, repeats // 3))

    cfg = model.cfg
    same_base = {k: v for k, v in vars(cfg).items() if k != "variant"}
    more = eager if cfg.variant == "more" else MorePolicy.from_config(ModelConfig(**{**same_base, "variant": "more"}))
    dense = MorePolicy.from_config(ModelConfig(**{**same_base, "variant": "dense"}))
    unfused = copy.deepcopy(more)
    unfused.model.fuse_adapters(False)  # the training weights as they are: the fusion's baseline
    compared = {"more": copy.copy(more), "dense": dense, "more_unfused": unfused}
    for each in compared.values():  # one image repeated: step by step, or a guess would always be right
        each.speculative = False
    variants = interleaved_ms({name: (lambda each: lambda: each.act(image, INSTRUCTION))(each)
                               for name, each in compared.items()}, repeats)
    roof = roofline.measure(stepwise, image, INSTRUCTION, repeats)  # the phases as eager torch runs them
    train = train_samples_per_s(train_steps, train_batch, model.cfg) if train_steps > 0 else {}
    result = {
        "engine": engine,
        "ms_per_action": round(ms, 2),
        "action_hz": round(1000.0 / ms, 1),
        "ms_per_action_torch": round(torch_ms, 2),
        "engine_speedup": round(torch_ms / ms, 2),  # eager torch over the engine, same run
        "ms_per_action_stepwise": round(timed["stepwise"], 2),  # eager, no guess: 12 decoder passes
        "speculative_speedup": round(timed["stepwise"] / torch_ms, 2),  # eager step by step over eager guessing
        "decode_passes_mean": round(float(np.mean(passes)), 2),
        # the engine at vla_node's rate, idle between actions: what an action costs when deployed
        "ms_per_action_paced": round(paced, 2),
        "paced_rate_hz": PACED_RATE_HZ,
        "paced_slowdown": round(paced / ms, 2),
        # the engine's decode of one image with no guess (passes until its bins repeat themselves)
        "onnx_decoder_ms_unguessed": None if decoder_ms is None else round(decoder_ms, 2),
        # each ONNX graph's call alone: where the engine's time goes (one guess pass per action,
        # with the glyph features where the instruction names a letter, and a recheck per wrong guess)
        "onnx_graph_ms": graph_ms,
        "compute_bound_ms": roof["compute_bound_ms"],
        "roofline_ratio": round(ms / roof["compute_bound_ms"], 2),
        "bound_ratio": round(ms / roof["bound_ms"], 2),  # against compute and the decode steps' weight reads
        "roofline": roof,
        "kv_cache_speedup": round(cache["no_cache"] / cache["cache"], 2),
        "moe_overhead_ratio": round(variants["more"] / variants["dense"], 3),
        "fusion_speedup": round(variants["more_unfused"] / variants["more"], 2),
        "train_samples_per_s": round(train["loader"], 2) if train else None,  # None: --train-steps 0
        "train_samples_per_s_inline": round(train["inline"], 2) if train else None,  # the old path, same run
        "train_speedup": round(train["loader"] / train["inline"], 2) if train else None,
        # the last layer's FFN only at the action positions, against every position (both with the loader)
        "train_ffn_tail_speedup": round(train["loader"] / train["loader_every_position"], 2) if train else None,
        # opt-in bf16 autocast on a CPU with bf16 instructions (None without them), same run
        "train_samples_per_s_bf16": round(train["bf16"], 2) if "bf16" in train else None,
        "train_bf16_speedup": round(train["bf16"] / train["inline"], 2) if "bf16" in train else None,
        # each training process's peak memory (today's keeps what it frees: about its peak from the start)
        "train_peak_rss_mb": train.get("peak_rss_mb"),
        "params": model.param_counts(),
        "params_fuyu8b_more": fuyu8b_params(),
        "detail_ms": {"decode_cache": round(cache["cache"], 2), "decode_no_cache": round(cache["no_cache"], 2),
                      "act_more": round(variants["more"], 2), "act_dense": round(variants["dense"], 2),
                      "act_more_unfused": round(variants["more_unfused"], 2)},
        "model": {"checkpoint": str(path) if path else None, "variant": cfg.variant, "hidden_size": cfg.hidden_size,
                  "num_layers": cfg.num_layers, "prefix_tokens": model.layout.prefix_len},
        "threads": threads, "repeats": repeats, "train_batch": train_batch, "machine": machine(),
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "goals": {"action_hz": ">= 100", "roofline_ratio": "<= 3", "kv_cache_speedup": ">= 3",
                  "moe_overhead_ratio": "<= 1.3"},
    }
    return result


GRAPH_FIGURES = ("vla_command_age_ms_p50", "vla_command_age_ms_p99", "vla_command_age_ms_max", "vla_commands_aged",
                 "vla_command_age_method", "vla_decision_ms_p50", "vla_decision_ms_p99",
                 "command_age_ms_p50", "command_age_ms_p99", "command_delivery_ms_p50", "command_delivery_ms_p99",
                 "command_interval_ms_p50", "command_interval_ms_p99", "sim_realtime_factor", "instructions",
                 "episodes", "successes", "crashes", "cpu_percent", "load_avg_1m_mean", "cpu_count", "minutes")


def measure_graph(args) -> tuple[dict | None, int]:
    """The soak bench for ``--graph-minutes``; its latency figures."""
    from more_ros.bench import soak  # rclpy: only --graph runs nodes (this module stays ROS-free)

    parser = argparse.ArgumentParser()
    soak.add_arguments(parser)
    options = parser.parse_args(["--minutes", str(args.graph_minutes)])
    options.checkpoint, options.domain_id = args.checkpoint, args.domain_id
    result, code = soak.Soak(options).run()
    if result is None:
        return None, code
    return {"graph": {k: result[k] for k in GRAPH_FIGURES}, "machine": machine(),
            "goals": {"vla_command_age_ms_p99": "<= 40"}}, code


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--graph", action="store_true",
                        help="measure the command age through the running node graph instead (real DDS, realtime)")
    parser.add_argument("--graph-minutes", type=float, default=1.0, help="length of the --graph run (default 1)")
    parser.add_argument("--domain-id", type=int, default=None, metavar="N",
                        help="--graph: ROS_DOMAIN_ID of the run (default: $ROS_DOMAIN_ID, else one from the pid)")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    parser.add_argument("--engine", choices=["onnx", "torch"], default="onnx",
                        help="inference engine timed as ms_per_action (eager torch is timed beside it)")
    parser.add_argument("--repeats", type=int, default=30, help="timed repeats per figure (median)")
    parser.add_argument("--checkpoint", help="a MoRE checkpoint (default: DEFAULT_CHECKPOINT if it exists)")
    parser.add_argument("--train-steps", type=int, default=10,
                        help="training steps timed for train_samples_per_s (0: the training figures are not measured)")


def run(args) -> int:
    if args.graph:
        result, code = measure_graph(args)
        if result is not None:
            report(result, args.json)
        return code
    result = measure(args.threads, args.repeats, args.checkpoint, args.train_steps, engine=args.engine)
    return report(result, args.json)
