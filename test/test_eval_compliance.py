"""Gait, speed and style compliance, computed right on hand-built episodes."""
import numpy as np
import pytest

from more_ros import command as cmd
from more_ros.eval import compliance


def episode(gait: str, vx: float, n: int = 10, **values) -> np.ndarray:
    return np.stack([cmd.make_command(gait, vx=vx, **values)] * n)


def test_gait_compliance_is_the_share_of_commands_in_the_named_gait():
    commands = np.concatenate([episode("pace", 0.5, 6), episode("trot", 0.5, 4)])
    assert compliance.gait_compliance(commands, "pace") == pytest.approx(0.6)
    assert compliance.gait_compliance(commands, "trot") == pytest.approx(0.4)
    assert compliance.gait_compliance(commands, "bound") == 0.0
    assert compliance.gait_compliance(np.zeros((0, 12)), "trot") is None


def test_the_commanded_gait_is_the_preset_most_commands_are_in():
    commands = np.concatenate([episode("bound", 0.5, 7), episode("trot", 0.5, 3)])
    gait, share = compliance.commanded_gait(commands)
    assert gait == "bound" and share == pytest.approx(0.7)
    off_preset = episode("trot", 0.5, theta1=0.25)  # between the presets
    assert compliance.commanded_gait(off_preset) == (None, 0.0)
    assert compliance.commanded_gait(np.zeros((0, 12))) == (None, 0.0)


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
    assert compliance.summarise(rows) == {"gait_compliance": 0.75, "speed_compliance": 0.5, "style_compliance": None,
                                          "speed_judged": 2, "style_judged": 0}
    rows[0]["style_compliance"], rows[2]["style_compliance"] = 0.25, 0.75
    assert compliance.summarise(rows)["style_compliance"] == 0.5 and compliance.summarise(rows)["style_judged"] == 2


def test_style_compliance_is_the_share_of_commands_with_the_phrase_values():
    high = cmd.STYLE_PHRASES["with high steps"]
    commands = np.concatenate([episode("trot", 0.5, 3, **high), episode("trot", 0.5, 1)])
    assert compliance.style_compliance(commands, high) == pytest.approx(0.75)
    assert compliance.style_compliance(commands, {}) is None  # no style phrase: nothing to judge
    wide_and_quick = {**cmd.STYLE_PHRASES["with a wide stance"], **cmd.STYLE_PHRASES["with quick steps"]}
    both = episode("pace", 0.3, 2, **wide_and_quick)
    only_wide = episode("pace", 0.3, 2, **cmd.STYLE_PHRASES["with a wide stance"])
    assert compliance.style_compliance(np.concatenate([both, only_wide]), wide_and_quick) == pytest.approx(0.5)
    row = compliance.episode_compliance(commands, "trot", 0.5, high)
    assert row["style_compliance"] == pytest.approx(0.75) and row["gait_compliance"] == 1.0
