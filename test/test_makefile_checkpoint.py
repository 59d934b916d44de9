"""`make checkpoint` resumes: each step whose output exists (and is newer than its inputs) is skipped."""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

STEPS = [  # every output of the pipeline, in the order it is made
    "data/train_bags.done", "data/finetune_bags.done", "data/train_ds/meta/info.json",
    "train/more_stage1/model.safetensors",
    *[path for stage in (2, 3) for path in (
        f"data/more_stage{stage}_dagger_bags.done", f"data/more_stage{stage}_ds/meta/info.json",
        f"train/more_stage{stage}/model.safetensors")],
    "data/more_stage4_dagger_bags.done", "data/colour_bags.done", "data/more_colours_ds/meta/info.json",
    "train/more_colours/model.safetensors",
    "data/paired_bags.done", "data/letter_bags.done", "data/letter_dagger_bags.done",
    "data/more_glyphs_ds/meta/info.json", "train/more_glyphs/model.safetensors",
]

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")


def _planned(tmp_path) -> list[str]:
    """The commands `make -n checkpoint` would run with every output under tmp_path."""
    (tmp_path / "venv").mkdir(exist_ok=True)
    (tmp_path / "venv" / ".installed").touch()
    out = subprocess.run(["make", "-n", "--no-print-directory", "-C", str(ROOT), "checkpoint", f"VENV={tmp_path}/venv",
                          f"DATA={tmp_path}/data", f"RUNS={tmp_path}/train"],
                         capture_output=True, text=True, check=True).stdout
    return [line for line in out.replace("\\\n", " ").splitlines() if line.strip()]


def _make_outputs(tmp_path, paths):
    for i, rel in enumerate(paths):  # increasing mtimes: each output newer than what it came from
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
        os.utime(path, (1_000_000 + i, 1_000_000 + i))


def test_a_fresh_run_plans_every_step(tmp_path):
    planned = _planned(tmp_path)
    # train, finetune, three DAgger rounds, colours, paired targets, letters and their DAgger round
    assert sum(" collect " in line for line in planned) == 9
    assert sum(" bag2dataset " in line for line in planned) == 5
    assert sum(" train " in line for line in planned) == 5  # stages 1-3, the colour-grounded one, the glyph one
    colour_train, last_train = [line for line in planned if " train " in line][-2:]
    assert "suite_colours.yaml" in next(line for line in planned if " collect " in line and "colour_bags" in line)
    assert "--init-from " + f"{tmp_path}/train/more_stage3/model.safetensors" in colour_train
    assert "more_stage4/" not in colour_train  # stage 4 is a sibling, not a step
    assert "--init-from " + f"{tmp_path}/train/more_colours/model.safetensors" in last_train
    assert "train_glyph_affinity.yaml" in last_train
    letter_dagger = next(line for line in planned if " collect " in line and "letter_dagger_bags" in line)
    assert "suite_letters.yaml" in letter_dagger and "--dagger " + f"{tmp_path}/train/more_colours/" in letter_dagger
    assert planned[-1].startswith("cp ") and planned[-1].endswith("more_ros/assets/more_default.safetensors")


def test_a_finished_run_only_copies_the_checkpoint(tmp_path):
    _make_outputs(tmp_path, STEPS)
    assert [line.split()[0] for line in _planned(tmp_path)] == ["cp"]


def test_a_run_killed_in_stage_3_goes_on_from_its_dagger_round(tmp_path):
    killed_at = STEPS.index("data/more_stage3_dagger_bags.done")
    _make_outputs(tmp_path, STEPS[:killed_at])
    planned = _planned(tmp_path)
    assert not any("more_stage1 " in line or "--out " + f"{tmp_path}/train/more_stage2" in line for line in planned)
    collects = [line for line in planned if " collect " in line]
    # stage 3's and 4's rounds, the colour suite, paired targets, letters and the letters' DAgger round
    assert len(collects) == 6 and sum("--dagger" in line for line in collects) == 3
    assert "more_stage2/model.safetensors" in collects[0]  # stage 2 drives stage 3's round
    # a partial collection is deleted before it is collected again
    assert planned[0] == f"rm -rf {tmp_path}/data/more_stage3_dagger_bags"
