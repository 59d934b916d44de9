"""Demo pictures of a task scene: the front camera and a top-down view, as PNG files.

    write_snapshot("runs/demo", "go_to", seed=0)
    # -> runs/demo/go_to_seed0_camera.png, runs/demo/go_to_seed0_topdown.png (+ .json with the task status)

The robot stands (PD hold at the home pose) for ``settle_s`` before the pictures.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def write_snapshot(out_dir, task: str | None = "go_to", seed: int = 0, image_size: int = 224,
                   topdown_size: int = 480, settle_s: float = 0.5, suite=None) -> dict[str, Path]:
    """Render one task scene; returns the paths written (camera, topdown, info)."""
    from PIL import Image

    from sim_bridge.sim import Go2Sim

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim = Go2Sim(image_size, image_size, suite=suite)
    try:
        sim.reset(task, seed)
        sim.stand(settle_s)
        stem = f"{task or 'arena'}_seed{seed}"
        paths = {"camera": out / f"{stem}_camera.png", "topdown": out / f"{stem}_topdown.png",
                 "info": out / f"{stem}.json"}
        Image.fromarray(sim.render_camera()).save(paths["camera"])
        Image.fromarray(sim.render_topdown(topdown_size, topdown_size)).save(paths["topdown"])
        facts = {k: v for k, v in sim.privileged().items() if isinstance(v, (str, int, float, bool, list, dict))}
        paths["info"].write_text(json.dumps({"status": sim.task_status(), "privileged": facts},
                                            indent=2, default=_jsonable))
    finally:
        sim.close()
    return paths


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))
