"""Where the time of one MoRE action goes, against what this machine can do (``bench vla``'s roofline).

One action is: preprocessing (resize, patches, prefix ids), the embedding of the prefix (word
and patch embeddings, and the glyph features when the model has them), the prefix through the
decoder (one pass over ``prefix_len`` tokens), and 11 one-token steps against the KV cache plus
12 action heads (the decode steps). For each phase this module counts

* its FLOPs, with ``torch.utils.flop_counter.FlopCounterMode`` (matmuls and convolutions), plus
  the attention's, which that counter does not see on the CPU (counted from the shapes);
* the weight bytes the decode steps read: every step reads each layer's (fused) matrices once,
  which at 256 wide is more than the cores' L2 holds;

and measures, in the same process and on the same threads,

* the sustained matmul throughput at the model's own shapes: each linear of a decoder layer,
  the patch projection and an action head, at ``prefix_len`` rows, back to back (GFLOP/s);
* the read bandwidth over a working set of one decode step's weight bytes (GB/s).

``compute_bound_ms`` is FLOPs over that throughput; the decode steps' ``memory_bound_ms`` is
their weight bytes over that bandwidth; ``bound_ms`` takes the larger of the two per phase.
"""
from __future__ import annotations

import torch
from torch.utils.flop_counter import FlopCounterMode

from more_ros import command
from more_ros.bench import median_seconds
from more_ros.model.lora import DenseLoRAFFN, LoRALinear, MixLoRAFFN
from more_ros.model.more import KVCache, MoreModel


def _flops(fn) -> int:
    counter = FlopCounterMode(display=False)
    with counter:
        fn()
    return int(counter.get_total_flops())


def attention_flops(model: MoreModel, queries: int, keys_before: int) -> int:
    """QK^T and AV of ``queries`` tokens, the i-th seeing ``keys_before + i + 1`` keys, over every layer."""
    keys = sum(keys_before + i + 1 for i in range(queries))
    return 2 * 2 * model.num_heads * model.head_dim * keys * len(model.layers)


def step_weight_bytes(model: MoreModel) -> int:
    """Bytes of weights one decode step reads: each layer's attention and FFN matrices, one action head."""
    total = 0
    for layer in model.layers:
        attn = layer.self_attn
        for linear in (attn.query_key_value, attn.dense):
            w = linear.merged_weight if getattr(linear, "merged_weight", None) is not None else _frozen(linear).weight
            total += w.numel() * w.element_size()
        mlp = layer.mlp
        if isinstance(mlp, MixLoRAFFN) and mlp.fused is not None:
            fw = mlp.fused
            inner, hidden = mlp.up_base.out_features, mlp.down_base.out_features
            chosen = fw.top_k * mlp.rank * (2 * inner + hidden)  # the chosen experts' factor rows
            total += (fw.up_w.numel() + fw.down_base_w.numel() + chosen) * fw.up_w.element_size()
        else:
            total += sum(p.numel() * p.element_size() for p in mlp.parameters())
    head = model.backbone.lm_head.weight
    return total + command.NUM_BINS * head.shape[1] * head.element_size()


def _frozen(linear) -> torch.nn.Linear:
    """The base nn.Linear of a LoRA-wrapped linear (the linear itself when unwrapped: the "full" variant)."""
    return linear.base if isinstance(linear, LoRALinear) else linear


def _ffn_linears(mlp) -> tuple[torch.nn.Linear, torch.nn.Linear]:
    """The up and down projections of a decoder layer's FFN, whatever the variant wrapped it with."""
    if isinstance(mlp, MixLoRAFFN):
        return mlp.up_base, mlp.down_base
    if isinstance(mlp, DenseLoRAFFN):
        return mlp.up.base, mlp.down.base
    return mlp.dense_h_to_4h, mlp.dense_4h_to_h


def matmul_gflops(model: MoreModel, rows: int, repeats: int) -> float:
    """Sustained GFLOP/s of the model's own linear shapes at ``rows`` rows, timed back to back."""
    layer = model.layers[0]
    linears = (_frozen(layer.self_attn.query_key_value), _frozen(layer.self_attn.dense), *_ffn_linears(layer.mlp),
               model.backbone.model.vision_embed_tokens)
    shapes = [(m.in_features, m.out_features) for m in linears]
    shapes.append((model.backbone.lm_head.weight.shape[1], command.NUM_BINS))  # one dimension's action head
    p = next(model.parameters())
    pairs = [(torch.randn(rows, k, dtype=p.dtype, device=p.device), torch.randn(k, n, dtype=p.dtype, device=p.device))
             for k, n in shapes]
    flops = sum(2 * rows * k * n for k, n in shapes)

    def run():
        for a, b in pairs:
            torch.mm(a, b)

    inner = 20  # matmuls of well under a millisecond: time many per repeat
    seconds = median_seconds(lambda: [run() for _ in range(inner)], repeats, warmup=3) / inner
    return flops / seconds / 1e9


