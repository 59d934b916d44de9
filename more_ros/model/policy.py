"""The policy the VLA node calls: image + instruction -> 12-D command.

    policy = MorePolicy.from_checkpoint(DEFAULT_CHECKPOINT)
    command12 = policy.act(image_uint8_hxwx3, "go to the red cube")

Images of another size are resized (PIL, bilinear) to the model's input;
anything but uint8 RGB is refused with a ValueError. An empty instruction is
allowed; an overlong one is truncated with a warning.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from more_ros import command
from more_ros.model.checkpoint import CheckpointError, load_model
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.tokens import patchify, prepare_images

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent / "assets" / "more_default.safetensors"


class MorePolicy:
    def __init__(self, model: MoreModel, metadata: dict | None = None):
        self.model = model.eval()
        self.model.fuse_adapters()  # the policy never changes weights: merged copies are safe
        self.metadata = metadata or {}

    @classmethod
    def from_checkpoint(cls, path: str | Path = DEFAULT_CHECKPOINT, backbone_dir: str | None = None) -> "MorePolicy":
        path = Path(path)
        if not path.is_file():
            hint = " (the default checkpoint is not built yet: train one with `more-ros train`)" \
                if path == DEFAULT_CHECKPOINT else ""
            raise CheckpointError(f"checkpoint {path} does not exist{hint}")
        model, meta = load_model(path, backbone_dir)
        return cls(model, meta)

    @classmethod
    def from_config(cls, cfg: ModelConfig | None = None) -> "MorePolicy":
        """An untrained policy (random adapters on the configured backbone)."""
        return cls(MoreModel(cfg or ModelConfig()))

    @torch.inference_mode()
    def act_bins(self, images, instructions: list[str]) -> np.ndarray:
        """uint8 images (B, H, W, 3) + B instructions -> bins (B, 12)."""
        images = prepare_images(images, self.model.cfg.image_size)
        if len(instructions) != images.shape[0]:
            raise ValueError(f"{images.shape[0]} images but {len(instructions)} instructions")
        instructions = [str(t) for t in instructions]
        device = self.model.backbone.lm_head.weight.device
        ids = self.model.layout.prefix_ids(instructions).to(device)
        patches = patchify(images.to(device), self.model.cfg.patch_size)
        return self.model.decode(patches, ids).cpu().numpy()

    def act_batch(self, images, instructions: list[str]) -> np.ndarray:
        """(B, H, W, 3) uint8 + B instructions -> (B, 12) commands in more_ros.command.NAMES order."""
        return command.decode(self.act_bins(images, instructions))

    def act(self, image, instruction: str) -> np.ndarray:
        """One uint8 RGB image (H, W, 3) + instruction -> (12,) command."""
        image = np.asarray(image)
        if image.ndim != 3:
            raise ValueError(f"act takes one (H, W, 3) image, got shape {image.shape}; use act_batch")
        return self.act_batch(image[None], [instruction])[0]
