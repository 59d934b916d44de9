"""MoRE model: adapters, routing, the lean forward vs transformers', decoding, fuyu-8b shape."""
import numpy as np
import pytest
import torch

from more_ros import command
from more_ros.model import lora
from more_ros.model.letters import LETTERS
from more_ros.model.lora import MixLoRAFFN
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.tokens import NUM_ACTION_TOKENS, WordTokenizer, patchify

TINY = dict(hidden_size=64, num_layers=2, num_heads=2, intermediate_size=256, max_text_tokens=24)


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _inputs(model, batch=2, seed=0):
    gen = torch.Generator().manual_seed(seed)
    images = torch.randint(0, 256, (batch, 120, 120, 3), dtype=torch.uint8, generator=gen)
    prefix = model.layout.prefix_ids(["go to the red cube", "crawl under the bar", "", "unload"][:batch])
    bins = torch.randint(0, command.NUM_BINS, (batch, command.NUM_DIMS), generator=gen)
    return patchify(images, 15), prefix, bins


def _randomise_lora_b(model):
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("lora_b") or name.endswith("up_b") or name.endswith("down_b"):
                p.copy_(torch.randn(p.shape, generator=gen) * 0.05)


@pytest.mark.parametrize("variant", ["more", "dense"])
def test_zero_lora_b_equals_base_model(variant):
    base = MoreModel(ModelConfig(variant="full", **TINY)).eval()
    adapted = MoreModel(ModelConfig(variant=variant, **TINY)).eval()
    patches, prefix, bins = _inputs(base)
    ids = base.layout.action_ids(bins)
    with torch.no_grad():
        expected = base(patches, prefix, ids)
        got = adapted(patches, prefix, ids)
        assert torch.allclose(got, expected, atol=1e-5)
        _randomise_lora_b(adapted)
        assert not torch.allclose(adapted(patches, prefix, ids), expected, atol=1e-3)


@pytest.mark.parametrize("variant", ["more", "dense", "full"])
def test_lean_forward_matches_transformers_fuyu(variant):
    model = MoreModel(ModelConfig(variant=variant, **TINY)).eval()
    _randomise_lora_b(model)
    patches, prefix, bins = _inputs(model)
    ids = model.layout.action_ids(bins)
    with torch.no_grad():
        ours = model(patches, prefix, ids)
        full_ids = torch.cat([prefix, ids[:, :-1]], dim=1)
        theirs = model.backbone(input_ids=full_ids, pixel_values=patches, use_cache=False).logits[:, -12:]
    assert torch.allclose(ours, theirs, atol=1e-4), (ours - theirs).abs().max()


def test_gradients_reach_only_adapters_and_routers():
    model = MoreModel(ModelConfig(variant="more", **TINY))
    _randomise_lora_b(model)
    patches, prefix, bins = _inputs(model)
    model(patches, prefix, model.layout.action_ids(bins)).logsumexp(-1).mean().backward()
    adapter_words = ("lora_a", "lora_b", "up_a", "up_b", "down_a", "down_b", "router.weight")
    for name, p in model.named_parameters():
        is_adapter = name.endswith(adapter_words)
        assert p.requires_grad == is_adapter, name
        if is_adapter:
            assert p.grad is not None and p.grad.abs().sum() > 0, name
        else:
            assert p.grad is None, name


@pytest.mark.parametrize("variant", ["more", "dense", "full"])
def test_the_training_forward_skips_the_last_ffn_where_no_loss_reads_with_the_same_result(variant):
    """Only the action positions' last-layer FFN runs by default: the same logits, router
    probabilities (the load-balancing loss) and gradients as running it at every position."""
    model = MoreModel(ModelConfig(variant=variant, **TINY))
    _randomise_lora_b(model)
    patches, prefix, bins = _inputs(model, batch=3)
    ids = model.layout.action_ids(bins)
    results = []
    for every_position in (True, False):
        model.zero_grad()
        logits = model(patches, prefix, ids, every_position=every_position)
        probs = [p.detach().clone() for p in model.router_probs()]
        logits.logsumexp(-1).mean().backward()
        grads = {n: p.grad.clone() for n, p in model.named_parameters() if p.requires_grad}
        results.append((logits.detach(), probs, grads))
    (full, full_probs, full_grads), (tail, tail_probs, tail_grads) = results
    assert torch.allclose(tail, full, atol=1e-5)
    assert len(tail_probs) == len(full_probs) == (2 if variant == "more" else 0)
    for a, b in zip(tail_probs, full_probs):
        assert a.shape == b.shape and torch.allclose(a, b, atol=1e-6)
    assert tail_grads.keys() == full_grads.keys()
    for name in full_grads:
        assert torch.allclose(tail_grads[name], full_grads[name], atol=1e-6, rtol=1e-4), name


