"""`more-ros eval --template`: one's own phrasings on a suite's scenes, without writing a suite."""
import argparse
import json

from more_ros.eval import runner
from sim_bridge.suite import Suite


def test_a_template_of_ones_own_is_evaluated_on_the_suites_scenes(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    runner.add_arguments(parser)
    out = tmp_path / "probe"
    args = parser.parse_args(["--direct", "--episodes", "1", "--tasks", "crawl", "--threads", "1", "--out", str(out),
                              "--template", "Duck under that bar, please!"])
    assert runner.run(args) == 0
    result = json.loads((out / "eval.json").read_text())
    assert [e["instruction"] for e in result["episodes"]] == ["Duck under that bar, please!"]
    assert result["normalise_instructions"] is True and result["seed_base"] == 100_000  # the defaults, recorded
    assert Suite.load(out / "suite.yaml").task("crawl").templates == ("Duck under that bar, please!",)
    # a placeholder the task cannot fill is refused before anything runs
    bad = parser.parse_args(["--direct", "--episodes", "1", "--tasks", "crawl", "--out", str(tmp_path / "bad"),
                             "--template", "crawl under the {size} bar"])
    assert runner.run(bad) == 2 and "--template" in capsys.readouterr().err
