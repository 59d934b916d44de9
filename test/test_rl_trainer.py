"""Trainer: learns on synthetic data, resumes after a kill, runs under torchrun (DDP, gloo)."""
import argparse
import importlib.util
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from more_ros.config import config_path
from more_ros.data.convert import convert
from more_ros.data.dataset import MoreDataset
from more_ros.data.synthetic_bags import write_synthetic_bag
from more_ros.model import checkpoint as ckpt
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.policy import MorePolicy
from more_ros.model.tokens import patchify
from more_ros.rl import trainer as trainer_module
from more_ros.rl.losses import advantage_weighted_imitation_loss, critic_advantages
from more_ros.rl.synthetic_dataset import SyntheticDataset
from more_ros import command as cmd
from more_ros.rl.trainer import StepBatches, TrainConfig, Trainer, collate, gait_weights, training_indices

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(hidden_size=64, num_layers=2, num_heads=2, intermediate_size=256, max_text_tokens=32)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def converted(tmp_path, episodes: int, frames: int):
    """A dataset converted from a synthetic recorded-schema bag of ``episodes`` x ``frames``."""
    bag = write_synthetic_bag(tmp_path / "bag", num_episodes=episodes, frames_per_episode=frames)
    convert([bag], tmp_path / "ds", workers=1, progress=False)
    return tmp_path / "ds"


def _config(**kw):
    base = dict(batch_size=8, steps=30, lr=2e-3, checkpoint_every=1000, log_every=5, seed=1)
    return TrainConfig(**{**base, **kw})


def test_synthetic_items_follow_the_dataset_contract():
    ds = SyntheticDataset(20, seed=0)
    item = ds[4]
    assert item["image"].dtype == torch.uint8 and item["image"].shape == (120, 120, 3)
    assert item["next_image"].shape == (120, 120, 3) and isinstance(item["instruction"], str)
    assert item["action"].dtype == torch.float32 and item["action"].shape == (12,)
    assert item["action_tokens"].dtype == torch.int64 and item["action_tokens"].shape == (12,)
    assert bool(item["done"]) and int(item["steps_to_end"]) == 0 and item["quality"] in ("expert", "suboptimal")
    assert float(item["reward"]) == (1.0 if bool(item["success"]) else 0.0)
    assert not bool(ds[0]["done"]) and float(ds[0]["reward"]) == 0.0 and int(ds[0]["steps_to_end"]) == 4
    assert all(ds.qualities[i] == "expert" for i in training_indices(ds, "expert", "rl"))


def test_relabelled_frames_train_rl_only_with_their_executed_command():
    class Frames:
        qualities = ["expert", "suboptimal", "relabelled", "expert"]

        def __len__(self):
            return 4
    assert training_indices(Frames(), "expert", "il") == [0, 2, 3]
    assert training_indices(Frames(), "all", "il") == [0, 1, 2, 3]
    assert training_indices(Frames(), "expert", "rl") == [0, 3]  # executed command unknown: no transition
    assert training_indices(Frames(), "all", "rl") == [0, 1, 3]
    recorded = Frames()
    recorded.executed_known = [True] * 4
    assert training_indices(recorded, "all", "rl") == [0, 1, 2, 3]


def test_the_success_filter_keeps_the_episodes_that_reached_their_goal_whoever_drove():
    class Frames:
        qualities = ["expert", "suboptimal", "suboptimal", "relabelled", "unknown"]
        successes = [True, True, False, False, True]
        executed_known = [True] * 5

        def __len__(self):
            return 5
    assert training_indices(Frames(), "success", "il") == [0, 1]  # an unknown source: no filter keeps it
    assert training_indices(Frames(), "success", "rl") == [0, 1]
    ds = SyntheticDataset(20, seed=0)
    kept = training_indices(ds, "success", "il")
    assert kept and all(bool(ds[i]["success"]) for i in kept)
    assert {i for i in range(len(ds)) if bool(ds[i]["success"])} == set(kept)
    with pytest.raises(ValueError, match="data_filter 'good'"):
        TrainConfig(data_filter="good")