def test_top_k_routing_picks_k_experts_per_token():
    model = MoreModel(ModelConfig(variant="more", num_experts=6, top_k=2, **TINY)).eval()
    ffn = model.moe_layers()[0]
    x = torch.randn(37, 64)
    gates, experts, probs = ffn.router(x)
    assert experts.shape == (37, 2) and gates.shape == (37, 2) and probs.shape == (37, 6)
    assert all(len(set(row.tolist())) == 2 for row in experts)
    assert torch.allclose(gates.sum(-1), torch.ones(37))
    # the kept experts are the two most probable, gates their renormalised probabilities
    top = probs.topk(2, dim=-1)
    assert torch.equal(experts, top.indices)
    assert torch.allclose(gates, top.values / top.values.sum(-1, keepdim=True))


@pytest.mark.parametrize("top_k", [1, 2, 3])
def test_moe_output_is_gate_weighted_sum_of_experts(top_k):
    """Eq. 2 / eq. 6 written out per expert, against the layer (every evaluation path)."""
    model = MoreModel(ModelConfig(variant="more", top_k=top_k, **TINY)).eval()
    _randomise_lora_b(model)
    ffn: MixLoRAFFN = model.moe_layers()[0]
    x = torch.randn(12, 64)
    r, s = ffn.rank, ffn.scale
    with torch.no_grad():
        gates, experts, _ = ffn.router(x)
        expected = torch.zeros(12, 64)
        for t in range(12):
            for g, k in zip(gates[t], experts[t].tolist()):
                rows = slice(k * r, (k + 1) * r)
                w_up = ffn.up_base.weight + s * ffn.up_b[rows].T @ ffn.up_a[rows]
                w_down = ffn.down_base.weight + s * ffn.down_b[rows].T @ ffn.down_a[rows]
                hidden = ffn.act(x[t] @ w_up.T + ffn.up_base.bias)
                expected[t] += g * (hidden @ w_down.T + ffn.down_base.bias)
        for fused in (False, True):  # training weights, merged inference copies
            ffn.fuse(fused)
            for few_max in (0, 100):  # dense in rank, every expert with sparse gates
                ffn.few_tokens_max = few_max
                assert torch.allclose(ffn(x), expected, atol=1e-5)
                one_at_a_time = torch.cat([ffn(x[t:t + 1]) for t in range(12)])  # decode steps
                assert torch.allclose(one_at_a_time, expected, atol=1e-5)


