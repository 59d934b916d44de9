"""The MoRE model: a Fuyu decoder (transformers' FuyuForCausalLM) with MixLoRA adapters.

    image (120x120) -> 64 patches of 15x15 -> linear projection --+
    instruction -> word tokens -> embeddings ----------------------+-> decoder x L -> action logits
    a^1 .. a^11 (teacher forcing / decoding) -> embeddings --------+

The weights live in a stock ``FuyuForCausalLM`` (so fuyu-8b loads with
``from_pretrained``); adapters replace its modules in place (``lora.py``).
The forward below walks the same modules (layer norms, fused QKV, q/k layer
norm, partial rotary, causal attention, FFN) as transformers' Persimmon code,
but with a preallocated KV cache and nothing else per token: transformers'
per-token overhead dominates at the small size (through its forward, the 12 action tokens of a
4-layer, 256-wide model took about 35 ms with the cache on 2 threads: under 30 Hz). A test checks
that it matches ``FuyuForCausalLM.forward``.

Variants (``ModelConfig.variant``):
  "more"  frozen backbone, MixLoRA FFN + one LoRA per attention linear (paper);
  "dense" frozen backbone, one LoRA per linear, no MoE ("w/o MoE");
  "full"  no adapters, every weight trains (QUART-like).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from more_ros import command
from more_ros.config import load_params
from more_ros.model.colours import COLOUR_SRGB
from more_ros.model.letters import LETTERS, PatchGlyphAffinity
from more_ros.model.lora import DenseLoRAFFN, LoRALinear, MixLoRAFFN
from more_ros.model.tokens import NUM_ACTION_TOKENS, FuyuPromptLayout, PromptLayout, WordTokenizer

VARIANTS = ("more", "dense", "full")
# Parts a fine-tune (--init-from) may add to a checkpoint trained without them: the ModelConfig
# flag -> the prefix of the part's parameter names.
ADDABLE_PARTS = {"colour_grounding": "colour_map.", "patch_positions": "patch_position",
                 "glyph_affinity": "glyph_affinity."}
# Config keys of removed experiments: a checkpoint that has one switched off still loads.
RETIRED_OFF_KEYS = ("colour_affinity",)


@dataclass
class ModelConfig:
    """Everything that fixes the architecture; stored in every checkpoint.

    The defaults are the embedded small model (trains on 2 CPU cores, decodes
    a 12-D command in well under 20 ms). ``backbone_dir`` set: a local
    fuyu-8b-shaped checkpoint directory, whose own config overrides the sizes.
    """

    variant: str = "more"
    hidden_size: int = 256
    num_layers: int = 2
    num_heads: int = 4
    intermediate_size: int = 1024
    image_size: int = 120
    patch_size: int = 15
    max_text_tokens: int = 24       # word tokens: the suites' instructions are 8-16
    rope_theta: float = 25000.0
    init_std: float = 0.02
    backbone_seed: int = 0          # the small backbone's weights are regenerated from it
    backbone_dir: str = ""          # local fuyu-8b directory ("" = small random backbone)
    num_experts: int = 8
    top_k: int = 2
    lora_rank: int = 8
    lora_alpha: float = 16.0
    router_init_std: float = 0.02
    extra_trainable: list = field(default_factory=list)  # backbone parameter name prefixes to train too
    colour_grounding: bool = False  # colour words embed as a learnt map of their sRGB (colours.py)
    patch_positions: bool = False   # a learnt position embedding per image patch (Fuyu has none)
    glyph_affinity: bool = False    # per patch, the named letter and where it is (letters.PatchGlyphAffinity)
    # Added to a glyph window's spread per pixel, so flat windows (floor, sky) do not score on noise.
    # The shipped weights were trained with 0.02; 0.005 matched dim (purple) boxes better.
    glyph_flat_floor: float = 0.02

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant {self.variant!r} unknown; known: {', '.join(VARIANTS)}")
        if self.image_size % self.patch_size:
            raise ValueError(f"image_size {self.image_size} is not a multiple of patch_size {self.patch_size}")
        if self.colour_grounding and self.backbone_dir:
            raise ValueError("colour_grounding needs the small model's word tokenizer (backbone_dir must be empty)")
        if self.glyph_affinity and self.backbone_dir:
            raise ValueError("glyph_affinity needs the small model's word tokenizer (backbone_dir must be empty)")
        self.extra_trainable = list(self.extra_trainable)

    @classmethod
    def from_dict(cls, values: dict) -> "ModelConfig":
        known = {f.name for f in fields(cls)}
        values = dict(values)
        switched_on = [key for key in RETIRED_OFF_KEYS if values.pop(key, False)]
        if switched_on:
            raise ValueError(f"model config uses {switched_on}, an experiment removed from more_ros "
                             "(it lives in the git history before 2026-12-18)")
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"unknown model config keys {sorted(unknown)}")
        return cls(**values)

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides) -> "ModelConfig":
        return cls.from_dict({**load_params(path, "more_model"), **overrides})

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @property
    def num_patches(self) -> int:
        return (self.image_size // self.patch_size) ** 2


def _small_fuyu_config(cfg: ModelConfig, tok: WordTokenizer):
    from transformers import FuyuConfig  # heavy (about 1 s): only building a backbone needs the Fuyu classes

    vocab = tok.vocab_size + NUM_ACTION_TOKENS
    return FuyuConfig(
        image_size=cfg.image_size, patch_size=cfg.patch_size, image_token_id=tok.IMAGE,
        text_config=dict(
            model_type="persimmon", vocab_size=vocab, hidden_size=cfg.hidden_size,
            intermediate_size=cfg.intermediate_size, num_hidden_layers=cfg.num_layers,
            num_attention_heads=cfg.num_heads, hidden_act="relu2", qk_layernorm=True,
            max_position_embeddings=512, layer_norm_eps=1e-5, initializer_range=cfg.init_std,
            rope_parameters={"rope_type": "default", "rope_theta": cfg.rope_theta, "partial_rotary_factor": 0.5},
            pad_token_id=tok.PAD, bos_token_id=tok.BOS, eos_token_id=tok.EOS,
        ),
    )


def _seeded_init(model: nn.Module, seed: int, std: float) -> None:
    """Deterministic init independent of transformers' init code: N(0, std) matrices, LN 1, bias 0.

    Drawn on the device the model was built on (a generator of that device's kind: the same
    seed gives other numbers on a GPU than on the CPU, where the shipped weights were drawn).
    """
    device = next(model.parameters()).device
    gen = torch.Generator(device=device).manual_seed(seed)
    with torch.no_grad():
        for name, p in sorted(model.named_parameters()):
            if p.ndim >= 2:
                p.copy_(torch.randn(p.shape, generator=gen, device=device) * std)
            else:
                p.fill_(0.0 if name.endswith("bias") else 1.0)


def weights_fingerprint(tensors: dict[str, torch.Tensor]) -> str:
    h = hashlib.sha256()
    for name in sorted(tensors):
        h.update(name.encode())
        h.update(tensors[name].detach().float().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def file_hash(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def build_backbone(cfg: ModelConfig):
    """-> (FuyuForCausalLM, PromptLayout, identity dict). Never downloads."""
    # heavy (seconds): ModelConfig and checkpoint headers are read without the Fuyu model classes
    from transformers import FuyuForCausalLM

    if not cfg.backbone_dir:
        tok = WordTokenizer()
        fuyu_cfg = _small_fuyu_config(cfg, tok)
        model = FuyuForCausalLM(fuyu_cfg)
        _seeded_init(model, cfg.backbone_seed, cfg.init_std)
        layout = PromptLayout(tok, num_patches=cfg.num_patches, max_text_tokens=cfg.max_text_tokens,
                              vocab_size=fuyu_cfg.text_config.vocab_size, pad_id=tok.PAD, bos_id=tok.BOS,
                              image_id=tok.IMAGE, boa_id=tok.BOA, action_offset=tok.vocab_size)
        identity = {"kind": "random", "seed": cfg.backbone_seed, "vocab_hash": tok.vocab_hash,
                    "config_hash": hashlib.sha256(fuyu_cfg.to_json_string().encode()).hexdigest()[:16],
                    # hashed on the CPU only: a GPU-built backbone is other numbers (and may be 9 B of them)
                    "fingerprint": weights_fingerprint(dict(model.state_dict()))
                    if model.lm_head.weight.device.type == "cpu" else None}
        return model, layout, identity
    from transformers import AutoTokenizer  # a local fuyu-8b directory only

    local = Path(cfg.backbone_dir)
    if not (local / "config.json").is_file():
        raise FileNotFoundError(f"backbone_dir {local} has no config.json (a local fuyu-8b directory is needed; "
                                "nothing is downloaded)")
    model = FuyuForCausalLM.from_pretrained(local, local_files_only=True)
    tok = AutoTokenizer.from_pretrained(local, local_files_only=True)
    vocab = model.config.text_config.vocab_size
    # FuyuProcessor's tokens: |SPEAKER| per image patch, |NEWLINE| after each row, pad id 0
    special = {name: tok.get_vocab().get(name) for name in ("|SPEAKER|", "|NEWLINE|", FuyuPromptLayout.BOA_STRING)}
    missing = [name for name, i in special.items() if i is None]
    if missing:
        raise ValueError(f"backbone_dir {local}: the tokenizer has no {missing} (not a Fuyu tokenizer)")
    if special["|SPEAKER|"] != model.config.image_token_id:
        raise ValueError(f"backbone_dir {local}: image_token_id {model.config.image_token_id} is not the "
                         f"tokenizer's |SPEAKER| ({special['|SPEAKER|']})")
    layout = FuyuPromptLayout(tok, row_width=cfg.image_size // cfg.patch_size, newline_id=special["|NEWLINE|"],
                              num_patches=cfg.num_patches, max_text_tokens=cfg.max_text_tokens,
                              vocab_size=vocab, pad_id=0, bos_id=tok.bos_token_id, image_id=special["|SPEAKER|"],
                              boa_id=special[FuyuPromptLayout.BOA_STRING], action_offset=vocab - NUM_ACTION_TOKENS)
    identity = {"kind": "local", "config_hash": file_hash(local / "config.json")}
    return model, layout, identity


def add_adapters(backbone, cfg: ModelConfig) -> None:
    """Insert the variant's adapters into every decoder layer and set requires_grad."""
    if cfg.variant == "full":
        backbone.requires_grad_(True)
        return
    backbone.requires_grad_(False)
    hidden = backbone.config.text_config.hidden_size
    for layer in backbone.model.language_model.layers:
        attn = layer.self_attn
        attn.query_key_value = LoRALinear(attn.query_key_value, cfg.lora_rank, cfg.lora_alpha)
        attn.dense = LoRALinear(attn.dense, cfg.lora_rank, cfg.lora_alpha)
        if cfg.variant == "more":
            layer.mlp = MixLoRAFFN(layer.mlp, hidden, cfg.num_experts, cfg.top_k, cfg.lora_rank,
                                   cfg.lora_alpha, cfg.router_init_std)
        else:
            layer.mlp = DenseLoRAFFN(layer.mlp, cfg.lora_rank, cfg.lora_alpha)
    for name, p in backbone.named_parameters():
        if any(name.startswith(prefix) for prefix in cfg.extra_trainable):
            p.requires_grad_(True)


