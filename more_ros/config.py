"""Config files are ROS 2 parameter files; this reads them for the CLI and the core.

The same ``config/*.yaml`` serves ``--ros-args --params-file`` and ``more-ros``:

    sim_node:
      ros__parameters:
        image_rate_hz: 5.0
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


class ConfigError(ValueError):
    """A config file that is missing, malformed, or lacks a section."""


def config_path(name: str) -> Path:
    """``config/NAME`` of the source tree, or of the installed share directory."""
    candidate = CONFIG_DIR / name
    if candidate.exists():
        return candidate
    try:
        from ament_index_python.packages import get_package_share_directory

        shared = Path(get_package_share_directory("more_ros")) / "config" / name
        if shared.exists():
            return shared
    except Exception:  # not installed as a ROS package: fall through to the error
        pass
    raise ConfigError(f"config file {name!r} not found in {CONFIG_DIR}")


def load_yaml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError as exc:
        raise ConfigError(f"{path}: no such file") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def load_params(path: str | Path, node_name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` (or of ``/**``) in a parameter file."""
    data = load_yaml(path)
    for key in (node_name, f"/{node_name}", "/**"):
        section = data.get(key)
        if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
            return dict(section["ros__parameters"])
    raise ConfigError(f"{path}: no '{node_name}: ros__parameters:' section")
