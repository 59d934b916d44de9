"""The pretrained sentence encoder (all-MiniLM-L6-v2 from its PyPI wheel) and the model part that reads it."""
import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from more_ros.model import checkpoint as ckpt
from more_ros.model.more import ModelConfig, MoreModel
from more_ros.model.policy import MorePolicy
from more_ros.model import sentence
from more_ros.model.sentence import DIM, SentenceEncoder, shared_encoder
from more_ros.rl.synthetic_dataset import SyntheticDataset
from more_ros.rl.trainer import TrainConfig, Trainer

TINY = dict(hidden_size=64, num_layers=2, num_heads=2, intermediate_size=256, max_text_tokens=32)
TEMPLATE = "go through the green triangle tunnel"
# short phrasings of the held-out kind: no training template says them this way
SAME_TASK = ["go into and through the green triangle tunnel",
             "walk through the tunnel shaped like a triangle, the green one"]
OTHER_TASKS = ["crawl under the bar", "drop the ball into the green traybox", "go to the green triangle"]


@pytest.fixture(scope="module")
def encoder() -> SentenceEncoder:
    return shared_encoder()


def test_vectors_are_unit_and_do_not_depend_on_the_batch_they_were_encoded_in(encoder):
    texts = [TEMPLATE, *SAME_TASK, *OTHER_TASKS, "", "please go to the red ball quickly with a bounding gait"]
    together = encoder._encode(texts)
    alone = torch.cat([encoder._encode([t]) for t in texts])
    assert together.shape == (len(texts), DIM)
    assert torch.equal(together, alone)  # padded to one length: bit for bit, so resumed runs are exact
    assert torch.allclose(together.norm(dim=-1), torch.ones(len(texts)), atol=1e-5)
    assert torch.equal(encoder(texts[::-1]), together.flip(0))  # the cached path returns the same vectors


def test_the_cache_keeps_the_recently_asked_and_forgets_the_oldest(monkeypatch):
    monkeypatch.setattr(sentence, "CACHE_SIZE", 3)
    encoder = SentenceEncoder()
    encoder(["a", "b", "c"])
    encoder(["a"])  # now b is the oldest
    assert encoder(["d", "e", "a"]).shape == (3, DIM)  # more new texts than room: still answered
    assert list(encoder._cache) == ["d", "e", "a"]


def test_a_rephrased_instruction_lands_nearer_its_task_than_other_tasks(encoder):
    template, same, other = encoder([TEMPLATE]), encoder(SAME_TASK), encoder(OTHER_TASKS)
    nearest_other = (other @ template.T).max()
    assert ((same @ template.T) > nearest_other).all()


def _pair(seed: int = 0):
    """A tiny model and the same with the sentence embedding, holding the same trained weights."""
    torch.manual_seed(seed)
    plain = MoreModel(ModelConfig(**TINY)).eval()
    reading = MoreModel(ModelConfig(**TINY, sentence_embedding="instruction")).eval()
    meta = {"backbone": json.dumps(plain.backbone_identity)}
    ckpt.load_weights(reading, plain.trainable_state(), meta, "plain", absent_ok=("sentence_projection.",))
    return plain, reading


def test_the_added_part_starts_at_zero_and_changes_no_action():
    plain, reading = _pair()
    images = np.random.default_rng(0).integers(0, 255, (3, 120, 120, 3), dtype=np.uint8)
    instructions = [TEMPLATE, SAME_TASK[1], "crawl under the bar quickly with a bounding gait"]
    assert np.array_equal(MorePolicy(plain).act_bins(images, instructions),
                          MorePolicy(reading).act_bins(images, instructions))
    with torch.no_grad():  # a trained projection moves every instruction slot, and nothing else
        reading.sentence_projection.bias.fill_(1.0)
        ids = reading.layout.prefix_ids(instructions)
        moved = reading.embed(None, ids, sentence=reading.sentence_vectors(instructions)) - plain.embed(None, ids)
    slots = torch.zeros(ids.shape[1], dtype=torch.bool)
    slots[reading.layout.num_patches:reading.layout.prefix_len] = True
    assert torch.allclose(moved[:, slots], torch.ones(()))
    assert not moved[:, ~slots].any()


def test_the_sentence_vector_is_required_exactly_when_the_model_reads_it():
    plain, reading = _pair()
    ids = reading.layout.prefix_ids([TEMPLATE])
    with pytest.raises(ValueError, match="sentence_vectors"):
        reading.embed(None, ids)
    with pytest.raises(ValueError, match="without sentence_embedding"):
        plain.embed(None, ids, sentence=torch.zeros(1, DIM))
    assert plain.sentence_vectors([TEMPLATE]) is None
    with pytest.raises(ValueError, match="small model"):
        ModelConfig(sentence_embedding="instruction", backbone_dir="/nonexistent")


def test_a_checkpoint_names_its_encoder_and_a_different_one_is_refused(tmp_path):
    _, reading = _pair()
    path = tmp_path / "m.safetensors"
    ckpt.save_model(reading, path)
    tensors, meta, _ = ckpt.header(path)
    assert json.loads(meta["backbone"])["sentence_encoder"].startswith("all-MiniLM-L6-v2:")
    loaded, _ = ckpt.load_model(path)
    assert loaded.sentence_projection is not None
    identity = json.loads(meta["backbone"])
    identity["sentence_encoder"] = "all-MiniLM-L6-v2:0000000000000000"
    with pytest.raises(ckpt.CheckpointError, match="sentence_encoder"):
        ckpt.load_weights(loaded, tensors, {**meta, "backbone": json.dumps(identity)}, "other")


def test_init_from_a_run_without_it_adds_it_and_training_moves_the_projection(tmp_path):
    torch.set_num_threads(1)
    data = SyntheticDataset(40, seed=0)
    train = dict(batch_size=8, checkpoint_every=1000, log_every=5, seed=1, lr=2e-3)
    Trainer(TrainConfig(steps=2, **train), data, tmp_path / "first", ModelConfig(**TINY), progress=False).fit()
    first = str(tmp_path / "first" / "model.safetensors")
    cfg = TrainConfig(steps=3, init_from=first, sentence_embedding="instruction", **train)
    assert cfg.model().sentence_embedding  # the override
    run = Trainer(cfg, data, tmp_path / "second", replace(ModelConfig(**TINY), sentence_embedding="instruction"),
                  progress=False)
    assert not run.model.sentence_projection.weight.detach().any()
    run.fit()
    trained = MorePolicy.from_checkpoint(tmp_path / "second" / "model.safetensors").model
    assert trained.sentence_projection.weight.detach().any()


def test_without_names_the_vector_says_what_to_do_not_with_which_target():
    assert sentence.without_names("Go to the Purple ball quickly with a bounding gait") == \
        "go to the ball quickly with a bounding gait"
    assert sentence.without_names("find letter d") == "find letter"
    torch.manual_seed(0)
    model = MoreModel(ModelConfig(**TINY, sentence_embedding="without_names"))
    red, purple, crawl = model.sentence_vectors(["go to the red ball", "go to the purple ball", "crawl under the bar"])
    assert torch.equal(red, purple) and not torch.equal(red, crawl)
    with pytest.raises(ValueError, match="unknown"):
        ModelConfig(sentence_embedding="yes")
