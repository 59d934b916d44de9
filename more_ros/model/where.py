"""Where in view a built-in match is: the summary glyph affinity hands to the decoder.

Our small decoder does not learn to turn towards the one patch a per-patch feature marks, but
it uses an image-wide summary of where that patch is at once (``letters.PatchGlyphAffinity``:
Distinguish success 0.20 -> 0.80 through the graph, docs/experiments.md).
"""
from __future__ import annotations

import torch


def where_in_view(score: torch.Tensor, grid: int, temperature: float = 0.1) -> torch.Tensor:
    """Per-patch scores (B, grid * grid) in [0, 1] -> (B, 2): (x * c, c).

    x in [-1 (left), 1 (right)] is the score-weighted image column of the match (a softmax
    over the columns' best scores) and c the best score: how sure the match is.
    """
    columns = score.view(-1, grid, grid).amax(1)  # (B, grid)
    weights = torch.softmax(columns / temperature, dim=1)
    x = (weights * torch.linspace(-1.0, 1.0, grid, dtype=score.dtype, device=score.device)).sum(1)
    confidence = columns.amax(1)
    return torch.stack([x * confidence, confidence], dim=1)
