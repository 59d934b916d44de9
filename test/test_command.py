from dataclasses import replace

import numpy as np
import pytest

from more_ros import command as cmd
from more_ros.model import checkpoint as ckpt
from more_ros.model.policy import DEFAULT_CHECKPOINT


def test_twelve_dimensions_in_paper_order():
    assert cmd.NAMES == ("vx", "vy", "wz", "theta1", "theta2", "theta3", "f", "hz", "phi", "sy", "hzf", "T")


def test_encode_decode_within_one_bin():
    rng = np.random.default_rng(0)
    values = rng.uniform(cmd.LOW, cmd.HIGH, size=(1000, cmd.NUM_DIMS))
    back = cmd.decode(cmd.encode(values))
    width = (cmd.HIGH - cmd.LOW) / (cmd.NUM_BINS - 1)
    assert np.all(np.abs(back - values) <= width / 2 + 1e-12)


def test_range_ends_and_presets_are_exact():
    assert np.array_equal(cmd.decode(cmd.encode(cmd.LOW)), cmd.LOW)
    assert np.array_equal(cmd.decode(cmd.encode(cmd.HIGH)), cmd.HIGH)
    assert cmd.is_terminal(cmd.decode(cmd.encode(cmd.STAND_COMMAND)))


def test_out_of_range_values_are_clamped():
    big = cmd.make_command(vx=9.0, hz=-1.0)
    clamped = cmd.clamp(big)
    assert clamped[cmd.INDEX["vx"]] == cmd.HIGH[0]
    assert clamped[cmd.INDEX["hz"]] == cmd.LOW[cmd.INDEX["hz"]]


@pytest.mark.parametrize("bad", [[0.0] * 11, [0.0] * 13, [float("nan")] * 12, [float("inf")] + [0.0] * 11, "abc"])
def test_malformed_commands_are_refused(bad):
    with pytest.raises(cmd.CommandError):
        cmd.validate(bad)


def test_make_command_by_name_and_gait():
    c = cmd.make_command("bound", vx=0.4)
    d = cmd.as_dict(c)
    assert d["vx"] == 0.4 and (d["theta1"], d["theta2"], d["theta3"]) == cmd.GAIT_PRESETS["bound"]
    with pytest.raises(cmd.CommandError):
        cmd.make_command("gallop")
    with pytest.raises(cmd.CommandError):
        cmd.make_command(speed=1.0)
    assert np.array_equal(cmd.from_dict(d), c)


def test_spec_id_matches_the_shipped_checkpoint_and_follows_the_ranges(monkeypatch):
    # The shipped weights were trained against this spec: the id must not drift by accident.
    _, meta = ckpt.read(DEFAULT_CHECKPOINT)
    assert cmd.spec_id() == meta["spec_id"] and len(meta["spec_id"]) == 16
    vy = cmd.DIMENSIONS[cmd.INDEX["vy"]]
    narrower = tuple(replace(d, high=0.5) if d is vy else d for d in cmd.DIMENSIONS)
    monkeypatch.setattr(cmd, "DIMENSIONS", narrower)
    assert cmd.spec_id() != meta["spec_id"]
