"""Text checks, bucketing, and the WordPiece tokenizer against ``vocab.txt``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ghost_jax.conditioning.text import PromptTooLong, TextInputError, Tokenizer, check_prompt
from ghost_jax.conditioning.text.encoder import batch_bucket
from ghost_jax.conditioning.text.tokenize import bucket_length, validate_texts


@pytest.mark.parametrize("bad, where", [
    ([""], "text 0 is empty"), (["ok", "   \n\t"], "text 1 is empty"),
    (["ok", 3], "text 1 is a int"), ([b"walk"], "text 0 is a bytes"), ([None], "text 0 is a None"),
    ("a person walks", "single str"),
])
def test_bad_texts_are_refused(bad, where):
    with pytest.raises(TextInputError, match=where):
        validate_texts(bad)
    assert issubclass(TextInputError, ValueError)


def test_buckets():
    assert [bucket_length(n, 256) for n in (1, 16, 17, 64, 65, 200, 256)] == [
        16, 16, 32, 64, 128, 256, 256]
    assert bucket_length(100, 80) == 80
    assert [batch_bucket(n) for n in (1, 2, 3, 5, 33, 64)] == [1, 2, 4, 8, 64, 64]


@pytest.fixture(scope="module")
def model_dir():
    from ghost_jax.conditioning.text import MissingTextDependency, resolve_model_dir

    pytest.importorskip("tokenizers", reason="pip install 'ghost_jax[text]'")
    try:
        return resolve_model_dir()
    except MissingTextDependency as err:
        pytest.skip(str(err))


@pytest.fixture(scope="module")
def tokenizer(model_dir):
    return Tokenizer(model_dir / "tokenizer.json", max_seq_length=256)


def test_ids_of_a_known_sentence(tokenizer, model_dir):
    """Lower-cased WordPiece ids, looked up by line in vocab.txt (id = line index)."""
    vocab = (model_dir / "vocab.txt").read_text().splitlines()
    pieces = ["[CLS]", "a", "person", "kicks", "forward", ".", "[SEP]",
              "[CLS]", "some", "##rsa", "##ult", "##s", "[SEP]"]
    want = [vocab.index(p) for p in pieces]
    assert want[0] == 101 and want[6] == 102 and vocab.index("[PAD]") == 0
    batch = tokenizer(["A person KICKS forward.", "somersaults"])
    assert batch.ids.shape == batch.mask.shape == (2, 16)
    assert batch.ids.dtype == batch.mask.dtype == np.int32
    assert batch.ids[0, :7].tolist() == want[:7] and batch.ids[1, :6].tolist() == want[7:]
    assert batch.lengths.tolist() == [7, 6] and not batch.truncated.any()
    assert batch.mask.sum(1).tolist() == [7, 6]
    assert (batch.ids[batch.mask == 0] == 0).all()
    assert tokenizer.count("A person KICKS forward.") == 7


def test_long_text_is_truncated_like_the_library(tokenizer, model_dir):
    """Over 256 tokens: the first 255 and [SEP], a warning; ids as tokenizers' own truncation."""
    from tokenizers import Tokenizer as HFTokenizer

    text = "the person walks forward and then turns left " * 40  # 321 tokens with specials
    with pytest.warns(UserWarning, match=r"texts \[1\] exceed 256 tokens"):
        batch = tokenizer(["short one", text])
    assert batch.ids.shape == (2, 256) and batch.truncated.tolist() == [False, True]
    assert batch.lengths[1] == 256 and batch.ids[1, -1] == 102
    ref = HFTokenizer.from_file(str(model_dir / "tokenizer.json"))
    ref.enable_truncation(256)
    assert batch.ids[1].tolist() == ref.encode(text).ids
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tokenizer(["short one"])


def test_pad_to(tokenizer):
    batch = tokenizer(["walk"], pad_to=40)
    assert batch.ids.shape == (1, 40) and batch.mask.sum() == 3
    with pytest.raises(TextInputError, match="pad_to 2 is shorter"):
        tokenizer(["walk"], pad_to=2)


def test_check_prompt(tokenizer):
    assert check_prompt("a person walks forward", 16, tokenizer) == 6
    assert check_prompt("a person walks forward", 6, tokenizer) == 6
    with pytest.raises(PromptTooLong, match="prompt has 6 tokens, more than the limit of 5"):
        check_prompt("a person walks forward", 5, tokenizer)
    with pytest.raises(TextInputError, match="empty"):
        check_prompt("  ", 16, tokenizer)
    with pytest.raises(TextInputError, match="is a int"):
        check_prompt(7, 16, tokenizer)
    with pytest.raises(ValueError, match="max_tokens 300 must be in"):
        check_prompt("walk", 300, tokenizer)
    assert issubclass(PromptTooLong, ValueError)
