"""The shipped recipe (config/recipe.yaml) runs end to end at toy scale, resumes, and refuses bad recipes."""
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from more_ros import cli
from more_ros.config import ConfigError
from more_ros.model.policy import MorePolicy
from more_ros.recipe import Recipe, Runner

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """Every stage of the shipped recipe, at its toy scale, in one run."""
    base = tmp_path_factory.mktemp("recipe")
    dirs = ["--data-dir", str(base / "data"), "--runs-dir", str(base / "train")]
    assert cli.main(["recipe", "run", "--tiny", *dirs]) == 0
    return Runner(Recipe.load("recipe.yaml"), base / "data", base / "train", tiny=True), dirs


@pytest.mark.slow
def test_the_tiny_recipe_makes_every_output_and_the_shipped_stage_acts(tiny_run):
    runner, _ = tiny_run
    assert not runner.pending()
    for stage in runner.recipe.stages:
        assert runner.marker(stage).is_file(), stage.name
    info = json.loads(runner.marker(runner.by_name["more_glyphs_ds"]).read_text())
    assert info["total_episodes"] >= 12  # two episodes from each of the six collections
    policy = MorePolicy.from_checkpoint(runner.marker(runner.by_name[runner.recipe.ship]))
    assert policy.model.cfg.glyph_affinity and policy.model.cfg.colour_grounding  # the last stage's parts
    image = np.full((120, 120, 3), 128, dtype=np.uint8)
    assert policy.act(image, "go to the red ball").shape == (12,)


@pytest.mark.slow
def test_a_finished_recipe_skips_everything_and_a_deleted_output_redoes_what_follows(tiny_run, capsys):
    runner, dirs = tiny_run
    assert cli.main(["recipe", "plan", *dirs, "--tiny"]) == 0
    assert capsys.readouterr().out == ""
    # Redo stage 3's DAgger collection: its dataset, stage 3 and everything after them follow.
    stamp = runner.marker(runner.by_name["more_stage3_dagger_bags"])
    saved = stamp.stat()
    stamp.unlink()
    try:
        pending = [s.name for s in runner.pending()]
        names = [s.name for s in runner.recipe.stages]
        assert pending[0] == "more_stage3_dagger_bags"
        after = {"more_stage3_ds", "more_stage3", "more_stage4_dagger_bags", "more_colours", "more_glyphs"}
        assert after <= set(pending)
        assert not set(pending) & set(names[:names.index("more_stage3_dagger_bags")])
        assert {"colour_bags", "paired_bags", "letter_bags"}.isdisjoint(pending)  # they read no earlier stage
    finally:
        stamp.touch()
        os.utime(stamp, ns=(saved.st_atime_ns, saved.st_mtime_ns))


@pytest.mark.slow
def test_from_a_stage_runs_only_it_and_the_later_ones(tiny_run, capsys):
    runner, dirs = tiny_run
    stamp = runner.marker(runner.by_name["language_bags"])
    saved = stamp.stat()
    stamp.touch()  # newer than what reads it: the language dataset and run are redone
    # and an earlier stage made stale as well: --from leaves it alone
    early = runner.marker(runner.by_name["more_stage1"])
    early_saved = early.stat()
    early.touch()
    try:
        assert cli.main(["recipe", "plan", *dirs, "--tiny", "--from", "language_bags"]) == 0
        planned = [line.split()[1] for line in capsys.readouterr().out.splitlines()]
        assert planned == ["bag2dataset", "train"]  # more_language_ds and more_language
        assert "more_stage2" in [s.name for s in runner.pending()]  # what --from leaves alone
        later = Runner(runner.recipe, runner.data, runner.runs, tiny=True, start="language_bags")
        assert [s.name for s in later.pending()] == ["more_language_ds", "more_language"]
    finally:
        for path, st in ((stamp, saved), (early, early_saved)):
            os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_from_a_stage_refuses_to_start_without_the_outputs_it_reads(tmp_path, capsys):
    dirs = ["--data-dir", str(tmp_path / "data"), "--runs-dir", str(tmp_path / "train")]
    assert cli.main(["recipe", "run", *dirs, "--from", "language_bags"]) == 2
    err = capsys.readouterr().err
    assert "more_glyphs" in err and "finetune_bags" in err and "more_stage1" not in err  # only what it reads
    assert cli.main(["recipe", "plan", *dirs, "--from", "no_such_stage"]) == 2
    assert "no such stage" in capsys.readouterr().err


@pytest.mark.parametrize("stages, message", [
    ("[{name: ds, convert: [bags]}]", "no earlier stage makes"),
    ("[{name: a, collect: {suite: suite_train.yaml, episodes: 2}}, {name: a, convert: [a]}]", "defined twice"),
    ("[{name: run, train: {config: train_wo_rl.yaml}}]", "data is required"),
    ("[{name: x, bake: {}}]", "one of collect/convert/train"),
])
def test_a_malformed_recipe_is_refused_naming_the_stage(tmp_path, stages, message):
    path = tmp_path / "recipe.yaml"
    path.write_text(f"recipe:\n  ros__parameters:\n    stages: {stages}\n")
    with pytest.raises(ConfigError, match=message):
        Recipe.load(path)


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_make_checkpoint_runs_the_recipe_and_ships_its_result(tmp_path):
    (tmp_path / ".installed").touch()
    out = subprocess.run(["make", "-n", "--no-print-directory", "-C", str(ROOT), "checkpoint", f"VENV={tmp_path}",
                          f"STAMP={tmp_path}/.installed", "DATA=d", "RUNS=r"],
                         capture_output=True, text=True, check=True).stdout
    assert out.split() == [f"{tmp_path}/bin/more-ros", "recipe", "run", "config/recipe.yaml", "--data-dir", "d",
                           "--runs-dir", "r", "--ship"]