def test_gait_balance_draws_every_gait_equally_often(monkeypatch):
    class Frames:  # six trotting frames, two pacing: trot, trot, trot, pace, twice
        action_tokens = np.stack([cmd.encode(cmd.make_command(g)) for g in ["trot"] * 3 + ["pace"]] * 2)
    indices = list(range(8))
    assert gait_weights(Frames(), indices, 0.0) is None
    w = gait_weights(Frames(), indices, 1.0)
    assert np.allclose(w[[0, 1, 2, 4, 5, 6]], 1 / 12) and np.allclose(w[[3, 7]], 1 / 4)
    half = gait_weights(Frames(), indices, 0.5)  # n ** -0.5: 6 trot frames weigh sqrt(6), 2 pace sqrt(2)
    assert np.isclose(half[[3, 7]].sum() / half.sum(), np.sqrt(2) / (np.sqrt(2) + np.sqrt(6)))

    monkeypatch.setattr(trainer_module, "collate", lambda items, image_size: {"item": np.asarray(items)})
    batches = [StepBatches(range(8), indices, seed=3, batch_size=4000, world=1, rank=0, image_size=120, weights=w)
               for _ in range(2)]
    drawn = batches[0][7]["item"]
    assert (drawn == batches[1][7]["item"]).all()  # a function of the step
    assert (batches[0][7]["index"].numpy() == drawn).all()  # each item's frame number (item i is i here)
    assert abs(np.isin(drawn, [3, 7]).mean() - 0.5) < 0.05  # the two pacing frames: half of the draws
    with pytest.raises(ValueError, match="gait_balance"):
        TrainConfig(gait_balance=1.5)


@pytest.mark.parametrize("objective,variant,drop", [("rl", "more", 0.8), ("il", "dense", 0.95)])
def test_short_synthetic_run_lowers_the_loss(tmp_path, objective, variant, drop):
    cfg = _config(objective=objective, variant=variant, steps=25, lr=5e-3)
    trainer = Trainer(cfg, SyntheticDataset(200, seed=0), tmp_path, ModelConfig(variant=variant, **TINY),
                      progress=False)
    history = trainer.fit()
    first = sum(h["loss"] for h in history[:3]) / 3
    last = sum(h["loss"] for h in history[-3:]) / 3
    assert last < drop * first, (first, last)
    assert (tmp_path / "metrics.csv").is_file() and any((tmp_path / "tensorboard").iterdir())
    policy = MorePolicy.from_checkpoint(tmp_path / "model.safetensors")
    assert policy.act(SyntheticDataset(5)[0]["image"].numpy(), "go to the red cube").shape == (12,)


class Killed(Exception):
    pass