def read_gbs(nbytes: int, repeats: int) -> float:
    """GB/s of a sum over a float32 buffer of ``nbytes`` (the size of a step's weights, so it sits in cache)."""
    buf = torch.rand(max(1, nbytes // 4))
    inner = 20
    seconds = median_seconds(lambda: [buf.sum() for _ in range(inner)], repeats, warmup=3) / inner
    return buf.numel() * 4 / seconds / 1e9


def measure(policy, image, instruction: str, repeats: int) -> dict:
    """The breakdown (ms by phase, each timed on its own; ``other`` is act minus the rest), FLOPs,
    throughput and bounds of ``policy.act(image, instruction)``."""
    model: MoreModel = policy.model
    with torch.inference_mode():
        patches, ids = policy.model_inputs(image[None], [instruction])
        text_ids = ids[:, patches.shape[1]:]
        embeds = model.embed(patches, ids)
        p = next(model.parameters())

        def prefix():
            cache = KVCache(len(model.layers), 1, model.num_heads, model.max_len, model.head_dim, p.dtype, p.device)
            model.decoder(embeds, 0, cache)

        def glyph():  # as embed runs it: only when the instruction names a letter
            if model.glyph_affinity is not None:
                letter, named = model._named_letter(text_ids)
                if bool(named.any()):
                    model.glyph_affinity(patches, letter, named)

        prefix_matmuls = _flops(prefix)
        flops = {"embed": _flops(lambda: model.embed(patches, ids)), "glyph": _flops(glyph),
                 "prefix": prefix_matmuls + attention_flops(model, embeds.shape[1], 0)}
        steps = command.NUM_DIMS - 1
        flops["decode_steps"] = (_flops(lambda: model.decode(patches, ids)) - flops["embed"] - prefix_matmuls
                                 + attention_flops(model, steps, embeds.shape[1]))
        flops["embed"] -= flops["glyph"]
        def timed(fn) -> float:
            return median_seconds(fn, repeats, warmup=3)

        seconds = {"act": timed(lambda: policy.act(image, instruction)),
                   "preprocess": timed(lambda: policy.model_inputs(image[None], [instruction])),
                   "embed_all": timed(lambda: model.embed(patches, ids)), "glyph": timed(glyph),
                   "prefix": timed(prefix), "decode": timed(lambda: model.decode(patches, ids))}
    ms = {"preprocess": seconds["preprocess"], "embed": seconds["embed_all"] - seconds["glyph"],
          "glyph": seconds["glyph"], "prefix": seconds["prefix"],
          "decode_steps": seconds["decode"] - seconds["embed_all"] - seconds["prefix"]}
    ms["other"] = seconds["act"] - seconds["preprocess"] - seconds["decode"]  # output decoding, checks, calls
    ms = {k: 1000.0 * v for k, v in ms.items()}
    gflops = matmul_gflops(model, model.layout.prefix_len, repeats)
    step_bytes = step_weight_bytes(model)
    gbs = read_gbs(step_bytes, repeats)
    compute_ms = {k: v / gflops / 1e6 for k, v in flops.items()}
    memory_ms = {"decode_steps": steps * step_bytes / gbs / 1e6}
    bound = {k: max(compute_ms[k], memory_ms.get(k, 0.0)) for k in compute_ms}
    return {
        "breakdown_ms": {k: round(v, 3) for k, v in ms.items()},
        "mflops_per_action": round(sum(flops.values()) / 1e6, 1),
        "mflops": {k: round(v / 1e6, 2) for k, v in flops.items()},
        "matmul_gflops": round(gflops, 1),
        "step_weight_mb": round(step_bytes / 2 ** 20, 2),
        "read_gbs": round(gbs, 1),
        "compute_bound_ms": round(sum(compute_ms.values()), 3),
        "memory_bound_ms_decode_steps": round(memory_ms["decode_steps"], 3),
        "bound_ms": round(sum(bound.values()), 3),
        "bound_ms_by_phase": {k: round(v, 3) for k, v in bound.items()},
    }
