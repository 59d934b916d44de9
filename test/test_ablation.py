"""The Table II ablation recipe (config/ablation.yaml) runs at toy scale and its table is written."""
import argparse
import json
import shutil
import subprocess
from pathlib import Path

import pytest

from more_ros import cli
from more_ros.config import ConfigError, find, load_params
from more_ros.eval.table2 import differences, standard_error, table_evals
from more_ros.recipe import SECTION, Recipe, Runner
from more_ros.rl.trainer import add_arguments, train_config

ROOT = Path(__file__).resolve().parents[1]
ROWS = ("more", "wo_rl", "wo_moe", "wo_suboptimal", "quart_like", "more_pure", "more_bc03", "more_bc01",
        "more_critic", "more_awr", "il_all", "more_sarsa", "more_critic_dims",
        "il_success", "more_outcome", "more_outcome_g1", "more_iql")


def test_the_rows_differ_only_where_the_papers_rows_differ():
    recipe = Recipe.load("ablation.yaml")
    runner = Runner(recipe, Path("d"), Path("r"))
    trains = {s.name: s for s in recipe.stages if s.kind == "train"}
    assert len(trains) == 20
    # the same data, steps, schedule and held-out episodes for every row (the bc_weight sweep's
    # rows set their cross-entropy weight on top, the control of critic weighting its data filter)
    assert {s.spec["data"] for s in trains.values()} == {"table2_ds"}
    assert len({s.spec["steps"] for s in trains.values()}) == 1
    on_top = ("bc_weight", "data_filter", "awr_advantage", "awr_temperature", "backup", "gamma")
    budgets = {json.dumps({k: v for k, v in s.spec["set"].items() if k not in on_top}, sort_keys=True)
               for s in trains.values()}
    assert len(budgets) == 1
    configs = {}
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    for name, stage in trains.items():  # the config as the stage's command line makes it
        argv = runner.argv(stage)
        assert argv[0] == "train"
        configs[name] = cfg = train_config(parser.parse_args(argv[1:]))
        assert cfg.lr_schedule == "cosine" and 0 < cfg.lr_at(cfg.steps - 1) < cfg.lr_at(cfg.warmup_steps), name
    expected = {"table2_more": ("more", "rl", "all"), "table2_wo_rl": ("more", "il", "expert"),
                "table2_wo_moe": ("dense", "rl", "all"), "table2_wo_suboptimal": ("more", "rl", "expert"),
                "table2_quart_like": ("full", "il", "expert"), "table2_more_pure": ("more", "rl", "all"),
                "table2_more_bc03": ("more", "rl", "all"), "table2_more_bc01": ("more", "rl", "all"),
                "table2_more_critic": ("more", "critic_weighted", "all"),
                "table2_more_awr": ("more", "critic_weighted", "all"), "table2_il_all": ("more", "il", "all"),
                "table2_more_sarsa": ("more", "rl", "all"),
                "table2_more_critic_dims": ("more", "critic_weighted", "all"),
                "table2_il_success": ("more", "il", "success"),
                "sel_more_success_t01": ("more", "critic_weighted", "all"),
                "sel_more_success_t03": ("more", "critic_weighted", "all"),
                "table2_more_sarsa_g1": ("more", "rl", "all"),
                "sel_more_outcome_g1": ("more", "critic_weighted", "all"),
                "sel_more_iql_t009": ("more", "critic_weighted", "all"),
                "sel_more_iql_t003": ("more", "critic_weighted", "all")}
    # the toy run keeps every frame of the filtered row (no toy episode reaches its goal), the real run does not
    tiny = Runner(recipe, Path("d"), Path("r"), tiny=True)
    assert train_config(parser.parse_args(tiny.argv(trains["table2_il_success"])[1:])).data_filter == "all"
    for name, (variant, objective, data_filter) in expected.items():
        c = configs[name]
        assert (c.variant, c.objective, c.data_filter) == (variant, objective, data_filter), name
        assert (c.batch_size, c.seed, c.model_config) == (16, 0, "model_small.yaml"), name
    rl = [configs[n] for n in ("table2_more", "table2_wo_moe", "table2_wo_suboptimal")]
    fields = ("alpha", "gamma", "target_tau", "truncation_bootstrap", "bc_weight", "monte_carlo_bound", "lr")
    assert len({tuple(getattr(c, f) for f in fields) for c in rl}) == 1  # one RL method in every RL row
    assert rl[0].bc_weight == 1.0
    for name, weight in (("table2_more_pure", 0.0), ("table2_more_bc03", 0.3), ("table2_more_bc01", 0.1)):
        c = configs[name]  # the MoRE row but for the cross-entropy's weight
        assert c.bc_weight == weight and all(getattr(c, f) == getattr(rl[0], f) for f in fields if f != "bc_weight")
    sarsa, pure = configs["table2_more_sarsa"], configs["table2_more_pure"]  # the pure row but for its backups
    assert (sarsa.backup, pure.backup) == ("sarsa", "max")
    assert all(getattr(sarsa, f) == getattr(pure, f) for f in fields)
    undiscounted = configs["table2_more_sarsa_g1"]  # the SARSA row's critic but for its discount
    assert (undiscounted.backup, undiscounted.gamma, sarsa.gamma) == ("sarsa", 1.0, 0.98)
    assert all(getattr(undiscounted, f) == getattr(sarsa, f) for f in fields if f != "gamma")
    # the critic-weighted rows read the pure row's or the SARSA row's Q-function, from the stage that made it
    for name, advantage, source in (("table2_more_critic", "q", "table2_more_pure"),
                                    ("table2_more_awr", "return", "table2_more_pure"),
                                    ("table2_more_critic_dims", "per_dimension", "table2_more_sarsa"),
                                    ("sel_more_success_t01", "success", "table2_more_sarsa"),
                                    ("sel_more_success_t03", "success", "table2_more_sarsa"),
                                    ("sel_more_outcome_g1", "success", "table2_more_sarsa_g1")):
        critic = trains[name]
        assert critic.spec["critic"] == source and source in critic.inputs
        argv = runner.argv(critic)
        assert argv[argv.index("--critic") + 1] == str(runner.marker(trains[source]))
        assert configs[name].awr_advantage == advantage
    # the IQL row reads the advantages that a critic stage fitted on the w/o RL row's features
    critic = next(s for s in recipe.stages if s.kind == "critic")
    assert (critic.name, critic.spec["policy"], critic.spec["data"]) == ("table2_iql_critic", "table2_wo_rl",
                                                                         "table2_ds")
    argv = runner.argv(critic)
    assert argv[:1] == ["critic"] and argv[argv.index("--policy") + 1] == str(runner.marker(trains["table2_wo_rl"]))
    for name in ("sel_more_iql_t009", "sel_more_iql_t003"):
        argv = runner.argv(trains[name])
        assert argv[argv.index("--critic") + 1] == str(runner.marker(critic)) == "r/table2_iql_critic/advantages.npz"
        assert configs[name].awr_advantage == "frame"
    # every row is evaluated on both suites, 25 episodes per task, as the model reads the instructions typed,
    # on the evaluation seeds; a candidate (not a row) on the selection seeds only
    rows = set(load_params(find("ablation.yaml"), SECTION)["table"]["rows"].values())
    assert rows <= set(trains)
    for name in trains:
        evals = [s for s in recipe.stages if s.kind == "eval" and s.spec["checkpoint"] == name]
        selection = [s for s in evals if s.spec.get("seed_base") == 200000]
        assert sorted(s.spec["suite"] for s in table_evals(recipe, name)) == (
            ["suite_heldout.yaml", "suite_train.yaml"] if name in rows else [])
        assert sorted(s.spec["suite"] for s in selection) == (
            ["suite_heldout.yaml", "suite_train.yaml"] if name.startswith("sel_") else [])
        assert all(runner.argv(s)[runner.argv(s).index("--episodes") + 1] == "25" for s in evals)
        assert all("--raw-instructions" in runner.argv(s) for s in evals)