@pytest.mark.parametrize("word_noise, rephrase", [(0.0, 0.0), (0.3, 0.5)])
def test_killed_run_resumes_from_its_checkpoint(tmp_path, word_noise, rephrase):
    data = SyntheticDataset(100, seed=2)
    cfg = _config(steps=6, checkpoint_every=3, log_every=1, batch_size=4, unseen_word_replace=word_noise,
                  unseen_word_insert=word_noise, rephrase=rephrase, filler_words=word_noise)
    model_cfg = ModelConfig(**TINY)
    straight = Trainer(cfg, data, tmp_path / "straight", model_cfg, progress=False).fit()

    def kill_at_4(trainer, metrics):
        if trainer.step == 4:
            raise Killed()
    with pytest.raises(Killed):
        Trainer(cfg, data, tmp_path / "killed", model_cfg, progress=False).fit(on_step=kill_at_4)
    assert not (tmp_path / "killed" / "model.safetensors").exists()
    resumed = Trainer(cfg, data, tmp_path / "killed", model_cfg, progress=False)
    assert resumed.step == 3 and resumed.resumed_from.name == "step_0000003.safetensors"
    rest = resumed.fit()
    assert [h["step"] for h in rest] == [4, 5, 6]
    for a, b in zip(straight[3:], rest):
        assert a["loss"] == pytest.approx(b["loss"], rel=1e-5, abs=1e-7)
    rows = (tmp_path / "killed" / "metrics.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == [1, 2, 3, 4, 5, 6]
    a = MorePolicy.from_checkpoint(tmp_path / "straight" / "model.safetensors").model.trainable_state()
    b = MorePolicy.from_checkpoint(tmp_path / "killed" / "model.safetensors").model.trainable_state()
    assert all(torch.allclose(a[n], b[n], atol=1e-6) for n in a)


def test_refuses_to_resume_a_different_model(tmp_path):
    data = SyntheticDataset(40, seed=0)
    cfg = _config(steps=1, checkpoint_every=1, batch_size=2)
    Trainer(cfg, data, tmp_path, ModelConfig(**TINY), progress=False).fit()
    with pytest.raises(ValueError, match="cannot resume"):
        Trainer(cfg, data, tmp_path, ModelConfig(**{**TINY, "lora_rank": 4}), progress=False)


def test_cosine_schedule_warms_up_then_decays_to_min_lr():
    cfg = _config(steps=110, lr=1e-3, lr_schedule="cosine", warmup_steps=10, min_lr=1e-4)
    assert cfg.lr_at(0) == pytest.approx(1e-4) and cfg.lr_at(9) == pytest.approx(1e-3)
    assert cfg.lr_at(10) == pytest.approx(1e-3) and cfg.lr_at(60) == pytest.approx(5.5e-4)
    assert cfg.lr_at(110) == pytest.approx(1e-4)
    assert _config(lr=1e-3).lr_at(50) == 1e-3
    with pytest.raises(ValueError, match="lr_schedule"):
        _config(lr_schedule="step")


def test_init_from_starts_a_fresh_run_at_another_runs_weights(tmp_path):
    data = SyntheticDataset(40, seed=0)
    model_cfg = ModelConfig(**TINY)
    Trainer(_config(steps=3), data, tmp_path / "first", model_cfg, progress=False).fit()
    first = tmp_path / "first" / "model.safetensors"
    second = Trainer(_config(steps=2, init_from=str(first)), data, tmp_path / "second", model_cfg, progress=False)
    assert second.step == 0 and second.initialised_from == first
    start = MorePolicy.from_checkpoint(first).model.trainable_state()
    mine = second.model.trainable_state()
    assert all(torch.equal(start[n], mine[n]) for n in start)
    assert all(torch.equal(start[n], second.target[n]) for n in start)
    with pytest.raises(ValueError, match="cannot initialise"):
        Trainer(_config(init_from=str(first)), data, tmp_path / "third", ModelConfig(**{**TINY, "lora_rank": 4}),
                progress=False)


def test_unseen_word_noise_probabilities_are_checked():
    with pytest.raises(ValueError, match="unseen_word_replace"):
        TrainConfig(unseen_word_replace=1.0)
    with pytest.raises(ValueError, match="unseen_word_insert"):
        TrainConfig(unseen_word_insert=-0.1)
    with pytest.raises(ValueError, match="rephrase"):
        TrainConfig(rephrase=1.5)


def test_ablation_configs():
    expected = {"train_more.yaml": ("more", "rl", "all"), "train_wo_rl.yaml": ("more", "il", "expert"),
                "train_wo_moe.yaml": ("dense", "rl", "all"), "train_wo_suboptimal.yaml": ("more", "rl", "expert"),
                "train_quart_like.yaml": ("full", "il", "expert")}
    for name, (variant, objective, data_filter) in expected.items():
        cfg = TrainConfig.from_yaml(config_path(name))
        assert (cfg.variant, cfg.objective, cfg.data_filter) == (variant, objective, data_filter), name
        assert cfg.beta == 0.002 and cfg.model().variant == variant
    paper = TrainConfig.from_yaml(config_path("train_base.yaml"))
    assert (paper.alpha, paper.bc_weight, paper.truncation_bootstrap) == (0.5, 0.0, False)  # the paper's values
    rows = [TrainConfig.from_yaml(config_path(n)) for n in ("train_more.yaml", "train_wo_moe.yaml",
                                                            "train_wo_suboptimal.yaml")]
    assert {(c.alpha, c.bc_weight, c.truncation_bootstrap) for c in rows} == {(255.0, 1.0, True)}
    assert TrainConfig.from_yaml(config_path("train_more_pure.yaml")).objective_name() == "offline RL (MoRE)"
    assert "MoRE + BC" in rows[0].objective_name()


@pytest.mark.slow
def test_ddp_two_processes_with_torchrun(tmp_path):
    """2 gloo processes x batch 2 == 1 process x batch 4 (same draws; beta 0 and bc_weight 0: every loss
    term is then a mean over the batch; the added cross-entropy is a mean over a process's expert frames)."""
    model_yaml = tmp_path / "model_tiny.yaml"
    model_yaml.write_text("more_model:\n  ros__parameters:\n"
                          + "".join(f"    {k}: {v}\n" for k, v in TINY.items()))
    train_yaml = tmp_path / "train_tiny.yaml"
    train_yaml.write_text(f"base: {config_path('train_more.yaml')}\nmore_train:\n  ros__parameters:\n"
                          f"    model_config: {model_yaml}\n    beta: 0.0\n    bc_weight: 0.0\n")
    out = tmp_path / "run"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
         "-m", "more_ros.rl.trainer", "--config", str(train_yaml), "--synthetic", "40", "--out", str(out),
         "--steps", "2", "--batch-size", "2", "--threads", "1", "--no-progress"],
        capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["world_size"] == 2 and summary["step"] == 2
    assert Path(out / "checkpoints" / "step_0000002.safetensors").is_file()

    cfg = TrainConfig.from_yaml(train_yaml, steps=2, batch_size=4)
    single = Trainer(cfg, SyntheticDataset(40, seed=0), tmp_path / "single", cfg.model(), progress=False)
    single.fit()
    ddp = MorePolicy.from_checkpoint(out / "model.safetensors").model.trainable_state()
    for name, p in single.model.trainable_state().items():
        assert torch.allclose(p, ddp[name], atol=1e-5), name


