"""Lower-case letter glyphs of Pillow's bundled font, as float masks.

One home for two users: the simulator paints them on its Distinguish boxes
(``sim_bridge.scene_objects.paint_letter``), and the model's glyph prior matches images against
them (``more_ros.model.letters``). That both use the same font is a stated limitation of the
prior (more_ros/assets/MODEL_CARD.md, Limitations): on letters in another typeface it would do worse.
"""
from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw, ImageFont

_CACHE: dict[tuple[str, int], np.ndarray] = {}


def letter_mask(letter: str, size_px: int) -> np.ndarray:
    """(size, size) float32 mask in [0, 1] of ``letter``, centred, its font size 1.1 x ``size_px``."""
    key = (letter, size_px)
    if key not in _CACHE:
        font = ImageFont.load_default(size=int(size_px * 1.1))
        img = Image.new("L", (size_px, size_px), 0)
        ImageDraw.Draw(img).text((size_px / 2, size_px / 2), letter, font=font, fill=255, anchor="mm")
        _CACHE[key] = np.asarray(img, dtype=np.float32) / 255.0
    return _CACHE[key]
