"""Pictures people would rather look at than read: episode videos, trajectory plots, success bars."""
from __future__ import annotations

import os
import textwrap
from pathlib import Path

import numpy as np


CAMERA_HZ = 5.0  # sim_node's image rate: the video rate of camera frames alone
FOLLOW_HZ = 25.0  # the follow view's rate (graph_episode renders it): fast enough to show a gait


def episode_video(outcome, path: str | Path) -> Path:
    """An episode's video: camera frames beside the follow view where recorded (at FOLLOW_HZ), else alone."""
    frames = beside(outcome.frames, outcome.follow_frames)
    return write_video(frames, path, fps=FOLLOW_HZ if outcome.follow_frames else CAMERA_HZ)


def write_video(frames: list[np.ndarray], path: str | Path, fps: float = CAMERA_HZ) -> Path:
    """Camera frames (uint8 HxWx3) -> an H.264 mp4 (imageio + PyAV)."""
    import imageio.v3 as iio  # heavy (and PyAV behind it): only the video needs it

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = [_even(f) for f in frames]
    iio.imwrite(path, np.stack(frames), fps=fps, codec="libx264", plugin="pyav")
    return path


def beside(camera: list[np.ndarray], follow: list[tuple[int, np.ndarray]]) -> list[np.ndarray]:
    """Video frames: at each follow view (camera frame index, view), that camera frame scaled up
    by whole pixels to the view's height, left of the view.

    Without follow views (``eval --direct``), the camera frames as they are.
    """
    if not follow:
        return list(camera)
    out = []
    for index, side in follow:
        cam = camera[index]
        k = max(1, side.shape[0] // cam.shape[0])
        big = cam.repeat(k, axis=0).repeat(k, axis=1)
        height = max(big.shape[0], side.shape[0])
        out.append(np.concatenate([_pad_to(big, height), _pad_to(side, height)], axis=1))
    return out


def _pad_to(frame: np.ndarray, height: int) -> np.ndarray:
    return np.pad(frame, ((0, height - frame.shape[0]), (0, 0), (0, 0)))


def _even(frame: np.ndarray) -> np.ndarray:
    """H.264 wants even sides: pad by one row / column where needed."""
    h, w = frame.shape[:2]
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def plot_trajectory(topdown: np.ndarray, extent: tuple[float, float, float, float], trajectory, path: str | Path,
                    title: str = "") -> Path:
    """The base's (t, x, y) path over a top-down render covering ``extent`` = (x0, x1, y0, y1) metres."""
    import matplotlib  # heavy: only the plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after use("Agg"): no display needed

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 6 * topdown.shape[0] / topdown.shape[1]))
    ax.imshow(topdown, extent=extent, origin="upper")
    if len(trajectory):
        xy = np.asarray(trajectory, dtype=float)[:, 1:3]
        ax.plot(xy[:, 0], xy[:, 1], color="magenta", linewidth=2, label="base path")
        ax.plot(*xy[0], "o", color="white", markeredgecolor="black", label="start")
        ax.plot(*xy[-1], "*", color="magenta", markersize=14, markeredgecolor="black", label="end")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(textwrap.fill(title, 70), fontsize=9)  # an instruction and a failure's description: long
    return save_figure(fig, path)


def plot_success(tasks: dict[str, dict], path: str | Path, title: str) -> Path:
    """Bars per task: success rate (the paper's Table I as a picture), gait and speed compliance;
    beside them, how each task's episodes ended (successes, then the failures by kind)."""
    import matplotlib  # heavy: only the plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after use("Agg"): no display needed

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(tasks)
    series = (("success_rate", "success", "tab:blue"), ("gait_compliance", "gait compliance", "tab:green"),
              ("speed_compliance", "speed compliance", "tab:orange"))
    fig, (ax, ends) = plt.subplots(1, 2, figsize=(14, 3.5), gridspec_kw={"width_ratios": [8, 4]})
    _plot_endings(ends, tasks, names)
    width = 0.8 / len(series)
    for k, (key, label, colour) in enumerate(series):
        values = [tasks[n].get(key) for n in names]
        xs = [i + (k - 1) * width for i in range(len(names))]
        bars = ax.bar(xs, [v or 0.0 for v in values], width, color=colour, label=label)
        for bar, v in zip(bars, values):
            ax.text(bar.get_x() + bar.get_width() / 2, (v or 0.0) + 0.02, "-" if v is None else f"{v:.2f}",
                    ha="center", fontsize=6)
    ax.set_xticks(range(len(names)), names)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_ylim(0, 1.15)
    ax.set_ylabel("rate")
    ax.set_title(title, fontsize=9)
    return save_figure(fig, path)


def _plot_endings(ax, tasks: dict[str, dict], names: list[str]) -> None:
    """Stacked horizontal bars per task: successes, then each kind of failure (eval.ending)."""
    kinds = list(dict.fromkeys(k for n in names for k in tasks[n].get("failures", {})))
    palette = ["tab:red", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:gray", "tab:olive",
               "tab:cyan", "gold", "black"]
    left = [0] * len(names)
    for label, colour in [("success", "tab:blue")] + list(zip(kinds, palette * (1 + len(kinds) // len(palette)))):
        counts = [tasks[n].get("successes", 0) if label == "success" else tasks[n].get("failures", {}).get(label, 0)
                  for n in names]
        ax.barh(range(len(names)), counts, left=left, color=colour, label=label)
        left = [a + b for a, b in zip(left, counts)]
    ax.set_yticks(range(len(names)), names, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("episodes")
    ax.set_title("how the episodes ended", fontsize=9)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))


def save_figure(fig, path, dpi: int = 100) -> Path:
    """Write ``fig`` to ``path`` whole or not at all (a temporary file, then a rename)."""
    import matplotlib.pyplot as plt  # heavy: loaded (on Agg) by the plot that made ``fig``

    path = Path(path)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    os.replace(tmp, path)
    return path
