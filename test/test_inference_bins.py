"""The shipped policy decodes the same bins as when its golden file was written, on 2,016 dataset frames.

Speed work on inference (fused adapters, the one-token decode step, the glyph features, the
ONNX Runtime engine, guess-and-check decoding) must not change a single chosen bin. The golden
file holds, for the 504 frames of the sample dataset (bags/sample) each with four instructions
(its episode's own and three others, with and without the speed and gait clause), the 12 bins
the shipped checkpoint chose step by step, one frame at a time, as vla_node does. Each engine
decodes them in that order with the last call's bins as its guess, so the guesses are often
wrong (another instruction's gait and speed). After retraining the shipped checkpoint, write
the file again from the code before the change under test:

    python test/test_inference_bins.py --write
"""
import hashlib
import sys
from pathlib import Path

import numpy as np
import pytest

from more_ros.bench.vla import recorded_frames
from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy

GOLDEN = Path(__file__).resolve().parent / "data" / "shipped_bins.npz"
OTHER_INSTRUCTIONS = ("walk over to the red ball", "go to the box with the letter b fast with a trotting gait",
                      "get low and crawl beneath the bar")


def frames_and_instructions(workdir: Path) -> tuple[list[np.ndarray], list[str]]:
    images, texts = [], []
    for image, own in zip(*recorded_frames(workdir)):
        for text in (own, *OTHER_INSTRUCTIONS):
            images.append(image)
            texts.append(text)
    return images, texts


def decode_one_at_a_time(images, texts, engine: str = "torch", speculative: bool = True) -> np.ndarray:
    policy = MorePolicy.from_checkpoint(DEFAULT_CHECKPOINT, engine=engine)
    policy.speculative = speculative
    return np.stack([policy.act_bins(image[None], [text])[0] for image, text in zip(images, texts)]).astype(np.uint8)


def checkpoint_sha() -> str:
    return hashlib.sha256(DEFAULT_CHECKPOINT.read_bytes()).hexdigest()


@pytest.mark.parametrize("engine", ["torch", "onnx"])
def test_the_shipped_policy_chooses_the_golden_bins(tmp_path, engine):
    golden = np.load(GOLDEN)
    if str(golden["checkpoint_sha256"]) != checkpoint_sha():
        pytest.fail(f"{GOLDEN.name} was written for another checkpoint: write it again from the code before "
                    "the change (python test/test_inference_bins.py --write)")
    images, texts = frames_and_instructions(tmp_path)
    assert len(images) == len(golden["bins"]) == 2016
    bins = decode_one_at_a_time(images, texts, engine)
    differ = np.flatnonzero((bins != golden["bins"]).any(1))
    assert differ.size == 0, f"{differ.size} of {len(bins)} frames decode other bins, e.g. frame {differ[:5]}"


if __name__ == "__main__":
    import tempfile

    if sys.argv[1:] != ["--write"]:
        sys.exit(__doc__)
    with tempfile.TemporaryDirectory() as tmp:
        bins = decode_one_at_a_time(*frames_and_instructions(Path(tmp)), speculative=False)
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, bins=bins, checkpoint_sha256=np.array(checkpoint_sha()))
    print(f"wrote {GOLDEN}: {len(bins)} frames")
