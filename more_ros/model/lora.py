"""LoRA, the top-K router and the Mixture of LoRA Experts FFN (MixLoRA, paper eqs. 2, 3, 6).

All three wrap frozen base weights of a Fuyu (Persimmon) decoder layer in place:
the base ``nn.Linear`` objects are kept (and stay frozen), the adapters add
``scale * B A x`` with ``scale = alpha / rank`` and ``B`` initialised to zero, so a
freshly adapted model computes exactly what the base model computes.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def _init_lora_a(a: torch.Tensor) -> None:
    nn.init.kaiming_uniform_(a, a=math.sqrt(5))  # as nn.Linear; B = 0 keeps the start exact


class LoRALinear(nn.Module):
    """y = W x + b + (alpha / r) B A x   (LoRA; the attention's single adapter)."""

    def __init__(self, base: nn.Linear, rank: int, alpha: float):
        super().__init__()
        self.base = base
        self.scale = alpha / rank
        self.lora_a = nn.Parameter(torch.empty(rank, base.in_features))
        self.lora_b = nn.Parameter(torch.zeros(base.out_features, rank))
        _init_lora_a(self.lora_a)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.add(self.base(x), F.linear(F.linear(x, self.lora_a), self.lora_b), alpha=self.scale)


class TopKRouter(nn.Module):
    """G(x) = renormalised TopK(softmax(W_g x))   (paper eq. 3, MixLoRA form).

    Paper eq. 3 writes Softmax(TopK(W_g x)); we use MixLoRA's softmax over all N
    experts, keep the top K, renormalise them to sum 1: the same gates (softmax
    restricted to the K survivors), and the full softmax ``probs`` is what the
    load-balancing loss (eq. 9) needs.
    """

    def __init__(self, hidden_size: int, num_experts: int, top_k: int, init_std: float):
        super().__init__()
        if not 1 <= top_k <= num_experts:
            raise ValueError(f"top_k={top_k} must be in [1, num_experts={num_experts}]")
        self.top_k = top_k
        self.weight = nn.Parameter(torch.randn(num_experts, hidden_size) * init_std)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """x (T, d) -> gates (T, K), expert ids (T, K), router probabilities (T, N)."""
        probs = F.softmax(F.linear(x, self.weight), dim=-1, dtype=torch.float32).to(x.dtype)
        gates, experts = probs.topk(self.top_k, dim=-1)
        return gates / gates.sum(-1, keepdim=True), experts, probs


class DenseLoRAFFN(nn.Module):
    """FFN(x) = (W_down + dW_down) f((W_up + dW_up) x): one LoRA per linear ("w/o MoE")."""

    def __init__(self, mlp: nn.Module, rank: int, alpha: float):
        super().__init__()
        self.up = LoRALinear(mlp.dense_h_to_4h, rank, alpha)
        self.down = LoRALinear(mlp.dense_4h_to_h, rank, alpha)
        self.act = mlp.act
        self.last_router_probs = None  # no router: nothing to balance

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.down(self.act(self.up(x)))


class MixLoRAFFN(nn.Module):
    """y = sum_k G(x)_k E_k(x),  E_k(x) = (W_down + dW_down^k) f((W_up + dW_up^k) x)   (eqs. 2, 6).

    All experts share the frozen base FFN (W_up, W_down); expert k owns a LoRA
    pair (A, B) on each linear, dW^k = (alpha / r) B_k A_k. Because W_down is
    linear and the K gates sum to one, sum_k G_k W_down f(h_k) =
    W_down (sum_k G_k f(h_k)): the base down projection runs once per token, not
    K times; only f and the rank-r deltas run per selected expert.

    Two exact evaluations, picked by size. Few tokens (decoding): every expert
    runs, weighted by the sparse gate vector G(x) (zero outside the top K),
    literally eq. 2 — N small rank-r matmuls cost less than gathering the K
    experts' matrices. Many tokens (prefix, training): all experts' A and B are
    one stacked matmul masked to each token's K experts ("dense in rank"), so
    f runs K times per token, not N.

    The router's full softmax of the last call is kept in ``last_router_probs``
    (T, N) for the load-balancing loss (eq. 9).
    """

    few_tokens_max = 8  # at most this many tokens: run every expert with sparse gates

    def __init__(self, mlp: nn.Module, hidden_size: int, num_experts: int, top_k: int,
                 rank: int, alpha: float, router_init_std: float):
        super().__init__()
        self.up_base, self.down_base, self.act = mlp.dense_h_to_4h, mlp.dense_4h_to_h, mlp.act
        self.router = TopKRouter(hidden_size, num_experts, top_k, router_init_std)
        self.num_experts, self.rank, self.scale = num_experts, rank, alpha / rank
        inner = self.up_base.out_features
        # expert k's A is rows [k*r, (k+1)*r) of the stacked A; its B likewise.
        self.up_a = nn.Parameter(torch.empty(num_experts * rank, hidden_size))
        self.up_b = nn.Parameter(torch.zeros(num_experts * rank, inner))
        self.down_a = nn.Parameter(torch.empty(num_experts * rank, inner))
        self.down_b = nn.Parameter(torch.zeros(num_experts * rank, hidden_size))
        for a in (self.up_a, self.down_a):
            for k in range(num_experts):
                _init_lora_a(a.data[k * rank:(k + 1) * rank])
        self.register_buffer("row_expert", torch.arange(num_experts * rank) // rank, persistent=False)
        self.last_router_probs = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        x = x.reshape(-1, shape[-1])                                  # (T, d)
        gates, experts, self.last_router_probs = self.router(x)       # (T, K)
        if x.shape[0] <= self.few_tokens_max:
            y = self._every_expert(x, gates, experts)
        else:
            y = self._dense_in_rank(x, gates, experts)
        return y.reshape(shape)

    def _every_expert(self, x, gates, experts):
        t, n, r = x.shape[0], self.num_experts, self.rank
        g = torch.zeros_like(self.last_router_probs).scatter_(1, experts, gates)     # G(x): (T, N), K non-zero
        z = F.linear(x, self.up_a).view(t, n, r).transpose(0, 1)                      # A_k x: (N, T, r)
        h = torch.add(self.up_base(x), z @ self.up_b.view(n, r, -1), alpha=self.scale)  # (N, T, 4d)
        a = self.act(h)                                                               # f(h_k)
        mixed = (g.T.unsqueeze(-1) * a).sum(0)                                        # sum_k G_k f(h_k)
        za = (a @ self.down_a.view(n, r, -1).transpose(1, 2)) * g.T.unsqueeze(-1)     # G_k A_k f(h_k)
        delta = za.transpose(0, 1).reshape(t, n * r) @ self.down_b
        return torch.add(self.down_base(mixed), delta, alpha=self.scale)

    def _dense_in_rank(self, x, gates, experts):
        pick = (experts.unsqueeze(-1) == self.row_expert).to(x.dtype)                # (T, K, N*r)
        up = (F.linear(x, self.up_a).unsqueeze(1) * pick) @ self.up_b                # B_k A_k x per slot
        a = self.act(torch.add(self.up_base(x).unsqueeze(1), up, alpha=self.scale))  # (T, K, 4d)
        mixed = (gates.unsqueeze(1) @ a).squeeze(1)                                  # sum_k G_k f(h_k)
        delta = ((a @ self.down_a.T) * pick * gates.unsqueeze(-1)).sum(1) @ self.down_b
        return torch.add(self.down_base(mixed), delta, alpha=self.scale)
