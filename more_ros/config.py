"""Config files are ROS 2 parameter files; this reads them for the CLI and the core.

The same ``config/*.yaml`` serves ``--ros-args --params-file`` and ``more-ros``:

    sim_node:
      ros__parameters:
        image_rate_hz: 5.0

A file read by ``more-ros`` (not by a node) may state only what differs from another:

    base: train_base.yaml          # a path relative to this file
    more_train:
      ros__parameters:
        objective: il

Mappings merge key by key (the file's own values win), anything else is replaced.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


class ConfigError(ValueError):
    """A config file that is missing, malformed, or lacks a section."""


def parse_sets(items: list[str], prog: str = "more-ros") -> dict:
    """``--set`` values: ``["alpha=255", "min_lr=1e-5", "lr_schedule=cosine"]`` -> {"alpha": 255,
    "min_lr": 1e-05, ...}: each value as JSON if it is JSON (YAML would read 1e-5 as a string), else
    as YAML. ``prog`` names the command in the error a malformed item ends it with."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise SystemExit(f"{prog}: --set {item!r}: expected KEY=VALUE")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = yaml.safe_load(value)
    return out


def config_path(name: str) -> Path:
    """``config/NAME`` of the source tree, or of the installed share directory."""
    candidate = CONFIG_DIR / name
    if candidate.exists():
        return candidate
    try:  # ament_index_python exists only in a ROS 2 install (not a pip dependency)
        from ament_index_python.packages import get_package_share_directory

        shared = Path(get_package_share_directory("more_ros")) / "config" / name
        if shared.exists():
            return shared
    except Exception:  # not installed as a ROS package: fall through to the error
        pass
    raise ConfigError(f"config file {name!r} not found in {CONFIG_DIR}")


def find(name_or_path: str | Path) -> Path:
    """A path as given if it is a file, else ``config/NAME`` (see :func:`config_path`)."""
    path = Path(name_or_path)
    return path if path.is_file() else config_path(str(name_or_path))


BASE_KEY = "base"


def load_yaml(path: str | Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The mapping in ``path``, merged over its ``base:`` file (and that file's base, ...)."""
    path = Path(path)
    if path.resolve() in _chain:
        raise ConfigError(f"{path}: base files form a loop: {' -> '.join(str(p) for p in (*_chain, path))}")
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError as exc:
        raise ConfigError(f"{path}: no such file") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    if BASE_KEY not in data:
        return data
    base = data.pop(BASE_KEY)
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{path}: {BASE_KEY}: expected a file name, got {base!r}")
    return _merge(load_yaml(path.parent / base, (*_chain, path.resolve())), data)


def _merge(base: dict, delta: dict) -> dict:
    out = dict(base)
    for key, value in delta.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_params(path: str | Path, node_name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` (or of ``/**``) in a parameter file."""
    data = load_yaml(path)
    for key in (node_name, f"/{node_name}", "/**"):
        section = data.get(key)
        if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
            return dict(section["ros__parameters"])
    raise ConfigError(f"{path}: no '{node_name}: ros__parameters:' section")
