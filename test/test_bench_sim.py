"""The `more-ros bench sim` command."""
import json

import pytest

from more_ros import cli, go2


def test_bench_sim_prints_one_json_object(capsys):
    rc = cli.main(["bench", "sim", "--json", "--seconds", "0.2", "--frames", "3"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("physics_steps_per_s", "realtime_factor_physics", "render_ms_224", "realtime_factor_with_camera"):
        assert result[key] > 0, key
    # Both figures are rounded from the same unrounded rate, so they agree to the coarser rounding only.
    expected = result["physics_steps_per_s"] * go2.CONTROL_DT_S
    assert result["realtime_factor_physics"] == pytest.approx(expected, abs=0.006)
