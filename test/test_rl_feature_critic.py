"""The critic on a policy's frozen features (more_ros.rl.feature_critic) and the trainer's use of it."""
import argparse
import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from more_ros import command as cmd
from more_ros.data.convert import convert
from more_ros.data.synthetic_bags import write_synthetic_bag
from more_ros.model import checkpoint as ckpt
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.rl import feature_critic as fc
from more_ros.rl.synthetic_dataset import SyntheticDataset
from more_ros.rl.trainer import TrainConfig, Trainer

TINY = dict(hidden_size=64, num_layers=2, num_heads=2, intermediate_size=256, max_text_tokens=32)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _two_track_episodes(episodes: int = 60, length: int = 8, seed: int = 0):
    """A toy MDP: the first action picks a track (bin 50 or bin 10 in dimension 0); the good track's
    episodes earn 1 at their end, the bad one's 0. State: [time, track] (track 0 before it is chosen)."""
    rng = np.random.default_rng(seed)
    states, bins, reward, done = [], [], [], []
    for _ in range(episodes):
        good = bool(rng.random() < 0.5)
        for t in range(length):
            track = 0.0 if t == 0 else (1.0 if good else -1.0)
            states.append([t / length, track])
            action = np.full(cmd.NUM_DIMS, 30)
            if t == 0:
                action[0] = 50 if good else 10
            bins.append(action)
            reward.append(1.0 if good and t == length - 1 else 0.0)
            done.append(t == length - 1)
    done = np.array(done)
    n = len(done)
    trans = {"next": np.where(done, np.arange(n), np.arange(n) + 1),
             "reward": np.array(reward, np.float32), "done": done}
    return np.array(states, np.float32), np.array(bins, np.int64), trans


def test_iql_on_frozen_states_ranks_the_action_that_leads_to_reward():
    states, bins, trans = _two_track_episodes()
    cfg = fc.CriticConfig(steps=1500, batch_size=128, hidden=32, lr=3e-3, gamma=0.9)
    critic, log = fc.fit(states, bins, trans, np.ones(len(states), bool), cfg, progress=False)
    out = fc.evaluate(critic, states, bins)
    first = np.flatnonzero(states[:, 0] == 0)
    good_first = first[bins[first, 0] == 50]
    bad_first = first[bins[first, 0] == 10]
    # the good track's first action has the larger advantage; the good track the larger value later on
    assert out["advantage"][good_first].mean() > out["advantage"][bad_first].mean() + 0.1
    later = states[:, 0] > 0.5
    assert out["value"][later & (states[:, 1] > 0)].mean() > out["value"][later & (states[:, 1] < 0)].mean() + 0.3
    assert log[-1]["q_loss"] < log[0]["q_loss"]


def test_cross_fitting_scores_each_episode_by_a_critic_that_never_fitted_it(monkeypatch):
    states, bins, trans = _two_track_episodes(episodes=12)
    episodes = np.repeat(np.arange(12), 8)
    held = episodes == 11
    calls = []
    real_fit = fc.fit

    def recording_fit(states, bins, trans, train, cfg, progress=True):
        calls.append((set(episodes[train]), cfg.seed))
        return real_fit(states, bins, trans, train, cfg, progress)
    monkeypatch.setattr(fc, "fit", recording_fit)
    cfg = fc.CriticConfig(steps=5, batch_size=16, hidden=8, folds=3)
    critics, out, logs = fc.cross_fit(states, bins, trans, episodes, ~held, cfg, progress=False)
    assert len(critics) == len(logs) == 3 and [seed for _, seed in calls] == [0, 1, 2]
    for k, (fitted, _) in enumerate(calls):
        assert fitted == {e for e in range(11) if e % 3 != k}  # the held-out episode never fitted
    for k, critic in enumerate(critics):  # each frame's numbers are its fold's critic's
        scored = episodes % 3 == k
        assert np.allclose(out["advantage"][scored], fc.evaluate(critic, states[scored], bins[scored])["advantage"])
    with pytest.raises(ValueError, match="no episode left"):
        fc.cross_fit(states, bins, trans, np.zeros(len(states), np.int64), ~held, replace(cfg, folds=2), False)


def test_expectile_loss_weighs_under_and_over_estimates_asymmetrically():
    diff = torch.tensor([1.0, -1.0])
    assert float(fc.expectile_loss(diff[:1], 0.7)) == pytest.approx(0.7)
    assert float(fc.expectile_loss(diff[1:], 0.7)) == pytest.approx(0.3)
    with pytest.raises(ValueError, match="expectile"):
        fc.CriticConfig(expectile=1.0)


