"""The demo snapshot writer and the `more-ros bench sim` command."""
import json

import numpy as np
import pytest
from PIL import Image

from more_ros import cli, go2
from sim_bridge.snapshot import write_snapshot


def test_write_snapshot_writes_camera_and_topdown_pngs(tmp_path):
    paths = write_snapshot(tmp_path / "demo", "go_through", seed=2, image_size=96, topdown_size=128, settle_s=0.1)
    camera, top = np.asarray(Image.open(paths["camera"])), np.asarray(Image.open(paths["topdown"]))
    assert camera.shape == (96, 96, 3) and top.shape == (128, 128, 3)
    assert camera.std() > 5 and top.std() > 5
    info = json.loads(paths["info"].read_text())
    assert info["status"]["task"] == "go_through" and info["status"]["seed"] == 2
    assert "tunnel" in info["status"]["instruction"] and "goal_xy" in info["privileged"]


def test_bench_sim_prints_one_json_object(capsys):
    rc = cli.main(["bench", "sim", "--json", "--seconds", "0.2", "--frames", "3"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("physics_steps_per_s", "realtime_factor_physics", "render_ms_224", "realtime_factor_with_camera"):
        assert result[key] > 0, key
    # Both figures are rounded from the same unrounded rate, so they agree to the coarser rounding only.
    expected = result["physics_steps_per_s"] * go2.CONTROL_DT_S
    assert result["realtime_factor_physics"] == pytest.approx(expected, abs=0.006)
