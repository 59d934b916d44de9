"""The ONNX Runtime engine decodes the bins eager torch decodes, exports once, and never leaves half a file."""
from pathlib import Path

import numpy as np
import pytest
import torch

from more_ros.model import onnx_decoder
from more_ros.model.onnx_decoder import GRAPHS, graphs_of
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.policy import MorePolicy

TINY = {"hidden_size": 64, "num_layers": 2, "num_heads": 2, "intermediate_size": 128, "lora_rank": 4,
        "num_experts": 4, "top_k": 2, "glyph_affinity": True, "patch_positions": True}
INSTRUCTIONS = ["go to the red ball quickly with a pacing gait", "crawl under the bar",
                "distinguish letter b slowly while bounding"]


@pytest.fixture(scope="module")
def cache_root(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")  # one per module: the second test reads the first's graph


@pytest.fixture
def cache(cache_root, monkeypatch):
    monkeypatch.setenv("MORE_ROS_CACHE", str(cache_root))
    return cache_root / "onnx"


def tiny_model(seed: int) -> MoreModel:
    torch.manual_seed(seed)
    model = MoreModel(ModelConfig(**TINY))
    for p in model.parameters():  # trained-looking adapters, so that the experts' routes differ
        if p.requires_grad:
            p.data.normal_(0.0, 0.2)
    return model


def test_onnx_engine_decodes_the_same_bins_as_eager_torch(cache):
    model = tiny_model(0)
    eager, onnx = MorePolicy(model), MorePolicy(model, engine="onnx")
    images = np.random.default_rng(0).integers(0, 256, (3, 120, 120, 3), dtype=np.uint8)
    for image, text in zip(images, INSTRUCTIONS):  # one at a time, as vla_node acts (batch 1)
        np.testing.assert_array_equal(onnx.act(image, text), eager.act(image, text))
    eager.speculative = False
    for image, text in zip(images[::-1], INSTRUCTIONS):  # guesses from other images and instructions
        np.testing.assert_array_equal(onnx.act(image, text), eager.act(image, text))
        assert 1 <= onnx.last_passes <= 12
    np.testing.assert_array_equal(onnx.act(image, text), eager.act(image, text))
    assert onnx.last_passes == 1  # the same frame again: the guess is right
    assert sorted(p.name for p in cache.iterdir()) == sorted(onnx.onnx_decoder.path(g, 1).name for g in GRAPHS)


def test_a_graph_is_exported_once_per_model_and_a_failed_export_leaves_nothing(cache, monkeypatch):
    exported = sorted(cache.iterdir())  # the first test's graphs of tiny_model(0)

    def no_export(*args, **kwargs):
        raise AssertionError("exported again")
    with monkeypatch.context() as m:
        m.setattr(onnx_decoder, "export", no_export)
        decoder = MorePolicy(tiny_model(0), engine="onnx").onnx_decoder
        assert sorted(decoder.path(graph, 1) for graph in GRAPHS) == exported

    def killed(program, path, *args, **kwargs):  # the process dies while the file is being written
        (Path(path).parent / Path(path).name).write_bytes(b"\0" * 100)
        raise KeyboardInterrupt
    monkeypatch.setattr(torch.onnx.ONNXProgram, "save", killed)
    with pytest.raises(KeyboardInterrupt):
        MorePolicy(tiny_model(1), engine="onnx")  # other weights: another graph
    assert sorted(cache.iterdir()) == exported


def test_the_glyph_features_guess_pass_is_exported_only_for_a_model_that_has_them():
    assert graphs_of(tiny_model(0)) == GRAPHS == ("guess", "guess_glyphs", "recheck")
    torch.manual_seed(0)
    assert graphs_of(MoreModel(ModelConfig(**{**TINY, "glyph_affinity": False}))) == ("guess", "recheck")


def test_an_unknown_engine_is_refused_by_name():
    with pytest.raises(ValueError, match="engine 'tensorrt' is not one of torch, onnx"):
        MorePolicy(tiny_model(3), engine="tensorrt")