def test_standard_errors_and_differences():
    assert standard_error(0.5, 100) == pytest.approx(0.05)
    rows = {"more": {"train": {"average": 0.6, "se": 0.03}}, "wo_rl": {"train": {"average": 0.5, "se": 0.04}}}
    d = differences(rows, ["train"])["wo_rl"]["train"]
    assert d["difference"] == pytest.approx(0.1) and d["se"] == pytest.approx(0.05)


def test_the_table_takes_each_rows_last_q_diagnostics(tmp_path):
    from more_ros.eval.table2 import last_diagnostics

    csv = tmp_path / "metrics.csv"
    csv.write_text("step,loss,diag_agree,diag_agree_vx,diag_q_mc_spearman\n10,1.0,,,\n500,0.5,0.9,0.8,0.1\n"
                   "510,0.4,,,\n1000,0.3,0.95,0.85,-0.2\n1010,0.3,,,\n")
    assert last_diagnostics(csv) == {"step": 1000, "agree": 0.95, "agree_vx": 0.85, "q_mc_spearman": -0.2}
    assert last_diagnostics(tmp_path / "none.csv") == {}


def test_a_table_row_that_names_no_train_stage_is_refused(tmp_path):
    path = tmp_path / "ab.yaml"
    path.write_text("recipe:\n  ros__parameters:\n"
                    "    table: {rows: {more: nothing}}\n"
                    "    stages: [{name: b, collect: {suite: suite_train.yaml, episodes: 2}}]\n")
    assert cli.main(["table2", "--recipe", str(path), "--out", str(tmp_path / "out")]) == 2
    with pytest.raises(ConfigError, match="eval: suite is required"):
        bad = tmp_path / "bad.yaml"
        bad.write_text("recipe:\n  ros__parameters:\n    stages: [{name: b, collect: {suite: s.yaml, episodes: 2}},"
                       " {name: d, convert: [b]}, {name: t, train: {config: train_more.yaml, data: d}},"
                       " {name: e, eval: {checkpoint: t}}]\n")
        Recipe.load(bad)


