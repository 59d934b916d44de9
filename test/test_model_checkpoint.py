"""Checkpoints round-trip exactly and refuse what does not fit; the policy API handles bad input."""
import json
import warnings

import numpy as np
import pytest
import torch

from more_ros import command
from more_ros.model import checkpoint as ckpt
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy

TINY = dict(hidden_size=64, num_layers=2, num_heads=2, intermediate_size=256, max_text_tokens=24)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny model with non-trivial adapters, saved once."""
    torch.set_num_threads(1)
    model = MoreModel(ModelConfig(**TINY)).eval()
    gen = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for p in model.trainable_state().values():
            p.add_(torch.randn(p.shape, generator=gen) * 0.05)
    path = tmp_path_factory.mktemp("ckpt") / "m.safetensors"
    ckpt.save_model(model, path, step=7, extra={"note": "test"})
    return model, path


def _images(n=2, size=120, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (n, size, size, 3), dtype=np.uint8)


def test_save_load_round_trip_is_exact(trained):
    model, path = trained
    loaded, meta = ckpt.load_model(path)
    assert meta["step"] == "7" and json.loads(meta["extra"]) == {"note": "test"}
    assert meta["spec_id"] == command.spec_id()
    for (name, a), (name_b, b) in zip(sorted(model.state_dict().items()), sorted(loaded.state_dict().items())):
        assert name == name_b and torch.equal(a, b), name
    policy_a, policy_b = MorePolicy(model), MorePolicy.from_checkpoint(path)
    images = _images()
    assert np.array_equal(policy_a.act_batch(images, ["go to the red cube", "crawl"]),
                          policy_b.act_batch(images, ["go to the red cube", "crawl"]))


def test_checkpoint_holds_only_trainable_weights(trained):
    model, path = trained
    tensors, _ = ckpt.read(path)
    assert set(tensors) == set(model.trainable_state())
    assert path.stat().st_size < 20e6


def test_refuses_missing_and_corrupt_files(tmp_path, trained):
    _, path = trained
    with pytest.raises(ckpt.CheckpointError, match="does not exist"):
        MorePolicy.from_checkpoint(tmp_path / "nope.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(ckpt.CheckpointError, match="not a readable safetensors"):
        MorePolicy.from_checkpoint(bad)
    pickled = tmp_path / "pickle.safetensors"
    torch.save({"a": torch.zeros(2)}, pickled)  # a pickle is never unpickled
    with pytest.raises(ckpt.CheckpointError, match="not a readable safetensors"):
        MorePolicy.from_checkpoint(pickled)


def test_a_flipped_bit_in_the_weights_or_header_is_refused_by_name(tmp_path, trained):
    _, path = trained
    data = bytearray(path.read_bytes())
    header_len = int.from_bytes(data[:8], "little")
    for name, offset in (("weights", 8 + header_len + (len(data) - 8 - header_len) // 2), ("header", 20)):
        flipped = bytearray(data)
        flipped[offset] ^= 0x10
        bad = tmp_path / f"{name}.safetensors"
        bad.write_bytes(bytes(flipped))
        with pytest.raises(ckpt.CheckpointError, match=f"checkpoint {bad} is"):
            MorePolicy.from_checkpoint(bad)


def _rewrite(src, dst, **meta_changes):
    tensors, meta = ckpt.read(src)
    meta.update(meta_changes)
    ckpt.atomic_save(tensors, dst, meta)
    return dst


def test_refuses_other_command_spec(tmp_path, trained):
    _, path = trained
    other = _rewrite(path, tmp_path / "spec.safetensors", spec_id="0123456789abcdef")
    with pytest.raises(ckpt.CheckpointError, match="command spec mismatch"):
        MorePolicy.from_checkpoint(other)


def test_refuses_other_architecture_and_backbone(tmp_path, trained):
    _, path = trained
    config = json.loads(ckpt.read(path)[1]["model_config"])
    arch = _rewrite(path, tmp_path / "arch.safetensors", model_config=json.dumps({**config, "num_experts": 4}))
    with pytest.raises(ckpt.CheckpointError, match="architecture mismatch"):
        MorePolicy.from_checkpoint(arch)
    unknown = _rewrite(path, tmp_path / "unknown.safetensors", model_config=json.dumps({**config, "wings": 2}))
    with pytest.raises(ckpt.CheckpointError, match="architecture mismatch"):
        MorePolicy.from_checkpoint(unknown)
    seed = _rewrite(path, tmp_path / "seed.safetensors", model_config=json.dumps({**config, "backbone_seed": 5}))
    with pytest.raises(ckpt.CheckpointError, match="backbone mismatch"):
        MorePolicy.from_checkpoint(seed)
    fmt = _rewrite(path, tmp_path / "fmt.safetensors", format="something else")
    with pytest.raises(ckpt.CheckpointError, match="not a MoRE checkpoint"):
        MorePolicy.from_checkpoint(fmt)


def test_default_checkpoint_path_and_clear_error_when_absent():
    assert DEFAULT_CHECKPOINT.name == "more_default.safetensors"
    assert DEFAULT_CHECKPOINT.parent.name == "assets"
    if not DEFAULT_CHECKPOINT.exists():
        with pytest.raises(ckpt.CheckpointError, match="more-ros train"):
            MorePolicy.from_checkpoint()
    else:
        assert MorePolicy.from_checkpoint().act(_images(1)[0], "go to the red cube").shape == (12,)


def test_policy_input_handling(trained):
    model, _ = trained
    policy = MorePolicy(model)
    small = _images(1, 120)[0]
    out = policy.act(small, "go to the red cube")
    assert out.shape == (12,) and np.all(out >= command.LOW) and np.all(out <= command.HIGH)
    assert policy.act(np.zeros((224, 224, 3), np.uint8), "").shape == (12,)  # resized; empty instruction
    with pytest.warns(UserWarning, match="truncated"):
        policy.act(small, "go to the red cube " * 20)
    with pytest.raises(ValueError, match="uint8"):
        policy.act(small.astype(np.float32), "go")
    with pytest.raises(ValueError, match="RGB"):
        policy.act(np.zeros((120, 120, 4), np.uint8), "go")
    with pytest.raises(ValueError, match="one \\(H, W, 3\\) image"):
        policy.act(np.zeros((120, 120), np.uint8), "go")
    with pytest.raises(ValueError, match="instructions"):
        policy.act_batch(_images(2), ["only one"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert policy.act_batch(_images(3), ["a", "b", "c"]).shape == (3, 12)


def test_a_removed_experiment_loads_when_off_and_is_refused_by_name_when_on():
    assert ModelConfig.from_dict({"colour_affinity": False}) == ModelConfig()
    with pytest.raises(ValueError, match="colour_affinity"):
        ModelConfig.from_dict({"colour_affinity": True})
