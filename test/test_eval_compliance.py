"""Gait and speed compliance: computed right on hand-built episodes, and what the suites mean by a phrasing."""
import numpy as np
import pytest

from more_ros import command as cmd
from more_ros.eval import compliance
from sim_bridge.suite import Suite, SuiteError
from sim_bridge.tasks import make as make_task


def episode(gait: str, vx: float, n: int = 10, **values) -> np.ndarray:
    return np.stack([cmd.make_command(gait, vx=vx, **values)] * n)


def test_gait_compliance_is_the_share_of_commands_in_the_named_gait():
    commands = np.concatenate([episode("pace", 0.5, 6), episode("trot", 0.5, 4)])
    assert compliance.gait_compliance(commands, "pace") == pytest.approx(0.6)
    assert compliance.gait_compliance(commands, "trot") == pytest.approx(0.4)
    assert compliance.gait_compliance(commands, "bound") == 0.0
    assert compliance.gait_compliance(np.zeros((0, 12)), "trot") is None


def test_speed_compliance_judges_the_upright_walking_speed_against_the_speed_word():
    assert compliance.expected_speed_mps(0.67) == pytest.approx(0.67)
    assert compliance.expected_speed_mps(0.1) == pytest.approx(0.2)  # the experts' slowest walk
    normal = np.concatenate([episode("trot", 2 / 3, 8), episode("trot", 0.0, 5)])  # standing is not judged
    assert compliance.speed_compliance(normal, 0.67) is True
    assert compliance.speed_compliance(normal, 1.0) is False and compliance.speed_compliance(normal, 0.33) is False
    strafe = episode("trot", 0.6, vy=0.3)  # planar speed 0.67
    assert compliance.speed_compliance(strafe, 0.67) is True
    crouched = np.concatenate([episode("trot", 1.0, 5), episode("trot", 0.5, 20, hz=float(cmd.LOW[cmd.INDEX["hz"]]))])
    assert compliance.speed_compliance(crouched, 1.0) is True  # under the bar the speed is capped: not judged
    assert compliance.speed_compliance(episode("trot", 0.0), 0.67) is None


def test_summaries_skip_episodes_with_nothing_to_judge():
    rows = [{"gait_compliance": 1.0, "speed_compliance": True}, {"gait_compliance": 0.5, "speed_compliance": None},
            {"gait_compliance": None, "speed_compliance": False}]
    assert compliance.summarise(rows) == {"gait_compliance": 0.75, "speed_compliance": 0.5, "speed_judged": 2}


BASE = {"seeds": {"base": 0, "count": 5}, "speeds": {"slowly": 0.33, "normally": 0.67},
        "gaits": {"trotting": "trot", "pacing": "pace"}}


def suite(templates, **extra) -> Suite:
    task = {"time_limit_s": 10.0, "objects": ["ball"], "colours": ["red"], "templates": templates}
    return Suite.from_dict({**BASE, **extra, "tasks": {"go_to": task}})


def test_an_unknown_gait_word_or_a_short_form_without_defaults_is_refused_by_name():
    with pytest.raises(SuiteError, match="gaits.galloping: unknown gait preset 'gallop'"):
        Suite.from_dict({**BASE, "gaits": {"galloping": "gallop"}, "tasks": {}})
    with pytest.raises(SuiteError, match="names no speed, and the suite has no defaults.speed"):
        suite(["go to the {colour} {object}"])
    with pytest.raises(SuiteError, match="defaults.gait: 'bounding' is not one of"):
        suite(["go to the {colour} {object}"], defaults={"speed": "normally", "gait": "bounding"})
    with pytest.raises(SuiteError, match=r"speed_gait_pairs.exclude\[0\]"):
        suite(["go to the {colour} {object} {speed} with a {gait} gait"], speed_gait_pairs={"exclude": [["fast", "x"]]})


def test_a_phrasing_without_speed_or_gait_means_the_defaults_and_excluded_pairs_are_never_drawn():
    s = suite(["go to the {colour} {object}", "go to the {colour} {object} {speed} with a {gait} gait"],
              defaults={"speed": "normally", "gait": "trotting"},
              speed_gait_pairs={"exclude": [["slowly", "pacing"]]})
    seen = set()
    for seed in range(40):
        t = make_task("go_to", seed, s)
        seen.add((t.speed_word, t.gait_word))
        if "gait" not in t.instruction:
            assert (t.speed_word, t.gait) == ("normally", "trot")
        else:
            assert t.instruction.endswith(f"{t.speed_word} with a {t.gait_word} gait")
    assert ("slowly", "pacing") not in seen and ("normally", "pacing") in seen and ("slowly", "trotting") in seen


@pytest.mark.parametrize("short", [False, True])
def test_the_expert_walks_in_the_named_gait_and_speed_and_the_short_forms_defaults(short):
    from more_ros.control.controller import GaitController
    from more_ros.episode import run_episode
    from more_ros.experts.scripted import make_expert
    from sim_bridge.sim import Go2Sim

    language = Suite.load("suite_train_language.yaml")
    seed = next(k for k in range(language.base_seed, language.base_seed + 50)
                if ("gait" not in make_task("go_to", k, language).instruction) == short
                and (short or make_task("go_to", k, language).gait != "trot"))
    sim = Go2Sim(64, 64, suite=language)

    class Recorded:  # the expert, its commands kept
        def __init__(self):
            self.expert, self.commands = make_expert("go_to"), []
            self.name, self.quality = self.expert.name, self.expert.quality

        def reset(self, privileged, rng):
            self.expert.reset(privileged, rng)

        def act(self, privileged):
            self.commands.append(self.expert.act(privileged))
            return self.commands[-1]

    policy = Recorded()
    result = run_episode(sim, GaitController(), policy, "go_to", seed, np.random.default_rng(seed))
    priv = sim.privileged()
    if short:
        assert (priv["speed"], priv["gait"]) == ("normally", "trotting")
    assert result.success
    assert compliance.gait_compliance(np.array(policy.commands), priv["gait_preset"]) == 1.0
    assert compliance.speed_compliance(np.array(policy.commands), priv["speed_scale"]) is True
