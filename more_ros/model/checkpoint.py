"""MoRE checkpoints: safetensors (never pickle) with a JSON header naming what they fit.

A checkpoint holds only the *trainable* weights (adapters and routers; every
weight for the "full" variant) plus string metadata:

    format       "more_ros.checkpoint/1"
    model_config ModelConfig as JSON (variant, sizes, adapter settings)
    backbone     identity of the frozen weights the adapters were trained on
    spec_id      more_ros.command.spec_id() of the 12-D command spec
    step, extra  training step and free-form JSON (trainer config, metrics)
    sha256       hash of every tensor's name, dtype, shape and bytes: a flipped bit in
                 the weights, which safetensors itself would load, is refused

The frozen backbone is not shipped. The small model's backbone is regenerated
from ``backbone_seed`` by a fixed init (more.py ``_seeded_init``) and checked
against the stored weight fingerprint; fuyu-8b's comes from the user's local
directory, checked against the hash of its config.json. Any mismatch (format,
architecture, backbone, command spec, tensor names or shapes) is refused with a
CheckpointError naming it. Writes go to a temporary file, then os.replace.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from more_ros import command
from more_ros.model.more import ModelConfig, MoreModel

FORMAT = "more_ros.checkpoint/1"


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt, or made for another model or command spec."""


DIGEST_KEY = "sha256"


def tensors_digest(tensors: dict[str, torch.Tensor]) -> str:
    digest = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].detach().contiguous().cpu()
        digest.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        digest.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return digest.hexdigest()


def atomic_save(tensors: dict[str, torch.Tensor], path: str | Path, metadata: dict[str, str]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tensors = {k: v.detach().contiguous().cpu() for k, v in tensors.items()}
    save_file(tensors, str(tmp), metadata={**metadata, DIGEST_KEY: tensors_digest(tensors)})
    os.replace(tmp, path)


def read(path: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """Tensors and metadata of a safetensors file, or CheckpointError."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = dict(f.metadata() or {})
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint {path} is not a readable safetensors file: {exc}") from exc
    stored = meta.pop(DIGEST_KEY, None)  # checkpoints written before the digest have none
    if stored is not None and stored != tensors_digest(tensors):
        raise CheckpointError(f"checkpoint {path} is corrupt: its tensors do not match the sha256 in its header")
    return tensors, meta


def save_model(model, path: str | Path, step: int = 0, extra: dict | None = None) -> None:
    meta = {
        "format": FORMAT,
        "model_config": model.cfg.to_json(),
        "backbone": json.dumps(model.backbone_identity, sort_keys=True),
        "spec_id": command.spec_id(),
        "step": str(int(step)),
        "extra": json.dumps(extra or {}, sort_keys=True),
    }
    atomic_save(model.trainable_state(), path, meta)


def header(path: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, str], dict]:
    """Read and check the format and command spec; returns tensors, metadata, model config dict."""
    tensors, meta = read(path)
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: format {meta.get('format')!r} is not {FORMAT!r} (not a MoRE checkpoint)")
    if meta.get("spec_id") != command.spec_id():
        raise CheckpointError(f"{path}: command spec mismatch: checkpoint spec_id {meta.get('spec_id')!r}, "
                              f"this package's more_ros.command.spec_id() is {command.spec_id()!r}")
    try:
        config = json.loads(meta["model_config"])
        json.loads(meta["backbone"])
    except (KeyError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: header lacks a valid model_config/backbone: {exc}") from exc
    return tensors, meta, config


def load_model(path: str | Path, backbone_dir: str | None = None):
    """Build the MoreModel a checkpoint describes and load its trainable weights."""
    tensors, meta, config = header(path)
    if backbone_dir is not None:
        config["backbone_dir"] = str(backbone_dir)
    try:
        cfg = ModelConfig.from_dict(config)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: architecture mismatch: model_config not understood: {exc}") from exc
    model = MoreModel(cfg)
    load_weights(model, tensors, meta, str(path))
    return model, meta


def load_weights(model, tensors: dict[str, torch.Tensor], meta: dict[str, str], where: str = "checkpoint",
                 absent_ok: tuple[str, ...] = ()) -> None:
    """Check backbone identity, names and shapes, then copy ``tensors`` into ``model``.

    Weights whose names start with an ``absent_ok`` prefix may be missing from ``tensors``
    (they keep their values): a fine-tune that adds a module to a trained model.
    """
    stored = json.loads(meta["backbone"])
    mine = model.backbone_identity
    for key in ("kind", "config_hash", "seed", "vocab_hash", "fingerprint"):
        if stored.get(key) != mine.get(key):
            raise CheckpointError(f"{where}: backbone mismatch in {key}: checkpoint {stored.get(key)!r}, "
                                  f"this model {mine.get(key)!r}")
    target = model.trainable_state()
    missing, unexpected = sorted(set(target) - set(tensors)), sorted(set(tensors) - set(target))
    absent = {name for name in missing if name.startswith(absent_ok)}
    missing = [name for name in missing if name not in absent]
    target = {name: p for name, p in target.items() if name not in absent}
    if missing or unexpected:
        raise CheckpointError(f"{where}: architecture mismatch: missing {missing[:5]} unexpected {unexpected[:5]}")
    for name, p in target.items():
        if tuple(tensors[name].shape) != tuple(p.shape):
            raise CheckpointError(f"{where}: architecture mismatch in {name}: shape "
                                  f"{tuple(tensors[name].shape)} vs {tuple(p.shape)}")
    model.fuse_adapters(False)  # merged inference copies of the old weights would go stale
    with torch.no_grad():
        for name, p in target.items():
            p.copy_(tensors[name])
