"""Training-time rewording of instructions: the locomotion clause said another way
(TrainConfig.rephrase), the task itself said another way (TrainConfig.reword) and label-neutral
words put in (TrainConfig.filler_words).

The suites phrase gait and speed one way ("... slowly with a pacing gait"), so a model trained on
them reads the gait from that frame of words and misses it in others ("..., pacing"). The
experts' commands depend on what the clause means (speed word, gait word, style phrase), never
on its wording, so a frame's labels stay right when the clause is said another way:

    rephrase("go to the red ball slowly with a pacing gait", rng)
    -> "go to the red ball while pacing slowly"  |  "slowly at a pace, go to the red ball"  | ...

What changes: the gait clause's form (``GAIT_FORMS``), the order of speed and gait, the clause at
the end or the start, "please" added or dropped, and the everyday walk ("normally with a trotting
gait") left unsaid, which is what it means. The forms avoid those of the held-out suites
("using a", "in a ... gait", "{speed}, {gait}"), so those stay unseen. An instruction without
the clause is returned as it is, but for "please".

Filler words: a person's instruction carries words that change nothing the robot should do ("go
into and through the tunnel", "walk over to the ball"). A model trained on a few templates reads
such a word as a cue: told "go into and through the {colour} {object} tunnel" ("into" is a word
of the Unload templates) the 2026-12-18 default commanded 0.1-0.2 m/s on average and timed out in
7 of 10 scenes, where told "go through the ..." it went through 8 of 10 at 0.6 m/s. ``insert_fillers`` puts
vocabulary words no label depends on into training instructions at random places, so that the
task comes from the scene and the words that do carry labels.

Task wordings: the training suites say each task in two to five ways, and most of their frames in
one ("go to the {colour} {object}"), so the colour and object words always sit at the same place.
``reword_task`` recognises a training wording (``_TRAINING_FORMS``) and says the task in one of
``TASK_WORDINGS``: other verbs, orders and sentence shapes, the colour and object early or late. The
wordings use only words the training suites, the filler list or the clause forms already use, or
vocabulary words that no evaluation suite uses (test_rephrase checks it), so the evaluation suites'
own words (the short suite's "duck below", the unseen suite's "traverse") stay unseen.
"""
from __future__ import annotations

import random
import re

from more_ros.model.colours import COLOUR_SRGB

# gait word of the suites -> its noun (more_ros.command.GAIT_PRESETS names)
GAIT_NOUNS = {"trotting": "trot", "pacing": "pace", "bounding": "bound", "pronking": "pronk"}
SPEED_WORDS = ("slowly", "normally", "quickly")
DEFAULT_SPEED, DEFAULT_GAIT = "normally", "trotting"  # what a phrasing without them means (the suites' defaults)
GAIT_FORMS = ("with a {gait} gait", "while {gait}", "by {gait}", "with a {noun}", "at a {noun}")

# Vocabulary words (more_ros/model/vocab.txt) that no expert's command depends on: function words
# and motion verbs. Not the words that do: speed, gait and style words, colours, object and shape
# names, letters and digits (a one-letter word names the letter to find); nor the prepositions and
# verbs that are one task's cue ("into" for Unload, "through" and "pass" for Go through, "under" for
# Crawl, "around" for Go avoid): a filler that says another task cost success on the selection
# suites (docs/experiments.md, "Filler words: 4,000 steps, and a list without task words").
FILLER_WORDS = (
    ",", "the", "to", "of", "it", "that", "this", "there", "here", "please", "you", "and", "or", "then",
    "go", "walk", "move", "head", "get", "come", "keep", "find", "look", "see", "use",
)

_GAIT = "|".join(GAIT_NOUNS)
_SPEED = "|".join(SPEED_WORDS)
# the suites' clause at the end of an instruction: "[speed] with a {gait} gait" or a lone speed word
_CLAUSE = re.compile(rf"(?:,\s*)?\s*(?:\b(?P<speed>{_SPEED})\s+)?with a (?P<gait>{_GAIT}) gait\s*$"
                     rf"|(?:,\s*)?\s+(?P<lone>{_SPEED})\s*$")
_PLEASE = re.compile(r"^please\s+")

