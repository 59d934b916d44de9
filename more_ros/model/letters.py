"""What the small model knows about letter words before any training: what the letter looks like.

The paper's backbone reads text in images from web-scale pretraining; ours is a frozen random
decoder that has to learn it from the Distinguish episodes, and every model we trained stayed
at chance there (0.16-0.36 success, probe 0.49-0.53). With glyph affinity on
(``ModelConfig.glyph_affinity``) each image patch gets, for the letter the instruction names,
whether the image shows that letter there, and a summary of where in view that letter is.

The shapes are lower-case glyphs of Pillow's bundled font (``more_ros.glyphs``). The simulator
paints its letter boxes with the same glyphs, so this prior fits our scenes better than it
would fit a real sign in another typeface: the same kind of built-in knowledge as the colour
words' sRGB (``colours.py``), and closer to the scene than that.
"""
from __future__ import annotations

import string

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from more_ros.glyphs import letter_mask
from more_ros.model.tokens import unpatchify
from more_ros.model.where import where_in_view

LETTERS = string.ascii_lowercase
TEMPLATE_PX = 11
# The sizes (px) the image is resized to and matched at: a box's letter is about 8-12 px tall in
# the 120-px camera image at the start of a Distinguish episode and about 25 px near the goal.
MATCH_SIZES_PX = (96, 72, 54, 42)
# A window's letter probabilities are a softmax of its 26 correlations at this temperature; it
# counts as showing a letter at all by a sigmoid of its best correlation around LETTER_LEVEL.
# Chosen on the first frames of 40 Distinguish scenes per suite: the patch with
# the highest named-letter score is the target box's in 85 of 111 cases on the train suite and
# 82 of 123 held out; averaged over those cases, the target box scores 0.53 (0.43 held out) and
# the other boxes 0.04 (0.05).
LETTER_TEMPERATURE = 0.02
LETTER_LEVEL, LETTER_LEVEL_WIDTH = 0.6, 0.05


def glyph_templates(size_px: int = TEMPLATE_PX) -> torch.Tensor:
    """(26, 1, size, size) lower-case glyphs, each zero-mean with unit norm (for normalised correlation)."""
    t = torch.tensor(np.stack([letter_mask(letter, size_px) for letter in LETTERS]))[:, None]
    t = t - t.mean((2, 3), keepdim=True)
    return t / t.norm(dim=(2, 3), keepdim=True)


def box_means(x: torch.Tensor, k: int) -> torch.Tensor:
    """Means over every k x k window of x (B, C, H, W) -> (B, C, H - k + 1, W - k + 1).

    From an integral image (in float64, so the differences of large sums lose nothing): a few
    passes over the image, where a k x k convolution of ones took 10x as long (1-channel
    convolutions are the slow case of oneDNN).
    """
    s = F.pad(x.double().cumsum(2).cumsum(3), (1, 0, 1, 0))
    return ((s[..., k:, k:] - s[..., :-k, k:] - s[..., k:, :-k] + s[..., :-k, :-k]) / (k * k)).to(x.dtype)