def test_trains_from_a_converted_dataset(tmp_path):
    """Recorded-schema bags -> bag2dataset -> MoreDataset -> two training steps."""
    data = MoreDataset(converted(tmp_path, episodes=2, frames=4), image_size=120)
    cfg = _config(steps=2, batch_size=2, checkpoint_every=2)
    history = Trainer(cfg, data, tmp_path / "run", ModelConfig(**TINY), progress=False).fit()
    assert [h["step"] for h in history] == [1, 2] and all(h["loss"] > 0 for h in history)
    assert (tmp_path / "run" / "model.safetensors").is_file()


def test_dataloader_workers_train_exactly_as_the_training_thread_and_resume(tmp_path):
    """data_workers builds the same batches ahead: the same losses and weights, killed and resumed too."""
    data = MoreDataset(converted(tmp_path, episodes=3, frames=5), image_size=120)
    model_cfg = ModelConfig(**TINY)
    cfg = _config(steps=5, batch_size=3, checkpoint_every=2, log_every=1)
    inline = Trainer(cfg, data, tmp_path / "inline", model_cfg, progress=False).fit()
    workers = replace(cfg, data_workers=2)

    def kill_at_3(trainer, metrics):
        if trainer.step == 3:
            raise Killed()
    with pytest.raises(Killed):
        Trainer(workers, data, tmp_path / "workers", model_cfg, progress=False).fit(on_step=kill_at_3)
    resumed = Trainer(workers, data, tmp_path / "workers", model_cfg, progress=False)
    assert resumed.step == 2
    rest = resumed.fit()
    assert [h["step"] for h in rest] == [3, 4, 5]
    assert [h["loss"] for h in rest] == [h["loss"] for h in inline[2:]]  # bit-identical
    a = MorePolicy.from_checkpoint(tmp_path / "inline" / "model.safetensors").model.trainable_state()
    b = MorePolicy.from_checkpoint(tmp_path / "workers" / "model.safetensors").model.trainable_state()
    assert all(torch.equal(a[n], b[n]) for n in a)


@pytest.mark.parametrize("objective", ["il", "rl"])
def test_workers_match_the_glyph_features_ahead_with_the_same_losses(tmp_path, objective, monkeypatch):
    """With glyph affinity on, batches built by a worker with a core of its own carry every letter's
    scores (the next frame's too, for the RL objective), which the step reads for the letter its
    instruction names: the losses of the step's own matching. A worker without a core of its own
    leaves the matching to the step."""
    convert([ROOT / "bags" / "sample"], tmp_path / "ds", workers=1, progress=False)
    data = MoreDataset(tmp_path / "ds", image_size=120, next_image=objective == "rl")  # a Distinguish episode
    model_cfg = ModelConfig(**TINY, glyph_affinity=True)
    cfg = _config(objective=objective, steps=3, batch_size=3, log_every=1, rephrase=0.5)
    inline = Trainer(cfg, data, tmp_path / "inline", model_cfg, progress=False)
    monkeypatch.setattr(trainer_module, "_usable_cores", lambda: 1)  # one thread (the fixture) on one core
    assert "letter_table" not in next(Trainer(replace(cfg, data_workers=1), data, tmp_path / "shared", model_cfg,
                                              progress=False).batches())
    monkeypatch.setattr(trainer_module, "_usable_cores", lambda: 2)
    ahead = Trainer(replace(cfg, data_workers=1), data, tmp_path / "ahead", model_cfg, progress=False)
    batch = next(ahead.batches())
    assert batch["letter_table"].shape == (3, 26, model_cfg.num_patches)
    assert ("next_letter_table" in batch) == (objective == "rl")
    assert "letter_table" not in inline.batch(0)
    assert any(inline.model.names_letter(inline.model.layout.prefix_ids([t])) for t in batch["instruction"])
    blank = {**batch, "letter_table": torch.zeros_like(batch["letter_table"])}  # the step does read it
    losses = [{k: float(v.detach()) for k, v in t.losses(b).items()}
              for t, b in ((inline, inline.batch(0)), (ahead, batch), (ahead, blank))]
    assert losses[0].keys() == losses[1].keys()
    assert all(losses[0][k] == pytest.approx(losses[1][k], rel=1e-5, abs=1e-6) for k in losses[0])
    assert losses[2]["loss"] != pytest.approx(losses[1]["loss"], rel=1e-5)


