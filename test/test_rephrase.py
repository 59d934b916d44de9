"""Rephrased locomotion clauses and reworded tasks keep what the instruction asks for, in wordings
the evaluation suites do not use."""
import random
import re
import string

import pytest

from more_ros.command import STYLE_PHRASES
from more_ros.model.colours import COLOUR_SRGB
from more_ros.model.rephrase import (FILLER_WORDS, GAIT_FORMS, GAIT_NOUNS, SPEED_WORDS, TASK_WORDINGS, insert_fillers,
                                     parse_task, rephrase, reword_task, split_clause)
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


TRAINING_SUITES = ("suite_train", "suite_train_language", "suite_colours", "suite_paired", "suite_letters")
EVALUATION_SUITES = ("suite_train_short", "suite_paraphrase", "suite_unseen_phrasing", "suite_heldout",
                     "suite_heldout_locomotion", "suite_locomotion_selection")


def suite_templates(name: str) -> list[str]:
    suite = Suite.load(f"config/{name}.yaml")
    return [t for task in suite.tasks.values() for t in task.templates]


def template_words(names) -> set[str]:
    return {w for name in names for t in suite_templates(name)
            for w in re.findall(r"[a-z]+|,", re.sub(r"\{\w+\}", "", t))}


def suite_instructions(name: str, n: int):
    """(task, instruction) of about n of the suite's episodes, spread over all its tasks."""
    suite = Suite.load(f"config/{name}.yaml")
    episodes = suite.episodes()
    return [(task, make_task(task, seed, suite).instruction) for task, seed in episodes[::max(1, len(episodes) // n)]]


def test_every_training_instruction_is_recognised_with_its_task():
    for name in TRAINING_SUITES:
        for task, instruction in suite_instructions(name, 300):
            parsed = parse_task(instruction)
            assert parsed is not None and parsed[0] == task, (name, instruction, parsed)


def test_a_reworded_task_keeps_its_slots_and_clause():
    rng = random.Random(3)
    drawn = {task: set() for task in TASK_WORDINGS}
    for task, instruction in suite_instructions("suite_train_language", 400):
        _, slots, rest = parse_task(instruction)
        for _ in range(5):
            out = reword_task(instruction, rng)
            assert out.endswith(rest), (instruction, out)
            said = out[:len(out) - len(rest)].removeprefix("please ")
            wording = said
            for slot, word in slots.items():  # the slot words, each where the drawn wording puts it
                wording = re.sub(rf"\b{word}\b", "{" + slot + "}", wording)
            assert wording in TASK_WORDINGS[task], (instruction, out)
            drawn[task].add(wording)
    assert all(len(forms) >= 10 for forms in drawn.values()), {t: len(f) for t, f in drawn.items()}


def test_an_instruction_in_no_training_wording_is_not_reworded():
    rng = random.Random(4)
    for text in ("walk over to the red ball", "go to the letterbox", "crawl under the red bar quickly",
                 "go to the ball slowly", "find letter b"):
        assert reword_task(text, rng) == text


def test_task_wordings_use_no_word_only_the_evaluation_suites_use():
    vocabulary = set(read_vocabulary())
    seen = template_words(TRAINING_SUITES) | set(FILLER_WORDS) | {
        w for form in GAIT_FORMS for w in re.findall(r"[a-z]+", re.sub(r"\{\w+\}", "", form))}
    evaluation_only = template_words(EVALUATION_SUITES) - seen
    assert "beneath" in evaluation_only and "traverse" in evaluation_only  # the check has teeth
    held_out = {re.sub(r"\s*\{(speed|gait|style)\}", "", t).replace("{colour}", "{c}").replace("{object}", "{o}")
                for name in EVALUATION_SUITES for t in suite_templates(name)}
    for task, wordings in TASK_WORDINGS.items():
        assert len(set(wordings)) == len(wordings) >= 12, task
        for wording in wordings:
            words = set(re.findall(r"[a-z]+|[,?]", re.sub(r"\{\w\}", "", wording)))
            assert words <= vocabulary | seen and not words & evaluation_only, (wording, words - vocabulary - seen,
                                                                                 words & evaluation_only)
            assert wording.replace("{l}", "{o}") not in held_out, wording
            assert " a " not in f" {wording} " or task != "distinguish"  # "a" would name a letter