def _rotary_matrices(cos: torch.Tensor, sin: torch.Tensor, head_dim: int) -> torch.Tensor:
    """Persimmon's partial rotary embedding as one (head_dim x head_dim) matrix per position.

    x @ M[p] == concat(x_rot * cos + rotate_half(x_rot) * sin, x_pass): the first
    ``cos.shape[-1]`` dims rotate in halves, the rest pass through unchanged.
    """
    positions, rot = cos.shape
    half = rot // 2
    m = torch.eye(head_dim).repeat(positions, 1, 1)
    idx = torch.arange(half)
    m[:, :rot, :rot] = torch.diag_embed(cos)
    m[:, idx + half, idx] = -sin[:, :half]   # out[j] gets -x[j + half] sin   (j < half)
    m[:, idx, idx + half] = sin[:, half:]    # out[j + half] gets +x[j] sin
    return m


def speculative_decode(first, again, draft: torch.Tensor | None = None, batch: int = 1,
                       device: torch.device | str = "cpu") -> tuple[torch.Tensor, int]:
    """Greedy decoding by guess and check (lossless speculative decoding with a given draft).

    ``first(guess)``: the prefix and the guess's action tokens a^1..a^11 in one causal pass ->
    each dimension's greedy bin given the guess before it (B, 12); ``again(guess)``: the same
    for dimensions 2..12 against the prefix's cached keys (B, 11). A bin is the greedy one when
    every guess before it is, so when a pass's bins equal the guess it was given they are all
    greedy. Otherwise the guess takes the pass's bins up to its first wrong dimension (those are
    right, and the one after them is right on the next pass: at most 12 passes, the step-by-step
    decode's count) and keeps the draft after it, which is usually right again: the previous
    frame's command mostly differs from this one's in a velocity or two and nowhere else
    (docs/experiments.md, "Guess-and-check decoding"). ``draft`` None (``batch`` rows on
    ``device``): every pass's bins are the next guess. Returns (bins, passes).
    """
    if draft is None:
        guess = torch.zeros(batch, command.NUM_DIMS, dtype=torch.long, device=device)
    else:
        guess = draft = draft.to(device=device, dtype=torch.long)
    bins = first(guess)
    passes = 1
    dims = torch.arange(command.NUM_DIMS, device=bins.device)
    while passes < command.NUM_DIMS:
        wrong = bins[:, :-1] != guess[:, :-1]
        if not wrong.any():
            break
        first_wrong = torch.where(wrong.any(1), wrong.to(torch.int8).argmax(1), command.NUM_DIMS)
        guess = bins if draft is None else torch.where(dims <= first_wrong[:, None], bins, draft)
        bins = torch.cat([bins[:, :1], again(guess)], dim=1)
        passes += 1
    return bins, passes