def test_imitation_never_decodes_the_next_frame(tmp_path):
    root = converted(tmp_path, episodes=1, frames=4)
    both, one = MoreDataset(root), MoreDataset(root, next_image=False)
    assert not torch.equal(both[0]["next_image"], both[0]["image"])
    assert torch.equal(one[0]["next_image"], one[0]["image"]) and torch.equal(one[0]["image"], both[0]["image"])


def test_init_from_an_ungrounded_run_adds_colour_grounding_without_changing_its_actions(tmp_path):
    data = SyntheticDataset(40, seed=0)
    Trainer(_config(steps=3), data, tmp_path / "first", ModelConfig(**TINY), progress=False).fit()
    first = MorePolicy.from_checkpoint(tmp_path / "first" / "model.safetensors").model.eval()
    grounded_cfg = ModelConfig(**TINY, colour_grounding=True)
    run = Trainer(_config(steps=2, init_from=str(tmp_path / "first" / "model.safetensors")), data,
                  tmp_path / "second", grounded_cfg, progress=False)
    grounded = run.model.eval()
    patches = patchify(collate([data[0]], grounded_cfg.image_size)["image"], grounded_cfg.patch_size)
    for colour, same in (("red", True), ("yellow", True), ("pink", False)):
        prefix = grounded.layout.prefix_ids([f"go to the {colour} ball quickly with a trotting gait"])
        with torch.no_grad():
            before, after = first(patches, prefix), grounded(patches, prefix)
        # fitted exactly on the four colours the source learnt; an unseen one now follows its sRGB
        assert torch.allclose(before, after, atol=1e-4) == same, colour
    assert run.target["colour_map.weight"].shape == (TINY["hidden_size"], 3)
    run.fit()
    with pytest.raises(ValueError, match="cannot initialise"):  # the other way round is refused
        Trainer(_config(init_from=str(tmp_path / "second" / "model.safetensors")), data, tmp_path / "third",
                ModelConfig(**TINY), progress=False)


def test_init_from_adds_patch_positions_and_glyph_affinity(tmp_path):
    data = SyntheticDataset(40, seed=0)
    grounded = ModelConfig(**TINY, colour_grounding=True)
    Trainer(_config(steps=3), data, tmp_path / "first", grounded, progress=False).fit()
    first = MorePolicy.from_checkpoint(tmp_path / "first" / "model.safetensors").model.eval()
    assert _config(colour_grounding=True, glyph_affinity=True).model().glyph_affinity  # the override
    cfg = _config(steps=2, init_from=str(tmp_path / "first" / "model.safetensors"))
    placed = Trainer(cfg, data, tmp_path / "second", replace(grounded, patch_positions=True), progress=False)
    patches = patchify(collate([data[0]], grounded.image_size)["image"], grounded.patch_size)
    prefix = first.layout.prefix_ids(["go to the red ball quickly with a trotting gait"])
    with torch.no_grad():  # positions start at zero: the same actions
        assert torch.allclose(first(patches, prefix), placed.model.eval()(patches, prefix), atol=1e-5)
    run = Trainer(cfg, data, tmp_path / "third", replace(grounded, glyph_affinity=True),
                  progress=False)
    with torch.no_grad():  # the trained weights are the source's; only the new parts are fresh
        assert torch.equal(run.model.colour_map.weight, first.colour_map.weight)
    run.fit()
    trained = MorePolicy.from_checkpoint(tmp_path / "third" / "model.safetensors").model
    assert trained.cfg.glyph_affinity and trained.glyph_affinity is not None


def test_time_limit_ends_are_marked_truncated(tmp_path):
    """Synthetic episodes alternate success and a time-limit failure: only the failure's last frame
    is truncated (the sim's reason "time limit ..."), the success's is terminal."""
    data = MoreDataset(converted(tmp_path, episodes=2, frames=3))
    items = [data[i] for i in range(len(data))]
    assert [bool(it["done"]) for it in items] == [False, False, True] * 2
    assert [bool(it["truncated"]) for it in items] == [False] * 5 + [True]
    assert [bool(it["success"]) for it in items] == [True] * 3 + [False] * 3


