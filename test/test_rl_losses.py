"""Offline RL objective terms against hand computation (paper eqs. 7-9)."""
import math

import pytest
import torch

from more_ros import command
from more_ros.model.tokens import NUM_ACTION_TOKENS, PromptLayout, WordTokenizer
from more_ros.rl.losses import (advantage_weighted_imitation_loss, bellman_targets, conservative_q_loss,
                                critic_advantages, imitation_loss, switch_load_balancing_loss)

TOK = WordTokenizer()
LAYOUT = PromptLayout(TOK, num_patches=64, max_text_tokens=8, vocab_size=TOK.vocab_size + NUM_ACTION_TOKENS,
                      pad_id=TOK.PAD, bos_id=TOK.BOS, image_id=TOK.IMAGE, boa_id=TOK.BOA,
                      action_offset=TOK.vocab_size)
V = LAYOUT.vocab_size
sig = lambda x: 1.0 / (1.0 + math.exp(-x))  # noqa: E731


def _set_bin(logits, b, position, bin_, value):
    logits[b, position, LAYOUT.dim_slice(position).start + bin_] = value


def test_bellman_targets_on_a_two_step_episode():
    """Step 0 -> step 1 (last, success, reward 1), gamma 0.9."""
    gamma = 0.9
    target = torch.full((2, 12, V), -10.0)
    picks = torch.linspace(-2.0, 3.0, 12)
    for b in range(2):
        for i in range(12):
            _set_bin(target, b, i, (7 * i + b) % 256, float(picks[i]) + b)
        target[b, 5, 10] = 20.0                 # an invalid (text) id: never part of a max
        target[b, 5, LAYOUT.dim_slice(6).start + 3] = 20.0  # another dimension's bin: ignored too
    next_first = torch.full((2, V), -10.0)
    next_first[0, LAYOUT.dim_slice(0).start + 42] = 0.5   # Q'(s_1, best a^1) = sigmoid(0.5)
    next_first[1, LAYOUT.dim_slice(0).start + 1] = 4.0
    next_first[:, 11] = 30.0                               # invalid at the next state: ignored
    reward = torch.tensor([0.0, 1.0])  # the last frame's reward (frame 1's own)
    success, steps_to_end = torch.tensor([True, True]), torch.tensor([1, 0])

    got = bellman_targets(target, next_first, LAYOUT, reward, success, steps_to_end, gamma,
                          monte_carlo_bound=False)
    for b in range(2):
        for i in range(11):
            assert got[b, i].item() == pytest.approx(sig(float(picks[i + 1]) + b), abs=1e-6)
    assert got[0, 11].item() == pytest.approx(0.0 + gamma * sig(0.5), abs=1e-6)
    assert got[1, 11].item() == pytest.approx(1.0, abs=1e-6)   # r + gamma * 0 (done)

    bounded = bellman_targets(target, next_first, LAYOUT, reward, success, steps_to_end, gamma)
    mc = torch.tensor([[gamma ** 1], [gamma ** 0]])
    assert torch.allclose(bounded, torch.maximum(got, mc))
    assert bounded[0, 11].item() == pytest.approx(0.9)          # MC return 0.9 > 0.9 * sigmoid(0.5)
    failed = bellman_targets(target, next_first, LAYOUT, reward, torch.tensor([False, False]),
                             steps_to_end, gamma)
    assert torch.allclose(failed, got)                          # failures: the bound is 0


def test_sarsa_targets_take_the_logged_bins_not_the_best():
    """backup "sarsa": each dimension's target is the next dimension's value at the bin the data took,
    the last one the later frame's value at its logged first bin."""
    gamma = 0.9
    target = torch.full((1, 12, V), -10.0)
    logged = torch.tensor([[3 * i + 1 for i in range(12)]])
    for i in range(12):
        _set_bin(target, 0, i, int(logged[0, i]), 0.1 * i)      # the logged bin
        _set_bin(target, 0, i, 200, 5.0)                          # a better bin the data did not take
    next_first = torch.full((1, V), -10.0)
    next_first[0, LAYOUT.dim_slice(0).start + 9] = 0.3           # the later frame's logged first bin
    next_first[0, LAYOUT.dim_slice(0).start + 100] = 6.0          # its best one
    args = (LAYOUT, torch.tensor([0.0]), torch.tensor([False]), torch.tensor([4]), gamma)
    got = bellman_targets(target, next_first, *args, monte_carlo_bound=False, sarsa=(logged, torch.tensor([9])))
    expected = [sig(0.1 * (i + 1)) for i in range(11)] + [gamma * sig(0.3)]
    assert got[0].tolist() == pytest.approx(expected, abs=1e-6)
    best = bellman_targets(target, next_first, *args, monte_carlo_bound=False)
    assert best[0].tolist() == pytest.approx([sig(5.0)] * 11 + [gamma * sig(6.0)], abs=1e-6)


