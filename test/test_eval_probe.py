"""The instruction-grounding probe: its pair metric, the props it names, and a run on real scenes."""
import json
import math
import re

import numpy as np
import pytest

from more_ros import command
from more_ros.eval.probe import TURN, named_objects, ordered_pairs, probe_task
from more_ros.geometry import bearing
from more_ros.model.policy import MorePolicy
from sim_bridge.go2_model import CAMERA_FOVY_DEG


def test_ordered_pairs_counts_turns_that_follow_the_bearing():
    bearings = [0.5, 0.0, -0.5]
    assert ordered_pairs(bearings, [1.0, 0.0, -1.0], 0.2) == (3, 3)
    assert ordered_pairs(bearings, [-1.0, 0.0, 1.0], 0.2) == (0, 3)
    assert ordered_pairs(bearings, [0.3, 0.3, 0.3], 0.2) == (0, 3)  # a tie follows nothing
    assert ordered_pairs([0.1, 0.0], [1.0, 0.0], 0.2) == (0, 0)  # too close in bearing to score


def test_named_objects_skips_props_an_instruction_cannot_single_out():
    privileged = {"colour": "red", "object": "ball", "target_xy": [2.0, 0.0],
                  "distractors": [{"colour": "red", "object": "ball", "xy": [2.0, 1.0]},
                                  {"colour": "blue", "object": "cube", "xy": [2.0, -1.0]}]}
    assert named_objects("go_to", privileged) == [("blue", "cube", [2.0, -1.0])]
    boxes = {"boxes": [{"letter": "a", "colour": "white", "xy": [2.0, 0.4]},
                       {"letter": "b", "colour": "cyan", "xy": [2.0, -0.4]}]}
    assert [o for _, o, _ in named_objects("distinguish", boxes)] == ["a", "b"]
    with pytest.raises(ValueError, match="crawl"):
        named_objects("crawl", {})


class _LetterOracle:
    """Turns towards the box its instruction names (read from the sim), or away with ``sign=-1``."""

    def __init__(self, sim, sign=1.0):
        self.sim, self.sign = sim, sign

    def expected_commands(self, images, instructions):
        x, y, _ = self.sim.base_position()
        yaw = self.sim.base_yaw_rad()
        boxes = {b["letter"]: b["xy"] for b in self.sim.privileged()["boxes"]}
        out = np.zeros((len(instructions), command.NUM_DIMS))
        for i, text in enumerate(instructions):
            bx, by = boxes[re.search(r"letter (\w)", text).group(1)]
            out[i, TURN] = self.sign * bearing((bx, by), (x, y), yaw)
        return out


@pytest.fixture(scope="module")
def sim_and_suite():
    from sim_bridge.sim import Go2Sim
    from sim_bridge.suite import Suite

    suite = Suite.load("suite_train.yaml")
    sim = Go2Sim(120, 120, suite=suite)
    yield sim, suite
    sim.close()


def test_probe_scores_an_oracle_one_and_its_mirror_zero(sim_and_suite):
    sim, suite = sim_and_suite
    follows = probe_task(_LetterOracle(sim), sim, suite, "distinguish", range(3), at_s=(0.0, 1.0))
    assert follows["frames"] == 6 and follows["pairs"] >= 6
    assert follows["score"] == 1.0
    assert probe_task(_LetterOracle(sim, -1.0), sim, suite, "distinguish", range(3), at_s=(0.0, 1.0))["score"] == 0.0


def test_probe_asks_only_about_props_in_the_cameras_view(sim_and_suite):
    sim, suite = sim_and_suite

    class Recorder:  # notes how far to the side each asked-about prop stands
        widest_asked_rad = 0.0

        def expected_commands(self, images, instructions):
            x, y, _ = sim.base_position()
            yaw = sim.base_yaw_rad()
            props = named_objects("go_to", sim.privileged())
            for text in instructions:
                xy = next(xy for c, o, xy in props if f"the {c} {o} " in text)
                self.widest_asked_rad = max(self.widest_asked_rad, abs(bearing(xy, (x, y), yaw)))
            return np.zeros((len(instructions), command.NUM_DIMS))

    recorder = Recorder()
    probe_task(recorder, sim, suite, "go_to", range(12), at_s=(0.0,))
    # the train suite's distractors stand up to 0.7 rad to the side, beyond the view's 0.51
    assert 0.0 < recorder.widest_asked_rad < math.radians(CAMERA_FOVY_DEG) / 2


def test_the_shipped_policy_turns_towards_the_named_letter(sim_and_suite):
    # Glyph affinity is what makes the shipped policy's turn follow the named letter: on these
    # scenes its probe is far above the 0.5 of a policy blind to the instruction (measured 0.739;
    # the previous default 0.716). 24 scenes, 134 pairs: on 6 (33 pairs) the two scored 0.697 and
    # 0.727 and a blind policy's standard error is 0.09; here it is 0.04.
    sim, suite = sim_and_suite
    result = probe_task(MorePolicy.from_checkpoint(), sim, suite, "distinguish", range(24), at_s=(0.0, 1.0))
    assert result["frames"] == 48 and result["pairs"] >= 100
    assert result["score"] > 0.7


def test_cli_prints_the_table_and_one_json_object(capsys):
    from more_ros.cli import main

    assert main(["probe", "--tasks", "distinguish", "--scenes", "1", "--at-s", "0", "--json"]) == 0
    out = capsys.readouterr()
    result = json.loads(out.out)
    assert result["tasks"][0]["task"] == "distinguish" and result["tasks"][0]["frames"] == 1
    assert "| distinguish | 1 |" in out.err


def test_expected_commands_stay_in_each_dimensions_range():
    policy = MorePolicy.from_checkpoint()
    images = np.random.default_rng(0).integers(0, 255, (2, 120, 120, 3), dtype=np.uint8)
    mean = policy.expected_commands(images, ["go to the red ball", "crawl under the bar"])
    assert mean.shape == (2, command.NUM_DIMS)
    assert np.all(mean >= command.LOW - 1e-9) and np.all(mean <= command.HIGH + 1e-9)
