"""LoRA, the top-K router and the Mixture of LoRA Experts FFN (MixLoRA, paper eqs. 2, 3, 6).

All three wrap frozen base weights of a Fuyu (Persimmon) decoder layer in place:
the base ``nn.Linear`` objects are kept (and stay frozen), the adapters add
``scale * B A x`` with ``scale = alpha / rank`` and ``B`` initialised to zero, so a
freshly adapted model computes exactly what the base model computes.

Inference fusion (``fuse(True)``, set by MorePolicy through MoreModel.fuse_adapters):
decoding a command is 12 one-token steps whose cost is the number of ops and
the weight bytes read, not FLOPs. A fused module keeps merged copies of its
weights (LoRA: W + scale B A; MixLoRA: one matrix for the up projection, every
expert's A and the router, and for a decode step the chosen experts' factors side
by side) and uses them whenever autograd is off. A change of the weights must drop the
copies: MoreModel's ``train(True)`` and weight loading call ``fuse(False)``.
"""
from __future__ import annotations

import functools
import itertools
import math
from typing import Callable, NamedTuple

import torch
import torch.nn.functional as F
from torch import nn
from transformers.activations import ReLUSquaredActivation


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
        self.merged_weight = None

    def fuse(self, on: bool) -> None:
        self.merged_weight = None
        if on:
            with torch.no_grad():
                self.merged_weight = torch.addmm(self.base.weight, self.lora_b, self.lora_a, alpha=self.scale)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.merged_weight is not None and not torch.is_grad_enabled():
            return F.linear(x, self.merged_weight, self.base.bias)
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
        return self.route(F.linear(x, self.weight))

    def route(self, logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Router logits W_g x (T, N) -> gates, expert ids, probabilities (as ``forward``)."""
        probs = F.softmax(logits, dim=-1, dtype=torch.float32).to(logits.dtype)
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


class _ChosenExperts(NamedTuple):
    """The factors of the K experts one token chose, side by side: slot k's rank rows are rows
    [k r, (k+1) r) of each (MixLoRAFFN._one_token)."""

    rank_rows: torch.Tensor  # their rows of the stacked A_up x: (K r,)
    up_b: torch.Tensor       # s B_up: (K r, 4d)
    down_a: torch.Tensor     # A_down: (K r, 4d)
    down_b: torch.Tensor     # s B_down: (K r, d)


class _FusedWeights(NamedTuple):
    """MixLoRAFFN's inference copies (N experts of rank r, scale s, hidden d, inner 4d) and what
    the fused forward reads per call, held here because a submodule or buffer attribute of an
    nn.Module costs a microsecond per access, which a decode step pays dozens of times."""

    up_w: torch.Tensor      # [W_up; A_1..A_N; W_g]: (4d + N r + N, d)
    up_bias: torch.Tensor   # [b_up; 0]
    up_b: torch.Tensor      # s B_up, expert-major: (N r, 4d)
    down_a_t: torch.Tensor  # A_down^T: (4d, N r)
    down_base_w: torch.Tensor  # W_down (the frozen weight itself)
    down_bias: torch.Tensor    # b_down
    down_b: torch.Tensor       # s B_down: (N r, d)
    own_rows: torch.Tensor     # (N, N r): row e is 1 on expert e's rank rows, 0 elsewhere
    slot_block: torch.Tensor   # (K, K r) block diagonal of ones: slot k keeps its own rank rows
    chosen: dict               # tuple of K expert ids -> _ChosenExperts, kept as decoding meets them
    chosen_max: int            # ... up to this many (CHOSEN_CACHE_BYTES)
    split: tuple[int, int, int]  # (4d, N r, N): base, A x and router logits in the up output
    top_k: int
    act_: Callable[[torch.Tensor], torch.Tensor]  # f, in place where it can be


# Per layer, for the chosen experts' gathered factors: every ordered pair of the small
# model's experts fits (56 x 147 KB); a float32 fuyu-8b layer keeps the first 7 pairs it
# meets (2.4 MB each) and gathers the others at every step.
CHOSEN_CACHE_BYTES = 16 * 2 ** 20


def _sum_slots(t: torch.Tensor) -> torch.Tensor:
    """t.sum(0) over the K expert slots: K - 1 adds beat the reduction kernel at these sizes
    (measured 9 against 29 us on (2, 90, 1024))."""
    return functools.reduce(torch.add, t.unbind(0))


def _relu_squared_(h: torch.Tensor) -> torch.Tensor:
    """Persimmon's relu^2 in place (one fewer (K, T, 4d) temporary)."""
    h = h.relu_()
    return h.mul_(h)


class _ReLUSquared(torch.autograd.Function):
    """Persimmon's relu^2 for training: the same values and gradients as transformers'
    ReLUSquaredActivation, with one tensor saved and two passes each way. Its autograd (relu, pow
    and their backwards) and the per-token bmm of the gated sum took 25.5 ms per MixLoRA layer and
    batch of 16 on one CPU thread; this and the broadcast sum of the dense-in-rank path 12.9 ms."""

    @staticmethod
    def forward(ctx, h: torch.Tensor) -> torch.Tensor:
        r = h.relu()
        ctx.save_for_backward(r)
        return r * r

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (r,) = ctx.saved_tensors
        return grad * (r + r)


class _GroupedReLU2(torch.autograd.Function):
    """MixLoRAFFN's training sum for Persimmon's relu^2, the (token, slot) pairs grouped by expert.

    (base (T, 4d), z = A_up x (T, N r), gates (T, K), expert ids (T, K), s B_up (N r, 4d), A_down
    (N r, 4d), N) -> (sum_k G_k f(h_k) (T, 4d), [G_k A_k f(h_k)] on each token's experts' rank rows
    (T, N r)), h_k = base + s B_k A_k x: what ``MixLoRAFFN._many_tokens`` computes. The T K pairs
    are sorted by expert, so each expert's rank-r factors multiply only its own pairs' rows (the
    dense-in-rank matmuls multiply every pair by all N experts' factors, N times the work, zeros
    but for the pair's own), and the backward is written out, working in place and keeping
    relu(h) alone. Measured on (1616, 2, 1024), one CPU thread, forward and backward: 40-43
    against 64-70 ms for the dense-in-rank sum with its own written-out backward. Rows are
    gathered with ``F.embedding``: 4x faster than ``index_select`` at these sizes.
    """

    @staticmethod
    def forward(ctx, base, z, gates, experts, up_b_scaled, down_a, num_experts: int):
        t, k = experts.shape
        rank = up_b_scaled.shape[0] // num_experts
        up_b_scaled, down_a = up_b_scaled.to(base.dtype), down_a.to(base.dtype)  # autocast's dtype, if on
        flat = experts.reshape(-1)
        order = torch.argsort(flat, stable=True)                    # pairs, expert by expert
        counts = torch.bincount(flat, minlength=num_experts).tolist()
        token = order.div(k, rounding_mode="floor")                 # each sorted pair's token
        rows = token * num_experts + flat[order]                    # its rank rows in z viewed (T N, r)
        g = gates.reshape(-1)[order].to(base.dtype).unsqueeze(-1)  # (P, 1)
        zs = F.embedding(rows, z.reshape(t * num_experts, rank))   # its expert's A x: (P, r)
        relu = F.embedding(token, base)                             # h_k, then relu(h_k): (P, 4d)
        weighted = torch.empty_like(relu)                           # G_k f(h_k)
        za = torch.empty_like(zs)                                   # G_k A_k f(h_k)
        blocks = [(slice(i, i + c), slice(e * rank, (e + 1) * rank))
                  for e, (i, c) in enumerate(zip(itertools.accumulate(counts, initial=0), counts))]
        for pairs, ranks in blocks:  # an expert's rows at a time: they stay in cache from op to op
            h = relu[pairs].addmm_(zs[pairs], up_b_scaled[ranks]).relu_()
            torch.mul(h, h, out=weighted[pairs]).mul_(g[pairs])
            torch.mm(weighted[pairs], down_a[ranks].T, out=za[pairs])
        mixed = base.new_zeros(base.shape).index_add_(0, token, weighted)
        za = base.new_zeros(t * num_experts, rank).index_copy_(0, rows, za)
        ctx.save_for_backward(order, token, rows, g, zs, relu, up_b_scaled, down_a)
        ctx.blocks = blocks
        return mixed, za.view(t, num_experts * rank)

    @staticmethod
    def backward(ctx, g_mixed, g_za):
        order, token, rows, g, zs, relu, up_b_scaled, down_a = ctx.saved_tensors
        t, rank = g_mixed.shape[0], zs.shape[1]
        g_za = F.embedding(rows, g_za.reshape(-1, rank).to(relu.dtype))                # (P, r)
        g_h = F.embedding(token, g_mixed.to(relu.dtype))        # d / d G_k f(h_k), then d / d h_k
        g_gate = g.new_empty(len(g))                            # d / d G_k
        g_up_b, g_down_a, g_zs = torch.empty_like(up_b_scaled), torch.empty_like(down_a), torch.empty_like(zs)
        for pairs, ranks in ctx.blocks:
            r, grad, gate = relu[pairs], g_h[pairs], g[pairs]
            grad.addmm_(g_za[pairs], down_a[ranks])
            act = r * r
            torch.mm((g_za[pairs] * gate).T, act, out=g_down_a[ranks])
            torch.linalg.vecdot(act, grad, out=g_gate[pairs])
            grad.mul_(r).mul_(2.0 * gate)                       # f'(h) = 2 relu(h), times G_k
            torch.mm(zs[pairs].T, grad, out=g_up_b[ranks])
            torch.mm(grad, up_b_scaled[ranks].T, out=g_zs[pairs])
        g_base = g_mixed.new_zeros(g_mixed.shape, dtype=relu.dtype).index_add_(0, token, g_h)
        g_z = g_zs.new_zeros(t * (up_b_scaled.shape[0] // rank), rank).index_copy_(0, rows, g_zs)
        g_gates = torch.empty_like(g_gate).index_copy_(0, order, g_gate)
        return g_base, g_z.view(t, -1), g_gates.view(t, -1), None, g_up_b, g_down_a, None


class MixLoRAFFN(nn.Module):
    """y = sum_k G(x)_k E_k(x),  E_k(x) = (W_down + dW_down^k) f((W_up + dW_up^k) x)   (eqs. 2, 6).

    All experts share the frozen base FFN (W_up, W_down); expert k owns a LoRA
    pair (A, B) on each linear, dW^k = (alpha / r) B_k A_k. Because W_down is
    linear and the K gates sum to one, sum_k G_k W_down f(h_k) =
    W_down (sum_k G_k f(h_k)): the base down projection runs once per token, not
    K times; only f and the rank-r deltas run per selected expert.

    Training (autograd on) has two exact evaluations, picked by size. Few
    tokens: every expert runs, weighted by the sparse gate vector G(x) (zero
    outside the top K), literally eq. 2. Many tokens (``_many_tokens``): f runs K
    times per token, not N; for relu^2 the (token, slot) pairs are grouped by
    expert, each group multiplied by its own expert's factors (``_GroupedReLU2``),
    otherwise all experts' A and B are one stacked matmul masked to each token's K
    experts ("dense in rank"). Fused inference (``_fused_forward``) is the
    dense-in-rank sum laid out slot-major and computed in place, or for one
    token (a decode step) the K slots as rows of a few fused matmuls.

    The router's full softmax of the last call is kept in ``last_router_probs``
    (T, N) for the load-balancing loss (eq. 9); fused inference skips it (None).
    """

    few_tokens_max = 8  # at most this many tokens: run every expert with sparse gates

    def __init__(self, mlp: nn.Module, hidden_size: int, num_experts: int, top_k: int,
                 rank: int, alpha: float, router_init_std: float):
        super().__init__()
        self.up_base, self.down_base, self.act = mlp.dense_h_to_4h, mlp.dense_4h_to_h, mlp.act
        relu_squared = isinstance(mlp.act, ReLUSquaredActivation)
        self.train_act = _ReLUSquared.apply if relu_squared else mlp.act
        # the training sum through _GroupedReLU2 (relu^2 only); False: dense in rank through
        # autograd, as before 2026-12-25 (the training benchmark's baseline)
        self.written_backward = relu_squared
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
        self.fused: _FusedWeights | None = None

    def fuse(self, on: bool) -> None:
        if not on:
            self.fused = None
            return
        n, r, s = self.num_experts, self.rank, self.scale
        inner = self.up_base.out_features
        hidden, k = self.down_base.out_features, self.router.top_k
        with torch.no_grad():
            up_w = torch.cat([self.up_base.weight, self.up_a, self.router.weight])
            entry_bytes = k * r * (2 * inner + hidden) * up_w.element_size()
            self.fused = _FusedWeights(
                up_w=up_w, up_bias=torch.cat([self.up_base.bias, up_w.new_zeros(n * r + n)]),
                up_b=s * self.up_b, down_a_t=self.down_a.T.contiguous(),
                down_base_w=self.down_base.weight.detach(), down_bias=self.down_base.bias.detach(),
                down_b=s * self.down_b,
                own_rows=(torch.arange(n)[:, None] == self.row_expert).to(up_w.dtype),
                slot_block=torch.block_diag(*[up_w.new_ones(1, r)] * k), chosen={},
                chosen_max=CHOSEN_CACHE_BYTES // entry_bytes, split=(inner, n * r, n), top_k=k,
                act_=_relu_squared_ if isinstance(self.act, ReLUSquaredActivation) else self.act)

    def forward(self, x: torch.Tensor, tail: int | None = None) -> torch.Tensor:
        """x (..., d) -> (..., d). ``tail``: x is (B, T, d) and only its last ``tail`` positions' outputs
        are computed, (B, tail, d); the router still reads all T, so ``last_router_probs`` (for the
        load-balancing loss) is what the whole sequence gives (MoreModel.decoder's tail)."""
        if self.fused is not None and not torch.is_grad_enabled():
            x = x if tail is None else x[:, -tail:]
            shape = x.shape
            return self._fused_forward(x.reshape(-1, shape[-1])).reshape(shape)
        gates, experts, self.last_router_probs = self.router(x.reshape(-1, x.shape[-1]))  # (B T, K)
        if tail is not None:
            b, k = x.shape[0], gates.shape[-1]
            gates, experts = (g.view(b, -1, k)[:, -tail:].reshape(-1, k) for g in (gates, experts))
            x = x[:, -tail:]
        shape = x.shape
        x = x.reshape(-1, shape[-1])                                  # (T, d)
        base, z = self.up_base(x), F.linear(x, self.up_a)
        if x.shape[0] <= self.few_tokens_max:
            mixed, za = self._every_expert(base, z, gates, experts)
        else:
            mixed, za = self._many_tokens(base, z, gates, experts)
        return torch.add(self.down_base(mixed), za @ self.down_b, alpha=self.scale).reshape(shape)

    def _fused_forward(self, x: torch.Tensor) -> torch.Tensor:
        """Inference with the fused copies; the renormalised top-K softmax is the softmax of
        the top-K logits (only the load-balancing loss needs the full softmax)."""
        fw = self.fused
        base, z, logits = F.linear(x, fw.up_w, fw.up_bias).split(fw.split, dim=1)
        top, experts = logits.topk(fw.top_k, dim=-1)
        gates = F.softmax(top, dim=-1)
        if self.last_router_probs is not None:
            self.last_router_probs = None
        if x.shape[0] == 1 and not torch.compiler.is_exporting():  # its cache of gathers is Python, not graph
            return self._one_token(fw, base, z, gates, experts)
        # Slot-major (K, T, .) dense in rank: the base add and gate products are contiguous broadcasts.
        (inner, n_r, _), k, t = fw.split, fw.top_k, x.shape[0]
        pick = F.embedding(experts.T, fw.own_rows)      # (K, T, N*r); a row lookup beats comparing ids
        h = ((z * pick).reshape(k * t, n_r) @ fw.up_b).view(k, t, inner).add_(base)         # h_k
        weighted = fw.act_(h).mul_(gates.T.unsqueeze(-1))                                  # G_k f(h_k)
        za = ((weighted.view(k * t, inner) @ fw.down_a_t).view(k, t, n_r) * pick).sum(0)  # sum_k G_k A_k f(h_k)
        return F.linear(_sum_slots(weighted), fw.down_base_w, fw.down_bias).addmm_(za, fw.down_b)

    @staticmethod
    def _one_token(fw: _FusedWeights, base, z, gates, experts) -> torch.Tensor:
        """A decode step, the K slots as K rows over the chosen experts' factors only.

        At this size the cost is the ops (a few microseconds each, whatever their work) and the
        weight bytes read. So this path reads W_down once, for the gated sum of the slots, and of
        the adapters only the K chosen experts' rank rows (gathered once per tuple of experts).
        Measured per action, interleaved in one process, against one matmul of the K rows with
        W_down and every expert's A_down: 13.0 against 13.96 ms (dense: 10.44 ms), the same bins
        on 2,000 dataset frames.
        """
        key = tuple(experts.view(-1).tolist())
        chosen = fw.chosen.get(key) or MixLoRAFFN._gather_chosen(fw, key)
        h = torch.addmm(base, z.index_select(1, chosen.rank_rows) * fw.slot_block, chosen.up_b)  # h_k: (K, 4d)
        f = fw.act_(h)                                                                           # f(h_k)
        za = gates @ (F.linear(f, chosen.down_a) * fw.slot_block)          # [G_k A_k f(h_k)]_k: (1, K r)
        return torch.addmm(F.linear(gates @ f, fw.down_base_w, fw.down_bias), za, chosen.down_b)

    @staticmethod
    def _gather_chosen(fw: _FusedWeights, key: tuple[int, ...]) -> _ChosenExperts:
        r = fw.split[1] // fw.split[2]
        rows = torch.cat([torch.arange(e * r, (e + 1) * r, device=fw.up_b.device) for e in key])
        chosen = _ChosenExperts(rank_rows=rows, up_b=fw.up_b[rows], down_a=fw.down_a_t.T[rows].contiguous(),
                                down_b=fw.down_b[rows])
        if len(fw.chosen) < fw.chosen_max:
            fw.chosen[key] = chosen
        return chosen

    def _every_expert(self, base, z, gates, experts):
        t, n, r = base.shape[0], self.num_experts, self.rank
        g = base.new_zeros(t, n).scatter_(1, experts, gates)                          # G(x): (T, N), K non-zero
        h = torch.baddbmm(base.unsqueeze(0), z.view(t, n, r).transpose(0, 1), self.up_b.view(n, r, -1),
                          alpha=self.scale)                                            # h_k: (N, T, 4d)
        weighted = self.train_act(h) * g.T.unsqueeze(-1)                               # G_k f(h_k)
        za = weighted @ self.down_a.view(n, r, -1).transpose(1, 2)                    # A_k G_k f(h_k): (N, T, r)
        return weighted.sum(0), za.transpose(0, 1).reshape(t, n * r)

    def _many_tokens(self, base, z, gates, experts):
        if self.written_backward:
            return _GroupedReLU2.apply(base, z, gates, experts, self.scale * self.up_b, self.down_a,
                                       self.num_experts)
        pick = (experts.unsqueeze(-1) == self.row_expert).to(base.dtype)             # (T, K, N*r)
        up = (z.unsqueeze(1) * pick) @ self.up_b                                     # B_k A_k x per slot
        a = self.train_act(torch.add(base.unsqueeze(1), up, alpha=self.scale))       # f(h_k): (T, K, 4d)
        mixed = (a * gates.unsqueeze(-1)).sum(1)  # sum_k G_k f(h_k); a (1 x K) @ (K x 4d) bmm per token was 2x slower
        za = ((a @ self.down_a.T) * pick * gates.unsqueeze(-1)).sum(1)               # sum_k G_k A_k f(h_k)
        return mixed, za