# Task -> wordings of it; {c} colour, {o} object (a shape for tunnels), {l} letter.
TASK_WORDINGS: dict[str, tuple[str, ...]] = {
    "go_to": (
        "go to the {c} {o}", "walk to the {c} {o}", "move to the {c} {o}", "come to the {c} {o}",
        "go toward the {c} {o}", "walk towards the {c} {o}", "move towards the {c} {o}",
        "go to the {c} {o} and stop", "walk to the {c} {o} and stop there", "the {c} {o}, go to it",
        "the {c} {o}, walk to it", "pick the {c} {o} and go to it", "choose the {c} {o} and walk to it",
        "look at the {c} {o} and go to it", "see the {c} {o} ? go to it", "to the {c} {o}",
        "go to the {o}, the {c} {o}", "walk to the {c} {o} then stop", "go next to the {c} {o}",
    ),
    "go_avoid": (
        "go to the {c} {o} and avoid the obstacle", "walk to the {c} {o} and avoid the obstacle",
        "move to the {c} {o} and avoid the obstacle", "go to the {c} {o} around the obstacle",
        "go around the obstacle to the {c} {o}", "walk around the obstacle to the {c} {o}",
        "go to the {c} {o} without hitting the obstacle", "walk to the {c} {o} without touching the obstacle",
        "avoid the obstacle and go to the {c} {o}", "avoid the obstacle, walk to the {c} {o}",
        "go to the {c} {o}, avoid the obstacle", "go past the obstacle to the {c} {o}",
        "walk past the obstacle to the {c} {o}", "go toward the {c} {o} and avoid the obstacle",
        "go to the {c} {o} and go around the obstacle", "the {c} {o}, go to it and avoid the obstacle",
        "move towards the {c} {o} without hitting the obstacle",
    ),
    "go_through": (
        "go through the {c} {o} tunnel", "walk through the {c} {o} tunnel", "move through the {c} {o} tunnel",
        "pass through the {c} {o} tunnel", "come through the {c} {o} tunnel",
        "go through the {c} tunnel with the {o} shape", "pass through the {c} tunnel with the {o} shape",
        "the {c} {o} tunnel, go through it", "the {c} {o} tunnel, walk through it",
        "go to the {c} {o} tunnel and go through it", "walk to the {c} {o} tunnel and pass through it",
        "go through the {c} {o} tunnel and stop", "go forward through the {c} {o} tunnel",
        "through the {c} {o} tunnel", "choose the {c} {o} tunnel and go through it",
        "go through the tunnel with the {c} {o} shape", "go through the {o} tunnel, the {c} {o} tunnel",
    ),
    "crawl": (
        "crawl under the bar", "get down and crawl under the bar", "go under the bar", "move under the bar",
        "crawl underneath the bar", "go underneath the bar", "get down and go under the bar",
        "pass under the bar", "get under the bar", "go down and crawl under the bar", "the bar, crawl under it",
        "get down, crawl under the bar", "crawl under the bar and stop", "walk under the bar",
    ),
    "distinguish": (
        "distinguish letter {l}", "go to the letter {l}", "walk to the box with the letter {l}",
        "go to the box with the letter {l}", "go to the box with letter {l}", "walk to the letter {l}",
        "move to the letter {l}", "go to the box labelled {l}", "walk to the box labeled {l}",
        "choose the box with the letter {l}", "pick the letter {l} box and go to it", "the letter {l}, go to it",
        "go to the sign with the letter {l}", "go to the {l} box", "distinguish the letter {l}",
    ),
    "unload": (
        "unload the ball into the {c} traybox", "put the ball into the {c} traybox",
        "tip the ball into the {c} traybox", "unload the ball onto the {c} traybox",
        "unload the ball into the {c} tray", "go to the {c} traybox and unload the ball",
        "carry the ball to the {c} traybox and unload it", "unload into the {c} traybox",
        "unload it into the {c} traybox", "the {c} traybox, unload the ball into it",
        "put the ball into the {c} tray", "tip the ball onto the {c} traybox",
    ),
}

