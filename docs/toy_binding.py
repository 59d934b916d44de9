"""The session-11 toy (MODEL_CARD.md): can the small MoRE model bind a colour word to a place?

Each image is grey with two squares of different training colours, one on each half (or,
with --single, only the named one). The instruction names one square's colour; the label
turns towards it (wz = +0.5 left, -0.5 right; every other dimension 0). After --steps of
imitation (batch 16, Adam 3e-4), it prints the share of 256 fresh images whose decoded turn
has the label's sign: 0.5 is chance.

    python docs/toy_binding.py --steps 600                      # about 2 min on 2 cores
    python docs/toy_binding.py --steps 400 --patch-positions --colour-affinity
"""
import argparse
import time

import numpy as np
import torch

from more_ros import command
from more_ros.config import config_path
from more_ros.model.colours import COLOUR_SRGB
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.tokens import patchify
from more_ros.rl.losses import imitation_loss

COLOURS = ["red", "green", "blue", "yellow", "white", "black", "cyan", "brown", "magenta"]
TURN = command.INDEX["wz"]


def make_batch(rng, layout, n: int, size: int, single: bool):
    images = np.full((n, 120, 120, 3), 128, np.uint8)
    instructions, bins = [], np.tile(command.encode(np.zeros(command.NUM_DIMS)), (n, 1))
    for i in range(n):
        left_colour, right_colour = rng.choice(len(COLOURS), 2, replace=False)
        left = bool(rng.random() < 0.5)
        rows = rng.integers(30, 90 - size, 2)
        cols = rng.integers(5, 55 - size), rng.integers(65, 115 - size)
        for side, (colour, row, col) in enumerate(zip((left_colour, right_colour), rows, cols)):
            if single and side != (0 if left else 1):
                continue
            images[i, row:row + size, col:col + size] = np.array(COLOUR_SRGB[COLOURS[colour]]) * 255
        instructions.append(f"go to the {COLOURS[left_colour if left else right_colour]} ball quickly "
                            "with a trotting gait")
        turn = np.zeros(command.NUM_DIMS)
        turn[TURN] = 0.5 if left else -0.5
        bins[i] = command.encode(turn)
    return patchify(torch.from_numpy(images), 15), layout.prefix_ids(instructions), torch.from_numpy(bins)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--size", type=int, default=8, help="square side in px (patches are 15)")
    parser.add_argument("--single", action="store_true", help="only the named square: a pure 'where' task")
    parser.add_argument("--variant", default="more", help="more | dense | full (every weight trains)")
    parser.add_argument("--patch-positions", action="store_true")
    parser.add_argument("--colour-affinity", action="store_true")
    args = parser.parse_args()
    torch.manual_seed(0)
    cfg = ModelConfig.from_yaml(config_path("model_small.yaml"), variant=args.variant, colour_grounding=True,
                                patch_positions=args.patch_positions, colour_affinity=args.colour_affinity)
    model = MoreModel(cfg)
    layout, rng = model.layout, np.random.default_rng(0)
    params = [p for p in model.parameters() if p.requires_grad]
    optimiser = torch.optim.Adam(params, lr=3e-4)
    start = time.time()
    for _ in range(args.steps):
        patches, prefix, bins = make_batch(rng, layout, 16, args.size, args.single)
        loss = imitation_loss(model(patches, prefix, layout.action_ids(bins)), layout.action_ids(bins))
        optimiser.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimiser.step()
    patches, prefix, bins = make_batch(rng, layout, 256, args.size, args.single)
    turns = command.decode(model.eval().decode(patches, prefix).numpy())[:, TURN]
    wanted = command.decode(bins.numpy())[:, TURN]
    print(f"turn sign accuracy {np.mean(np.sign(turns) == np.sign(wanted)):.3f} after {args.steps} steps "
          f"({time.time() - start:.0f} s)")


if __name__ == "__main__":
    main()
