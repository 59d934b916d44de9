"""Recorded bag -> episodes of aligned 5 Hz frames (no dataset layout here).

Episode boundaries come from ``/task/status`` (JSON of ``sim.task_status()``):
an episode starts with a ``running`` status after a terminal one, or when the
task / seed / instruction changes, or when the status ``time_s`` goes back (a
reset); it ends at its first ``success`` or ``failure`` status (or, not
terminated, where the next one starts or the bag ends).

Frames are the camera images inside an episode, thinned to at most ``fps``
(the last image of a decided episode is always kept: the deciding frame).
Each frame pairs its image (time t) with

- ``action``: the latest ``/more/command`` stamped at or before t + half a
  frame period (the command computed from this image is published just after
  it; the next one comes a whole period later); on the last frame of a decided
  episode, at or before the deciding status + half a period (the policy's
  final command, T = 1 for an expert, may follow the last image),
- ``observation.state``: the latest joint state and odometry at or before t
  (schema.STATE_NAMES),
- ``instruction``: the latest ``/instruction`` at or before t in the episode,
  else the status's instruction.

Frames keep their measured times here; the dataset puts frame k at k / fps
(LeRobot's grid: the thinned frames are a period apart, the deciding frame
excepted) and keeps the deciding frame's measured time in the episode's
``last_frame_time_s`` (more_ros.data.lerobot).

The last frame of an episode has ``done``; if the episode succeeded its
reward is 1 (paper: sparse reward on success), every other reward 0.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from rosbags.highlevel import AnyReader

from more_ros import topics
from more_ros.data import schema

REQUIRED_TOPICS = dict(schema.RECORDED_TOPICS)
READ_TOPICS = {**REQUIRED_TOPICS, **schema.OPTIONAL_TOPICS}  # read when present
POLICIES_KEY = "more_ros.policies"  # bag custom_data: JSON {"task:seed": {"policy", "quality"}}
# "relabelled": a learner drove, the scripted expert labelled every frame (more-ros collect --dagger)
QUALITIES = ("expert", "suboptimal", "relabelled")


class BagError(ValueError):
    """A bag that cannot be converted; the message names the file and the problem."""

    def __init__(self, path, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = str(path), problem


@dataclass
class Recording:
    """A bag's messages, raw: topic -> (stamps_ns int64 array, list of CDR bytes)."""
    path: Path
    stamps: dict[str, np.ndarray]
    raw: dict[str, list[bytes]]
    custom_data: dict[str, str]
    message_count: int = 0
    # Splits that could not be read, as (file name, problem, start ns, end ns): the episodes that
    # overlap them are skipped, the rest of the bag is used.
    bad_splits: list[tuple[str, str, int, int]] = field(default_factory=list)


@dataclass
class Episode:
    source: str
    task: str
    seed: int
    instruction: str
    success: bool
    terminated: bool
    reason: str
    policy: str
    quality: str
    timestamps_s: np.ndarray  # (N,) measured, since the episode's first frame (the dataset: k / fps)
    images: list = field(repr=False)  # N uint8 (H, W, 3) arrays
    instructions: list[str] = field(repr=False)
    actions: np.ndarray = field(repr=False)  # (N, 12) float64
    states: np.ndarray = field(repr=False)  # (N, STATE_DIM) float32
    # (N, 12) float64: the commands executed where ``actions`` are another policy's labels (DAgger);
    # None when the bag has none for the episode (then ``actions`` were executed, unless relabelled)
    executed: np.ndarray | None = field(default=None, repr=False)

    @property
    def length(self) -> int:
        return len(self.images)