_C = "(?P<c>" + "|".join(COLOUR_SRGB) + ")"
# The training suites' task wordings (suite_train*.yaml, suite_colours, suite_paired, suite_letters);
# a task is recognised only in these, so an instruction whose words carry anything else (a style
# phrase inside it, a wording from elsewhere) is never reworded.
_TRAINING_FORMS: tuple[tuple[str, re.Pattern], ...] = tuple((task, re.compile(form)) for task, form in (
    ("distinguish", r"^(?:distinguish letter|go to the letter|walk to the box with the letter) (?P<l>[a-z])"),
    ("go_avoid", rf"^(?:go|walk) to the {_C} (?P<o>\w+) (?:and avoid|around|without hitting) the obstacle"),
    ("go_avoid", rf"^go around the obstacle to the {_C} (?P<o>\w+)"),
    ("go_through", rf"^(?:go|walk|pass) through the {_C} (?P<o>\w+) tunnel"),
    ("go_to", rf"^(?:go|walk|move) to the {_C} (?P<o>\w+)"),
    ("crawl", r"^(?:crawl under the bar|get down and crawl under the bar|go under the bar)"),
    ("unload", rf"^(?:unload|put|tip) the ball into the {_C} traybox"),
))
_REST = re.compile(r"^(?:$|[ ,])")  # what may follow a recognised task wording: the clause, or nothing


def parse_task(instruction: str) -> tuple[str, dict[str, str], str] | None:
    """(task, its slot words, the rest after the task wording) of a training wording, else None;
    "please" at the start is not part of it."""
    text = _PLEASE.sub("", instruction.strip())
    for task, form in _TRAINING_FORMS:
        m = form.match(text)
        if m is not None and _REST.match(text[m.end():]):
            return task, {k: v for k, v in m.groupdict().items() if v is not None}, text[m.end():]
    return None


def reword_task(instruction: str, rng: random.Random) -> str:
    """The instruction with its task said in a randomly drawn one of TASK_WORDINGS (same slots,
    same clause after it, "please" kept); an instruction in no training wording comes back as it is."""
    parsed = parse_task(instruction)
    if parsed is None:
        return instruction
    task, slots, rest = parsed
    words = rng.choice(TASK_WORDINGS[task]).format(**slots)
    # "please" before a wording that starts with a verb; one that starts "the ..." or "to ..." drops it
    polite = _PLEASE.match(instruction.strip()) and not words.startswith(("the ", "to ", "through "))
    return f"{'please ' if polite else ''}{words}{rest}"


def split_clause(instruction: str) -> tuple[str, str | None, str | None]:
    """(the instruction without its trailing locomotion clause, speed word or None, gait word or None)."""
    m = _CLAUSE.search(instruction)
    if m is None:
        return instruction, None, None
    return instruction[:m.start()], m.group("speed") or m.group("lone"), m.group("gait")


def rephrase(instruction: str, rng: random.Random) -> str:
    """The same instruction with its locomotion clause said in a randomly drawn other way."""
    text = instruction.strip()
    polite = bool(_PLEASE.match(text))
    task, speed, gait = split_clause(_PLEASE.sub("", text))
    parts = []
    if speed == DEFAULT_SPEED and gait == DEFAULT_GAIT and rng.random() < 1 / 3:
        speed = gait = None  # the everyday walk, left unsaid
    if gait is not None:
        parts.append(rng.choice(GAIT_FORMS).format(gait=gait, noun=GAIT_NOUNS[gait]))
    if speed is not None:
        parts.insert(rng.randrange(len(parts) + 1), speed)
    clause = " ".join(parts)
    if polite != (rng.random() < 0.2):  # "please" toggled one time in five
        task = f"please {task}"
    if clause and rng.random() < 0.25:
        return f"{clause}, {task}"
    return f"{task} {clause}".strip()


def insert_fillers(instruction: str, rng: random.Random, chance: float, room: int) -> str:
    """``instruction`` with a filler word (FILLER_WORDS) put before each of its words with
    probability ``chance``, at most ``room`` of them (each is one token of the small model's
    vocabulary, so ``room`` is what the text slots have left). Draws nothing when ``chance`` is 0."""
    if chance <= 0.0:
        return instruction
    out = []
    for word in instruction.split():
        if room > 0 and rng.random() < chance:
            out.append(rng.choice(FILLER_WORDS))
            room -= 1
        out.append(word)
    return " ".join(out)
