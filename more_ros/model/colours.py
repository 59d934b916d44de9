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
