"""Token layout of a MoRE step: image patches, instruction bytes, 12 action tokens.

One step's sequence (paper eq. 4, one factor per action dimension):

    [64 image placeholders] [bos] [text, left-padded to max_text_tokens] [BOA] a^1 ... a^12

The logits at BOA predict a^1; the logits at a^i predict a^(i+1). Every action
dimension i owns ``NUM_BINS`` reserved token ids ``action_offset + i * NUM_BINS + bin``,
so "the valid bins of dimension i" is one contiguous id range and every other id
is invalid at that position. Bins come from more_ros.command (encode / decode).

The small model's vocabulary (WordTokenizer; shipped, never downloaded):
0 pad, 1 bos, 2 eos, 3 image placeholder, 4 BOA (begin of action), 5..260 bytes,
then the words of vocab.txt, then 12 x 256 action ids. The fuyu-8b vocabulary is its own tokenizer's; its
action ids are the last 12 x 256 ids of the vocabulary.
"""
from __future__ import annotations

import hashlib
import math
import re
import warnings
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from more_ros import command

NUM_ACTION_TOKENS = command.NUM_DIMS * command.NUM_BINS


VOCAB_FILE = Path(__file__).with_name("vocab.txt")


def read_vocabulary(path: Path = VOCAB_FILE) -> list[str]:
    """The shipped word list: one word per line, '#' lines are comments."""
    words = [line.strip() for line in path.read_text(encoding="utf-8").splitlines()]
    words = [w for w in words if w and not w.startswith("#")]
    if len(set(words)) != len(words):
        raise ValueError(f"{path}: duplicate words")
    return words


class WordTokenizer:
    """Offline tokenizer of the small model: one id per known word, UTF-8 bytes for the rest.

    Text is lower-cased, typographic quotes made plain, and split into words and single
    punctuation marks; an apostrophe inside a word keeps it one word ("don't", "i'd"), so that
    a contraction's ending is not read as a one-letter word, which would name a letter
    (MoreModel._named_letter). A word of the shipped vocabulary (``vocab.txt``) is one token; any
    other word is spelled out byte by byte, so every string has an encoding and nothing is ever
    downloaded. Suite instructions are 8-14 words: 8-16 tokens, where bytes took 50-90.
    """

    PAD, BOS, EOS, IMAGE, BOA = 0, 1, 2, 3, 4
    BYTE_OFFSET = 5
    WORD_OFFSET = BYTE_OFFSET + 256
    _SPLIT = re.compile(r"[^\W_]+(?:'[^\W_]+)*|[^\w\s]|_", re.UNICODE)
    _PLAIN_QUOTES = str.maketrans({"\u2018": "'", "\u2019": "'", "\u201c": '"', "\u201d": '"'})

    def __init__(self, words: list[str] | None = None):
        self.words = read_vocabulary() if words is None else list(words)
        self.word_ids = {w: self.WORD_OFFSET + i for i, w in enumerate(self.words)}
        self.vocab_size = self.WORD_OFFSET + len(self.words)  # action ids follow
        self.vocab_hash = hashlib.sha256("\n".join(self.words).encode()).hexdigest()[:16]

    def encode(self, text: str, max_tokens: int | None = None) -> list[int]:
        """Token ids of ``text``. Longer than ``max_tokens``: without its spelled-out words, so that
        the known words outlast the truncation that may follow (a policy reads an unknown word as
        noise; measured, the instruction without them did better than with them shortened to fit:
        docs/experiments.md, "Words outside the vocabulary, instructions too long ...")."""
        words = []
        for word in self._split(text):
            known = self.word_ids.get(word)
            words.append([known] if known is not None else [self.BYTE_OFFSET + b for b in word.encode("utf-8")])
        if max_tokens is not None and sum(map(len, words)) > max_tokens:
            words = [word for word in words if word[0] >= self.WORD_OFFSET]
        return [i for word in words for i in word]

    def unknown_words(self, text: str) -> list[str]:
        """The words of ``text`` outside the vocabulary (spelled out, or left out of an instruction too long)."""
        return [w for w in self._split(text) if w not in self.word_ids]

    def _split(self, text: str) -> list[str]:
        """``text``'s words and punctuation marks, lower case, quotes plain (the class docstring)."""
        return self._SPLIT.findall(text.lower().translate(self._PLAIN_QUOTES))

    def decode(self, ids: list[int]) -> str:
        """Known words joined by spaces; byte runs are joined into their word."""
        pieces, run = [], bytearray()
        for i in ids:
            if self.BYTE_OFFSET <= i < self.WORD_OFFSET:
                run.append(i - self.BYTE_OFFSET)
                continue
            if run:
                pieces.append(run.decode("utf-8", errors="replace"))
                run = bytearray()
            if self.WORD_OFFSET <= i < self.vocab_size:
                pieces.append(self.words[i - self.WORD_OFFSET])
        if run:
            pieces.append(run.decode("utf-8", errors="replace"))
        return " ".join(pieces)


