"""`more-ros bench vla --json` prints the VLA speed figures its goals are stated in (action rate, roofline
ratio, KV-cache speed-up, MoE overhead, training throughput) and the parameter counts; behaviour only:
no speed is asserted. `bench fuyu8b` needs a GPU and says so."""
import json

import pytest
import torch

from more_ros import cli
from more_ros.bench import CPU_FLAGS


def test_bench_vla_prints_one_json_object(capsys):
    rc = cli.main(["bench", "vla", "--json", "--repeats", "1", "--train-steps", "1", "--threads", "1"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("ms_per_action", "action_hz", "kv_cache_speedup", "moe_overhead_ratio", "fusion_speedup",
                "train_samples_per_s", "train_samples_per_s_inline", "compute_bound_ms", "roofline_ratio",
                "ms_per_action_torch", "engine_speedup", "onnx_decoder_ms_unguessed", "ms_per_action_stepwise",
                "speculative_speedup", "ms_per_action_paced", "train_ffn_tail_speedup"):
        assert result[key] > 0, key
    assert 1 <= result["decode_passes_mean"] <= 12
    assert result["paced_slowdown"] == pytest.approx(result["ms_per_action_paced"] / result["ms_per_action"], rel=0.02)
    if result["train_samples_per_s_bf16"] is not None:  # a CPU with bf16 instructions
        assert result["train_bf16_speedup"] == pytest.approx(
            result["train_samples_per_s_bf16"] / result["train_samples_per_s_inline"], rel=0.02)
    assert set(result["train_peak_rss_mb"]) >= {"inline", "loader", "loader_every_position"}  # a process each
    assert all(mb > 0 for mb in result["train_peak_rss_mb"].values())
    assert result["machine"]["cpu_count"] >= 1 and set(result["machine"]["cpu_flags"]) <= set(CPU_FLAGS)
    assert result["engine"] == "onnx"  # vla_node's engine, eager torch timed beside it
    assert set(result["onnx_graph_ms"]) == {"guess", "guess_glyphs", "recheck"}  # the shipped model names letters
    assert all(ms > 0 for ms in result["onnx_graph_ms"].values())
    assert result["engine_speedup"] == pytest.approx(result["ms_per_action_torch"] / result["ms_per_action"], rel=0.02)
    assert result["speculative_speedup"] == pytest.approx(
        result["ms_per_action_stepwise"] / result["ms_per_action_torch"], rel=0.02)
    roof = result["roofline"]
    assert result["roofline_ratio"] == pytest.approx(result["ms_per_action"] / result["compute_bound_ms"], rel=0.02)
    assert roof["mflops_per_action"] == pytest.approx(sum(roof["mflops"].values()), abs=0.2)
    assert roof["mflops"]["prefix"] > roof["mflops"]["decode_steps"] > 0 and roof["mflops"]["glyph"] > 0
    assert set(roof["breakdown_ms"]) == {"preprocess", "embed", "glyph", "prefix", "decode_steps", "other"}
    assert roof["matmul_gflops"] > 0 and roof["read_gbs"] > 0 and roof["bound_ms"] >= roof["compute_bound_ms"]
    assert result["action_hz"] == pytest.approx(1000.0 / result["ms_per_action"], rel=0.01)
    assert result["moe_overhead_ratio"] == pytest.approx(
        result["detail_ms"]["act_more"] / result["detail_ms"]["act_dense"], abs=0.01)
    params = result["params"]
    assert 0 < params["trainable"] < params["total"] and 0 < params["active_per_token"] <= params["total"]
    fuyu8b = result["params_fuyu8b_more"]
    assert fuyu8b["total"] - fuyu8b["backbone"] == fuyu8b["trainable"] > 0  # the adapters are all that trains


def test_bench_fuyu8b_refuses_without_cuda(capsys):
    if torch.cuda.is_available():
        pytest.skip("a GPU is here: scripts/gpu_check.sh runs this benchmark")
    assert cli.main(["bench", "fuyu8b", "--json"]) == 2
    assert "no CUDA device" in capsys.readouterr().err