@pytest.mark.parametrize("top_k", [1, 2, 3])
def test_the_grouped_sum_and_its_written_out_backward_match_autograd(top_k):
    """The relu^2 training sum grouped by expert (its own backward) against the dense-in-rank sum
    through autograd and against every expert with sparse gates (eq. 2 literally): outputs and
    every gradient; then with an expert that no token chose."""
    model = MoreModel(ModelConfig(variant="more", top_k=top_k, **TINY))
    _randomise_lora_b(model)
    ffn: MixLoRAFFN = model.moe_layers()[0]
    x = torch.randn(40, 64, generator=torch.Generator().manual_seed(3))
    upstream = torch.randn(40, 64, generator=torch.Generator().manual_seed(4))
    results = {}
    assert ffn.written_backward  # as a Fuyu backbone's relu^2 layer has it
    for path, written, few_max in (("written", True, 0), ("autograd", False, 0), ("every", True, 100)):
        ffn.written_backward, ffn.few_tokens_max = written, few_max
        x_in = x.clone().requires_grad_()
        ffn.zero_grad()
        out = ffn(x_in)
        (out * upstream).sum().backward()
        results[path] = [out.detach(), x_in.grad] + [p.grad.clone() for p in ffn.parameters() if p.requires_grad]
    for path in ("autograd", "every"):
        for got, expected in zip(results["written"], results[path]):
            assert torch.allclose(got, expected, atol=1e-5, rtol=1e-4), path
    with torch.autocast("cpu", dtype=torch.bfloat16):  # bf16 training runs it too
        out = ffn(x.clone().requires_grad_())
    (out.float() * upstream).sum().backward()
    assert all(p.grad.dtype == torch.float32 for p in ffn.parameters() if p.requires_grad)

    gen = torch.Generator().manual_seed(5)
    n, r, inner = ffn.num_experts, ffn.rank, ffn.up_base.out_features
    experts = torch.stack([torch.randperm(n - 1, generator=gen)[:top_k] + 1 for _ in range(40)])  # never 0
    inputs = [torch.randn(40, inner, generator=gen), torch.randn(40, n * r, generator=gen),
              torch.rand(40, top_k, generator=gen)]
    weights = [torch.randn(40, inner, generator=gen), torch.randn(40, n * r, generator=gen)]
    sums = {}
    for written in (True, False):
        ffn.written_backward = written
        ffn.zero_grad()
        leaves = [t.clone().requires_grad_() for t in inputs]
        mixed, za = ffn._many_tokens(*leaves, experts)
        ((mixed * weights[0]).sum() + (za * weights[1]).sum()).backward()
        sums[written] = [mixed, za] + [t.grad for t in leaves] + [ffn.up_b.grad, ffn.down_a.grad]
    for got, expected in zip(sums[True], sums[False]):
        assert torch.allclose(got, expected, atol=1e-5, rtol=1e-4)
    assert not sums[True][-1][:r].any()  # expert 0's A_down: no gradient


def test_a_decode_step_gathers_the_chosen_experts_when_their_cache_is_full(monkeypatch):
    model = MoreModel(ModelConfig(variant="more", **TINY)).eval()
    _randomise_lora_b(model)
    ffn: MixLoRAFFN = model.moe_layers()[0]
    x = torch.randn(12, 64)
    with torch.no_grad():
        expected = ffn(x)  # training weights, all tokens at once
        for cache_bytes, cached in ((lora.CHOSEN_CACHE_BYTES, True), (0, False)):
            monkeypatch.setattr(lora, "CHOSEN_CACHE_BYTES", cache_bytes)
            ffn.fuse(True)
            steps = torch.cat([ffn(x[t:t + 1]) for t in range(12)])
            assert torch.allclose(steps, expected, atol=1e-5)
            tuples = {tuple(e) for e in ffn.router(x)[1].tolist()}
            assert set(ffn.fused.chosen) == (tuples if cached else set())


@pytest.mark.parametrize("variant", ["more", "dense"])
def test_fused_inference_matches_training_weights_and_is_dropped_on_change(variant):
    model = MoreModel(ModelConfig(variant=variant, **TINY)).eval()
    _randomise_lora_b(model)
    patches, prefix, bins = _inputs(model, batch=3)
    with torch.no_grad():
        logits = model(patches, prefix, model.layout.action_ids(bins))
    decoded = model.decode(patches, prefix)
    model.fuse_adapters()
    with torch.no_grad():
        assert torch.allclose(model(patches, prefix, model.layout.action_ids(bins)), logits, atol=1e-5)
    assert torch.equal(model.decode(patches, prefix), decoded)
    # with autograd on, the trainable weights are used (the merged copies carry no gradient)
    model(patches, prefix, model.layout.action_ids(bins)).sum().backward()
    assert all(p.grad is not None for p in model.trainable_state().values())
    model.train()
    assert all(getattr(m, "fused", None) is None and getattr(m, "merged_weight", None) is None
               for m in model.modules())


