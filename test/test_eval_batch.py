"""`more-ros eval --direct --batch N`: episodes in threads, their decisions decoded as one batch."""
import argparse
import threading

import numpy as np
import pytest
import torch

from more_ros.config import config_path
from more_ros.eval import runner
from more_ros.eval.direct import DecisionBatcher


class _EchoPolicy:
    """act_batch answers each image's first pixel; records the batches and the drafts it was given."""

    def __init__(self, fail_on: int | None = None):
        self.draft = None
        self.batches, self.drafts = [], []
        self.fail_on = fail_on

    def act_batch(self, images, texts):
        self.batches.append(list(texts))
        self.drafts.append(None if self.draft is None else self.draft.clone())
        if self.fail_on is not None and any(int(im[0, 0, 0]) == self.fail_on for im in images):
            raise ValueError("bad frame")
        values = torch.tensor([float(im[0, 0, 0]) for im in images])
        self.draft = values[:, None].repeat(1, 12).long()
        return values[:, None].repeat(1, 12).numpy()


def _ask(batcher, k, values, answers, errors):
    slot = batcher.slot(k)
    try:
        for v in values:
            image = np.full((2, 2, 3), v, dtype=np.uint8)
            answers.append((k, v, float(slot.act(image, f"slot {k}")[0])))
    except Exception as exc:
        errors.append(exc)
    finally:
        batcher.leave(k)


def _run(batcher, per_slot):
    answers, errors = [], []
    threads = [threading.Thread(target=_ask, args=(batcher, k, vs, answers, errors)) for k, vs in enumerate(per_slot)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert not any(t.is_alive() for t in threads), "a slot is still waiting: the batcher deadlocked"
    return answers, errors


def test_each_round_decodes_every_held_slot_once_and_answers_each_its_own():
    policy = _EchoPolicy()
    batcher = DecisionBatcher(policy, 3)
    answers, errors = _run(batcher, [[10, 11, 12, 13], [20, 21], [30, 31, 32]])  # slots leave at different times
    assert not errors
    assert sorted(answers) == sorted((k, v, float(v)) for k, vs in enumerate([[10, 11, 12, 13], [20, 21],
                                                                              [30, 31, 32]]) for v in vs)
    assert [len(b) for b in policy.batches] == [3, 3, 2, 1]  # rounds shrink as slots run out of episodes
    assert (batcher.rounds, batcher.decisions) == (4, 9)
    # each slot's guess is its own last bins, in the batch's slot order; no guess before every slot has one
    assert policy.drafts[0] is None
    assert policy.drafts[1][:, 0].tolist() == [10, 20, 30] and policy.drafts[3][:, 0].tolist() == [12]


def test_a_failed_decode_reaches_every_waiting_slot_and_nobody_hangs():
    batcher = DecisionBatcher(_EchoPolicy(fail_on=21), 2)
    answers, errors = _run(batcher, [[10, 11, 12], [20, 21, 22]])
    assert len(errors) == 2 and {type(e) for e in errors} <= {ValueError, RuntimeError}
    assert sorted(a[1] for a in answers) == [10, 20]


def _args(*extra):
    parser = argparse.ArgumentParser()
    runner.add_arguments(parser)
    return parser.parse_args(["--suite", str(config_path("suite_train.yaml")), "--direct", *extra])


@pytest.mark.slow
def test_batched_episodes_end_as_they_do_one_at_a_time(tmp_path):
    from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy

    torch.set_num_threads(1)
    policy = MorePolicy.from_checkpoint(DEFAULT_CHECKPOINT)
    episodes = [("go_to", 100_000), ("go_to", 100_001), ("go_avoid", 100_000)]
    alone = runner._run_episodes(_args(), policy, episodes, tmp_path, progress=False)
    together = runner._run_episodes(_args("--batch", "2"), policy, episodes, tmp_path, progress=False)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(together) == strip(alone)  # success, reason, deciding time, commands' compliance, in order
    assert [(r["task"], r["seed"]) for r in together] == episodes


def test_batch_needs_the_direct_mode(capsys):
    parser = argparse.ArgumentParser()
    runner.add_arguments(parser)
    assert runner.run(parser.parse_args(["--batch", "2", "--episodes", "1"])) == 2
    assert "--batch 2: needs --direct" in capsys.readouterr().err