class KVCache:
    """Preallocated keys and values per layer: (B, heads, max_len, head_dim)."""

    def __init__(self, num_layers, batch, heads, max_len, head_dim, dtype, device):
        self.k = [torch.empty(batch, heads, max_len, head_dim, dtype=dtype, device=device) for _ in range(num_layers)]
        self.v = [torch.empty_like(k) for k in self.k]
        self.length = 0

    @classmethod
    def holding(cls, keys: list[torch.Tensor], values: list[torch.Tensor]) -> "KVCache":
        """A cache of the given keys and values (B, heads, P, head_dim) per layer, to be read only."""
        cache = cls.__new__(cls)
        cache.k, cache.v, cache.length = list(keys), list(values), keys[0].shape[2]
        return cache


# English one-letter words: they name a letter where nothing else does (MoreModel._named_letter).
WORD_LETTERS = ("a", "i")
LETTER_CUE = "letter"  # a one-letter word after it is the named letter whatever it is ("the letter a")


class MoreModel(nn.Module):
    """Fuyu backbone + adapters + the action-token layout; forward returns action logits."""

    def __init__(self, cfg: ModelConfig, device: str | torch.device | None = None):
        """``device``: build every tensor there (a fuyu-8b-sized model is never materialised on the CPU)."""
        super().__init__()
        if device is not None:
            with torch.device(device):
                self._build(cfg)
        else:
            self._build(cfg)

    def _build(self, cfg: ModelConfig) -> None:
        self.cfg = cfg
        backbone, self.layout, self.backbone_identity = build_backbone(cfg)
        add_adapters(backbone, cfg)
        self.backbone = backbone
        text = backbone.config.text_config
        self.num_heads = text.num_attention_heads
        self.head_dim = text.hidden_size // self.num_heads
        self.max_len = self.layout.prefix_len + command.NUM_DIMS
        lm = backbone.model.language_model
        positions = torch.arange(self.max_len).unsqueeze(0)
        with torch.no_grad():
            cos, sin = lm.rotary_emb(torch.zeros(1, dtype=torch.float32), positions)
        self.register_buffer("rope_cos", cos[0], persistent=False)  # (max_len, rotary dims)
        self.register_buffer("rope_sin", sin[0], persistent=False)
        self.register_buffer("rope", _rotary_matrices(cos[0], sin[0], self.head_dim), persistent=False)
        self.colour_map = None
        self.grounded_token_ids: frozenset[int] = frozenset()  # words embedded from prior knowledge
        if cfg.colour_grounding:
            self._add_colour_grounding(text.vocab_size, text.hidden_size)
        self.patch_position = None
        if cfg.patch_positions:
            self.patch_position = nn.Parameter(torch.zeros(cfg.num_patches, text.hidden_size))
        self.glyph_affinity = None
        if cfg.glyph_affinity:
            self._add_glyph_affinity(text.vocab_size, text.hidden_size)

    def _add_colour_grounding(self, vocab_size: int, hidden: int) -> None:
        """Per token id: its colour word's sRGB and whether it is one (a lookup, so embed stays batched)."""
        srgb, is_colour = torch.zeros(vocab_size, 3), torch.zeros(vocab_size, dtype=torch.bool)
        for word, rgb in COLOUR_SRGB.items():
            token = self.layout.tokenizer.word_ids.get(word)
            if token is not None:
                srgb[token], is_colour[token] = torch.tensor(rgb), True
        self.register_buffer("colour_srgb", srgb, persistent=False)
        self.register_buffer("is_colour", is_colour, persistent=False)
        self.grounded_token_ids = frozenset(torch.nonzero(is_colour).flatten().tolist())
        self.colour_map = nn.Linear(3, hidden)
        # a from-scratch start: grounded vectors of the same scale as the frozen word embeddings
        self.fit_colour_map(sorted(COLOUR_SRGB))

    def _add_glyph_affinity(self, vocab_size: int, hidden: int) -> None:
        """Per token id: its index in letters.LETTERS if it is a one-letter word, else -1."""
        letter_index = torch.full((vocab_size,), -1, dtype=torch.long)
        for i, letter in enumerate(LETTERS):
            token = self.layout.tokenizer.word_ids.get(letter)
            if token is not None:
                letter_index[token] = i
        self.register_buffer("letter_index", letter_index, persistent=False)
        word_letter = torch.zeros(vocab_size, dtype=torch.bool)
        for word in WORD_LETTERS:
            token = self.layout.tokenizer.word_ids.get(word)
            if token is not None:
                word_letter[token] = True
        self.register_buffer("word_letter", word_letter, persistent=False)
        self.letter_cue_id = self.layout.tokenizer.word_ids.get(LETTER_CUE, -1)
        self.glyph_affinity = PatchGlyphAffinity(hidden, self.cfg.image_size, self.cfg.patch_size,
                                                 self.cfg.glyph_flat_floor)

    def fit_colour_map(self, words: list[str]) -> None:
        """Least-squares affine map from these colour words' sRGB to their frozen word embeddings.

        Used when a checkpoint trained without grounding is fine-tuned with it: fitted on the colours
        that checkpoint learnt, their grounded embeddings start near the vectors it knows.
        """
        ids = [self.layout.tokenizer.word_ids[w] for w in words]
        targets = self.backbone.model.language_model.embed_tokens.weight.detach()[ids].cpu().double()
        x = torch.cat([self.colour_srgb[ids].cpu(), torch.ones(len(ids), 1)], dim=1).double()
        solution = torch.linalg.lstsq(x, targets, driver="gelsd").solution.float()  # on the CPU: any device
        with torch.no_grad():  # minimum-norm solution: exact for up to four colours
            self.colour_map.weight.copy_(solution[:3].T)
            self.colour_map.bias.copy_(solution[3])

    # -- pieces -------------------------------------------------------------------
    @property
    def layers(self):
        return self.backbone.model.language_model.layers

    def moe_layers(self) -> list[MixLoRAFFN]:
        return [layer.mlp for layer in self.layers if isinstance(layer.mlp, MixLoRAFFN)]

    def router_probs(self) -> list[torch.Tensor]:
        """Each MoE layer's router softmax (T, N) from the last forward."""
        return [m.last_router_probs for m in self.moe_layers()]

    def embed(self, patches: torch.Tensor | None, ids: torch.Tensor,
              unseen: tuple[torch.Tensor, torch.Tensor] | None = None, glyphs: bool | None = None,
              letter_table: torch.Tensor | None = None) -> torch.Tensor:
        """Image patches go where the placeholders are: the first num_patches positions.

        ``unseen`` (mask (B, P) bool, vectors (B, P, d)) over the first P positions (the prefix):
        the masked ones take the given vectors instead of their token's embedding
        (PromptLayout.unseen_word_noise). ``glyphs``: whether the glyph features are computed
        (None: where an instruction names a letter, ``names_letter``; a static graph is traced
        one way or the other, and rows that name no letter get zeros either way). ``letter_table``:
        the patches' every-letter scores (``PatchGlyphAffinity.letter_table``), read instead of
        matching the named letter here.
        """
        if self.layout.newline_id is not None:  # Fuyu's own layout: as FuyuForCausalLM places the patches
            if unseen is not None:
                raise ValueError("unseen-word noise needs the small model's layout")
            embeds = self.backbone.model.language_model.embed_tokens(ids)
            if patches is None:
                return embeds
            vision = self.backbone.model.vision_embed_tokens(patches.to(embeds.dtype))
            return embeds.masked_scatter((ids == self.layout.image_id)[..., None], vision)
        text_from = 0 if patches is None else patches.shape[1]
        text_ids = ids[:, text_from:]
        text = self.backbone.model.language_model.embed_tokens(text_ids)
        if self.colour_map is not None:
            grounded = self.colour_map(self.colour_srgb[text_ids]).to(text.dtype)
            text = torch.where(self.is_colour[text_ids, None], grounded, text)
        if unseen is not None:
            mask, vectors = unseen
            covered = mask.shape[1] - text_from
            noisy = torch.where(mask[:, text_from:, None], vectors[:, text_from:].to(text.dtype), text[:, :covered])
            text = torch.cat([noisy, text[:, covered:]], dim=1)
        if patches is None:
            return text
        vision = self.backbone.model.vision_embed_tokens(patches.to(text.dtype))
        if self.patch_position is not None:
            vision = vision + self.patch_position.to(vision.dtype)
        if self.glyph_affinity is not None:
            letter, named = self._named_letter(text_ids)
            if glyphs is None:  # the feature is zero where no letter is named: skip the matching
                glyphs = bool(named.any())
            if glyphs:
                vision = vision + self.glyph_affinity(patches, letter, named, letter_table).to(vision.dtype)
        return torch.cat([vision, text], dim=1)

    def names_letter(self, ids: torch.Tensor) -> bool:
        """Whether ``embed`` computes glyph features for these prefix ids (B, P): some row names a letter."""
        if self.glyph_affinity is None or self.layout.newline_id is not None:
            return False
        return bool(self._named_letter(ids[:, self.cfg.num_patches:])[1].any())

    def _named_letter(self, text_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The letter each instruction names (B,) as an index into LETTERS, and whether it names one.

        The named letter is the first one-letter word right after "letter"; failing that, the first
        other than the English words "a" and "i" (in "go to a box marked c" it is c); failing that,
        the first one-letter word. So "... with a trotting gait" still counts as naming the letter a,
        as the shipped weights were trained: the policy learns from the instruction's other words
        when the feature is noise.
        """
        is_letter = self.letter_index[text_ids] >= 0
        after_cue = torch.zeros_like(is_letter)
        after_cue[:, 1:] = text_ids[:, :-1] == self.letter_cue_id
        rank = is_letter.long() * (1 + (~self.word_letter[text_ids]).long() + 2 * after_cue.long())
        # the best-ranked one-letter word, the first of equals (argmax returns the first maximum)
        first = rank.argmax(1)
        token = text_ids.gather(1, first[:, None])[:, 0]
        return self.letter_index[token].clamp_min(0), is_letter.any(1)

    def _rotate(self, x: torch.Tensor, start: int) -> torch.Tensor:
        """Partial rotary embedding of x (B, H, T, head_dim) at positions [start, start+T).

        One token: a single (head_dim x head_dim) matmul (cheapest per step);
        many tokens: the elementwise form (cheapest per sequence). Same numbers.
        """
        t = x.shape[-2]
        if t == 1:
            return x @ self.rope[start]
        cos, sin = self.rope_cos[start:start + t], self.rope_sin[start:start + t]
        rot, rest = x[..., :cos.shape[-1]], x[..., cos.shape[-1]:]
        half = cos.shape[-1] // 2
        rotated = torch.cat([-rot[..., half:], rot[..., :half]], dim=-1)
        return torch.cat([rot * cos + rotated * sin, rest], dim=-1)

    def decoder(self, h: torch.Tensor, start: int = 0, cache: KVCache | None = None,
                attended: torch.Tensor | None = None, tail: int | None = None) -> torch.Tensor:
        """Hidden states (B, T, d) at positions [start, start+T) -> final-normed states.

        ``tail``: only the last ``tail`` positions' states are wanted (B, tail, d), as the training
        forward reads them; the last layer's FFN then runs on those alone (no later layer reads the
        others), and its router still on every position, so the load-balancing loss is unchanged.

        With ``cache``: keys/values are written at those positions and the
        queries attend to everything cached before them (causal); a chunk of several tokens
        after position 0 reads the cache and writes nothing (the recheck pass, whose positions
        are computed anew each time). Without:
        plain causal self-attention over the T positions (start must be 0).
        ``attended`` (B, start+T) bool: the keys that may be read (PromptLayout.attended);
        None: all of them.
        """
        b, t, d = h.shape
        chunk = t > 1 and start > 0  # several tokens after cached positions (the recheck pass)
        if chunk and cache is None:
            raise ValueError("a multi-token chunk after position 0 needs the cache of the positions before it")
        mask = None
        if chunk:  # query i reads keys up to start + i
            query = torch.arange(start, start + t, device=h.device)[:, None]
            keys = torch.arange(start + t, device=h.device)[None]
            mask = keys <= query
            if attended is not None:  # and itself always, so that a padding row is not empty
                mask = (attended[:, None, None, :start + t] & mask) | (keys == query)
        elif attended is not None:
            mask = attended[:, None, None, :start + t]
            if t > 1:  # causal, and each position itself, so that a padding row is not empty
                causal = torch.ones(t, t, dtype=torch.bool, device=h.device).tril()
                mask = (mask & causal) | torch.eye(t, dtype=torch.bool, device=h.device)
        for i, layer in enumerate(self.layers):
            attn = layer.self_attn
            qkv = attn.query_key_value(layer.input_layernorm(h)).view(b, t, self.num_heads, 3, self.head_dim)
            q = attn.q_layernorm(qkv[..., 0, :]).transpose(1, 2)
            k = attn.k_layernorm(qkv[..., 1, :]).transpose(1, 2)
            v = qkv[..., 2, :].transpose(1, 2)
            q, k = self._rotate(q, start), self._rotate(k, start)
            if chunk:  # read the cache, leave it as it was
                k = torch.cat([cache.k[i][:, :, :start], k], dim=2)
                v = torch.cat([cache.v[i][:, :, :start], v], dim=2)
            elif cache is not None:
                cache.k[i][:, :, start:start + t] = k
                cache.v[i][:, :, start:start + t] = v
                k, v = cache.k[i][:, :, :start + t], cache.v[i][:, :, :start + t]
            if mask is None:
                out = F.scaled_dot_product_attention(q, k, v, is_causal=t > 1)
            else:
                out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
            h = h + attn.dense(out.transpose(1, 2).reshape(b, t, d))
            if tail is not None and i == len(self.layers) - 1:
                x = layer.post_attention_layernorm(h)
                ffn = layer.mlp(x, tail=tail) if isinstance(layer.mlp, MixLoRAFFN) else layer.mlp(x[:, -tail:])
                h = h[:, -tail:] + ffn
            else:
                h = h + layer.mlp(layer.post_attention_layernorm(h))
        return self.backbone.model.language_model.final_layernorm(h)

    def lm_head(self, h: torch.Tensor, vocab: slice | None = None) -> torch.Tensor:
        w = self.backbone.lm_head.weight
        return F.linear(h, w if vocab is None else w[vocab])

    # -- training forward -----------------------------------------------------------
    def forward(self, patches: torch.Tensor, prefix_ids: torch.Tensor, action_ids: torch.Tensor | None = None,
                unseen: tuple[torch.Tensor, torch.Tensor] | None = None, every_position: bool = False,
                letter_table: torch.Tensor | None = None) -> torch.Tensor:
        """Teacher-forced logits over the vocabulary at the action positions.

        With ``action_ids`` (B, 12): (B, 12, V), row i predicting dimension i from
        a^1..a^(i-1) (paper eq. 4). Without: (B, 1, V), the first dimension's logits.
        ``unseen``: prefix positions with replaced embeddings (see ``embed``).
        ``every_position``: the last layer's FFN runs at every position, not only at the action
        positions (``decoder``'s tail): the same logits, more work; the benchmark's baseline.
        ``letter_table``: the glyph features' every-letter scores of these patches (see ``embed``).
        """
        ids = prefix_ids if action_ids is None else torch.cat([prefix_ids, action_ids[:, :-1]], dim=1)
        n = 1 if action_ids is None else command.NUM_DIMS
        embeds = self.embed(patches, ids, unseen, letter_table=letter_table)
        h = self.decoder(embeds, attended=self.layout.attended(ids), tail=None if every_position else n)
        return self.lm_head(h[:, -n:])

    # -- decoding -------------------------------------------------------------------
    @torch.inference_mode()  # no autograd bookkeeping at all: measured faster than no_grad per op
    def decode(self, patches: torch.Tensor, prefix_ids: torch.Tensor, use_cache: bool = True,
               draft: torch.Tensor | None = None) -> torch.Tensor:
        """Greedy autoregressive decode of the 12 bins (B, 12), argmax over each dimension's valid bins.

        use_cache=True: the prefix runs once, then one token per step against the
        KV cache. use_cache=False: the whole sequence is recomputed for every
        token (the baseline of the kv_cache_speedup benchmark). ``draft`` (B, 12): a guess
        of the bins (the previous frame's, say), checked as ``speculative_decode`` does: the
        same greedy bins, in fewer passes when the guess is right.
        """
        embeds, attended = self.embed(patches, prefix_ids), self.layout.attended(prefix_ids)
        if draft is not None:
            return self.decode_speculative(embeds, draft, attended)[0]
        return self.decode_embeds(embeds, attended, use_cache)

    def decode_embeds(self, embeds: torch.Tensor, attended: torch.Tensor | None = None,
                      use_cache: bool = True) -> torch.Tensor:
        """``decode`` from the prefix's embeddings (B, P, d) on, one token per step."""
        b = embeds.shape[0]
        bins = torch.empty(b, command.NUM_DIMS, dtype=torch.long, device=embeds.device)
        attended = self._with_actions(attended)
        cache = self._cache(embeds) if use_cache else None
        h = self.decoder(embeds, 0, cache, attended)[:, -1]
        pos = embeds.shape[1]
        for dim in range(command.NUM_DIMS):
            bins[:, dim] = self.lm_head(h, self.layout.dim_slice(dim)).argmax(-1)
            if dim == command.NUM_DIMS - 1:
                break
            token = self.action_embeds(bins[:, dim:dim + 1], dim)
            if use_cache:
                h = self.decoder(token, pos, cache, attended)[:, -1]
                pos += 1
            else:
                embeds = torch.cat([embeds, token], dim=1)
                h = self.decoder(embeds, attended=attended)[:, -1]
        return bins

    def decode_speculative(self, embeds: torch.Tensor, draft: torch.Tensor | None,
                           attended: torch.Tensor | None = None) -> tuple[torch.Tensor, int]:
        """``decode_embeds``'s bins by guess and check (speculative_decode): (bins, passes)."""
        attended = self._with_actions(attended)
        cache = self._cache(embeds)
        return speculative_decode(lambda guess: self.guess_pass(embeds, guess, cache, attended),
                                  lambda guess: self.recheck_pass(guess, cache, embeds.shape[1], attended),
                                  draft, embeds.shape[0], embeds.device)

    def guess_pass(self, embeds: torch.Tensor, guess: torch.Tensor, cache: KVCache,
                   attended: torch.Tensor | None = None) -> torch.Tensor:
        """The prefix (B, P, d) and the guess's action tokens a^1..a^11 in one causal pass, the keys
        written to ``cache`` -> every dimension's greedy bin given the guess before it (B, 12)."""
        h = self.decoder(torch.cat([embeds, self.action_embeds(guess[:, :-1])], dim=1), 0, cache, attended)
        return self.greedy_bins(h[:, embeds.shape[1] - 1:])

    def recheck_pass(self, guess: torch.Tensor, cache: KVCache, prefix_len: int,
                     attended: torch.Tensor | None = None) -> torch.Tensor:
        """``guess_pass`` again for a new guess, the prefix's keys read from ``cache``: the bins of
        dimensions 2..12 (B, 11); the first dimension's depends on the prefix alone."""
        return self.greedy_bins(self.decoder(self.action_embeds(guess[:, :-1]), prefix_len, cache, attended), 1)

    def action_embeds(self, bins: torch.Tensor, first_dim: int = 0) -> torch.Tensor:
        """Bins (B, n) of dimensions first_dim.. -> their action tokens' embeddings (B, n, d)."""
        dims = torch.arange(first_dim, first_dim + bins.shape[1], device=bins.device)
        ids = self.layout.action_offset + dims * command.NUM_BINS + bins
        return self.backbone.model.language_model.embed_tokens(ids)

    def greedy_bins(self, h: torch.Tensor, first_dim: int = 0) -> torch.Tensor:
        """Final states (B, n, d), position i predicting dimension first_dim + i -> greedy bins (B, n)."""
        return torch.stack([self.lm_head(h[:, i], self.layout.dim_slice(first_dim + i)).argmax(-1)
                            for i in range(h.shape[1])], dim=1)

    def _cache(self, embeds: torch.Tensor) -> KVCache:
        return KVCache(len(self.layers), embeds.shape[0], self.num_heads, self.max_len, self.head_dim,
                       embeds.dtype, embeds.device)

    @staticmethod
    def _with_actions(attended: torch.Tensor | None) -> torch.Tensor | None:
        """Room in ``attended`` for the action tokens, which are always read."""
        return None if attended is None else F.pad(attended, (0, command.NUM_DIMS), value=True)

    # -- bookkeeping ---------------------------------------------------------------
    def fuse_adapters(self, on: bool = True) -> None:
        """Merged inference copies of the adapter weights on or off (lora.py): same outputs, fewer ops.

        Used only with autograd off; switching to train mode or loading weights turns it off.
        """
        for module in self.modules():
            if module is not self and hasattr(module, "fuse"):
                module.fuse(on)

    def train(self, mode: bool = True):
        if mode:
            self.fuse_adapters(False)  # training changes the weights the merged copies came from
        return super().train(mode)

    def trainable_state(self) -> dict[str, torch.Tensor]:
        return {n: p for n, p in self.named_parameters() if p.requires_grad}

    def param_counts(self) -> dict[str, int]:
        total = sum(p.numel() for p in self.parameters())
        trainable = sum(p.numel() for p in self.parameters() if p.requires_grad)
        inactive = 0  # LoRA weights of the N - K experts a token does not visit
        for m in self.moe_layers():
            per_expert = (m.up_a.numel() + m.up_b.numel() + m.down_a.numel() + m.down_b.numel()) // m.num_experts
            inactive += per_expert * (m.num_experts - m.router.top_k)
        return {"total": total, "trainable": trainable, "active_per_token": total - inactive}