def test_update_keeps_the_rows_not_run_here_from_the_last_table(tmp_path):
    from more_ros.eval.table2 import keep_unrun_rows

    previous = tmp_path / "table2.json"
    previous.write_text(json.dumps({"rows": {"wo_rl": {"label": "w/o RL", "steps": 4000, "train": {"average": 0.5}},
                                             "more": {"label": "old", "steps": 10}}}))
    rows = {"more": {"label": "MoRE + BC", "steps": 4000, "train": {"average": 0.6}},  # run here: stays
            "wo_rl": {"label": "w/o RL", "stage": "table2_wo_rl"},                    # not run here: kept
            "new": {"label": "new row"}}                                               # in neither
    assert keep_unrun_rows(rows, previous) == ["wo_rl"]
    assert rows["more"]["train"]["average"] == 0.6 and rows["wo_rl"]["train"]["average"] == 0.5
    assert rows["new"] == {"label": "new row"}
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ConfigError, match="broken.json is not a table2.json"):
        keep_unrun_rows(rows, tmp_path / "broken.json")
    with pytest.raises(ConfigError, match="does not exist"):
        keep_unrun_rows(rows, tmp_path / "absent.json")


@pytest.mark.slow
def test_the_tiny_ablation_trains_evaluates_and_tabulates_every_row(tmp_path):
    dirs = ["--data-dir", str(tmp_path / "data"), "--runs-dir", str(tmp_path / "train"),
            "--eval-dir", str(tmp_path / "eval")]
    assert cli.main(["recipe", "run", "ablation.yaml", "--tiny", *dirs]) == 0
    out = tmp_path / "results"
    assert cli.main(["table2", *dirs, "--out", str(out)]) == 0
    table = json.loads((out / "table2.json").read_text())
    assert set(table["rows"]) == set(ROWS) and table["command"] == "make ablation"
    for name in ROWS:
        row = table["rows"][name]
        assert row["steps"] == 2 and row["frames"] > 0
        for suite in ("train", "heldout"):
            assert set(row[suite]["tasks"]) == {"go_through"}  # the toy scale's one task
            assert 0.0 <= row[suite]["average"] <= 1.0 and row[suite]["episodes"] == 1
    assert set(table["differences_from_more"]) == set(ROWS) - {"more"}
    assert (out / "table2.png").stat().st_size > 0 and "| MoRE + BC | train |" in (out / "table2.md").read_text()


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_make_ablation_runs_the_recipe_then_the_table(tmp_path):
    (tmp_path / ".installed").touch()
    out = subprocess.run(["make", "-n", "--no-print-directory", "-C", str(ROOT), "ablation", f"VENV={tmp_path}",
                          f"STAMP={tmp_path / '.installed'}"], capture_output=True, text=True, check=True).stdout
    assert "recipe run config/ablation.yaml" in out and "table2 --recipe config/ablation.yaml" in out
