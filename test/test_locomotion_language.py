"""Locomotion in the language: what a suite's phrasing asks for, and the scripted experts doing it."""
import numpy as np
import pytest

from more_ros import command as cmd
from more_ros.eval import compliance
from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy
from sim_bridge.sim import Go2Sim
from sim_bridge.suite import Suite, SuiteError
from sim_bridge.tasks import make as make_task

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


def test_style_phrases_set_only_style_dimensions_within_their_ranges():
    for phrase, values in cmd.STYLE_PHRASES.items():
        assert values and set(values) <= set(cmd.STYLE_DIMENSIONS), phrase
        for name, value in values.items():
            assert cmd.LOW[cmd.INDEX[name]] <= value <= cmd.HIGH[cmd.INDEX[name]], (phrase, name)


def test_a_style_template_draws_a_phrase_and_the_expert_commands_it():
    from more_ros.experts.scripted import make_expert
    from sim_bridge.sim import Go2Sim

    with pytest.raises(SuiteError, match="names {style} but the suite has no styles"):
        suite(["go to the {colour} {object} {style}"], defaults={"speed": "normally", "gait": "trotting"})
    with pytest.raises(SuiteError, match="styles"):
        suite(["go to the {colour} {object}"], defaults={"speed": "normally", "gait": "trotting"},
              styles=["with wings"])
    s = suite(["go to the {colour} {object} {style}"], defaults={"speed": "normally", "gait": "trotting"},
              styles=["with high steps"])
    task = make_task("go_to", 3, s)
    assert task.instruction.endswith("with high steps") and task.style_phrase == "with high steps"
    sim = Go2Sim(64, 64, suite=s)
    sim.reset("go_to", 3)
    expert = make_expert("go_to")
    priv = sim.privileged()
    expert.reset(priv, np.random.default_rng(0))
    command = expert.act(priv)
    assert priv["style_values"] == {"hzf": 0.12}
    assert command[cmd.INDEX["hzf"]] == pytest.approx(0.12)


@pytest.fixture(scope="module")
def scene_frames():
    """The first camera frame of eight Go to scenes and eight Go avoid scenes (evaluation seeds)."""
    sim = Go2Sim(120, 120, suite=Suite.load("suite_train.yaml"))
    frames = []
    for task in ("go_to", "go_avoid"):
        for seed in range(100_000, 100_008):
            sim.reset(task, seed)
            frames.append(sim.render_camera())
    sim.close()
    return frames


@pytest.mark.parametrize("instruction, preset", [
    ("go to the red ball quickly with a pacing gait", "pace"),  # pairs the training suite has
    ("walk over to the red ball with a bounding gait", "bound"),
    ("please go to the blue cube slowly with a pronking gait", "pronk"),
    ("head to the green cylinder", "trot"),  # no gait word: the default
])
def test_the_default_policy_walks_in_the_gait_its_instruction_names(scene_frames, instruction, preset):
    policy = MorePolicy.from_checkpoint(DEFAULT_CHECKPOINT)
    commands = np.stack([policy.act(frame, instruction) for frame in scene_frames])
    assert compliance.gait_compliance(commands, preset) == 1.0, cmd.encode(commands)[:, 3:6]
