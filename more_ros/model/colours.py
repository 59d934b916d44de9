"""What the small model knows about colour words before any training: their standard sRGB.

The paper's backbone knows what "pink" looks like from web-scale pretraining. Ours is a
frozen random backbone, so a colour word that no training frame used is noise to it (the
held-out suite's gold, orange, pink and purple). With colour grounding on
(``ModelConfig.colour_grounding``) a colour word's embedding is a learnt affine map of the
word's sRGB below instead of its frozen random vector, so an unseen colour lands among the
colours the policy did learn.

The values are the W3C's named colours (CSS Color Module Level 4), general knowledge
independent of this project. They are not the simulator's materials
(``sim_bridge.suite.COLOURS``), which differ from them and are lit and shaded in the camera.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from more_ros.model.where import where_in_view

_CSS_HEX = {
    "red": "ff0000", "green": "008000", "blue": "0000ff", "yellow": "ffff00",
    "gold": "ffd700", "golden": "ffd700", "orange": "ffa500", "pink": "ffc0cb",
    "purple": "800080", "violet": "ee82ee", "black": "000000", "white": "ffffff",
    "grey": "808080", "gray": "808080", "brown": "a52a2a", "cyan": "00ffff", "magenta": "ff00ff",
}

# colour word -> (r, g, b) in [0, 1]
COLOUR_SRGB: dict[str, tuple[float, float, float]] = {
    word: tuple(int(code[i:i + 2], 16) / 255.0 for i in (0, 2, 4)) for word, code in _CSS_HEX.items()
}


class PatchColourAffinity(nn.Module):
    """Per image patch: how much of it looks like the colour the instruction names.

    Measured on a toy (``docs/toy_binding.py``: two coloured squares, one named; turn towards
    it): the plain model stays at chance after 1,000 steps (0.51), while a one-square "where"
    task learns in 400 (0.97). A random frozen decoder does not learn to bind a colour word to
    an image region in the steps we can afford; a pretrained backbone knows it, so here it is
    built in (with it and patch positions the toy reaches 1.00 in 1,000 steps). Each pixel's
    colour, through a learnt affine map (identity at the start, for light and shade), is
    compared with the named word's sRGB by a Gaussian at a few learnt widths; a patch's
    features are the means of those over its pixels, mapped into the hidden size. Since
    session 12 every patch also gets where in view the named colour is (``where_in_view``), the
    summary that made the letter prior work; the toy's figures were measured before it.
    """

    # A match is at most about 0.3 for a prop in a patch; the gain and a random (not zero) start
    # of the output map give the features the patch embeddings' scale (about 0.4 per dimension)
    # from the first step. In early runs of the toy a zero start stayed near chance (0.49-0.56
    # after 400-1,000 steps).
    GAIN = 10.0
    # A patch half covered by the named colour (at the narrowest width) counts as a sure match
    # for the where-in-view summary.
    COVER_FOR_SURE = 0.5
    WHERE_GAIN = 6.0  # as letters.PatchGlyphAffinity.GAIN: the summary is in [-1, 1]

    def __init__(self, hidden: int, widths: tuple[float, ...] = (0.1, 0.2, 0.4)):
        super().__init__()
        self.colour_transform = nn.Linear(3, 3)
        with torch.no_grad():
            self.colour_transform.weight.copy_(torch.eye(3))
            self.colour_transform.bias.zero_()
        self.log_width = nn.Parameter(torch.log(torch.tensor(widths)))
        self.out = nn.Linear(len(widths), hidden)
        self.where_out = nn.Linear(2, hidden)
        for layer in (self.out, self.where_out):
            nn.init.normal_(layer.weight, std=0.1)
            nn.init.zeros_(layer.bias)

    def match(self, patches: torch.Tensor, srgb: torch.Tensor) -> torch.Tensor:
        """Patches (B, P, p * p * 3) in [-1, 1], the named sRGB (B, 3) -> (B, P, widths): the mean match per patch."""
        b, p, _ = patches.shape
        pixels = self.colour_transform(patches.reshape(b, p, -1, 3).add(1.0).mul(0.5))
        dist2 = (pixels - srgb[:, None, None, :].to(pixels.dtype)).square().sum(-1, keepdim=True)
        width2 = self.log_width.mul(2.0).exp()
        return torch.exp(-dist2 / (2.0 * width2)).mean(2)

    def where(self, match: torch.Tensor) -> torch.Tensor:
        """(B, P, widths) -> (B, 2): where in view the named colour is (``where_in_view``), at the narrowest width."""
        with torch.no_grad():
            sure = match[..., 0].div(self.COVER_FOR_SURE).clamp(max=1.0)
            return where_in_view(sure, math.isqrt(match.shape[1]))

    def forward(self, patches: torch.Tensor, srgb: torch.Tensor, has_colour: torch.Tensor) -> torch.Tensor:
        """(B, P, hidden): the per-patch match and, added to every patch, where the colour is (as for
        letters, ``letters.PatchGlyphAffinity``). Where ``has_colour`` (B,) is false both features
        are zero (the per-patch map still adds its bias, as it did before the summary)."""
        match = self.match(patches, srgb)
        named = has_colour[:, None, None].to(match.dtype)
        return self.out(match * named * self.GAIN) + self.where_out(self.where(match) * self.WHERE_GAIN)[:, None] * named
