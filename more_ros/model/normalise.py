"""Instruction normalisation: a person's wording said again as the training templates say it.

    normalise_instruction("Can you squeeze under the bar, quickly?").text
    -> "crawl under the bar quickly with a trotting gait"
    normalise_instruction("please walk over to the ball that is red").text
    -> "go to the red ball normally with a trotting gait"

The model reads its training templates best (suite_train 0.91) and other wordings less well
(short ones 0.76, with verbs it never saw 0.68: README, Results), while what a wording means for
the robot is carried by a few words: the scene's nouns (tunnel, bar, traybox, letter, ball, cube,
cylinder, obstacle), one colour, a letter, and the speed, gait and style words. This reads those
words and writes the instruction the way ``CANONICAL`` says, with the locomotion clause always
said ("normally with a trotting gait" when the instruction names neither).

It is a rule, not the model, and it only rewrites what it can read without doubt: when the words
name no task, two tasks, two colours, two targets, two speeds or two gaits, a target without its
colour, or carry a negation that is not about the obstacle ("not the red ball"), the instruction
goes to the model as it is, and ``InstructionReading.note`` says why. vla_node logs both.
Switched off (``normalise_instructions: false``; ``more-ros eval --raw-instructions``) the model
reads every instruction as typed.
"""
from __future__ import annotations

import argparse
import json
import re
from dataclasses import asdict, dataclass

from more_ros.model.colours import COLOUR_SRGB
from more_ros.model.rephrase import DEFAULT_GAIT, DEFAULT_SPEED, GAIT_NOUNS

# task -> its instruction as suite_train.yaml's first template says it, without the clause
CANONICAL = {
    "go_to": "go to the {colour} {target}",
    "go_avoid": "go to the {colour} {target} and avoid the obstacle",
    "go_through": "go through the {colour} {target} tunnel",
    "crawl": "crawl under the bar",
    "distinguish": "distinguish letter {target}",
    "unload": "unload the ball into the {colour} traybox",
}
CLAUSE = "{speed} with a {gait} gait"

# The world's words (sim_bridge.scene_objects), each form a person may use -> the suites' word.
COLOURS = tuple(COLOUR_SRGB)  # the colour words the model knows as colours (a letter box's colour names nothing)
PROPS = {"ball": "ball", "balls": "ball", "sphere": "ball", "cube": "cube", "cubes": "cube", "block": "cube",
         "cylinder": "cylinder", "cylinders": "cylinder", "column": "cylinder", "pillar": "cylinder"}
SHAPES = {"rectangle": "rectangle", "rectangular": "rectangle", "triangle": "triangle", "triangular": "triangle"}
# Words that name a task by what its scene has (a task named by two of these is ambiguous).
TASK_NOUNS = {
    "go_through": {"tunnel", "tunnels", "arch", "archway", *SHAPES},
    "unload": {"traybox", "trayboxes", "tray", "trays", "bin", "basket", "unload", "unloading"},
    "crawl": {"bar", "bars", "beam", "barrier", "hurdle", "crawl", "crawling", "crouch", "crouching", "limbo"},
    "distinguish": {"letter", "letters", "distinguish"},
}
AVOID_WORDS = {"avoid", "avoiding", "obstacle", "obstacles", "dodge", "dodging", "around", "bump", "bumping", "hit",
               "hitting", "collide", "colliding", "touching"}
NEGATIONS = {"not", "dont", "never", "instead", "except", "rather", "nor"}
# Words after which a one-letter word is the letter a box shows ("the box marked a").
LETTER_CUES = {"letter", "marked", "labelled", "labeled", "showing", "shows", "says", "say", "reads", "reading",
               "written", "printed", "bearing", "bears", "has", "displays", "displaying"}