def test_decoding_emits_only_valid_bins_and_cache_matches_no_cache():
    model = MoreModel(ModelConfig(variant="more", **TINY)).eval()
    _randomise_lora_b(model)
    # make invalid ids the most likely ones: decoding must still pick valid bins
    with torch.no_grad():
        model.backbone.lm_head.weight[:model.layout.action_offset] *= 50.0
        model.backbone.lm_head.weight[model.layout.dim_slice(3)] *= 50.0
    patches, prefix, _ = _inputs(model, batch=3)
    bins = model.decode(patches, prefix, use_cache=True)
    assert bins.shape == (3, 12) and bins.min() >= 0 and bins.max() < command.NUM_BINS
    assert torch.equal(bins, model.decode(patches, prefix, use_cache=False))
    with torch.no_grad():  # greedy: each bin is the argmax of its dimension given the previous ones
        logits = model(patches, prefix, model.layout.action_ids(bins))
    assert torch.equal(model.layout.action_logits(logits).argmax(-1), bins)
    assert command.decode(bins.numpy()).shape == (3, 12)


@pytest.mark.parametrize("variant", ["more", "dense"])
def test_guess_and_check_decodes_the_greedy_bins_whatever_the_guess(variant):
    model = MoreModel(ModelConfig(variant=variant, **TINY)).eval()
    _randomise_lora_b(model)
    model.fuse_adapters()
    patches, prefix, random_bins = _inputs(model, batch=3)
    greedy = model.decode(patches, prefix)
    one_wrong = greedy.clone()
    one_wrong[:, 2] = (one_wrong[:, 2] + 1) % command.NUM_BINS
    with torch.inference_mode():
        embeds = model.embed(patches, prefix)
        for draft, most_passes in ((greedy, 1), (one_wrong, 2), (random_bins, 12), (None, 12)):
            bins, passes = model.decode_speculative(embeds, draft)
            assert torch.equal(bins, greedy) and 1 <= passes <= most_passes
        assert model.decode_speculative(embeds, greedy)[1] == 1  # a right guess: one pass
        # the untrained model's later bins follow every earlier token: a wrong guess takes passes
        assert model.decode_speculative(embeds, random_bins)[1] > 2
    assert torch.equal(model.decode(patches, prefix, draft=one_wrong), greedy)


def test_fuyu_8b_shape_on_meta_device_has_expected_parameter_count():
    from transformers import FuyuConfig, FuyuForCausalLM

    from more_ros.model.more import add_adapters

    config = FuyuConfig()  # fuyu-8b sizes
    t = config.text_config
    d, inner, vocab, layers = t.hidden_size, t.intermediate_size, t.vocab_size, t.num_hidden_layers
    head_dim = d // t.num_attention_heads
    per_layer = (d * 3 * d + 3 * d) + (d * d + d) + (d * inner + inner) + (inner * d + d) + 4 * d + 4 * head_dim
    patch = config.patch_size ** 2 * config.num_channels
    expected = layers * per_layer + 2 * vocab * d + 2 * d + (patch * d + d)
    with torch.device("meta"):
        model = FuyuForCausalLM(config)
        assert sum(p.numel() for p in model.parameters()) == expected
        assert 9.3e9 < expected < 9.5e9
        cfg = ModelConfig(variant="more")
        add_adapters(model, cfg)
    r, n = cfg.lora_rank, cfg.num_experts
    adapters = layers * (r * (d + 3 * d) + r * (d + d) + n * d + n * 2 * r * (d + inner))
    assert sum(p.numel() for p in model.parameters() if p.requires_grad) == adapters