def read_bag(path: str | Path) -> Recording:
    """Read every message of a bag (rosbag2 directory or .mcap file) as raw bytes; check the schema.

    A bag folder whose metadata.yaml reads but one of whose splits does not (truncated, a flipped
    bit) is read split by split: the good ones are kept and the bad ones listed in
    ``Recording.bad_splits``. A broken metadata.yaml refuses the whole bag: it holds each
    episode's policy and quality, and guessing them would mislabel the data.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(path, "no such file or directory")
    splits = _split_spans(path) if path.is_dir() else None  # raises, naming metadata.yaml, if it is broken
    corrupt = _corrupt_splits(path, splits) if splits else {}
    if not corrupt:
        try:
            return _read([path], path)
        except BagError:
            if not splits:
                raise
    recordings, bad = [], []
    for name, start, end, _ in splits:
        try:
            if name in corrupt:
                raise BagError(path / name, corrupt[name])
            recordings.append(_read([path / name], path, check_missing=False))
        except BagError as split_err:
            bad.append((name, split_err.problem, start, end))
    if not bad:  # every split reads alone: the fault is elsewhere, report it as it was
        return _read([path], path)
    if not recordings:
        raise BagError(path, "no split readable: " + "; ".join(f"{n}: {problem}" for n, problem, _, _ in bad))
    return _merge(path, recordings, bad)


def _corrupt_splits(path: Path, splits) -> dict[str, str]:
    """Splits whose bytes differ from the sha256 metadata.yaml recorded for them (newer bags)."""
    out = {}
    for name, _, _, sha in splits:
        if sha is not None and (path / name).is_file():
            if hashlib.sha256((path / name).read_bytes()).hexdigest() != sha:
                out[name] = "sha256 differs from metadata.yaml's (the file changed after it was written)"
    return out


def _split_spans(path: Path) -> list[tuple[str, int, int, str | None]] | None:
    """(file, start ns, end ns, sha256 or None) of each split metadata.yaml lists; None if none."""
    meta_path = path / "metadata.yaml"
    if not meta_path.is_file():
        return None
    try:
        info = yaml.safe_load(meta_path.read_text())["rosbag2_bagfile_information"]
        hashes = json.loads((info.get("custom_data") or {}).get(schema.SPLIT_SHA256_KEY, "{}"))
        files = [(f["path"], int(f["starting_time"]["nanoseconds_since_epoch"]),
                  int(f["starting_time"]["nanoseconds_since_epoch"]) + int(f["duration"]["nanoseconds"]),
                  hashes.get(f["path"]))
                 for f in info.get("files") or []]
    except (yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise BagError(meta_path, f"unreadable metadata.yaml ({type(exc).__name__}: {str(exc)[:200]})") from None
    return files or None


def _merge(path: Path, recordings: list, bad: list) -> "Recording":
    stamps = {t: np.concatenate([r.stamps[t] for r in recordings] or [np.zeros(0, np.int64)])
              for t in READ_TOPICS}
    raw = {t: [m for r in recordings for m in r.raw[t]] for t in READ_TOPICS}
    custom: dict[str, str] = {}
    for r in recordings:
        custom.update(r.custom_data)
    merged = Recording(path, stamps, raw, custom, sum(r.message_count for r in recordings), bad)
    _sort_in_time(merged)
    return merged


def _sort_in_time(rec: "Recording") -> None:
    for topic in READ_TOPICS:  # stable time order per topic
        order = np.argsort(np.asarray(rec.stamps[topic], dtype=np.int64), kind="stable")
        rec.stamps[topic] = np.asarray(rec.stamps[topic], dtype=np.int64)[order]
        rec.raw[topic] = [rec.raw[topic][i] for i in order]


def _read(paths: list[Path], path: Path, check_missing: bool = True) -> "Recording":
    stamps: dict[str, list[int]] = {t: [] for t in READ_TOPICS}
    raw: dict[str, list[bytes]] = {t: [] for t in READ_TOPICS}
    try:
        with AnyReader(paths) as reader:
            wanted = []
            for conn in reader.connections:
                expected = READ_TOPICS.get(conn.topic)
                if expected is None:
                    continue  # extra topics are allowed and ignored
                if conn.msgtype != expected:
                    raise BagError(path, f"topic {conn.topic} has unknown message type {conn.msgtype!r}"
                                         f" (expected {expected})")
                wanted.append(conn)
            custom = {}
            for sub in getattr(reader, "readers", []):
                metadata = getattr(getattr(sub, "storage", None), "metadata", None)
                custom.update(getattr(metadata, "custom", None) or {})
            count = 0
            for conn, stamp, data in reader.messages(connections=wanted):
                stamps[conn.topic].append(stamp)
                raw[conn.topic].append(data)
                count += 1
    except BagError:
        raise
    except Exception as exc:  # rosbags raises many kinds on corrupt or truncated files
        raise BagError(path, f"unreadable bag ({type(exc).__name__}: {exc})") from None
    missing = [t for t in REQUIRED_TOPICS if not raw[t]]
    if missing and check_missing:
        raise BagError(path, f"missing topic(s) {', '.join(missing)} (no messages)")
    rec = Recording(path, {t: np.asarray(v, dtype=np.int64) for t, v in stamps.items()}, raw, custom, count)
    _sort_in_time(rec)
    return rec


@dataclass
class _Span:
    start_ns: int
    end_ns: int
    status: dict
    final: dict
    terminated: bool = False


def episode_spans(rec: Recording) -> list[_Span]:
    """Cut the status stream into episodes (see the module docstring)."""
    spans: list[_Span] = []
    current: _Span | None = None
    last_time_s = None
    for stamp, data in zip(rec.stamps[topics.TASK_STATUS], rec.raw[topics.TASK_STATUS]):
        try:
            status = schema.status_dict(schema.deserialize(data, REQUIRED_TOPICS[topics.TASK_STATUS]))
        except Exception as exc:
            raise BagError(rec.path, f"bad /task/status message at {stamp} ns: {exc}") from None
        time_s = status.get("time_s")
        went_back = last_time_s is not None and time_s is not None and time_s < last_time_s
        last_time_s = time_s
        if not status.get("task"):
            continue  # flat arena, no episode
        key = (status.get("task"), status.get("seed"), status.get("instruction"))
        if status["phase"] == "running":
            if current is None or current.terminated or went_back or key != _key(current.status):
                if current is not None and not current.terminated:
                    current.end_ns = int(stamp) - 1
                current = _Span(int(stamp), int(stamp), status, status)
                spans.append(current)
            else:
                current.end_ns = int(stamp)
        elif current is not None and not current.terminated and key == _key(current.status):
            current.end_ns, current.final, current.terminated = int(stamp), status, True
    if current is not None and not current.terminated:
        current.end_ns = int(rec.stamps[topics.CAMERA_IMAGE][-1])
    return spans


def _key(status: dict):
    return status.get("task"), status.get("seed"), status.get("instruction")


def _latest(stamps: np.ndarray, t: int, lo: int) -> int | None:
    """Index of the last stamp <= t that is >= lo, or None."""
    i = int(np.searchsorted(stamps, t, side="right")) - 1
    return i if i >= 0 and stamps[i] >= lo else None


def _policies(rec: Recording) -> dict:
    text = rec.custom_data.get(POLICIES_KEY)
    if not text:
        return {}
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise BagError(rec.path, f"custom_data {POLICIES_KEY} is not JSON: {exc}") from None


def episodes(rec: Recording, fps: float = 5.0, default_quality: str = "expert",
             errors: list[BagError] | None = None):
    """Yield the bag's Episodes; empty ones are reported to ``errors`` (or raised) and skipped."""
    spans = episode_spans(rec)
    if not spans:
        raise BagError(rec.path, "no episode: /task/status never reports a task")
    policies = _policies(rec)
    img_t, cmd_t = rec.stamps[topics.CAMERA_IMAGE], rec.stamps[topics.COMMAND]
    exec_t = rec.stamps.get(topics.COMMAND_EXECUTED, np.zeros(0, np.int64))
    js_t, odom_t = rec.stamps[topics.JOINT_STATES], rec.stamps[topics.ODOM]
    ins_t = rec.stamps[topics.INSTRUCTION]
    period_ns = int(1e9 / fps)
    types = READ_TOPICS
    for n, span in enumerate(spans):
        lost = [name for name, _, start, end in rec.bad_splits if start <= span.end_ns and span.start_ns <= end]
        if lost:  # part of this episode was in a split that could not be read: never half an episode
            err = BagError(rec.path / lost[0], f"episode {span.status.get('task')} seed {span.status.get('seed')} "
                                               "skipped: it lies in this unreadable split")
            if errors is None:
                raise err
            errors.append(err)
            continue
        next_start = spans[n + 1].start_ns if n + 1 < len(spans) else np.iinfo(np.int64).max
        first = int(np.searchsorted(img_t, span.start_ns, side="left"))
        stop = int(np.searchsorted(img_t, span.end_ns, side="right"))
        chosen, last_kept = [], None
        for i in range(first, stop):  # thin to at most fps, tolerating stamp jitter
            if last_kept is None or img_t[i] - last_kept >= 0.75 * period_ns:
                chosen.append(i)
                last_kept = img_t[i]
        if span.terminated and stop > first and chosen[-1] != stop - 1:
            chosen.append(stop - 1)  # the deciding frame stays, however soon after the last one
        frames = []
        for i in chosen:
            t = int(img_t[i])
            horizon = t + period_ns // 2
            if span.terminated and i == chosen[-1]:  # the policy's last word on the deciding state
                horizon = min(max(horizon, span.end_ns + period_ns // 2), next_start - 1)
            c = _latest(cmd_t, horizon, span.start_ns)
            j = _latest(js_t, t, span.start_ns)
            o = _latest(odom_t, t, span.start_ns)
            if c is None or j is None or o is None:
                continue  # before the first command / state of the episode
            frames.append((i, c, j, o, _latest(ins_t, t, span.start_ns),
                           _latest(exec_t, horizon, span.start_ns) if len(exec_t) else None))
        label = f"episode {span.status.get('task')} seed {span.status.get('seed')} at {span.start_ns} ns"
        if not frames:
            err = BagError(rec.path, f"empty {label}: no frame with image, command and state")
            if errors is None:
                raise err
            errors.append(err)
            continue
        try:
            images = [schema.image_array(schema.deserialize(rec.raw[topics.CAMERA_IMAGE][i],
                                                            types[topics.CAMERA_IMAGE])) for i, *_ in frames]
            actions = np.stack([schema.command_array(schema.deserialize(rec.raw[topics.COMMAND][c],
                                                                        types[topics.COMMAND]))
                                for _, c, *_ in frames])
            executed = None  # all or nothing: a transition needs the executed command of every frame
            if all(f[5] is not None for f in frames):
                executed = np.stack([schema.command_array(schema.deserialize(
                    rec.raw[topics.COMMAND_EXECUTED][f[5]], types[topics.COMMAND_EXECUTED])) for f in frames])
            states = np.stack([schema.state_vector(
                schema.deserialize(rec.raw[topics.JOINT_STATES][j], types[topics.JOINT_STATES]),
                schema.deserialize(rec.raw[topics.ODOM][o], types[topics.ODOM])) for _, _, j, o, *_ in frames])
            instructions = [
                schema.deserialize(rec.raw[topics.INSTRUCTION][k], types[topics.INSTRUCTION]).data
                if k is not None else str(span.status.get("instruction", "")) for *_, k, _ in frames]
        except Exception as exc:
            err = BagError(rec.path, f"{label}: bad message ({type(exc).__name__}: {exc})")
            if errors is None:
                raise err from None
            errors.append(err)
            continue
        key = f"{span.status.get('task')}:{span.status.get('seed')}"
        label_info = policies.get(key, {})
        quality = label_info.get("quality", default_quality)
        if quality not in QUALITIES:
            quality = default_quality
        t0 = img_t[frames[0][0]]
        yield Episode(
            source=rec.path.name, task=str(span.status.get("task")), seed=int(span.status.get("seed") or 0),
            instruction=str(span.status.get("instruction", "")),
            success=bool(span.terminated and span.final.get("phase") == "success"),
            terminated=span.terminated, reason=str(span.final.get("reason", "")),
            policy=str(label_info.get("policy", "unknown")), quality=quality,
            timestamps_s=np.array([(img_t[i] - t0) / 1e9 for i, *_ in frames]),
            images=images, instructions=instructions, actions=actions, states=states, executed=executed)
