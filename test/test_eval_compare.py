"""``more-ros compare``: two evaluations of the same episodes, pair by pair."""
import json
import math

import pytest

from more_ros import cli
from more_ros.eval.compare import CompareError, compare, load, markdown


def evaluation(path, checkpoint, outcomes):
    """An eval.json of ``outcomes``: {(task, seed): failure kind, or None for a success}."""
    rows = [{"task": t, "seed": s, "success": kind is None, "failure": kind} for (t, s), kind in outcomes.items()]
    path.mkdir(parents=True, exist_ok=True)
    (path / "eval.json").write_text(json.dumps({"suite": "train", "checkpoint": checkpoint, "episodes": rows}))
    return path


def test_the_pairs_won_lost_and_the_paired_standard_error(tmp_path):
    a = {("go_to", 0): None, ("go_to", 1): None, ("go_to", 2): "went to another prop", ("go_to", 3): None,
         ("crawl", 0): "hit the bar", ("crawl", 1): None}
    b = {("go_to", 0): None, ("go_to", 1): "ended by the policy", ("go_to", 2): None, ("go_to", 3): None,
         ("crawl", 0): None, ("crawl", 1): None, ("crawl", 9): None}  # crawl 9: in B only
    result = compare(load(evaluation(tmp_path / "a", "a.safetensors", a)), load(evaluation(tmp_path / "b", "b", b)))
    go_to = result["tasks"]["go_to"]
    assert (go_to["episodes"], go_to["a"], go_to["b"], go_to["won"], go_to["lost"]) == (4, 0.75, 0.75, 1, 1)
    assert go_to["difference"] == 0.0 and go_to["se"] == pytest.approx(math.sqrt(2 / 3 / 4))  # d = 0, -1, +1, 0
    assert list(result["tasks"]) == ["go_to", "crawl"]  # the paper's order
    overall = result["overall"]
    assert (overall["episodes"], overall["won"], overall["lost"]) == (6, 2, 1)
    assert overall["difference"] == pytest.approx(1 / 6)
    assert result["left_out"] == 1
    assert result["failures"] == {"ended by the policy": [0, 1], "hit the bar": [1, 0], "went to another prop": [1, 0]}
    table = markdown(result)
    assert "| go_to | 4 | 0.750 | 0.750 | 1 | 1 | +0.000 (0.408) |" in table and "1 episodes are in only one" in table


def test_a_file_that_is_not_an_evaluation_is_refused_by_name(tmp_path, capsys):
    broken = tmp_path / "broken.json"
    broken.write_text('{"episodes": [{"task": "go_to"}]}')
    with pytest.raises(CompareError, match="broken.json: not an eval.json"):
        load(broken)
    good = evaluation(tmp_path / "good", "c", {("go_to", 0): None})
    assert cli.main(["compare", str(broken), str(good)]) == 2
    assert "broken.json" in capsys.readouterr().err
    other = evaluation(tmp_path / "other", "d", {("go_to", 7): None})
    assert cli.main(["compare", str(good), str(other)]) == 2  # no episode in common
    assert "share no episode" in capsys.readouterr().err
    assert cli.main(["compare", str(good), str(good / "eval.json"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["overall"]["episodes"] == 1