def test_n_step_targets_back_up_n_frames_or_to_the_episodes_end():
    """n = 3, gamma 0.9. Frame A: 5 frames before a success's end (bootstraps from 3 frames on);
    B: 2 before it (the window holds the end: gamma^2 r, nothing after a terminal state);
    C: 1 before a time-limit end (bootstraps from the last frame itself, 2 frames on);
    D: 1 before a failure's end (0)."""
    gamma, q = 0.9, sig(1.5)
    target = torch.full((4, 12, V), -10.0)
    next_first = torch.full((4, V), -10.0)
    next_first[:, LAYOUT.dim_slice(0).start + 9] = 1.5
    last_reward = torch.tensor([1.0, 1.0, 0.0, 0.0])
    success = torch.tensor([True, True, False, False])
    steps_to_end = torch.tensor([5, 2, 1, 1])
    truncated = torch.tensor([False, False, True, False])
    got = bellman_targets(target, next_first, LAYOUT, last_reward, success, steps_to_end, gamma,
                          monte_carlo_bound=False, truncated=truncated, n_step=3)[:, 11]
    expected = [gamma ** 3 * q, gamma ** 2 * 1.0, gamma ** 2 * q, 0.0]
    assert got.tolist() == pytest.approx(expected, abs=1e-6)
    bounded = bellman_targets(target, next_first, LAYOUT, last_reward, success, steps_to_end, gamma,
                              truncated=truncated, n_step=3)[:, 11]
    assert bounded[0].item() == pytest.approx(max(gamma ** 3 * q, gamma ** 5), abs=1e-6)
    # n = 1 is the one-step backup whatever the frame
    one = bellman_targets(target, next_first, LAYOUT, last_reward, success, steps_to_end, gamma,
                          monte_carlo_bound=False, truncated=truncated)[:, 11]
    assert one.tolist() == pytest.approx([gamma * q] * 4, abs=1e-6)


def test_conservative_terms_by_hand():
    logits = torch.zeros(1, 12, V)          # every Q = 0.5
    bins = torch.zeros(1, 12, dtype=torch.long)
    targets = torch.ones(1, 12)
    terms = conservative_q_loss(logits, bins, targets, LAYOUT)
    assert terms["bellman"].item() == pytest.approx(0.5 * 0.25)
    assert terms["conservative"].item() == pytest.approx(0.5 * 0.25)
    assert terms["invalid"].item() == pytest.approx(0.5 * 0.25)
    # the taken bin does not count in the conservative term; another valid bin does, 1/255 of it
    _set_bin(logits, 0, 2, 0, 50.0)
    _set_bin(logits, 0, 3, 9, 50.0)
    terms = conservative_q_loss(logits, bins, targets, LAYOUT)
    others = torch.full((12,), 0.25)
    others[3] = (254 * 0.25 + 1.0) / 255
    assert terms["conservative"].item() == pytest.approx(0.5 * others.mean().item(), rel=1e-5)
    assert terms["bellman"].item() == pytest.approx(0.5 * (11 * 0.25 + 0.0) / 12, rel=1e-4)
    # an invalid id with Q = 1 raises only the invalid term
    logits[0, 4, 20] = 50.0
    invalid = conservative_q_loss(logits, bins, targets, LAYOUT)["invalid"].item()
    assert invalid == pytest.approx(0.5 * (0.25 + 0.75 / (V - 256) / 12), rel=1e-5)


def test_load_balancing_loss_on_hand_built_routing():
    layer1 = torch.tensor([[0.7, 0.3], [0.6, 0.4], [0.9, 0.1], [0.2, 0.8]])
    f = torch.tensor([0.75, 0.25])
    p = layer1.mean(0)
    expected1 = 2 * float((f * p).sum())
    assert switch_load_balancing_loss([layer1]).item() == pytest.approx(expected1)
    uniform = torch.full((6, 3), 1 / 3)
    uniform_loss = switch_load_balancing_loss([uniform]).item()   # ties: argmax picks expert 0
    assert uniform_loss == pytest.approx(3 * (1.0 * 1 / 3))
    balanced = torch.eye(4)            # each token sure of a different expert: f = P = 1/4
    assert switch_load_balancing_loss([balanced]).item() == pytest.approx(1.0)
    assert switch_load_balancing_loss([layer1, balanced]).item() == pytest.approx((expected1 + 1.0) / 2)


def test_imitation_loss_is_cross_entropy_of_action_ids():
    logits = torch.zeros(1, 12, V)
    ids = LAYOUT.action_ids(torch.zeros(1, 12, dtype=torch.long))
    assert imitation_loss(logits, ids).item() == pytest.approx(math.log(V), rel=1e-5)
    assert command.NUM_BINS == 256


def test_critic_advantage_is_the_logged_actions_q_against_the_best_first_bin():
    logits = torch.zeros(2, 12, V)                   # every Q = 0.5
    bins = torch.zeros(2, 12, dtype=torch.long)
    bins[:, -1] = 7
    _set_bin(logits, 0, 11, 7, 2.0)                  # frame 0: Q(s, a) = sig(2)
    _set_bin(logits, 0, 0, 30, 3.0)                  #          V(s) = sig(3), another first-dimension bin
    _set_bin(logits, 1, 11, 7, 1.0)                  # frame 1: Q(s, a) = sig(1), V(s) = 0.5
    _set_bin(logits, 1, 11, 8, 9.0)                  # a better last bin does not count: only the first's max
    logits[1, 0, 3] = 9.0                            # nor does a text id at the first position
    found = critic_advantages(logits, bins, LAYOUT)
    assert found.tolist() == pytest.approx([sig(2) - sig(3), sig(1) - 0.5], rel=1e-5)
    # AWR's form: the logged return against the same baseline
    found = critic_advantages(logits, bins, LAYOUT, returns=torch.tensor([0.9, 0.0]))
    assert found.tolist() == pytest.approx([0.9 - sig(3), -0.5], rel=1e-5)


