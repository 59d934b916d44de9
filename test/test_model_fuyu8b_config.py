"""config/model_fuyu8b.yaml describes the paper's backbone: built on the meta device, it is fuyu-8b sized."""
import pytest
import torch
from transformers import FuyuConfig, FuyuForCausalLM

from more_ros.config import config_path
from more_ros.model.lora import MixLoRAFFN
from more_ros.model.more import ModelConfig, add_adapters, build_backbone

FUYU_8B_VOCAB = 262144  # adept/fuyu-8b's tokenizer


@pytest.fixture(scope="module")
def cfg():
    return ModelConfig.from_yaml(config_path("model_fuyu8b.yaml"))


def test_the_yaml_builds_a_fuyu8b_sized_more_on_the_meta_device(cfg):
    fuyu = FuyuConfig(image_size=cfg.image_size, patch_size=cfg.patch_size, text_config=dict(
        model_type="persimmon", vocab_size=FUYU_8B_VOCAB, hidden_size=cfg.hidden_size,
        intermediate_size=cfg.intermediate_size, num_hidden_layers=cfg.num_layers,
        num_attention_heads=cfg.num_heads, hidden_act="relu2", qk_layernorm=True,
        rope_parameters={"rope_type": "default", "rope_theta": cfg.rope_theta, "partial_rotary_factor": 0.5}))
    with torch.device("meta"):  # no memory: fuyu-8b's 9.4 B parameters as shapes only
        model = FuyuForCausalLM(fuyu)
        backbone = sum(p.numel() for p in model.parameters())
        add_adapters(model, cfg)
    assert 9.3e9 < backbone < 9.5e9
    layers = model.model.language_model.layers
    assert len(layers) == 36 and all(isinstance(layer.mlp, MixLoRAFFN) for layer in layers)
    assert layers[0].mlp.num_experts == cfg.num_experts == 8
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    assert 0 < trainable < 0.05 * backbone  # the frozen backbone carries the adapters
    assert model.model.vision_embed_tokens.in_features == cfg.patch_size ** 2 * 3  # 30x30 RGB patches


def test_without_the_local_copy_the_build_names_the_directory(cfg, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError, match="models/fuyu-8b has no config.json"):
        build_backbone(cfg)
