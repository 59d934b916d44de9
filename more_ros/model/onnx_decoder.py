"""MoRE's guess-and-check decode (more.speculative_decode) in ONNX Runtime: the guess pass (the
embedding of the image patches and the instruction, the prefix and a guess of the action
tokens, each dimension's argmax, the prefix's keys and values) and the recheck pass (the action
tokens again against those keys), so that a right guess costs one call (MorePolicy(engine="onnx")).

Why: at the small model's size a decode step is about 130 small ops, and torch's eager
dispatch costs several microseconds per op whatever its work; ONNX Runtime runs the same graph
with far less per op (docs/experiments.md, "VLA inference in ONNX Runtime"). The glyph features
(some 200 ops at four image sizes) are in the guess pass too: whether they run depends on the
instruction, which a static graph cannot branch on, so the guess pass is exported twice, with
them ("guess_glyphs", for instructions that name a letter) and without ("guess").

The graphs are exported (torch.onnx, dynamo) on first use of a model and cached under
``cache_dir()`` by a key of its weights, configuration and the library versions, so a later
start loads them in well under a second; each file appears by an atomic rename, so a killed
export leaves nothing half-written. Only the small model's layout (attention over every position) is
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

from more_ros import command
from more_ros.model.more import KVCache, MoreModel, speculative_decode, weights_fingerprint

GRAPH_VERSION = 3  # bump when the exported computation changes


def cache_dir() -> Path:
    """$MORE_ROS_CACHE, else $XDG_CACHE_HOME/more_ros, else ~/.cache/more_ros; then onnx/."""
    if os.environ.get("MORE_ROS_CACHE"):
        return Path(os.environ["MORE_ROS_CACHE"]) / "onnx"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "more_ros" / "onnx"


class _GuessPass(torch.nn.Module):
    """patches (B, N, p * p * 3), prefix ids (B, P), guess (B, 12) -> bins (B, 12), then the
    prefix's keys and values per layer; ``glyphs``: with the glyph features or without."""

    def __init__(self, model: MoreModel, glyphs: bool):
        super().__init__()
        self.model, self.glyphs = model, glyphs

    def forward(self, patches: torch.Tensor, ids: torch.Tensor, guess: torch.Tensor):
        embeds = self.model.embed(patches, ids, glyphs=self.glyphs)
        cache = self.model._cache(embeds)
        bins = self.model.guess_pass(embeds, guess, cache)
        p = embeds.shape[1]
        return bins, *[k[:, :, :p] for k in cache.k], *[v[:, :, :p] for v in cache.v]


class _RecheckPass(torch.nn.Module):
    """guess (B, 12), the prefix's keys and values per layer -> bins of dimensions 2..12 (B, 11)."""

    def __init__(self, model: MoreModel):
        super().__init__()
        self.model = model

    def forward(self, guess: torch.Tensor, *keys_values: torch.Tensor):
        n = len(self.model.layers)
        cache = KVCache.holding(list(keys_values[:n]), list(keys_values[n:]))
        return self.model.recheck_pass(guess, cache, keys_values[0].shape[2])


GRAPHS = ("guess", "guess_glyphs", "recheck")


def graphs_of(model: MoreModel) -> tuple[str, ...]:
    """The graphs ``model`` runs: the glyph features' guess pass only where it has them."""
    return tuple(g for g in GRAPHS if g != "guess_glyphs" or model.glyph_affinity is not None)


def graph_key(model: MoreModel) -> str:
    h = hashlib.sha256()
    h.update(weights_fingerprint(dict(model.state_dict())).encode())
    h.update(model.cfg.to_json().encode())
    h.update(f"{GRAPH_VERSION}|{torch.__version__}|{ort.__version__}".encode())
    return h.hexdigest()[:20]


def kv_names(model: MoreModel) -> list[str]:
    return [f"{kind}{i}" for kind in ("key", "value") for i in range(len(model.layers))]


