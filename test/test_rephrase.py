"""Rephrased locomotion clauses keep what the instruction asks for, in wordings the held-out suites do not use."""
import random
import re
import string

import pytest

from more_ros.command import STYLE_PHRASES
from more_ros.model.colours import COLOUR_SRGB
from more_ros.model.rephrase import FILLER_WORDS, GAIT_NOUNS, SPEED_WORDS, insert_fillers, rephrase, split_clause
from more_ros.model.tokens import read_vocabulary
from sim_bridge.suite import Suite
from sim_bridge.tasks import make as make_task


def meaning(text: str) -> tuple[str, str]:
    """(speed word, gait noun) a rephrased instruction names; the suites' defaults where it names none."""
    words = re.findall(r"\w+", text)
    speeds = [w for w in words if w in SPEED_WORDS]
    gaits = [GAIT_NOUNS.get(w, w) for w in words if w in GAIT_NOUNS or w in GAIT_NOUNS.values()]
    assert len(speeds) <= 1 and len(gaits) <= 1, text
    return (speeds or ["normally"])[0], (gaits or ["trot"])[0]


def training_instructions():
    """The language suite's instructions of 400 (task, seed) episodes: every template form."""
    suite = Suite.load("config/suite_train_language.yaml")
    return [make_task(name, seed, suite).instruction for name, seed in suite.episodes()[:400]]


def test_a_rephrased_instruction_asks_for_the_same_speed_gait_and_task():
    rng = random.Random(0)
    forms = set()
    for instruction in training_instructions():
        for _ in range(5):
            out = rephrase(instruction, rng)
            assert meaning(out) == meaning(instruction), (instruction, out)
            task, _, _ = split_clause(re.sub(r"^please ", "", instruction))
            assert task.removeprefix("please ") in out, (instruction, out)
            forms.add(re.sub(r"\b(" + "|".join([*SPEED_WORDS, *GAIT_NOUNS, *GAIT_NOUNS.values()]) + r")\b", "X",
                             out.replace(task, "")))
    assert len(forms) >= 12  # clause forms, orders and places all drawn


def test_held_out_wordings_are_never_produced():
    rng = random.Random(1)
    gaits = "|".join(GAIT_NOUNS)
    for speed in SPEED_WORDS:
        for gait in GAIT_NOUNS:
            for _ in range(50):
                out = rephrase(f"go to the red ball {speed} with a {gait} gait", rng)
                assert "using" not in out and " in a " not in out, out
                assert not re.search(rf"\b({'|'.join(SPEED_WORDS)}), ({gaits})\b", out), out


@pytest.mark.parametrize("instruction", ["crawl under the bar", "walk to the red ball with quick steps",
                                         "find letter b"])
def test_an_instruction_without_the_clause_keeps_its_words(instruction):
    rng = random.Random(2)
    assert {rephrase(instruction, rng).removeprefix("please ") for _ in range(20)} == {instruction}


def test_the_same_generator_state_gives_the_same_wording():
    text = "please go through the red triangle tunnel quickly with a bounding gait"
    assert [rephrase(text, random.Random(7)) for _ in range(3)] == [rephrase(text, random.Random(7))] * 3


def test_filler_words_are_vocabulary_words_that_carry_no_label():
    vocabulary = set(read_vocabulary())
    assert set(FILLER_WORDS) <= vocabulary
    labelled = set(SPEED_WORDS) | set(GAIT_NOUNS) | set(GAIT_NOUNS.values()) | set(COLOUR_SRGB)
    labelled |= {w for phrase in STYLE_PHRASES for w in phrase.split()} - {"with", "a"}
    labelled |= set(string.ascii_lowercase) | set(string.digits)
    assert not labelled & set(FILLER_WORDS)


def test_fillers_go_between_the_words_and_respect_the_room():
    text = "go through the red rectangle tunnel quickly with a pacing gait"
    n = len(text.split())
    every = insert_fillers(text, random.Random(0), 1.0, 30).split()  # one before every word
    assert every[1::2] == text.split() and set(every[0::2]) <= set(FILLER_WORDS)
    assert insert_fillers(text, random.Random(0), 1.0, 3).split()[3 * 2:] == text.split()[3:]  # room for 3
    for room in (0, 2, 30):
        assert len(insert_fillers(text, random.Random(room), 0.5, room).split()) - n <= room
    assert insert_fillers(text, random.Random(0), 0.0, 30) == text