LETTER_HOLDERS = {"box", "boxes", "crate", "sign", "card", "panel"}
SPEEDS = {
    "slowly": {"slowly", "slow", "slower", "gently", "gentle", "carefully", "careful", "cautiously", "leisurely",
               "unhurried"},
    "normally": {"normally", "normal", "regular", "usual", "moderate", "moderately", "steady", "steadily"},
    "quickly": {"quickly", "quick", "quicker", "fast", "faster", "rapidly", "rapid", "swiftly", "swift", "briskly",
                "brisk", "hurry", "hurriedly", "speedily", "run", "running", "sprint", "rush", "dash"},
}
# gait word -> its forms: "trotting", "trot", "trots" (the nouns are rephrase's)
GAITS = {word: {word, noun, noun + "s"} for word, noun in GAIT_NOUNS.items()}
# "at a slow pace", "at your own pace": the word pace after these says how fast, not the pacing gait
PACE_ADJECTIVES = set().union(*SPEEDS.values()) | {"own", "good", "comfortable", "relaxed", "walking"}
# A style phrase in the words a person may use -> its more_ros.command.STYLE_PHRASES key.
STYLES = {
    r"(?:with )?(?:quick|fast|rapid|brisk) steps": "with quick steps",
    r"(?:with )?slow steps": "with slow steps",
    r"(?:with )?high steps": "with high steps",
    r"(?:with )?low steps": "with low steps",
    r"(?:with )?(?:a )?(?:wide|broad) stance": "with a wide stance",
    r"(?:with )?(?:a )?narrow stance": "with a narrow stance",
    r"(?:standing|stand|walking|walk) tall": "standing tall",
}
_STYLE_RES = [(re.compile(rf"\b{pattern}\b"), phrase) for pattern, phrase in STYLES.items()]


@dataclass(frozen=True)
class InstructionReading:
    """What the policy is given for an instruction (``text``) and how it was read."""
    text: str
    normalised: bool = False  # False: ``text`` is the instruction as typed (``note`` says why)
    task: str | None = None  # the task its words point to, where they point to one
    colour: str | None = None
    target: str | None = None  # prop, tunnel shape or letter
    speed: str | None = None  # the speed word it names (None: the default)
    gait: str | None = None
    styles: tuple[str, ...] = ()
    note: str = ""


def words_of(text: str) -> list[str]:
    """Lower-case words, apostrophes dropped ("don't" -> "dont"), punctuation as a break."""
    return re.findall(r"[a-z0-9]+", text.lower().replace("'", "").replace("\u2019", ""))


def normalise_instruction(text: str) -> InstructionReading:
    """``text`` said as the training templates say it, or as it is where its words leave a doubt."""
    as_typed = " ".join(str(text).split())
    spoken = " ".join(words_of(as_typed))
    styles = tuple(dict.fromkeys(phrase for pattern, phrase in _STYLE_RES if pattern.search(spoken)))
    for pattern, _ in _STYLE_RES:  # "quick steps" says how to step, not how fast to go
        spoken = pattern.sub(" ", spoken)
    words = spoken.split()
    task, why = _task_of(words)

    def refuse(why: str) -> InstructionReading:
        return InstructionReading(as_typed, task=task, note=why)

    if task is None:
        return refuse(why)
    if NEGATIONS & set(words) and task != "go_avoid":  # "not the red ball"; "don't hit the obstacle" is Go avoid
        return refuse(f"has a negation ({', '.join(sorted(NEGATIONS & set(words)))})")
    speeds = _named(words, SPEEDS)
    pace_is_speed = any(w in ("pace", "paces") and i > 0 and words[i - 1] in PACE_ADJECTIVES
                        for i, w in enumerate(words))
    gaits = _named(words, GAITS, skip={"pace", "paces"} if pace_is_speed else set())
    if len(speeds) > 1 or len(gaits) > 1:
        return refuse(f"names more than one {'speed' if len(speeds) > 1 else 'gait'} "
                      f"({', '.join(speeds if len(speeds) > 1 else gaits)})")
    if task in ("go_to", "go_avoid"):
        targets = {PROPS[w] for w in words if w in PROPS}
    elif task == "go_through":
        targets = {SHAPES[w] for w in words if w in SHAPES}
    elif task == "distinguish":
        targets = {letter} if (letter := _letter(words)) else set()
    else:
        targets = {None}
    if len(targets) != 1:
        what = "tunnel shape" if task == "go_through" else "letter" if task == "distinguish" else "target"
        named = ", ".join(sorted(targets))
        return refuse(f"names more than one {what} ({named})" if targets else f"names no {what}")
    target = targets.pop()
    colours = list(dict.fromkeys(w for w in words if w in COLOURS))
    if task == "unload" and len(colours) > 1:  # "the red ball into the blue traybox": the traybox's colour
        colours = [_colour_nearest(words, TASK_NOUNS["unload"])]
    needs_colour = "{colour}" in CANONICAL[task]
    if needs_colour and len(colours) != 1:
        return refuse("names no colour" if not colours else f"names more than one colour ({', '.join(colours)})")
    colour = colours[0] if needs_colour else None
    speed = speeds[0] if speeds else DEFAULT_SPEED
    gait = gaits[0] if gaits else DEFAULT_GAIT
    said = CANONICAL[task].format(colour=colour, target=target)
    if styles and gait == DEFAULT_GAIT:  # the training data says a style with a speed and no gait
        said = f"{said} {speed} {' '.join(styles)}"
    else:
        said = " ".join([said, CLAUSE.format(speed=speed, gait=gait), *styles])
    return InstructionReading(said, True, task, colour, target, speeds[0] if speeds else None,
                              gaits[0] if gaits else None, styles)


