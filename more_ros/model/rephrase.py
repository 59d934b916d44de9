"""Training-time rewording of instructions: the locomotion clause said another way
(TrainConfig.rephrase) and label-neutral words put in (TrainConfig.filler_words).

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
"""
from __future__ import annotations

import random
import re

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
