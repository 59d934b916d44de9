"""MoRE's training objectives (paper eqs. 7-10; the per-dimension backup as in Q-Transformer).

Equation numbers follow the paper's order: (7) the per-dimension autoregressive
Bellman backup, (8) the conservative RL loss L_RL, (9) the load-balancing loss
L_MoE, (10) L = L_RL + beta * L_MoE.

Shapes: B steps, 12 action dimensions, V vocabulary ids, 256 bins per dimension.
``logits`` (B, 12, V) are the model's logits at the 12 action positions; row i
is the position that predicts dimension i (after a^1..a^(i-1)).

Q(s, a^{1:i}) = sigmoid(logit of token a^i)        (paper, after eq. 8)

Not the paper's: critic-weighted imitation (``critic_advantages``,
``advantage_weighted_imitation_loss``), one step of policy improvement on a Q-function
trained beforehand by eq. 8 (Brandfonbrener et al. 2021, "Offline RL without off-policy
evaluation"; the weighting of AWR and CRR). The policy acts from its own logits.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from more_ros import command
from more_ros.model.tokens import PromptLayout


@dataclass
class LossWeights:
    gamma: float = 0.98           # discount per 5 Hz step
    alpha: float = 0.5            # conservative term (eq. 8)
    invalid_weight: float = 0.5   # suppression of non-action tokens
    beta: float = 0.002           # load balancing (eq. 10)
    monte_carlo_bound: bool = True


def token_cross_entropy(logits: torch.Tensor, action_ids: torch.Tensor) -> torch.Tensor:
    """(B, 12) the cross-entropy of each action token over the whole vocabulary."""
    ce = F.cross_entropy(logits.reshape(-1, logits.shape[-1]).float(), action_ids.reshape(-1), reduction="none")
    return ce.view(logits.shape[0], -1)


def frame_cross_entropy(logits: torch.Tensor, action_ids: torch.Tensor) -> torch.Tensor:
    """(B,) each frame's mean cross-entropy of its action tokens over the whole vocabulary."""
    return token_cross_entropy(logits, action_ids).mean(-1)