def _policy_and_dataset(tmp_path, episodes=4, frames=6):
    bag = write_synthetic_bag(tmp_path / "bag", num_episodes=episodes, frames_per_episode=frames)
    convert([bag], tmp_path / "ds", workers=1, progress=False)
    model = MoreModel(ModelConfig(**TINY))
    ckpt.save_model(model, tmp_path / "policy.safetensors")
    return tmp_path / "policy.safetensors", tmp_path / "ds"


def _args(policy, data, out, *sets):
    parser = argparse.ArgumentParser()
    fc.add_arguments(parser)
    return parser.parse_args(["--policy", str(policy), "--data", str(data), "--out", str(out), "--no-progress",
                              "--set", "steps=20", "--set", "batch_size=8", "--set", "holdout_every=4", *sets])


def test_critic_command_writes_per_frame_advantages_and_reuses_its_feature_cache(tmp_path, capsys):
    policy, data = _policy_and_dataset(tmp_path)
    out = tmp_path / "critic"
    assert fc.run(_args(policy, data, out)) == 0
    from more_ros.data.dataset import MoreDataset
    dataset = MoreDataset(data, 120, next_image=False)
    advantage = fc.load_advantages(out / fc.ADVANTAGES, dataset)
    assert advantage.shape == (len(dataset),) and np.isfinite(advantage).all()
    report = json.loads((out / "critic.json").read_text())
    assert report["config"]["steps"] == 20 and report["dataset"]["frames"] == len(dataset)
    assert set(report["train"]) >= {"V_auc_success_vs_failure", "A_auc_success_vs_failure", "advantage_std"}
    assert report["held_out"]["frames"] + report["train"]["frames"] == len(dataset)
    features = np.load(out / "features.npy")
    assert features.shape == (len(dataset), TINY["hidden_size"])
    # a rerun reads the cached features, not the policy: a cache of other numbers shows through
    np.save(out / "features.npy", np.zeros_like(features))
    assert fc.run(_args(policy, data, out, "--set", "state=false")) == 0
    with np.load(out / fc.ADVANTAGES) as f:
        assert len(np.unique(f["value"])) == 2  # constant input: one value per fold's critic
    assert not list(out.glob("*.tmp*"))
    # another policy's weights: the features are read again
    other = MoreModel(ModelConfig(**TINY))
    with torch.no_grad():
        for p in other.parameters():
            if p.requires_grad:
                p.add_(0.1)
    ckpt.save_model(other, tmp_path / "other.safetensors")
    assert fc.run(_args(tmp_path / "other.safetensors", data, out)) == 0
    assert np.abs(np.load(out / "features.npy")).sum() > 0
    capsys.readouterr()
    assert fc.run(_args(policy, data, out, "--set", "gamma=0")) == 2
    assert "gamma" in capsys.readouterr().err
    assert fc.run(_args(policy, data, out, "--set", "nonsense=1")) == 2


def test_advantages_of_another_dataset_are_refused_by_name(tmp_path):
    data = SyntheticDataset(50, seed=1)
    path = tmp_path / "a.npz"
    np.savez(path, frames=49, advantage=np.zeros(49, np.float32))
    with pytest.raises(ValueError, match="a.npz.*49 frames.*50"):
        fc.load_advantages(path, data)
    with pytest.raises(FileNotFoundError, match="not an advantages file"):
        fc.load_advantages(tmp_path / "model.safetensors", data)


def test_trainer_weighs_each_frame_by_the_advantage_file(tmp_path):
    data = SyntheticDataset(100, seed=4)
    advantage = np.linspace(-1, 1, len(data)).astype(np.float32)
    path = tmp_path / fc.ADVANTAGES
    np.savez(path, frames=len(data), advantage=advantage)
    cfg = TrainConfig(objective="critic_weighted", critic=str(path), awr_advantage="frame", batch_size=16, steps=2,
                      lr=2e-3, checkpoint_every=1000, log_every=1, seed=1)
    trainer = Trainer(cfg, data, tmp_path / "policy", ModelConfig(**TINY), progress=False)
    assert trainer.critic is None  # no network in the step
    batch = trainer.batch(0)
    frames = batch["index"].numpy()
    assert all(torch.equal(batch["action_tokens"][i], data[int(f)]["action_tokens"]) for i, f in enumerate(frames))
    batch["executed_tokens"] = batch["action_tokens"].clone()  # no relabelled rows: one row per frame
    out = trainer.losses(batch)
    assert float(out["advantage"]) == pytest.approx(float(advantage[frames].mean()), rel=1e-5)
    trainer.fit()
    assert (tmp_path / "policy" / "model.safetensors").is_file()
    np.savez(path, frames=10, advantage=np.zeros(10, np.float32))
    with pytest.raises(ValueError, match="another dataset"):
        Trainer(replace(cfg), data, tmp_path / "p2", ModelConfig(**TINY), progress=False)