def test_n_step_items_look_n_frames_ahead_within_their_episode(tmp_path):
    data = MoreDataset(converted(tmp_path, episodes=2, frames=5), n_step=3)  # a success, then a time limit
    ahead = [min(3, 4 - f) for f in range(5)] * 2
    for i, a in enumerate(ahead):
        item = data[i]
        assert torch.equal(item["next_image"], torch.from_numpy(data.image(i + a).copy())), i
        assert float(item["last_reward"]) == (1.0 if i < 5 else 0.0)
        assert bool(item["episode_truncated"]) == (i >= 5)
    assert [bool(data[i]["truncated"]) for i in range(10)] == [False] * 9 + [True]
    one_step = MoreDataset(data.root)
    following = [min(i + 1, 4 if i < 5 else 9) for i in range(10)]  # the next frame, or the last itself
    assert all(torch.equal(one_step[i]["next_image"], torch.from_numpy(data.image(j).copy()))
               for i, j in enumerate(following))
    assert all(torch.equal(one_step[i]["next_executed_tokens"], one_step[j]["executed_tokens"])
               for i, j in enumerate(following))
    with pytest.raises(ValueError, match="n_step must be at least 1"):
        MoreDataset(data.root, n_step=0)


def test_n_step_rl_training_steps(tmp_path):
    data = SyntheticDataset(100, seed=1, n_step=4)
    cfg = _config(steps=3, objective="rl", truncation_bootstrap=True, n_step=4)
    history = Trainer(cfg, data, tmp_path / "run", ModelConfig(**TINY), progress=False).fit()
    assert len(history) == 3 and all(np.isfinite(h["loss"]) for h in history)


def test_sarsa_backups_train_on_the_later_frames_logged_bins(tmp_path):
    data = SyntheticDataset(40, seed=1)
    assert torch.equal(data[3]["next_executed_tokens"], data[4]["executed_tokens"])  # the frame after
    cfg = _config(steps=3, objective="rl", backup="sarsa")
    history = Trainer(cfg, data, tmp_path / "run", ModelConfig(**TINY), progress=False).fit()
    assert len(history) == 3 and all(np.isfinite(h["loss"]) for h in history)
    with pytest.raises(ValueError, match="backup"):
        _config(backup="expected")


def test_held_out_episodes_are_never_trained_and_feed_the_q_diagnostics(tmp_path):
    data = SyntheticDataset(400, seed=3)  # 80 episodes of 5 frames
    cfg = _config(steps=4, objective="rl", holdout_every=8, diagnostic_every=2, diagnostic_frames=20,
                  truncation_bootstrap=True)
    trainer = Trainer(cfg, data, tmp_path / "run", ModelConfig(**TINY), progress=False)
    assert not any(int(data.episode_index[i]) % 8 == 7 for i in trainer.indices)
    assert len(trainer.indices) == 400 - 10 * 5
    history = trainer.fit()
    diag = [h for h in history if "diag_agree" in h]
    assert [h["step"] for h in diag] == [2, 4]
    for h in diag:
        assert h["diag_frames"] == 20 and 0.0 <= h["diag_agree"] <= 1.0
        assert -1.0 <= h["diag_q_mc_spearman"] <= 1.0 and h["diag_action_gap_median"] >= 0.0
        assert 0.0 < h["diag_q_success"] < 1.0 and 0.0 < h["diag_q_failure"] < 1.0
    rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    assert "diag_agree_vx" in rows[0] and len(rows) == 1 + 2  # one row per logged step, no duplicates
    with pytest.raises(ValueError, match="holdout_every"):
        TrainConfig(diagnostic_every=10)