class PromptLayout:
    """Builds the fixed-length token sequence of one step and maps bins <-> ids.

    Fixed length (no attention mask): the text is truncated to ``max_text_tokens``
    (with a warning) or left-padded with ``pad_id``, so every step of every batch
    has the same positions and the action tokens always sit at the end.
    """

    newline_id = None  # FuyuPromptLayout: the token after each row of image patches

    def attended(self, prefix_ids: torch.Tensor) -> torch.Tensor | None:
        """The positions (B, T) bool that attention may read, or None for all of them.

        The small model is trained with its padded text slots attended (fixed positions); a
        pretrained backbone never saw padding, so FuyuPromptLayout masks it as FuyuProcessor's
        attention mask does.
        """
        return None

    def __init__(self, tokenizer, *, num_patches: int, max_text_tokens: int, vocab_size: int,
                 pad_id: int, bos_id: int, image_id: int, boa_id: int, action_offset: int):
        if action_offset + NUM_ACTION_TOKENS > vocab_size:
            raise ValueError(f"action ids [{action_offset}, {action_offset + NUM_ACTION_TOKENS}) "
                             f"exceed the vocabulary of {vocab_size}")
        self.tokenizer = tokenizer
        self.num_patches = num_patches
        self.max_text_tokens = max_text_tokens
        self.vocab_size = vocab_size
        self.pad_id, self.bos_id, self.image_id, self.boa_id = pad_id, bos_id, image_id, boa_id
        self.action_offset = action_offset
        self.prefix_len = num_patches + 1 + max_text_tokens + 1  # patches, bos, text, BOA
        self.text_start = num_patches + 1  # where the (padded) text slots begin

    # -- action ids -------------------------------------------------------------
    def action_ids(self, bins: torch.Tensor) -> torch.Tensor:
        """Bins (..., 12) -> token ids (..., 12)."""
        dims = torch.arange(command.NUM_DIMS, device=bins.device)
        return self.action_offset + dims * command.NUM_BINS + bins

    def dim_slice(self, dim: int) -> slice:
        """The vocabulary slice of dimension ``dim``'s valid bins."""
        start = self.action_offset + dim * command.NUM_BINS
        return slice(start, start + command.NUM_BINS)

    def action_logits(self, logits: torch.Tensor) -> torch.Tensor:
        """Logits (B, 12, V) at the 12 action positions -> valid-bin logits (B, 12, NUM_BINS)."""
        block = logits[..., self.action_offset:self.action_offset + NUM_ACTION_TOKENS]
        block = block.reshape(*logits.shape[:-1], command.NUM_DIMS, command.NUM_BINS)
        return torch.diagonal(block, dim1=-3, dim2=-2).movedim(-1, -2)

    # -- text -------------------------------------------------------------------
    def text_ids(self, instruction: str) -> list[int]:
        ids = self.tokenizer.encode(instruction, self.max_text_tokens)
        if len(ids) > self.max_text_tokens:
            warnings.warn(f"instruction of {len(ids)} tokens (without its unknown words) truncated to "
                          f"{self.max_text_tokens}: {instruction!r}", stacklevel=3)
            ids = ids[:self.max_text_tokens]
        return [self.pad_id] * (self.max_text_tokens - len(ids)) + ids

    def reading(self, instruction: str) -> tuple[str | None, list[str]]:
        """What the model reads of ``instruction`` where that is not all of it (its text slots
        decoded; None when it reads the whole), and the words of it that it does not know."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a truncation shows in what is read
            ids = [i for i in self.text_ids(instruction) if i != self.pad_id]
        whole = ids == self.tokenizer.encode(instruction)
        return None if whole else self.tokenizer.decode(ids), self.tokenizer.unknown_words(instruction)

    def text_room(self, instruction: str) -> int:
        """How many more tokens the text slots hold after ``instruction`` (negative: it is truncated)."""
        return self.max_text_tokens - len(self.tokenizer.encode(instruction))

    def prefix_ids(self, instructions: list[str]) -> torch.Tensor:
        """(B, prefix_len) ids: image placeholders, bos, padded text, BOA."""
        rows = [[self.image_id] * self.num_patches + [self.bos_id] + self.text_ids(t) + [self.boa_id]
                for t in instructions]
        return torch.tensor(rows, dtype=torch.long)

    def unseen_word_noise(self, prefix_ids: torch.Tensor, generator: torch.Generator, replace_p: float,
                          insert_p: float, known: frozenset[int] = frozenset()) -> tuple[torch.Tensor, torch.Tensor]:
        """Training augmentation: words the model has never learned, in the instruction.

        A word no training instruction uses still has a token, whose frozen
        embedding is an untrained random vector; a policy trained only on the
        training phrasings reacts to it arbitrarily. Here each text token is
        replaced with probability ``replace_p``, and a token is inserted before it
        with probability ``insert_p`` (while the text has room), by such a word:
        the returned mask marks those positions, and the model gives each a fresh
        random embedding (MoreModel.forward's ``unseen``), never the embedding of
        a real word. Ids in ``known`` are never replaced: words the model knows without
        training on them (grounded colour words). Returns (ids, mask), both (B, prefix_len);
        masked ids are pad.
        """
        start = self.text_start
        stop = start + self.max_text_tokens
        ids, mask = prefix_ids.clone(), torch.zeros(prefix_ids.shape, dtype=torch.bool)
        for b, row in enumerate(prefix_ids[:, start:stop].tolist()):
            words = [i for i in row if i != self.pad_id]
            draws = torch.rand(len(words), 2, generator=generator).tolist()
            out: list[int | None] = []  # None: an unseen word
            for j, (word, (u_insert, u_replace)) in enumerate(zip(words, draws)):
                if u_insert < insert_p and len(out) + 1 + len(words) - j <= self.max_text_tokens:
                    out.append(None)
                out.append(None if u_replace < replace_p and word not in known else word)
            pad = self.max_text_tokens - len(out)
            ids[b, start:stop] = torch.tensor([self.pad_id] * pad + [self.pad_id if w is None else w for w in out])
            mask[b, start + pad:stop] = torch.tensor([w is None for w in out], dtype=torch.bool)
        return ids, mask


class FuyuPromptLayout(PromptLayout):
    """The prefix as transformers' FuyuProcessor builds it, for a Fuyu backbone and its tokenizer.

    FuyuProcessor's sequence for one image and text: each row of image patches as that many
    image tokens followed by ``|NEWLINE|``, then ``<s>``, then the text and ``<0x04>`` (the
    beginning of the answer) tokenized together without special tokens; a batch is padded on
    the left. Here every sequence is padded on the left to the fixed ``prefix_len``, the text
    truncated (with a warning) to ``max_text_tokens`` before the answer token. The image
    embeddings go where the image tokens are (MoreModel.embed), as FuyuForCausalLM places them.
    """

    BOA_STRING = "<0x04>"

    def __init__(self, tokenizer, *, row_width: int, newline_id: int, **kwargs):
        super().__init__(tokenizer, **kwargs)
        if self.num_patches % row_width:
            raise ValueError(f"{self.num_patches} patches do not make rows of {row_width}")
        self.row_width, self.newline_id = row_width, newline_id
        self.image_tokens = self.num_patches + self.num_patches // row_width  # patches and a newline per row
        self.prefix_len = self.image_tokens + 1 + self.max_text_tokens + 1

    def prompt_ids(self, instruction: str) -> list[int]:
        """One unpadded prefix: FuyuProcessor's input ids for one image and ``instruction``."""
        image = ([self.image_id] * self.row_width + [self.newline_id]) * (self.num_patches // self.row_width)
        text = self.tokenizer(instruction + self.BOA_STRING, add_special_tokens=False)["input_ids"]
        if text[-1:] != [self.boa_id]:
            raise ValueError(f"the tokenizer does not end {instruction!r} + {self.BOA_STRING!r} with the "
                             f"answer token {self.boa_id}")
        if len(text) - 1 > self.max_text_tokens:
            warnings.warn(f"instruction of {len(text) - 1} tokens truncated to {self.max_text_tokens}: "
                          f"{instruction!r}", stacklevel=3)
            text = text[:self.max_text_tokens] + [self.boa_id]
        return image + [self.bos_id] + text

    def text_room(self, instruction: str) -> int:
        return self.max_text_tokens - len(self.tokenizer(instruction, add_special_tokens=False)["input_ids"])

    def reading(self, instruction: str) -> tuple[str | None, list[str]]:
        """As PromptLayout's; the backbone's tokenizer knows every word (no unknown ones)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            text = self.prompt_ids(instruction)[self.image_tokens + 1:-1]
        whole = text == self.tokenizer(instruction, add_special_tokens=False)["input_ids"]
        return None if whole else self.tokenizer.decode(text), []

    def attended(self, prefix_ids: torch.Tensor) -> torch.Tensor:
        """Everything but the left padding (FuyuProcessor's attention mask)."""
        return prefix_ids != self.pad_id

    def prefix_ids(self, instructions: list[str]) -> torch.Tensor:
        rows = [self.prompt_ids(str(t)) for t in instructions]
        return torch.tensor([[self.pad_id] * (self.prefix_len - len(r)) + r for r in rows], dtype=torch.long)

    def unseen_word_noise(self, *args, **kwargs):
        raise ValueError("unseen-word noise needs the small model's layout (text in fixed slots); "
                         "set unseen_word_replace and unseen_word_insert to 0 with backbone_dir")


def patchify(images: torch.Tensor, patch_size: int) -> torch.Tensor:
    """uint8 images (B, H, W, 3) -> Fuyu patches (B, H/p * W/p, p * p * 3) in [-1, 1].

    Same order as Fuyu's image processor: patches row-major, each flattened
    (row, column, channel), pixels normalised as (x / 255 - 0.5) / 0.5.
    """
    b, h, w, c = images.shape
    x = images.float().div(127.5).sub(1.0)
    x = x.reshape(b, h // patch_size, patch_size, w // patch_size, patch_size, c)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(b, (h // patch_size) * (w // patch_size), -1)


def unpatchify(patches: torch.Tensor, patch_size: int) -> torch.Tensor:
    """Square-image patches (B, P, p * p * 3), patchify's order and values -> images (B, H, W, 3)."""
    b, n, _ = patches.shape
    g = math.isqrt(n)
    x = patches.reshape(b, g, g, patch_size, patch_size, 3)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(b, g * patch_size, g * patch_size, 3)


def prepare_images(images, image_size: int) -> torch.Tensor:
    """uint8 RGB (H, W, 3) or (B, H, W, 3), numpy or torch -> (B, S, S, 3) uint8, resized if needed.

    Refuses anything that is not uint8 RGB with a clear error (ValueError).
    """
    arr = images.numpy() if isinstance(images, torch.Tensor) else np.asarray(images)
    if arr.dtype != np.uint8:
        raise ValueError(f"image must be uint8 RGB, got dtype {arr.dtype}")
    if arr.ndim == 3:
        arr = arr[None]
    if arr.ndim != 4 or arr.shape[-1] != 3:
        raise ValueError(f"image must be (H, W, 3) or (B, H, W, 3) RGB, got shape {tuple(arr.shape)}")
    if arr.shape[1] < 1 or arr.shape[2] < 1:
        raise ValueError(f"image has an empty side: {tuple(arr.shape)}")
    if arr.shape[1:3] != (image_size, image_size):
        arr = np.stack([np.asarray(Image.fromarray(a).resize((image_size, image_size), Image.BILINEAR))
                        for a in arr])
    arr = np.ascontiguousarray(arr)
    return torch.from_numpy(arr if arr.flags.writeable else arr.copy())  # e.g. a read-only ROS image buffer
