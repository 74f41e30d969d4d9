"""Text checks and WordPiece tokenisation into padded id / mask arrays.

``tokenizer.json`` (``tokenizers``) lower-cases, splits and adds ``[CLS] ... [SEP]``; its own
truncation (128) and fixed padding are switched off: the encoder truncates to the model's
``max_seq_length`` (256 for all-MiniLM-L6-v2, as sentence-transformers does) and pads each batch
to a bucketed length so the jitted forward compiles once per bucket, not once per length.

Input rules (``validate_texts``): every text must be a ``str`` with a non-space character;
anything else raises ``TextInputError`` naming the index. A text longer than ``max_seq_length``
tokens is truncated to its first ``max_seq_length - 1`` tokens plus ``[SEP]`` with a warning;
``check_prompt`` instead refuses one over a limit (``PromptTooLong``), for the CLI.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ghost_jax.conditioning.text.model_files import (
    INSTALL_HINT,
    MissingTextDependency,
    TextModelError,
)

# Padded sequence lengths (tokens); a batch takes the smallest that fits its longest text.
LENGTH_BUCKETS = (16, 32, 64, 128, 256, 512)


class TextInputError(ValueError):
    """A text given to the encoder is not a non-empty string."""


class PromptTooLong(TextInputError):
    """A prompt has more tokens than allowed (``check_prompt``)."""


@dataclasses.dataclass(frozen=True)
class TokenBatch:
    """Token ids of N texts padded to one length L.

    Attributes:
      ids: (N, L) int32 WordPiece ids, ``[CLS] ... [SEP]`` then ``[PAD]``.
      mask: (N, L) int32, 1 on real tokens (specials included) and 0 on padding.
      lengths: (N,) int32 real tokens per text after truncation.
      truncated: (N,) bool, the text had more than ``max_seq_length`` tokens.
    """

    ids: np.ndarray
    mask: np.ndarray
    lengths: np.ndarray
    truncated: np.ndarray


def validate_texts(texts: Sequence[str]) -> list[str]:
    """``texts`` as a list, after checking each is a ``str`` with a non-space character.

    A bare ``str`` is refused (it would be read as a sequence of characters).
    """
    if isinstance(texts, (str, bytes)):
        raise TextInputError("texts must be a sequence of strings, got a single "
                             f"{type(texts).__name__}; wrap it in a list")
    out = list(texts)
    for i, text in enumerate(out):
        if not isinstance(text, str):
            raise TextInputError(f"text {i} is a {type(text).__name__}, not a str")
        if not text.strip():
            raise TextInputError(f"text {i} is empty or whitespace only ({text!r})")
    return out


def bucket_lengths(n: int, max_len: int) -> list[int]:
    """The padded lengths a text of 1..``n`` tokens can take (``bucket_length``), ascending."""
    return sorted({bucket_length(k, max_len) for k in range(1, n + 1)})


def bucket_length(n: int, max_len: int) -> int:
    """The smallest ``LENGTH_BUCKETS`` entry ≥ ``n``, capped at ``max_len``."""
    for b in LENGTH_BUCKETS:
        if b >= n:
            return min(b, max_len)
    return max_len


class Tokenizer:
    """``tokenizer.json`` with truncation to ``max_seq_length`` and bucketed padding."""

    def __init__(self, path: str | Path, max_seq_length: int):
        try:
            from tokenizers import Tokenizer as _HFTokenizer
        except ImportError as err:
            raise MissingTextDependency(
                f"the text encoder needs tokenizers; {INSTALL_HINT}") from err
        self._tok: Any = _HFTokenizer.from_file(str(path))
        self._tok.no_padding()
        self._tok.no_truncation()
        self.max_seq_length = int(max_seq_length)
        ids = {name: self._tok.token_to_id(name) for name in ("[CLS]", "[SEP]", "[PAD]")}
        if None in ids.values():
            raise TextModelError(f"{path} lacks a special token of {sorted(ids)}")
        self.cls_id, self.sep_id, self.pad_id = ids["[CLS]"], ids["[SEP]"], ids["[PAD]"]

    def token_ids(self, texts: Sequence[str]) -> list[list[int]]:
        """Untruncated ids of each text, ``[CLS]`` and ``[SEP]`` included."""
        return [enc.ids for enc in self._tok.encode_batch(validate_texts(texts))]

    def count(self, text: str) -> int:
        """Tokens of one text, ``[CLS]`` and ``[SEP]`` included, before truncation."""
        return len(self.token_ids([text])[0])

    def __call__(self, texts: Sequence[str], pad_to: int | None = None,
                 warn: bool = True) -> TokenBatch:
        """Ids and mask of ``texts``, padded to ``pad_to`` (default: the bucket of the longest).

        Texts over ``max_seq_length`` tokens keep their first ``max_seq_length - 1`` tokens
        and ``[SEP]``, with a ``UserWarning`` naming their indices (unless ``warn`` is False:
        ``TokenBatch.truncated`` says which).
        """
        batch = self.pad(self.token_ids(texts), pad_to)
        if warn and batch.truncated.any():
            warnings.warn(f"texts {np.flatnonzero(batch.truncated).tolist()} exceed "
                          f"{self.max_seq_length} tokens and were truncated", UserWarning,
                          stacklevel=2)
        return batch

    def pad(self, seqs: Sequence[list[int]], pad_to: int | None = None) -> TokenBatch:
        """``TokenBatch`` of id lists from ``token_ids``: truncated and padded, no warning."""
        limit = self.max_seq_length
        truncated = np.array([len(s) > limit for s in seqs], dtype=bool)
        seqs = [[*s[: limit - 1], self.sep_id] if len(s) > limit else s for s in seqs]
        lengths = np.array([len(s) for s in seqs], dtype=np.int32)
        longest = int(lengths.max(initial=1))
        width = bucket_length(longest, limit) if pad_to is None else int(pad_to)
        if width < longest:
            raise TextInputError(f"pad_to {width} is shorter than the longest text ({longest})")
        ids = np.full((len(seqs), width), self.pad_id, dtype=np.int32)
        mask = np.zeros((len(seqs), width), dtype=np.int32)
        for row, seq in enumerate(seqs):
            ids[row, : len(seq)] = seq
            mask[row, : len(seq)] = 1
        return TokenBatch(ids=ids, mask=mask, lengths=lengths, truncated=truncated)


def check_prompt(text: str, max_tokens: int, tokenizer: Tokenizer | None = None) -> int:
    """Refuse a prompt that is not a non-empty string or is over ``max_tokens`` tokens.

    Tokens are counted with ``[CLS]`` and ``[SEP]`` (the unit of ``max_seq_length``), by
    ``tokenizer`` or by the default model's. Returns the count; raises ``TextInputError`` on an
    empty, whitespace-only or non-string prompt and ``PromptTooLong`` over the limit. A limit
    above the model's ``max_seq_length`` is refused too (the model would truncate).
    """
    (text,) = validate_texts([text])
    if tokenizer is None:
        from ghost_jax.conditioning.text.encoder import default_tokenizer

        tokenizer = default_tokenizer()
    if not 2 < max_tokens <= tokenizer.max_seq_length:
        raise ValueError(f"max_tokens {max_tokens} must be in (2, {tokenizer.max_seq_length}], "
                         "the model's max_seq_length")
    n = tokenizer.count(text)
    if n > max_tokens:
        raise PromptTooLong(f"prompt has {n} tokens, more than the limit of {max_tokens} "
                            f"([CLS] and [SEP] included): {text[:40]!r}...")
    return n