def test_bc_weight_adds_the_cross_entropy_and_is_named(tmp_path):
    data = SyntheticDataset(100, seed=4)
    model_cfg = ModelConfig(**TINY)
    pure = Trainer(_config(objective="rl", batch_size=32), data, tmp_path / "a", model_cfg, progress=False)
    mixed = Trainer(_config(objective="rl", batch_size=32, bc_weight=0.5), data, tmp_path / "b", model_cfg,
                    progress=False)
    batch = pure.batch(0)
    assert 0 < int(batch["expert"].sum()) < len(batch["expert"])  # a mixed batch
    a, b = pure.losses(batch), mixed.losses(batch)
    expert_only = Trainer(_config(objective="il"), data, tmp_path / "c", model_cfg, progress=False)
    ce = expert_only.losses({k: (v[batch["expert"]] if torch.is_tensor(v) else
                                 [x for x, e in zip(v, batch["expert"]) if e]) for k, v in batch.items()})["il"]
    assert float(b["bc"].detach()) == pytest.approx(float(ce.detach()), rel=1e-5)  # expert frames only
    assert float(b["loss"].detach()) == pytest.approx(float(a["loss"].detach()) + 0.5 * float(b["bc"].detach()),
                                                      rel=1e-5)
    assert pure.cfg.objective_name() == "offline RL (MoRE)"
    assert "MoRE + BC" in mixed.cfg.objective_name()


def test_critic_weighted_imitation_weighs_each_logged_action_by_a_frozen_critic(tmp_path):
    data = SyntheticDataset(100, seed=4)
    model_cfg = ModelConfig(**TINY)
    Trainer(_config(objective="rl", steps=3), data, tmp_path / "critic", model_cfg, progress=False).fit()
    critic_file = tmp_path / "critic" / "model.safetensors"
    cfg = _config(objective="critic_weighted", critic=str(critic_file), batch_size=32, steps=4,
                  unseen_word_replace=0.3)
    trainer = Trainer(cfg, data, tmp_path / "policy", model_cfg, progress=False)
    assert "not the paper's" in cfg.objective_name()
    batch = trainer.batch(0)
    assert 0 < int(batch["expert"].sum()) < len(batch["expert"])  # a mixed batch
    relabelled = int(batch["expert"].nonzero()[0])  # an expert label beside another executed command
    batch["executed_tokens"][relabelled, 0] = (batch["action_tokens"][relabelled, 0] + 1) % cmd.NUM_BINS
    # by hand: every executed action, and the label where it differs, through the critic (which reads the
    # recorded instruction) and the policy (which reads it with this step's unseen-word noise)
    layout = trainer.model.layout
    patches = patchify(batch["image"], model_cfg.patch_size)
    prefix, (mask, vectors) = trainer.noisy_prefix(batch["instruction"])
    clean = layout.prefix_ids(batch["instruction"])
    assert not torch.equal(prefix, clean)
    rows = [(i, batch["executed_tokens"][i]) for i in range(32)] + [(relabelled, batch["action_tokens"][relabelled])]
    critic, _ = ckpt.load_model(critic_file)
    with torch.no_grad():
        ids = layout.action_ids(torch.stack([b for _, b in rows]))
        frames = torch.tensor([i for i, _ in rows])
        critic_logits = critic(patches[frames], clean[frames], ids)
        policy_logits = trainer.model(patches[frames], prefix[frames], ids, unseen=(mask[frames], vectors[frames]))
    advantages = critic_advantages(critic_logits, torch.stack([b for _, b in rows]), layout)
    expected, _ = advantage_weighted_imitation_loss(policy_logits, ids, advantages, 0.1, 8.0)
    out = trainer.losses(batch)
    assert float(out["advantage"]) == pytest.approx(float(advantages.mean()), rel=1e-4)
    assert float(out["awr"].detach()) == pytest.approx(float(expected), rel=1e-4)
    assert 0 < float(out["awr_effective_share"]) <= 1
    weights = advantage_weighted_imitation_loss(policy_logits, ids, advantages, 0.1, 8.0)[1]
    suboptimal = ~batch["expert"][frames]  # the label row's frame is an expert's
    assert float(out["awr_weight_suboptimal"]) == pytest.approx(float(weights[suboptimal].mean()), rel=1e-4)
    # AWR's form: each row's logged return in Q(s, a)'s place (a label row has its frame's)
    awr = Trainer(replace(cfg, awr_advantage="return"), data, tmp_path / "awr", model_cfg, progress=False)
    returns = (batch["success"].float() * cfg.gamma ** batch["steps_to_end"].float())[frames]
    by_return = critic_advantages(critic_logits, torch.stack([b for _, b in rows]), layout, returns)
    assert float(awr.losses(batch)["advantage"]) == pytest.approx(float(by_return.mean()), rel=1e-4)
    # the outcome's form: the episode's success, undiscounted, in the same place
    by_outcome = Trainer(replace(cfg, awr_advantage="success"), data, tmp_path / "outcome", model_cfg, progress=False)
    outcome = critic_advantages(critic_logits, torch.stack([b for _, b in rows]), layout,
                                batch["success"].float()[frames])
    assert float(by_outcome.losses(batch)["advantage"]) == pytest.approx(float(outcome.mean()), rel=1e-4)
    assert not torch.allclose(outcome, by_return)  # the synthetic episodes end frames after these
    before = {n: t.clone() for n, t in trainer.critic.trainable_state().items()}
    trainer.fit()
    assert all(torch.equal(before[n], t) for n, t in trainer.critic.trainable_state().items())  # frozen
    policy = MorePolicy.from_checkpoint(tmp_path / "policy" / "model.safetensors")
    assert policy.act(data[0]["image"].numpy(), "go to the red cube").shape == (12,)
    with pytest.raises(ValueError, match="needs critic"):
        _config(objective="critic_weighted")
    with pytest.raises(ValueError, match="awr_advantage"):
        _config(objective="critic_weighted", critic="c.safetensors", awr_advantage="mc")
    Trainer(_config(objective="il", steps=1), data, tmp_path / "il", model_cfg, progress=False).fit()
    with pytest.raises(ckpt.CheckpointError, match="objective 'rl'"):
        Trainer(replace(cfg, critic=str(tmp_path / "il" / "model.safetensors")), data, tmp_path / "p2", model_cfg,
                progress=False)