def imitation_loss(logits: torch.Tensor, action_ids: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of the dataset's action tokens over the whole vocabulary (IL, "w/o RL")."""
    return frame_cross_entropy(logits, action_ids).mean()


def logged_return(success: torch.Tensor, steps_to_end: torch.Tensor, gamma: float) -> torch.Tensor:
    """(B,) the return of the logged episode from each frame: success * gamma^steps_to_end."""
    return success.float() * gamma ** steps_to_end.float()


@torch.no_grad()
def critic_advantages(critic_logits: torch.Tensor, action_bins: torch.Tensor, layout: PromptLayout,
                      returns: torch.Tensor | None = None, per_dimension: bool = False) -> torch.Tensor:
    """(B,) A(s, a) = Q(s, a) - V(s) from a trained Q-function's logits, teacher forced with ``action_bins``.

    Q(s, a) is the last dimension's Q of the logged action (all 12 bins chosen); V(s) the first
    dimension's best bin, which by the chain of maxes of eq. 7 is max_a Q(s, a). So A <= 0 where
    the critic is consistent, and 0 where the logged action is its greedy one. With ``returns``
    (B,) the logged return takes Q(s, a)'s place (AWR's advantage, the critic as its baseline).

    ``per_dimension``: (B, 12), what each logged bin adds given the bins before it,
    A_i = Q(s, a^{1:i}) - Q(s, a^{1:i-1}), and A_1 = Q(s, a^1) - max_b Q(s, b). Under SARSA
    backups Q(s, a^{1:i-1}) is the behaviour's mean over a^i of Q(s, a^{1:i}), so A_i is the
    bin's advantage over what the data did there; under eq. 7's maxes it is <= 0 as above.
    """
    q = torch.sigmoid(layout.action_logits(critic_logits).float())               # (B, 12, 256)
    if per_dimension:
        if returns is not None:
            raise ValueError("per-dimension advantages take the critic's Q, not the logged return")
        taken = q.gather(-1, action_bins[..., None]).squeeze(-1)                  # (B, 12)
        before = torch.cat([q[:, :1].amax(-1), taken[:, :-1]], dim=1)
        return taken - before
    q_taken = q[:, -1].gather(-1, action_bins[:, -1:]).squeeze(-1) if returns is None else returns.float()
    return q_taken - q[:, 0].amax(-1)


def advantage_weighted_imitation_loss(logits: torch.Tensor, action_ids: torch.Tensor, advantages: torch.Tensor,
                                      temperature: float, max_weight: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Cross-entropy of the logged actions, frame i weighted by exp(A_i / temperature) (AWR, CRR);
    with advantages (B, 12), token i, d by exp(A_id / temperature).

    The weights are divided by their batch mean, so that the step size is imitation's whatever the
    advantages' level, then capped at ``max_weight`` (one frame cannot carry a batch). -> (loss, weights).
    """
    ce = token_cross_entropy(logits, action_ids) if advantages.dim() == 2 else frame_cross_entropy(logits, action_ids)
    weights = advantage_weights(advantages, temperature, max_weight)
    return (weights * ce).mean(), weights


def advantage_weights(advantages: torch.Tensor, temperature: float, max_weight: float) -> torch.Tensor:
    """exp(A / temperature) over its mean, capped at ``max_weight`` (advantage_weighted_imitation_loss)."""
    weights = torch.exp((advantages - advantages.max()) / temperature)   # shifted: no overflow; the mean cancels it
    return (weights / weights.mean()).clamp(max=max_weight)


@torch.no_grad()
def bellman_targets(target_logits: torch.Tensor, target_next_first: torch.Tensor, layout: PromptLayout,
                    last_reward: torch.Tensor, success: torch.Tensor, steps_to_end: torch.Tensor, gamma: float,
                    monte_carlo_bound: bool = True, truncated: torch.Tensor | None = None,
                    n_step: int = 1, sarsa: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
    """Targets (B, 12) of eq. 7 from the EMA target network's logits.

      i < 12:  max_{a^{i+1}} Q'(s_t, a^{1:i}, a^{i+1})                      (next dimension, same state)
      i = 12:  R + gamma^k * (1 - terminal) * max_{a^1} Q'(s_{t+k}, a^1)   (first dimension, a later state)

    Max runs over the valid bins of that dimension only. With ``n_step`` = n = 1 this is eq. 7's
    one-step backup: k = 1, R = r_t. With n > 1 the last dimension backs up over n frames at once
    (fewer chained backups from the reward to the episode's start): while the episode goes on
    past frame t + n - 1, k = n and R = 0; when its last frame, ``steps_to_end`` = s frames on,
    comes sooner, R = gamma^s * ``last_reward`` (the reward of that last frame; rewards come
    only there) and the state backed up from is the last frame itself, k = s + 1. The caller
    gives ``target_next_first`` at frame t + min(n, s) (MoreDataset's ``n_step``).
    ``truncated`` (B,): the episode ended by its time limit or a cut-off bag, not in a state of
    the task; its last frame then bootstraps instead of counting as terminal (time is not
    observed, so a time-limit end is not a property of the state). None: every end is terminal.
    With the Monte Carlo bound (Q-Transformer), every target is at least gamma^s * success, the
    return of the logged episode from this step.
    ``sarsa`` = (this frame's executed bins (B, 12), the later frame's executed first bin (B,)):
    each max is replaced by the value of the bin the data took there (SARSA), so the Q-function
    learnt is the behaviour policy's, Q^beta (one-step RL's critic), and every dimension's value of
    the logged action estimates the same return: no chain of maxes.
    """
    q_dims = torch.sigmoid(layout.action_logits(target_logits).float())[:, 1:]                 # (B, 11, 256)
    q_first = torch.sigmoid(target_next_first[..., layout.dim_slice(0)].float())               # (B, 256)
    if sarsa is None:
        q_next_dim, q_next_state = q_dims.amax(-1), q_first.amax(-1)
    else:
        bins, next_first_bin = sarsa
        q_next_dim = q_dims.gather(-1, bins[:, 1:].unsqueeze(-1)).squeeze(-1)                  # (B, 11)
        q_next_state = q_first.gather(-1, next_first_bin.view(-1, 1)).squeeze(-1)              # (B,)
    s = steps_to_end.float()
    ends = steps_to_end < n_step                     # the window reaches the episode's last frame
    k = torch.where(ends, s + 1.0, float(n_step))
    reward = torch.where(ends, last_reward.float() * gamma ** s, 0.0)
    terminal = ends if truncated is None else ends & ~truncated
    last = reward + gamma ** k * (1.0 - terminal.float()) * q_next_state
    targets = torch.cat([q_next_dim, last.unsqueeze(-1)], dim=-1)
    if monte_carlo_bound:
        targets = torch.maximum(targets, logged_return(success, steps_to_end, gamma).unsqueeze(-1))
    return targets


def conservative_q_loss(logits: torch.Tensor, action_bins: torch.Tensor, targets: torch.Tensor,
                        layout: PromptLayout) -> dict[str, torch.Tensor]:
    """The three terms of L_RL (eq. 8), unweighted.

    bellman:      1/2 E[(Q(s, a) - B*Q'(s, a))^2] on the dataset's tokens.
    conservative: 1/2 E_{a ~ pi~_beta}[Q(s, a)^2] over the valid bins of each
                  dimension. pi~_beta = (1 - pi_beta) / Z with the behaviour
                  policy taken as the one-hot of the logged bin, so it is the
                  uniform average over the 255 valid bins not taken.
    invalid:      1/2 mean of Q^2 over every id that is not a valid bin of the
                  position's dimension (text ids and other dimensions' bins).
    The paper's pi~_beta over the whole vocabulary is alpha * conservative +
    alpha * invalid with one joint normaliser; we keep two weights.
    """
    q_valid = torch.sigmoid(layout.action_logits(logits).float())                  # (B, 12, 256)
    taken = F.one_hot(action_bins, command.NUM_BINS).bool()
    q_taken = q_valid[taken].view(action_bins.shape)
    bellman = 0.5 * (q_taken - targets).pow(2).mean()
    others = q_valid.pow(2).masked_fill(taken, 0.0).sum(-1) / (command.NUM_BINS - 1)
    conservative = 0.5 * others.mean()
    q_all_sq = torch.sigmoid(logits.float()).pow(2)                                # (B, 12, V)
    invalid_count = logits.shape[-1] - command.NUM_BINS
    invalid = 0.5 * ((q_all_sq.sum(-1) - q_valid.pow(2).sum(-1)) / invalid_count).mean()
    return {"bellman": bellman, "conservative": conservative, "invalid": invalid,
            "q_taken": q_taken.detach().mean(), "q_target": targets.mean()}


def switch_load_balancing_loss(router_probs: list[torch.Tensor]) -> torch.Tensor:
    """Switch Transformer's N * sum_k f_k P_k, averaged over MoE layers (eq. 9).

    f_k: fraction of tokens whose top router choice is expert k; P_k: mean router
    probability of expert k. It is 1 at perfect balance. The paper prints
    (1/N) sum_k f_k P_k while citing Switch; we use Switch's N-scaled form (the
    paper's differs by the constant N^2, which beta absorbs).
    """
    if not router_probs:
        return torch.zeros(())
    losses = []
    for probs in router_probs:
        n = probs.shape[-1]
        f = F.one_hot(probs.argmax(-1), n).float().mean(0)
        p = probs.float().mean(0)
        losses.append(n * (f * p).sum())
    return torch.stack(losses).mean()