def test_word_tokenizer_words_bytes_and_truncation():
    tok = WordTokenizer()
    ids = tok.encode("Go to the RED ball, quickly!")
    assert len(ids) == 8 and all(i >= tok.WORD_OFFSET for i in ids)  # every word and mark is known
    assert tok.decode(ids) == "go to the red ball , quickly !"
    assert tok.encode("don't") == [tok.BYTE_OFFSET + b for b in b"don't"]  # one word, not don ' t
    assert tok.encode("\u2018it\u2019s\u2019") == tok.encode("'it's'")  # typographic quotes are plain ones
    unknown = tok.encode("zebra")  # not in the vocabulary: spelled in bytes
    assert unknown == [tok.BYTE_OFFSET + b for b in b"zebra"] and tok.decode(unknown) == "zebra"
    layout = MoreModel(ModelConfig(**TINY)).layout
    assert layout.text_ids("")[-1] == layout.pad_id and len(layout.text_ids("")) == TINY["max_text_tokens"]
    with pytest.warns(UserWarning, match="truncated"):
        assert len(layout.text_ids("go " * 40)) == TINY["max_text_tokens"]
    # too long with unknown words: without them, the known words all kept
    polite = "hey there little robot, would you kindly walk over to the red ball"
    assert len(tok.encode(polite)) > 24
    assert tok.decode(tok.encode(polite, 24)) == "there , you walk over to the red ball"
    assert tok.encode("go to the red ball", 24) == tok.encode("go to the red ball")  # fits: as it is
    assert layout.reading("Hey robot, go to the red ball.") == (None, ["hey", "robot"])  # read whole
    assert layout.reading(polite) == ("there , you walk over to the red ball", ["hey", "little", "robot", "would",
                                                                              "kindly"])


def test_unseen_word_noise_replaces_and_inserts_only_within_the_text():
    layout = MoreModel(ModelConfig(**TINY)).layout
    prefix = layout.prefix_ids(["go to the red cube", "crawl under the bar quickly with a trotting gait"])
    start, stop = layout.num_patches + 1, layout.num_patches + 1 + layout.max_text_tokens
    same, mask = layout.unseen_word_noise(prefix, torch.Generator().manual_seed(0), 0.0, 0.0)
    assert torch.equal(same, prefix) and not mask.any()
    every, mask = layout.unseen_word_noise(prefix, torch.Generator().manual_seed(0), 0.999, 0.0)
    words = prefix != layout.pad_id
    words[:, :start], words[:, stop:] = False, False
    assert torch.equal(mask, words) and (every[mask] == layout.pad_id).all()
    assert torch.equal(every[:, :start], prefix[:, :start]) and torch.equal(every[:, stop:], prefix[:, stop:])
    grown, mask = layout.unseen_word_noise(prefix, torch.Generator().manual_seed(0), 0.0, 0.999)
    for row, old, unseen in zip(grown, prefix, mask):
        kept = [i for i, m in zip(row[start:stop].tolist(), unseen[start:stop].tolist()) if not m]
        assert [i for i in kept if i != layout.pad_id] == [i for i in old[start:stop].tolist() if i != layout.pad_id]
        n_words = int((old[start:stop] != layout.pad_id).sum())
        assert int(unseen.sum()) == min(n_words, layout.max_text_tokens - n_words)  # inserted while room


def test_unseen_word_noise_never_replaces_a_grounded_colour_word():
    model = MoreModel(ModelConfig(**TINY, colour_grounding=True))
    layout, tok = model.layout, model.layout.tokenizer
    assert model.grounded_token_ids == {tok.word_ids[w] for w in ("red", "pink", "grey", "gray", "gold", "golden",
                                                                  "green", "blue", "yellow", "orange", "purple",
                                                                  "violet", "black", "white", "brown", "cyan",
                                                                  "magenta")}
    prefix = layout.prefix_ids(["go to the red cube", "drop the ball into the pink traybox"])
    noisy, mask = layout.unseen_word_noise(prefix, torch.Generator().manual_seed(0), 0.999, 0.0,
                                           model.grounded_token_ids)
    for row, unseen, colour in zip(noisy, mask, ("red", "pink")):
        kept = row[~unseen]
        assert set((kept[kept != layout.pad_id]).tolist()) - {layout.image_id, layout.bos_id, layout.boa_id} \
            == {tok.word_ids[colour]}


def test_unseen_positions_take_the_given_vectors():
    model = MoreModel(ModelConfig(**TINY)).eval()
    _randomise_lora_b(model)
    patches, prefix, bins = _inputs(model)
    action_ids = model.layout.action_ids(bins)
    mask = torch.zeros(prefix.shape, dtype=torch.bool)
    mask[:, model.layout.num_patches + 1:] = True  # the text and BOA
    with torch.no_grad():
        own = model.embed(None, prefix)  # every prefix id's own embedding
        plain = model(patches, prefix, action_ids)
        assert torch.equal(model(patches, prefix, action_ids, unseen=(mask, own)), plain)
        noisy = model(patches, prefix, action_ids, unseen=(mask, torch.randn_like(own) * 0.02))
    assert not torch.allclose(noisy, plain)