def test_per_dimension_advantage_is_what_each_bin_adds_to_the_bins_before_it():
    logits = torch.zeros(1, 12, V)                   # every Q = 0.5
    bins = torch.full((1, 12), 4, dtype=torch.long)
    _set_bin(logits, 0, 0, 4, 1.0)                   # Q(s, a^1) = sig(1)
    _set_bin(logits, 0, 0, 9, 2.0)                   # the first dimension's best bin: sig(2)
    _set_bin(logits, 0, 1, 4, -1.0)                  # a^2 loses against a^1's value
    _set_bin(logits, 0, 1, 5, 4.0)                   # a bin not taken does not count past the first
    _set_bin(logits, 0, 11, 4, 3.0)                  # T's bin adds to Q(s, a^{1:11}) = 0.5
    found = critic_advantages(logits, bins, LAYOUT, per_dimension=True)[0].tolist()
    expected = [sig(1) - sig(2), sig(-1) - sig(1), 0.5 - sig(-1)] + [0.0] * 8 + [sig(3) - 0.5]
    assert found == pytest.approx(expected, abs=1e-6)
    with pytest.raises(ValueError, match="per-dimension"):
        critic_advantages(logits, bins, LAYOUT, returns=torch.tensor([1.0]), per_dimension=True)


def test_per_token_advantage_weights_weigh_each_tokens_cross_entropy():
    logits = torch.randn(2, 12, V)
    ids = LAYOUT.action_ids(torch.randint(0, 256, (2, 12)))
    advantages = torch.zeros(2, 12)
    advantages[1, 3] = -0.3
    loss, w = advantage_weighted_imitation_loss(logits, ids, advantages, 0.1, 8.0)
    assert w.shape == (2, 12)
    raw = torch.exp(advantages / 0.1)
    assert w.flatten().tolist() == pytest.approx((raw / raw.mean()).flatten().tolist(), rel=1e-5)
    per_token = torch.stack([torch.nn.functional.cross_entropy(logits[i], ids[i], reduction="none") for i in range(2)])
    assert loss.item() == pytest.approx((w * per_token).mean().item(), rel=1e-5)


def test_advantage_weights_divide_by_their_mean_and_are_capped():
    logits = torch.randn(3, 12, V)
    ids = LAYOUT.action_ids(torch.randint(0, 256, (3, 12)))
    equal, w = advantage_weighted_imitation_loss(logits, ids, torch.full((3,), -0.2), 0.1, 8.0)
    assert equal.item() == pytest.approx(imitation_loss(logits, ids).item(), rel=1e-5) and w.tolist() == [1, 1, 1]
    per_frame = torch.stack([imitation_loss(logits[i:i + 1], ids[i:i + 1]) for i in range(3)])
    advantages = torch.tensor([0.0, -0.1, -0.5])
    raw = torch.exp(advantages / 0.1)
    loss, w = advantage_weighted_imitation_loss(logits, ids, advantages, 0.1, 8.0)
    assert w.tolist() == pytest.approx((raw / raw.mean()).tolist(), rel=1e-5)
    assert loss.item() == pytest.approx((w * per_frame).mean().item(), rel=1e-5)
    _, capped = advantage_weighted_imitation_loss(logits, ids, advantages, 0.1, 1.5)
    assert capped.tolist() == pytest.approx([1.5, *(raw / raw.mean())[1:].tolist()], rel=1e-5)


def test_a_time_limit_end_bootstraps_and_a_terminal_one_does_not():
    """The last frame of an episode cut by its time limit is no terminal state: its target is
    r + gamma * max Q'(s_T); a fall or a success keeps the terminal target r."""
    gamma = 0.9
    target = torch.full((2, 12, V), -10.0)
    next_first = torch.full((2, V), -10.0)
    next_first[:, LAYOUT.dim_slice(0).start + 5] = 2.0
    reward = torch.tensor([0.0, 0.0])
    success, steps_to_end = torch.tensor([False, False]), torch.tensor([0, 0])
    truncated = torch.tensor([True, False])
    got = bellman_targets(target, next_first, LAYOUT, reward, success, steps_to_end, gamma,
                          truncated=truncated)
    assert got[0, 11].item() == pytest.approx(gamma * sig(2.0), abs=1e-6)
    assert got[1, 11].item() == pytest.approx(0.0, abs=1e-6)
    plain = bellman_targets(target, next_first, LAYOUT, reward, success, steps_to_end, gamma)
    assert plain[0, 11].item() == pytest.approx(0.0, abs=1e-6)  # without it every end is terminal
