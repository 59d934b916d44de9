"""The policy the VLA node calls: image + instruction -> 12-D command.

    policy = MorePolicy.from_checkpoint(DEFAULT_CHECKPOINT)
    command12 = policy.act(image_uint8_hxwx3, "go to the red cube")

``engine="onnx"`` runs the embedding (glyph features included) and the decode in ONNX Runtime
(more_ros.model.onnx_decoder: the same bins, fewer microseconds per op); "torch" runs them
eagerly. Either way the last action's bins are the guess that this action's decode checks
(more.speculative_decode, ``speculative=True``): the greedy bins whatever the guess, in one pass
over the prefix when it is right. Images of another size are resized (PIL, bilinear) to the
model's input; anything but uint8 RGB is refused with a
ValueError. An empty instruction is allowed; an overlong one is truncated with a warning.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch

from more_ros import command
from more_ros.model.checkpoint import CheckpointError, load_model
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.tokens import patchify, prepare_images

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent / "assets" / "more_default.safetensors"
# (NUM_BINS, 12): the command value of every bin of every dimension
_BIN_VALUES = command.decode(np.repeat(np.arange(command.NUM_BINS)[:, None], command.NUM_DIMS, axis=1))
ENGINES = ("torch", "onnx")


class MorePolicy:
    def __init__(self, model: MoreModel, metadata: dict | None = None, engine: str = "torch",
                 speculative: bool = True):
        if engine not in ENGINES:
            raise ValueError(f"engine {engine!r} is not one of {', '.join(ENGINES)}")
        self.model = model.eval()
        self.model.fuse_adapters()  # the policy never changes weights: merged copies are safe
        self.metadata = metadata or {}
        self.engine = engine
        # False: eager torch decodes step by step; ONNX (no step-by-step graph) checks no draft
        self.speculative = speculative
        self.draft: torch.Tensor | None = None  # the last bins: the next decode's guess (a hint, never a result)
        self.last_passes = command.NUM_DIMS     # decoder passes of the last action (12: step by step)
        self.onnx_decoder = None
        if engine == "onnx":
            from more_ros.model.onnx_decoder import OnnxDecoder  # onnxruntime loads only for this engine
            try:
                self.onnx_decoder = OnnxDecoder(self.model)
            except Exception as exc:  # an export this torch cannot do must not stop the robot: eager instead
                warnings.warn(f"ONNX engine unavailable ({type(exc).__name__}: {exc}); running eager torch")
                self.engine = "torch"

    @classmethod
    def from_checkpoint(cls, path: str | Path = DEFAULT_CHECKPOINT, backbone_dir: str | None = None,
                        engine: str = "torch") -> "MorePolicy":
        path = Path(path)
        if not path.is_file():
            hint = " (the default checkpoint is not built yet: train one with `more-ros train`)" \
                if path == DEFAULT_CHECKPOINT else ""
            raise CheckpointError(f"checkpoint {path} does not exist{hint}")
        model, meta = load_model(path, backbone_dir)
        return cls(model, meta, engine)

    @classmethod
    def from_config(cls, cfg: ModelConfig | None = None) -> "MorePolicy":
        """An untrained policy (random adapters on the configured backbone)."""
        return cls(MoreModel(cfg or ModelConfig()))

    def reading(self, instruction: str) -> tuple[str | None, list[str]]:
        """What the model reads of ``instruction`` where it does not read all of it (None: all), and
        the words of it that it does not know (PromptLayout.reading)."""
        return self.model.layout.reading(str(instruction))

    def model_inputs(self, images, instructions: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """uint8 images (B, H, W, 3) + B instructions -> (patches, prefix ids) on the model's device."""
        images = prepare_images(images, self.model.cfg.image_size)
        if len(instructions) != images.shape[0]:
            raise ValueError(f"{images.shape[0]} images but {len(instructions)} instructions")
        device = self.model.backbone.lm_head.weight.device
        ids = self.model.layout.prefix_ids([str(t) for t in instructions]).to(device)
        return patchify(images.to(device), self.model.cfg.patch_size), ids

    @torch.inference_mode()
    def act_bins(self, images, instructions: list[str]) -> np.ndarray:
        """uint8 images (B, H, W, 3) + B instructions -> bins (B, 12)."""
        patches, ids = self.model_inputs(images, instructions)
        draft = self.draft if self.draft is not None and self.draft.shape[0] == patches.shape[0] else None
        if self.onnx_decoder is not None:  # embedding and decode; with no draft each pass's bins are the next guess
            bins, self.last_passes = self.onnx_decoder(patches, ids, draft if self.speculative else None)
        else:
            embeds, attended = self.model.embed(patches, ids), self.model.layout.attended(ids)
            if self.speculative and draft is not None:
                bins, self.last_passes = self.model.decode_speculative(embeds, draft, attended)
            else:  # no guess yet, or asked for: step by step
                bins, self.last_passes = self.model.decode_embeds(embeds, attended), command.NUM_DIMS
        self.draft = bins
        return bins.cpu().numpy()

    @torch.inference_mode()
    def expected_commands(self, images, instructions: list[str]) -> np.ndarray:
        """(B, 12): each dimension's mean value under the policy's distribution over its bins,
        given the greedy bins of the dimensions before it (those act_batch decodes).

        The greedy command moves in whole bins and often ties between inputs; the mean varies
        smoothly with them, which is what a probe of the policy's sensitivity needs.
        """
        patches, ids = self.model_inputs(images, instructions)
        layout = self.model.layout
        bins = self.model.decode(patches, ids)
        probs = layout.action_logits(self.model(patches, ids, layout.action_ids(bins))).float().softmax(-1)
        return (probs.cpu().numpy() * _BIN_VALUES.T[None]).sum(-1)

    def act_batch(self, images, instructions: list[str]) -> np.ndarray:
        """(B, H, W, 3) uint8 + B instructions -> (B, 12) commands in more_ros.command.NAMES order."""
        return command.decode(self.act_bins(images, instructions))

    def act(self, image, instruction: str) -> np.ndarray:
        """One uint8 RGB image (H, W, 3) + instruction -> (12,) command."""
        image = np.asarray(image)
        if image.ndim != 3:
            raise ValueError(f"act takes one (H, W, 3) image, got shape {image.shape}; use act_batch")
        return self.act_batch(image[None], [instruction])[0]