def test_action_token_ids_are_reserved_and_distinct_per_dimension():
    model = MoreModel(ModelConfig(**TINY))
    layout = model.layout
    bins = torch.tensor([[0] * 12, [255] * 12])
    ids = layout.action_ids(bins)
    assert ids.min() == layout.action_offset and ids.max() == layout.action_offset + NUM_ACTION_TOKENS - 1
    assert len(set(ids.flatten().tolist())) == 24
    text_ids = set(layout.prefix_ids(["any text at all"]).flatten().tolist())
    assert not text_ids & set(range(layout.action_offset, layout.vocab_size))


def test_colour_grounding_embeds_colour_words_by_their_srgb_and_nothing_else():
    plain = MoreModel(ModelConfig(**TINY)).eval()
    grounded = MoreModel(ModelConfig(**TINY, colour_grounding=True)).eval()
    layout = grounded.layout
    words = ["go", "to", "the", "grey", "gray", "pink", "cube"]
    prefix = layout.prefix_ids([" ".join(words)])
    with torch.no_grad():
        with_map, without = grounded.embed(None, prefix)[0], plain.embed(None, prefix)[0]
    words_at = slice(-len(words) - 1, -1)  # the prefix ends with BOA
    text = with_map[words_at]
    assert torch.equal(text[3], text[4])  # grey and gray are one sRGB
    assert not torch.allclose(text[3], text[5])
    rows = [i for i, w in enumerate(words) if w not in ("grey", "gray", "pink")]
    assert torch.equal(text[rows], without[words_at][rows])  # other words keep their embedding
    with torch.no_grad():
        grounded.colour_map.weight.mul_(2.0)
        doubled = grounded.embed(None, prefix)[0][words_at]
    assert not torch.allclose(doubled[5], text[5]) and torch.equal(doubled[rows], text[rows])
    with pytest.raises(ValueError, match="colour_grounding"):
        ModelConfig(colour_grounding=True, backbone_dir="/somewhere")


def test_patch_positions_start_as_a_no_op_then_tell_patches_apart_by_place():
    plain = MoreModel(ModelConfig(**TINY)).eval()
    placed = MoreModel(ModelConfig(**TINY, patch_positions=True)).eval()
    placed.load_state_dict(plain.state_dict(), strict=False)
    patches, prefix, bins = _inputs(plain)
    actions = plain.layout.action_ids(bins)
    with torch.no_grad():
        assert torch.equal(placed(patches, prefix, actions), plain(patches, prefix, actions))
        torch.nn.init.normal_(placed.patch_position, std=0.1)
        swapped = patches.clone()
        swapped[:, [0, 1]] = patches[:, [1, 0]]
        # the same patch at two places now embeds differently
        assert not torch.allclose(placed.embed(swapped, prefix)[:, 1], placed.embed(patches, prefix)[:, 0])


def test_unpatchify_inverts_patchify():
    from more_ros.model.tokens import unpatchify

    images = torch.randint(0, 256, (2, 120, 120, 3), dtype=torch.uint8)
    patches = patchify(images, 15)
    assert torch.equal(unpatchify(patches, 15), images.float().div(127.5).sub(1.0))
    assert torch.equal(unpatchify(patches, 15)[0, 15:30, 0:15], patches[0, 8].reshape(15, 15, 3))  # row 1, column 0


