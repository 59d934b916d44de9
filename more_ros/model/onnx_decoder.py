"""MoreModel.decode_embeds as one ONNX Runtime graph: the prefix pass, the 11 one-token steps
and each dimension's argmax in a single call (MorePolicy(engine="onnx")).

Why: at the small model's size a decode step is about 130 small ops, and torch's eager
dispatch costs several microseconds per op whatever its work; ONNX Runtime runs the same graph
with far less per op (docs/experiments.md, "VLA inference in ONNX Runtime"). The embedding stays
in torch: whether the glyph features run depends on the instruction, which a static graph cannot
branch on.

The graph is exported (torch.onnx, dynamo) on first use of a model and cached under
``cache_dir()`` by a key of its weights, configuration and the library versions, so a later
start loads it in well under a second; the file appears by an atomic rename, so a killed export
leaves nothing half-written. Only the small model's layout (attention over every position) is
exported; a Fuyu backbone keeps the torch engine.
"""
from __future__ import annotations

import hashlib
import logging
import os
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from more_ros.model.more import MoreModel, weights_fingerprint

GRAPH_VERSION = 1  # bump when the exported computation changes


def cache_dir() -> Path:
    """$MORE_ROS_CACHE, else $XDG_CACHE_HOME/more_ros, else ~/.cache/more_ros; then onnx/."""
    if os.environ.get("MORE_ROS_CACHE"):
        return Path(os.environ["MORE_ROS_CACHE"]) / "onnx"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "more_ros" / "onnx"


class _GreedyDecode(torch.nn.Module):
    def __init__(self, model: MoreModel):
        super().__init__()
        self.model = model

    def forward(self, embeds: torch.Tensor) -> torch.Tensor:
        return self.model.decode_embeds(embeds)


def graph_key(model: MoreModel) -> str:
    h = hashlib.sha256()
    h.update(weights_fingerprint(dict(model.state_dict())).encode())
    h.update(model.cfg.to_json().encode())
    h.update(f"{GRAPH_VERSION}|{torch.__version__}|{ort.__version__}".encode())
    return h.hexdigest()[:20]


def export(model: MoreModel, path: Path, batch: int, prefix_len: int) -> None:
    """Write the greedy decode of ``model`` (fused adapters, eval mode) for ``batch`` rows, weights
    inline, to ``path``. Static shapes: a dynamic batch made the export take 3x as long."""
    path.parent.mkdir(parents=True, exist_ok=True)
    example = torch.zeros(batch, prefix_len, model.cfg.hidden_size)
    exporter_log = logging.getLogger("torch.onnx")
    level = exporter_log.level
    exporter_log.setLevel(logging.ERROR)  # it warns of every torchvision op it cannot register
    try:
        with tempfile.TemporaryDirectory(dir=path.parent) as tmp, torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            staged = Path(tmp) / path.name
            program = torch.onnx.export(_GreedyDecode(model), (example,), dynamo=True, input_names=["embeds"],
                                        output_names=["bins"], verbose=False)
            program.save(str(staged), external_data=False)
            os.replace(staged, path)
    finally:
        exporter_log.setLevel(level)


class OnnxDecoder:
    """embeds (B, P, d) float32 -> bins (B, 12) int64, as MoreModel.decode_embeds gives them.

    One graph per batch size, exported when a batch of that size first comes (vla_node: 1)."""

    def __init__(self, model: MoreModel, threads: int | None = None, directory: Path | None = None):
        if model.cfg.backbone_dir:  # its prefix has a padding mask (PromptLayout.attended), not exported
            raise ValueError("the ONNX engine runs the small model's layout only; use engine='torch' with a backbone")
        self.model = model
        self.directory = directory or cache_dir()
        self.key = graph_key(model)
        self.options = ort.SessionOptions()
        # One thread unless told: ORT's idle workers spin, and two of them on two cores starve
        # torch's threads, which run the embedding between calls (bench vla: eager torch 60 ms
        # per action beside a two-thread session, 27 ms alone).
        self.options.intra_op_num_threads = int(threads or 1)
        self.options.inter_op_num_threads = 1
        self.options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        self.options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        self.sessions: dict[int, ort.InferenceSession] = {}
        self.session(1)

    def path(self, batch: int) -> Path:
        return self.directory / f"decode-{self.key}-b{batch}.onnx"

    def session(self, batch: int) -> ort.InferenceSession:
        if batch not in self.sessions:
            path = self.path(batch)
            if not path.is_file():
                print(f"more_ros: exporting this model's decoder to ONNX (first use here, about 30 s): {path}",
                      file=sys.stderr, flush=True)
                export(self.model, path, batch, self.model.layout.prefix_len)
            self.sessions[batch] = ort.InferenceSession(str(path), self.options, providers=["CPUExecutionProvider"])
        return self.sessions[batch]

    def __call__(self, embeds: torch.Tensor) -> torch.Tensor:
        x = np.ascontiguousarray(embeds.detach().float().cpu().numpy())
        return torch.from_numpy(self.session(x.shape[0]).run(None, {"embeds": x})[0])
