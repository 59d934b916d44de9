"""The full-size path (``backbone_dir``): a local Fuyu directory, and the prefix as FuyuProcessor builds it.

A tiny Fuyu model and tokenizer are made in the test (fuyu-8b's weights are not here; nothing
is downloaded). The tokenizer behaves as fuyu-8b's does where FuyuProcessor relies on it: a
SentencePiece-style word-start marker (the processor strips the one it gets before the image
tokens) and |SPEAKER|, |NEWLINE|, <s> and <0x04> as tokens of their own.
"""
import numpy as np
import pytest
import torch
from PIL import Image

from more_ros import command
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.tokens import NUM_ACTION_TOKENS, FuyuPromptLayout, patchify

WORDS = ["<pad>", "<s>", "</s>", "<unk>", "|SPEAKER|", "|NEWLINE|", "<0x04>", "\u2581"] + \
    ["\u2581" + w for w in "go to the red cube crawl under bar".split()]
SIZE, PATCH = 60, 15  # 4 x 4 patches of 15 px
TINY = dict(hidden_size=64, num_layers=2, num_heads=2, intermediate_size=256, image_size=SIZE, patch_size=PATCH)


@pytest.fixture(scope="module")
def fuyu_dir(tmp_path_factory):
    from tokenizers import Regex, Tokenizer, models, pre_tokenizers
    from transformers import FuyuConfig, FuyuForCausalLM, PreTrainedTokenizerFast

    path = tmp_path_factory.mktemp("fuyu")
    tok = Tokenizer(models.WordLevel({w: i for i, w in enumerate(WORDS)}, unk_token="<unk>"))
    # the word-start marker first (a lone one before a leading image token), then the marker tokens apart
    tok.pre_tokenizer = pre_tokenizers.Sequence([
        pre_tokenizers.Metaspace(replacement="\u2581", prepend_scheme="first"),
        pre_tokenizers.Split(Regex(r"\|SPEAKER\||\|NEWLINE\||<s>|<0x04>"), behavior="isolated")])
    PreTrainedTokenizerFast(tokenizer_object=tok, bos_token="<s>", eos_token="</s>", pad_token="<pad>",
                            unk_token="<unk>").save_pretrained(path)
    config = FuyuConfig(image_size=SIZE, patch_size=PATCH, image_token_id=WORDS.index("|SPEAKER|"), text_config=dict(
        model_type="persimmon", vocab_size=len(WORDS) + NUM_ACTION_TOKENS, hidden_size=64, intermediate_size=256,
        num_hidden_layers=2, num_attention_heads=2, qk_layernorm=True, hidden_act="relu2"))
    FuyuForCausalLM(config).save_pretrained(path)
    return path


def processor(path):
    from transformers import AutoTokenizer, FuyuProcessor
    from transformers.models.fuyu.image_processing_pil_fuyu import FuyuImageProcessorPil

    class PilImages(FuyuImageProcessorPil):
        """transformers 5.23's fallback without torchvision hands its patchify a tensor it cannot transpose."""

        def patchify_image(self, image, patch_size=None):
            return torch.from_numpy(np.asarray(super().patchify_image(np.asarray(image), patch_size)))

    images = PilImages(patch_size={"height": PATCH, "width": PATCH})
    return FuyuProcessor(image_processor=images, tokenizer=AutoTokenizer.from_pretrained(path))


def image(seed=0):
    return np.random.default_rng(seed).integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8)


@pytest.mark.parametrize("text", ["go to the red cube", "crawl under the bar"])
def test_the_prefix_and_patches_are_fuyu_processors(fuyu_dir, text):
    model = MoreModel(ModelConfig(backbone_dir=str(fuyu_dir), max_text_tokens=8, **TINY))
    assert isinstance(model.layout, FuyuPromptLayout)
    theirs = processor(fuyu_dir)(images=Image.fromarray(image()), text=text, return_tensors="pt")
    prefix = model.layout.prefix_ids([text])[0].tolist()
    unpadded = prefix[next(i for i, t in enumerate(prefix) if t != 0):]
    assert unpadded == theirs["input_ids"][0].tolist()
    rows = [WORDS.index("|SPEAKER|")] * 4 + [WORDS.index("|NEWLINE|")]
    assert unpadded[:20] == rows * 4 and unpadded[20] == WORDS.index("<s>") and unpadded[-1] == WORDS.index("<0x04>")
    ours = patchify(torch.from_numpy(image())[None], PATCH)[0]
    assert torch.allclose(ours, theirs["image_patches"].reshape(ours.shape).float(), atol=1e-6)
    assert model.layout.reading(text) == (None, [])  # read whole; the tokenizer knows every word
    read_as, unknown = model.layout.reading(" ".join([text] * 4))  # over max_text_tokens: cut
    assert read_as is not None and unknown == []