def test_the_outcome_weights_script_groups_a_datasets_frames_by_source_and_outcome(tmp_path, capsys):
    """scripts/awr_weights.py on a converted dataset and an untrained critic: every frame counted
    once per grouping, the weight shares of complementary groups sum to one."""
    spec = importlib.util.spec_from_file_location("awr_weights", ROOT / "scripts" / "awr_weights.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.roc_auc(np.array([0.1, 0.2, 0.3, 0.4]), np.array([False, False, True, True])) == 1.0
    assert script.roc_auc(np.array([0.5, 0.5, 0.5]), np.array([True, False, False])) == 0.5
    assert np.isnan(script.roc_auc(np.array([0.1, 0.2]), np.array([True, True])))
    data = converted(tmp_path, episodes=3, frames=6)
    (tmp_path / "critic").mkdir()
    ckpt.save_model(MoreModel(ModelConfig(**TINY)), tmp_path / "critic" / "model.safetensors")
    assert script.main([str(data), str(tmp_path / "critic"), "--every", "1", "--holdout-every", "1000"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == 18
    groups = result["groups"]
    moving = [g for name, g in groups.items() if name.startswith(("standing,", "moving,"))]
    assert sum(g["frames"] for g in moving) == 18
    assert sum(g["share"] for g in moving) == pytest.approx(1.0, abs=0.01)


def test_a_float_parameter_written_without_a_dot_is_a_number(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text("more_train:\n  ros__parameters:\n    min_lr: 1e-5\n    alpha: 3\n")
    cfg = TrainConfig.from_yaml(path)
    assert cfg.min_lr == 1e-5 and isinstance(cfg.alpha, float)
    path.write_text("more_train:\n  ros__parameters:\n    min_lr: tiny\n")
    with pytest.raises(ValueError, match="min_lr='tiny' is not a number"):
        TrainConfig.from_yaml(path)


def test_set_overrides_any_parameter_as_yaml():
    from more_ros.rl.trainer import parse_sets
    assert parse_sets(["alpha=255", "truncation_bootstrap=true", "lr_schedule=cosine", "min_lr=1e-05",
                       'variant="dense"']) == {"alpha": 255, "truncation_bootstrap": True, "lr_schedule": "cosine",
                                              "min_lr": 1e-05, "variant": "dense"}
    with pytest.raises(SystemExit, match="KEY=VALUE"):
        parse_sets(["alpha"])


def test_set_reaches_parameters_that_also_have_a_flag_and_a_given_flag_wins():
    """`--set steps=N` once lost to the absent --steps flag: the config's own steps ran instead."""
    parser = argparse.ArgumentParser()
    trainer_module.add_arguments(parser)
    base = ["--config", "train_language_finetune.yaml", "--out", "unused"]
    sets = ["--set", "steps=2000", "--set", "lr=1e-4", "--set", "filler_words=0.1"]
    cfg = trainer_module.train_config(parser.parse_args(base + sets))
    assert (cfg.steps, cfg.lr, cfg.filler_words) == (2000, 1e-4, 0.1)
    assert trainer_module.train_config(parser.parse_args(base)).steps == 4000  # the file's
    assert trainer_module.train_config(parser.parse_args(base + ["--steps", "7", "--set", "steps=2000"])).steps == 7