def _pool_windows(n: int, grid: int) -> torch.Tensor:
    """(grid, k) the indices of adaptive pooling's windows [floor(i n / grid), ceil((i + 1) n / grid)),
    each padded to the longest with its own last index (which leaves a max unchanged)."""
    bounds = [((i * n) // grid, -(-(i + 1) * n // grid)) for i in range(grid)]
    k = max(end - start for start, end in bounds)
    return torch.tensor([[min(start + j, end - 1) for j in range(k)] for start, end in bounds])


def grid_max_pool(x: torch.Tensor, grid: int) -> torch.Tensor:
    """F.adaptive_max_pool2d(x, grid) for x (B, C, H, W), in gathers and maxes (the same numbers),
    which an ONNX graph has where it has no adaptive pooling (onnx_decoder exports this)."""
    rows, cols = _pool_windows(x.shape[-2], grid), _pool_windows(x.shape[-1], grid)
    return x[..., rows, :].amax(-2)[..., cols].amax(-1)


def named_letter_score(ink: torch.Tensor, templates: torch.Tensor, letter: torch.Tensor, grid: int,
                       flat_floor: float) -> torch.Tensor:
    """Ink (B, 1, H, W), letter indices (B,) -> (B, grid * grid) in [0, 1]: does the patch show that letter?

    Per window: the normalised correlation with each glyph, a softmax over the 26 of them (which
    letter is it), times whether it looks like a letter at all; the best window over every
    place inside the patch and every size of MATCH_SIZES_PX. ``flat_floor`` is added to a
    window's spread (per pixel) so that flat windows (floor, sky) do not score on noise
    (``ModelConfig.glyph_flat_floor``).
    """
    pick = letter[:, None, None, None]
    exporting = torch.onnx.is_in_onnx_export()  # ops ONNX Runtime has, or runs fast, in the same numbers
    best = None
    for logits, logsumexp, lettered in _letter_windows(ink, templates, flat_floor, exporting):
        which = (logits.gather(1, pick.expand(-1, 1, *logits.shape[2:])) - logsumexp).exp()
        best = _best_per_patch(best, which * lettered, templates.shape[-1], grid, exporting)
    return best.flatten(1)


def letter_scores(ink: torch.Tensor, templates: torch.Tensor, grid: int, flat_floor: float) -> torch.Tensor:
    """``named_letter_score`` for every letter at once: (B, 26, grid * grid), row l the score of LETTERS[l]
    (the same numbers, to float rounding). For training batches built ahead of the step, where the
    letter is not yet known (the step may reword the instruction)."""
    best = None
    for logits, logsumexp, lettered in _letter_windows(ink, templates, flat_floor, False):
        best = _best_per_patch(best, (logits - logsumexp).exp_().mul_(lettered), templates.shape[-1], grid, False)
    return best.flatten(2)


def _letter_windows(ink: torch.Tensor, templates: torch.Tensor, flat_floor: float, exporting: bool):
    """Per size of MATCH_SIZES_PX: every window's letter logits (B, 26, h, w), their logsumexp over the
    letters and whether the window shows a letter at all (B, 1, h, w)."""
    k = templates.shape[-1]
    for size in MATCH_SIZES_PX:
        image = F.interpolate(ink, size=(size, size), mode="bilinear", align_corners=False,
                              antialias=size < ink.shape[-1])
        mean, mean_sq = box_means(torch.cat([image, image.square()], 1), k).split(1, dim=1)
        spread = (mean_sq - mean.square()).clamp_min(0.0).sqrt() * k  # the window's centred norm
        corr = F.conv2d(image, templates) / (spread + flat_floor * k)  # (B, 26, h, w)
        best_corr = corr.amax(1, keepdim=True)
        logits = corr / LETTER_TEMPERATURE  # a letter's softmax share is exp(its logit - logsumexp)
        if exporting:  # torch's logsumexp written out (the same numbers): ONNX Runtime's own over the
            # channels took half of the exported features' time
            peak = best_corr / LETTER_TEMPERATURE  # logits.amax(1): a positive divisor keeps the max
            logsumexp = peak + (logits - peak).exp().sum(1, keepdim=True).log()
        else:
            logsumexp = logits.logsumexp(1, keepdim=True)
        yield logits, logsumexp, torch.sigmoid((best_corr - LETTER_LEVEL) / LETTER_LEVEL_WIDTH)


def _best_per_patch(best: torch.Tensor | None, score: torch.Tensor, k: int, grid: int, exporting: bool):
    """The running max over sizes of each patch's best window: ``score`` (B, C, h, w), padded back to
    the resized image's size (a window's score at its centre), max-pooled to (B, C, grid, grid)."""
    score = F.pad(score, (k // 2, k - 1 - k // 2, k // 2, k - 1 - k // 2))
    pooled = grid_max_pool(score, grid) if exporting else F.adaptive_max_pool2d(score, grid)
    return pooled if best is None else torch.maximum(best, pooled)


class PatchGlyphAffinity(nn.Module):
    """Per image patch: does it show the letter the instruction names, and where in view is it?

    Fixed features, computed without gradients from ``named_letter_score`` on the image's
    darkness (the letters are dark on lighter boxes): each patch's own score, and the
    image-wide ``where_in_view`` summary added to every patch. Learnt linear maps take them into
    the hidden size; instructions that name no letter get no feature.

    Why the summary: in 400 expert Distinguish frames of the training data, where
    the match is sure (c > 0.3, 39% of them), the sign of x agrees with the expert's turn in
    98% of the turning frames. Yet a policy given only the per-patch scores (and one given the
    named letter's correlation and its margin over the other letters) did not use them: its
    output map stayed at its initial norm, and Distinguish did not rise. Turning towards the one
    marked patch is the binding our small decoder does not learn in the steps we can afford
    (measured on a two-square toy, docs/experiments.md); the summary hands it over as two numbers.
    """

    # The score is near 0.5 on the target box and near 0 elsewhere: with random output maps of
    # std 0.1 the gain makes the target patch's feature a few times the patch embedding's scale.
    GAIN = 6.0

    def __init__(self, hidden: int, image_size: int, patch_size: int, flat_floor: float):
        super().__init__()
        self.patch_size, self.grid, self.flat_floor = patch_size, image_size // patch_size, float(flat_floor)
        self.register_buffer("templates", glyph_templates(), persistent=False)
        self.out = nn.Linear(1, hidden)
        self.where_out = nn.Linear(2, hidden)
        for layer in (self.out, self.where_out):
            nn.init.normal_(layer.weight, std=0.1)
            nn.init.zeros_(layer.bias)

    def ink(self, patches: torch.Tensor) -> torch.Tensor:
        """Patches (B, P, p * p * 3) in [-1, 1] -> the image's darkness (B, 1, H, W)."""
        image = unpatchify(patches.float(), self.patch_size)
        return 1.0 - (image.add(1.0).mul(0.5) * image.new_tensor([0.299, 0.587, 0.114])).sum(-1)[:, None]

    @torch.no_grad()
    def letter_table(self, patches: torch.Tensor) -> torch.Tensor:
        """Every letter's patch scores (B, 26, P): the scores ``features`` picks from, for a batch
        built before its instruction's letter is known (Trainer's DataLoader workers)."""
        return letter_scores(self.ink(patches), self.templates, self.grid, self.flat_floor)

    def features(self, patches: torch.Tensor, letter: torch.Tensor,
                 table: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Patches (B, P, p * p * 3) in [-1, 1], letter indices (B,) into LETTERS -> scores (B, P, 1), where (B, 2).
        ``table``: the patches' ``letter_table``, read instead of matching the letter here."""
        with torch.no_grad():
            if table is None:
                score = named_letter_score(self.ink(patches), self.templates, letter, self.grid, self.flat_floor)
            else:
                score = table.to(patches.device).gather(1, letter[:, None, None].expand(-1, 1, table.shape[2]))[:, 0]
            return score[..., None], where_in_view(score, self.grid)

    def forward(self, patches: torch.Tensor, letter: torch.Tensor, has_letter: torch.Tensor,
                table: torch.Tensor | None = None) -> torch.Tensor:
        """(B, P, hidden); zero where ``has_letter`` (B,) is false. ``table``: as ``features``."""
        named = has_letter[:, None, None].to(self.out.weight.dtype)
        score, where = self.features(patches, letter, table)
        mapped = self.out(score.to(named.dtype) * self.GAIN)
        mapped = mapped + self.where_out(where.to(named.dtype) * self.GAIN)[:, None]
        return mapped * named