def test_a_local_fuyu_acts_as_fuyu_itself_computes(fuyu_dir):
    """Unpadded (the text fills max_text_tokens): our forward equals FuyuForCausalLM's on the processor's input."""
    model = MoreModel(ModelConfig(backbone_dir=str(fuyu_dir), max_text_tokens=5, **TINY)).eval()
    assert model.backbone_identity["kind"] == "local"
    assert model.layout.action_offset == len(WORDS) and model.layout.boa_id == WORDS.index("<0x04>")
    patches = patchify(torch.from_numpy(image())[None], PATCH)
    prefix = model.layout.prefix_ids(["go to the red cube"])
    assert (prefix != 0).all()  # no padding: the processor's own sequence
    bins = torch.randint(0, command.NUM_BINS, (1, command.NUM_DIMS), generator=torch.Generator().manual_seed(0))
    ids = model.layout.action_ids(bins)
    with torch.no_grad():
        ours = model(patches, prefix, ids)
        theirs = model.backbone(input_ids=torch.cat([prefix, ids[:, :-1]], 1), pixel_values=patches,
                                use_cache=False).logits[:, -12:]
    assert torch.allclose(ours, theirs, atol=1e-4), (ours - theirs).abs().max()
    decoded = model.decode(patches, prefix)
    assert decoded.shape == (1, 12) and decoded.max() < command.NUM_BINS


def test_a_padded_prefix_is_masked_as_fuyu_masks_the_processors_padding(fuyu_dir):
    """Two instructions of different lengths in one batch: each row as FuyuForCausalLM computes it with the
    attention mask, and the cached decode equals the uncached one and the guess-and-check one."""
    model = MoreModel(ModelConfig(backbone_dir=str(fuyu_dir), max_text_tokens=8, **TINY)).eval()
    patches = patchify(torch.from_numpy(np.stack([image(0), image(1)])), PATCH)
    prefix = model.layout.prefix_ids(["go to the red cube", "crawl under"])
    attended = model.layout.attended(prefix)
    assert not attended.all() and (attended.sum(1) < prefix.shape[1]).all()  # both rows are padded
    bins = torch.randint(0, command.NUM_BINS, (2, command.NUM_DIMS), generator=torch.Generator().manual_seed(1))
    ids = model.layout.action_ids(bins)
    full = torch.cat([prefix, ids[:, :-1]], 1)
    with torch.no_grad():
        ours = model(patches, prefix, ids)
        theirs = model.backbone(input_ids=full, pixel_values=patches, attention_mask=(full != 0).long(),
                                use_cache=False).logits[:, -12:]
        unmasked = model.backbone(input_ids=full, pixel_values=patches, use_cache=False).logits[:, -12:]
    assert torch.allclose(ours, theirs, atol=1e-4), (ours - theirs).abs().max()
    assert not torch.allclose(ours, unmasked, atol=1e-4)  # the padding would have changed the answer
    decoded = model.decode(patches, prefix)
    assert torch.equal(decoded, model.decode(patches, prefix, use_cache=False))
    for draft in (bins, decoded):  # a wrong guess and the right one
        assert torch.equal(model.decode(patches, prefix, draft=draft), decoded)


def test_refusals_name_the_directory_and_the_missing_part(fuyu_dir, tmp_path):
    with pytest.raises(FileNotFoundError, match="config.json"):
        MoreModel(ModelConfig(backbone_dir=str(tmp_path / "absent")))
    model = MoreModel(ModelConfig(backbone_dir=str(fuyu_dir), max_text_tokens=8, **TINY))
    with pytest.raises(ValueError, match="small model's layout"):
        model.layout.unseen_word_noise(model.layout.prefix_ids(["go"]), torch.Generator(), 0.1, 0.0)