def export(model: MoreModel, path: Path, graph: str, batch: int, prefix_len: int) -> None:
    """Write ``graph`` (GRAPHS) of ``model`` (fused adapters, eval mode) for ``batch`` rows, weights
    inline, to ``path``. Static shapes: a dynamic batch made the export take 3x as long."""
    path.parent.mkdir(parents=True, exist_ok=True)
    guess = torch.zeros(batch, command.NUM_DIMS, dtype=torch.long)
    if graph in ("guess", "guess_glyphs"):
        cfg = model.cfg
        patches = torch.zeros(batch, cfg.num_patches, cfg.patch_size * cfg.patch_size * 3)
        ids = model.layout.prefix_ids(["go to the letter a"] * batch)  # any instruction: the shapes are fixed
        module, inputs = _GuessPass(model, graph == "guess_glyphs"), (patches, ids, guess)
        input_names, output_names = ["patches", "ids", "guess"], ["bins", *kv_names(model)]
    else:
        # one tensor each: inputs that are one object are traced as one input
        kv = [torch.zeros(batch, model.num_heads, prefix_len, model.head_dim) for _ in range(2 * len(model.layers))]
        module, inputs = _RecheckPass(model), (guess, *kv)
        input_names, output_names = ["guess", *kv_names(model)], ["bins"]
    exporter_log = logging.getLogger("torch.onnx")
    level = exporter_log.level
    exporter_log.setLevel(logging.ERROR)  # it warns of every torchvision op it cannot register
    try:
        with tempfile.TemporaryDirectory(dir=path.parent) as tmp, torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            staged = Path(tmp) / path.name
            program = torch.onnx.export(module, inputs, dynamo=True, input_names=input_names,
                                        output_names=output_names, verbose=False)
            program.save(str(staged), external_data=False)
            os.replace(staged, path)
    finally:
        exporter_log.setLevel(level)


class OnnxDecoder:
    """patches (B, N, p * p * 3) float32, prefix ids (B, P) and a draft (B, 12) or None ->
    (bins (B, 12) int64, passes), the bins MoreModel.decode gives.

    Three graphs per batch size (two without glyph features), exported when a batch of that
    size first comes (vla_node: 1)."""

    def __init__(self, model: MoreModel, threads: int | None = None, directory: Path | None = None):
        if model.cfg.backbone_dir:  # its prefix has a padding mask (PromptLayout.attended), not exported
            raise ValueError("the ONNX engine runs the small model's layout only; use engine='torch' with a backbone")
        self.model = model
        self.directory = directory or cache_dir()
        self.key = graph_key(model)
        self.kv_names = kv_names(model)
        self.options = ort.SessionOptions()
        # One thread unless told: ORT's idle workers spin, and two of them on two cores starve
        # torch's threads, which run the embedding between calls (bench vla: eager torch 60 ms
        # per action beside a two-thread session, 27 ms alone).
        self.options.intra_op_num_threads = int(threads or 1)
        self.options.inter_op_num_threads = 1
        self.options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        self.options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        self.sessions: dict[int, dict[str, ort.InferenceSession]] = {}
        self.graphs(1)

    def path(self, graph: str, batch: int) -> Path:
        return self.directory / f"{graph}-{self.key}-b{batch}.onnx"

    def graphs(self, batch: int) -> dict[str, ort.InferenceSession]:
        if batch not in self.sessions:
            sessions = {}
            for graph in graphs_of(self.model):
                path = self.path(graph, batch)
                if not path.is_file():
                    print(f"more_ros: exporting this model's {graph} pass to ONNX (first use here, about 10 s): "
                          f"{path}", file=sys.stderr, flush=True)
                    export(self.model, path, graph, batch, self.model.layout.prefix_len)
                sessions[graph] = ort.InferenceSession(str(path), self.options, providers=["CPUExecutionProvider"])
            self.sessions[batch] = sessions
        return self.sessions[batch]

    def __call__(self, patches: torch.Tensor, ids: torch.Tensor,
                 draft: torch.Tensor | None = None) -> tuple[torch.Tensor, int]:
        inputs = {"patches": np.ascontiguousarray(patches.detach().float().cpu().numpy()),
                  "ids": np.ascontiguousarray(ids.cpu().numpy())}
        sessions = self.graphs(inputs["patches"].shape[0])
        guess_graph = sessions["guess_glyphs" if self.model.names_letter(ids) else "guess"]
        keys_values: dict[str, np.ndarray] = {}

        def guess_pass(guess: torch.Tensor) -> torch.Tensor:
            bins, *kv = guess_graph.run(None, {**inputs, "guess": guess.numpy()})
            keys_values.update(zip(self.kv_names, kv))
            return torch.from_numpy(bins)

        def recheck_pass(guess: torch.Tensor) -> torch.Tensor:
            return torch.from_numpy(sessions["recheck"].run(None, {"guess": guess.numpy(), **keys_values})[0])

        return speculative_decode(guess_pass, recheck_pass, draft, inputs["patches"].shape[0])