def test_glyph_affinity_marks_the_patches_of_the_named_letter_only():
    from PIL import Image, ImageDraw, ImageFont

    model = MoreModel(ModelConfig(**TINY, glyph_affinity=True)).eval()
    layout = model.layout
    canvas = Image.new("RGB", (120, 120), (200, 200, 190))
    draw, font = ImageDraw.Draw(canvas), ImageFont.load_default(size=15)
    for letter, (row, col) in {"b": (3, 1), "e": (3, 6)}.items():  # dark letters on a light image
        draw.text((col * 15 + 7, row * 15 + 7), letter, font=font, fill=(15, 15, 15), anchor="mm")
    patches = patchify(torch.tensor(np.asarray(canvas))[None], 15)
    scores, wheres, outputs = {}, {}, {}
    for instruction in ("distinguish letter b slowly", "find the box marked e", "crawl under the bar"):
        text_ids = layout.prefix_ids([instruction])[:, layout.num_patches:]
        letter, named = model._named_letter(text_ids)
        with torch.no_grad():
            score, where = model.glyph_affinity.features(patches, letter)
            scores[instruction], wheres[instruction] = score[0, :, 0], where[0]
            outputs[instruction] = model.glyph_affinity(patches, letter, named)[0]
    b, e, _ = scores.values()
    at_b, at_e = 3 * 8 + 1, 3 * 8 + 6
    assert b.argmax() == at_b and e.argmax() == at_e  # the named letter's place, not the other's
    assert b[at_b] > 0.3 > 0.1 > b[at_e] and e[at_e] > 0.3 > 0.1 > e[at_b]
    # the summary: b is on the left (x * c < 0), e on the right, each matched with confidence c > 0.3
    (bx, bc), (ex, ec) = wheres["distinguish letter b slowly"], wheres["find the box marked e"]
    assert bx < -0.1 and ex > 0.1 and bc > 0.3 and ec > 0.3
    assert torch.all(outputs["crawl under the bar"] == 0)  # no one-letter word: no feature
    # every letter's scores at once (a DataLoader worker's table) give each letter's own
    table = model.glyph_affinity.letter_table(patches)
    assert table.shape == (1, len(LETTERS), layout.num_patches)
    for i in range(len(LETTERS)):
        letter = torch.tensor([i])
        with torch.no_grad():
            alone, from_table = (model.glyph_affinity.features(patches, letter, t) for t in (None, table))
        assert all(torch.allclose(a, b, atol=1e-6) for a, b in zip(alone, from_table)), LETTERS[i]
    # "a" and "i" name a letter where no other one-letter word does, or after "letter"
    named_letters = {"go to the red ball with a trotting gait": "a", "walk to a box marked c": "c",
                     "with a pace, go to the letter d": "d", "go to the letter a with a trotting gait": "a",
                     "I want you at the box with e": "e", "go to the letter i": "i", "crawl under the bar": None,
                     # a contraction's ending is no letter; a quoted letter is
                     "I\u2019d like you at the box b": "b", "don't stop before the box marked 'e'": "e"}
    text_ids = layout.prefix_ids(list(named_letters))[:, layout.num_patches:]
    letter, named = model._named_letter(text_ids)
    assert [LETTERS[i] if n else None for i, n in zip(letter.tolist(), named.tolist())] == list(named_letters.values())
    with pytest.raises(ValueError, match="glyph_affinity"):
        ModelConfig(glyph_affinity=True, backbone_dir="/somewhere")


def test_the_glyph_features_pooling_and_named_letter_test_are_exact_rewrites():
    """grid_max_pool is adaptive max pooling, in ops an ONNX graph has; names_letter is embed's test."""
    import torch.nn.functional as F

    from more_ros.model.letters import MATCH_SIZES_PX, grid_max_pool

    for size in (*MATCH_SIZES_PX, 120, 13, 8):  # the sizes that divide by the grid and those that do not
        x = torch.randn(2, 3, size, size)
        assert torch.equal(grid_max_pool(x, 8), F.adaptive_max_pool2d(x, 8)), size
    model = MoreModel(ModelConfig(**TINY, glyph_affinity=True)).eval()
    ids = model.layout.prefix_ids(["crawl under the bar", "go to the letter b"])
    assert [model.names_letter(ids[i:i + 1]) for i in range(2)] == [False, True] and model.names_letter(ids)
    assert not MoreModel(ModelConfig(**TINY)).names_letter(ids)  # no glyph features at all


def test_a_model_built_on_a_device_draws_its_backbone_there_and_the_cpu_build_is_unchanged():
    on_cpu = MoreModel(ModelConfig(**TINY), device="cpu")
    assert on_cpu.backbone_identity == MoreModel(ModelConfig(**TINY)).backbone_identity  # same seeded weights
    assert all(p.device.type == "cpu" for p in on_cpu.parameters())