def _task_of(words: list[str]) -> tuple[str | None, str]:
    """The task ``words`` point to (None where they point to none or to two), and why not."""
    tasks = [task for task, nouns in TASK_NOUNS.items() if nouns & set(words)]
    if not tasks and LETTER_HOLDERS & set(words) and _letter(words) is not None:
        tasks = ["distinguish"]  # "the box marked c"
    if len(tasks) > 1:
        return None, f"names more than one task ({', '.join(tasks)})"
    props = sorted({PROPS[w] for w in words if w in PROPS} - ({"ball"} if tasks == ["unload"] else set()))
    if tasks and props:  # "go to the red ball, then crawl under the bar": two tasks
        return None, f"names a {props[0]} beside the {tasks[0]} words"
    if tasks:
        return tasks[0], ""
    if not any(w in PROPS for w in words):
        return None, "names no task or target"
    return ("go_avoid" if AVOID_WORDS & set(words) else "go_to"), ""


def _named(words: list[str], table: dict[str, set[str]], skip: set[str] = frozenset()) -> list[str]:
    """The table's keys that ``words`` name, in order of first mention."""
    found = [key for w in words if w not in skip for key, forms in table.items() if w in forms]
    return list(dict.fromkeys(found))


def _letter(words: list[str]) -> str | None:
    """The letter a box shows: the one-letter word right after "letter", else the only one other than
    "a" and "i", else one right after a word such as "marked" or at the end ("find the box marked a")."""
    singles = [(i, w) for i, w in enumerate(words) if len(w) == 1 and w.isalpha()]
    after_letter = [w for i, w in singles if i > 0 and words[i - 1] in ("letter", "letters")]
    if after_letter:
        return after_letter[0] if len(set(after_letter)) == 1 else None
    others = {w for _, w in singles if w not in ("a", "i")}
    if others:
        return others.pop() if len(others) == 1 else None
    cued = {w for i, w in singles if (i > 0 and words[i - 1] in LETTER_CUES) or i == len(words) - 1}
    return cued.pop() if len(cued) == 1 else None


def _colour_nearest(words: list[str], nouns: set[str]) -> str:
    """Of the colours in ``words``, the one nearest a word of ``nouns``."""
    at = [i for i, w in enumerate(words) if w in nouns]
    return min((abs(i - j), w) for i, w in enumerate(words) if w in COLOURS for j in at)[1]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = ("How vla_node reads an instruction (normalise_instructions true, its default): the "
                          "words the model is given, or, where the words leave a doubt, the instruction as typed "
                          "and why.")
    parser.add_argument("instruction", nargs="+", help="the instruction (quote it, or give its words)")
    parser.add_argument("--json", action="store_true", help="print the whole reading as one JSON object")


def run(args) -> int:
    reading = normalise_instruction(" ".join(args.instruction))
    if args.json:
        print(json.dumps(asdict(reading)))
    elif reading.normalised:
        print(f"read as: {reading.text!r}  (task {reading.task})")
    else:
        print(f"read as typed: {reading.text!r}  (the instruction {reading.note})")
    return 0
