"""Task suite files: the shipped ones load, user files work, malformed ones name the field."""
import copy
from pathlib import Path

import pytest
import yaml

from sim_bridge.sim import Go2Sim
from sim_bridge.suite import TASK_NAMES, Suite, SuiteError

HELDOUT_COLOURS = {"gold", "orange", "pink", "purple"}


def test_shipped_suites_load_and_differ_as_documented():
    train = Suite.load("config/suite_train.yaml")
    heldout = Suite.load("config/suite_heldout.yaml")
    assert set(train.tasks) == set(heldout.tasks) == set(TASK_NAMES)
    for name in TASK_NAMES:
        t, h = train.task(name), heldout.task(name)
        assert not HELDOUT_COLOURS & set(t.colours)
        assert set(h.colours) <= HELDOUT_COLOURS
        assert not set(t.templates) & set(h.templates)  # unseen phrasings
        assert h.distractors[1] >= t.distractors[1]
    assert set(train.seeds()).isdisjoint(heldout.seeds())
    assert train.start != heldout.start
    assert train.task("unload").time_limit_s == train.task("go_through").time_limit_s == 15.0
    assert train.task("go_to").time_limit_s == 20.0
    assert len(train.episodes()) == len(train.tasks) * train.num_seeds


def test_the_unseen_phrasings_are_the_train_scenes_in_wordings_no_other_suite_has():
    train, unseen = Suite.load("config/suite_train.yaml"), Suite.load("config/suite_unseen_phrasing.yaml")
    others = [Suite.load(p) for p in sorted(Path("config").glob("suite_*.yaml"))
              if p.name != "suite_unseen_phrasing.yaml"]
    assert set(unseen.tasks) == set(TASK_NAMES) and unseen.seeds() == train.seeds() and unseen.start == train.start
    for name in TASK_NAMES:
        u, t = unseen.task(name), train.task(name)
        assert (u.objects, u.colours, u.distractors, u.time_limit_s) == (t.objects, t.colours, t.distractors,
                                                                         t.time_limit_s)
        assert len(u.templates) == 2
        seen = {template for suite in others if name in suite.tasks for template in suite.task(name).templates}
        assert not set(u.templates) & seen


def _suite_dict():
    return copy.deepcopy(yaml.safe_load(open("config/suite_train.yaml"))["suite"]["ros__parameters"])


def _write(tmp_path, params):
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump({"suite": {"ros__parameters": params}}))
    return path


def test_a_user_suite_drives_the_sim(tmp_path):
    d = _suite_dict()
    d["tasks"] = {"go_to": d["tasks"]["go_to"]}
    d["tasks"]["go_to"].update(colours=["purple"], objects=["cylinder"], distractors=[0, 0],
                               templates=["please approach the {colour} {object}, {speed}, {gait}"])
    suite = Suite.load(_write(tmp_path, d))
    sim = Go2Sim(32, 32, suite=suite)
    info = sim.reset("go_to", 5)
    assert info.instruction.startswith("please approach the purple cylinder, ")
    with pytest.raises(SuiteError, match="not in suite"):
        sim.reset("crawl", 0)
    sim.close()


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["tasks"].update(fly={}), "tasks.fly"),
    (lambda d: d["tasks"]["go_to"]["colours"].append("teal"), "tasks.go_to.colours[4]"),
    (lambda d: d["tasks"]["go_to"]["templates"].append("go to the {thing}"), "tasks.go_to.templates[2]"),
    (lambda d: d["tasks"]["go_to"]["templates"].append("go to {colour"), "tasks.go_to.templates[2]"),
    (lambda d: d["tasks"]["crawl"].pop("time_limit_s"), "tasks.crawl.time_limit_s"),
    (lambda d: d["tasks"]["crawl"].update(time_limit_s="soon"), "tasks.crawl.time_limit_s"),
    (lambda d: d["tasks"]["go_through"].update(objects=["hexagon"]), "tasks.go_through.objects[0]"),
    (lambda d: d["tasks"]["go_to"].update(distractors=[3, 1]), "tasks.go_to.distractors"),
    (lambda d: d["tasks"]["crawl"].update(params={"bar_height": [0.3, 0.31]}), "tasks.crawl.params.bar_height"),
    (lambda d: d["tasks"]["crawl"].update(params={"bar_underside_m": 0.3}), "tasks.crawl.params.bar_underside_m"),
    (lambda d: d.update(gaits={"gliding": "glide"}), "gaits.gliding"),
    (lambda d: d.update(speeds={"slowly": 3.0}), "speeds.slowly"),
    (lambda d: d["seeds"].update(count=0), "seeds.count"),
    (lambda d: d.pop("seeds"), "seeds"),
    (lambda d: d.update(start={"z_m": [0, 1]}), "start.z_m"),
    (lambda d: d.update(colour="red"), "colour"),
])
def test_malformed_suites_name_the_field(tmp_path, edit, field):
    d = _suite_dict()
    edit(d)
    with pytest.raises(SuiteError) as err:
        Suite.load(_write(tmp_path, d))
    assert f": {field}:" in str(err.value)


def test_unknown_task_and_missing_section_are_refused(tmp_path):
    with pytest.raises(SuiteError, match="unknown task"):
        Suite.default().task("fly")
    path = tmp_path / "x.yaml"
    path.write_text("other_node:\n  ros__parameters: {a: 1}\n")
    with pytest.raises(SuiteError, match="suite"):
        Suite.load(path)
    with pytest.raises(SuiteError, match="no such file"):
        Suite.load(tmp_path / "missing.yaml")


@pytest.mark.parametrize("path", ["config/suite_train.yaml", "config/suite_heldout.yaml"])
def test_every_episode_of_the_shipped_suites_lays_out(path):
    """Each (task, seed) of the suite places all its props (no 'no free place' errors)."""
    from sim_bridge import tasks

    suite = Suite.load(path)
    for name, seed in suite.episodes():
        task = tasks.make(name, seed, suite)
        assert task.instruction and task.object_word in task.instruction or name == "crawl"


def test_a_bare_suite_name_is_found_in_the_config_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert Suite.load("suite_heldout.yaml").name == "heldout"
