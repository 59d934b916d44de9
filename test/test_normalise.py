"""Instruction normalisation: what every suite's instructions mean, read back from their words."""
import json
from pathlib import Path

import numpy as np
import pytest

from more_ros import command as cmd
from more_ros.model.normalise import CANONICAL, CLAUSE, STYLES, normalise_instruction
from more_ros.model.vla_session import VlaSession
from sim_bridge import tasks
from sim_bridge.suite import Suite

CONFIG = Path(__file__).resolve().parent.parent / "config"
SUITES = sorted(CONFIG.glob("suite_*.yaml"))


@pytest.mark.parametrize("path", SUITES, ids=lambda p: p.stem)
def test_every_suite_instruction_reads_as_its_episode_means_it(path):
    suite = Suite.load(path)
    for name, task_config in suite.tasks.items():
        for seed in range(8 * len(task_config.templates)):  # every template drawn, most of them several times
            task = tasks.make(name, seed, suite=suite)
            r = normalise_instruction(task.instruction)
            where = f"{path.stem} {name} {seed}: {task.instruction!r} -> {r}"
            assert r.task == name, where
            assert (r.speed or suite.default_speed, r.gait or suite.default_gait) == \
                (task.speed_word, task.gait_word), where
            assert r.styles == ((task.style_phrase,) if task.style_phrase else ()), where
            if name in ("go_to", "go_avoid", "go_through", "unload"):
                assert r.colour == task.colour_word, where
            if name != "unload" and name != "crawl":
                assert r.target == task.object_word, where


def test_the_canonical_form_is_a_training_template():
    train = Suite.load(CONFIG / "suite_train.yaml")
    for name, said in CANONICAL.items():
        template = said.replace("{target}", "{object}") + " " + CLAUSE
        assert template in train.task(name).templates


@pytest.mark.parametrize("typed, said", [
    ("Can you squeeze under the bar, quickly?", "crawl under the bar quickly with a trotting gait"),
    ("please walk over to the ball that is red", "go to the red ball normally with a trotting gait"),
    ("the tunnel shaped like a triangle, the green one: go in", "go through the green triangle tunnel normally "
     "with a trotting gait"),
    ("go to the red ball but don't hit the obstacle", "go to the red ball and avoid the obstacle normally with a "
     "trotting gait"),
    ("drop the red ball in the BLUE tray", "unload the ball into the blue traybox normally with a trotting gait"),
    ("find the box marked c", "distinguish letter c normally with a trotting gait"),
    ("which box says a?", "distinguish letter a normally with a trotting gait"),
    ("go to the letter i", "distinguish letter i normally with a trotting gait"),
    ("head to the pink cylinder at a slow pace", "go to the pink cylinder slowly with a trotting gait"),
    ("at a pace, head to the pink cylinder", "go to the pink cylinder normally with a pacing gait"),
    ("bound over to the gold cube fast", "go to the gold cube quickly with a bounding gait"),
    ("go to the red ball with quick steps", "go to the red ball normally with quick steps"),
    ("pronk to the red ball with a wide stance", "go to the red ball normally with a pronking gait with a wide stance"),
])
def test_a_persons_wording_said_as_the_templates_say_it(typed, said):
    r = normalise_instruction(typed)
    assert r.normalised and r.text == said and r.note == ""


@pytest.mark.parametrize("typed, why", [
    ("stand still", "no task"),
    ("don't go to the red ball", "negation"),
    ("go to the red ball, not the blue one", "negation"),
    ("go to the red ball or the blue cube", "more than one target"),
    ("go to the red blue ball", "more than one colour"),
    ("go to the ball", "no colour"),
    ("crawl through the red triangle tunnel", "more than one task"),
    ("go to the red ball, then crawl under the bar", "names a ball beside the crawl words"),
    ("unload the cube into the red traybox", "names a cube beside the unload words"),
    ("go through the green tunnel", "no tunnel shape"),
    ("go to the box with the letter", "no letter"),
    ("go to the red ball slowly and quickly", "more than one speed"),
    ("trot and then pronk to the red ball", "more than one gait"),
])
def test_a_wording_in_doubt_goes_to_the_model_as_typed(typed, why):
    r = normalise_instruction(f"  {typed} ")
    assert not r.normalised and r.text == typed and why in r.note


def test_style_phrases_are_the_commands_and_not_speed_words():
    assert set(STYLES.values()) <= set(cmd.STYLE_PHRASES)
    assert normalise_instruction("go to the red ball with slow steps").speed is None


class _Recorder:
    def __init__(self):
        self.instructions = []

    def act(self, image, instruction):
        self.instructions.append(instruction)
        return cmd.make_command(vx=0.3)


@pytest.mark.parametrize("normalise, given", [(True, "crawl under the bar normally with a trotting gait"),
                                               (False, "Duck under that bar, please!")])
def test_the_session_gives_the_policy_the_reading(normalise, given):
    policy = _Recorder()
    session = VlaSession(policy, normalise_instructions=normalise)
    session.set_instruction("Duck under that bar, please!")
    session.step(np.zeros((4, 4, 3), np.uint8))
    assert session.instruction == "Duck under that bar, please!" and policy.instructions == [given]


def test_more_ros_read_says_how_an_instruction_is_read(capsys):
    from more_ros import cli

    assert cli.main(["read", "--json", "Could you trot over to the golden cylinder, fast?"]) == 0
    reading = json.loads(capsys.readouterr().out)
    assert reading["text"] == "go to the golden cylinder quickly with a trotting gait" and reading["normalised"]
    assert cli.main(["read", "go", "to", "the", "red", "ball,", "not", "the", "blue", "one"]) == 0
    assert "read as typed: 'go to the red ball, not the blue one'" in capsys.readouterr().out
