"""An installed more_ros has the layout `ros2 run more_ros NODE` looks for."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NODES = ["sim_node", "gait_controller_node", "vla_node", "expert_node", "recorder_node"]


@pytest.fixture(scope="module")
def prefix(tmp_path_factory):
    prefix = tmp_path_factory.mktemp("install")
    build = tmp_path_factory.mktemp("build")
    subprocess.run(
        [sys.executable, "setup.py", "-q", "build", "--build-base", str(build), "egg_info", "--egg-base", str(build),
         "install", "--prefix", str(prefix), "--single-version-externally-managed", "--record", str(build / "rec.txt")],
        cwd=ROOT, check=True, capture_output=True)
    return prefix


def test_ament_index_finds_the_package_and_its_executables(prefix, monkeypatch):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert Path(get_package_prefix("more_ros")) == prefix
    share = Path(get_package_share_directory("more_ros"))
    assert (share / "package.xml").is_file()
    assert (share / "config" / "vla.yaml").is_file()
    for node in NODES:  # what `ros2 run more_ros NODE` executes
        exe = prefix / "lib" / "more_ros" / node
        assert exe.is_file() and os.access(exe, os.X_OK), exe


def test_installed_cli_runs(prefix):
    site = next(prefix.glob("lib/python*/site-packages"))
    env = dict(os.environ, PYTHONPATH=str(site))
    out = subprocess.run([str(prefix / "lib" / "more_ros" / "more-ros"), "--help"], env=env, cwd="/",
                         capture_output=True, text=True, check=True)
    assert "train" in out.stdout and "bench" in out.stdout
    where = subprocess.run([sys.executable, "-c", "import more_ros; print(more_ros.__file__)"], env=env, cwd="/",
                           capture_output=True, text=True, check=True)
    assert Path(where.stdout.strip()).is_relative_to(prefix)  # the installed copy, not the source tree
