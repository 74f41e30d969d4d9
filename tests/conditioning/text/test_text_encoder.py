"""``TextEncoder`` on the real all-MiniLM-L6-v2 weights: shapes, masking, caching, retracing."""

from __future__ import annotations

import numpy as np
import pytest

from ghost_jax.conditioning.text import EmbeddingCache, TextEncoder, TextInputError

WALK = "a person walks forward"


def test_embed_shape_dtype_norm(text_encoder):
    e = text_encoder.embed([WALK, "someone is walking ahead", "a person kicks with the right leg"])
    assert text_encoder.dim == 384 and text_encoder.max_tokens == 256
    assert e.shape == (3, 384) and e.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, atol=1e-5)
    assert text_encoder.embed([]).shape == (0, 384)


def test_padding_does_not_change_an_embedding(text_encoder):
    """The same text padded to 16 or 64 tokens, or beside a long text in one batch."""
    short = text_encoder.tokenizer([WALK])
    wide = text_encoder.tokenizer([WALK], pad_to=64)
    e16, e64 = text_encoder.forward(short.ids, short.mask), text_encoder.forward(wide.ids,
                                                                                 wide.mask)
    long = "the man slowly raises both arms above his head, then lowers them to his sides " * 2
    both = text_encoder.tokenizer([WALK, long])
    mixed = text_encoder.forward(both.ids, both.mask)
    np.testing.assert_allclose(e64, e16, atol=1e-6)
    np.testing.assert_allclose(mixed[:1], e16, atol=1e-6)
    states = text_encoder.token_states(wide.ids, wide.mask)
    assert states.shape == (1, 64, 384)
    pooled = states[0, :6].mean(0)
    np.testing.assert_allclose(pooled / np.linalg.norm(pooled), e16[0], atol=1e-5)
    with pytest.raises(TextInputError, match="must be one"):
        text_encoder.forward(wide.ids, wide.mask[:, :10])
    with pytest.raises(TextInputError, match="more than the model's 512 positions"):
        text_encoder.forward(np.zeros((1, 600), np.int32), np.ones((1, 600), np.int32))
    # the mask matters: counting the padding as tokens gives another embedding
    wrong = text_encoder.forward(wide.ids, np.ones_like(wide.mask))
    assert np.abs(wrong - e16).max() > 1e-2


def test_one_trace_per_bucket(text_encoder):
    """Batch-1 texts of 4 to 15 tokens share the (1, 16) program; 17+ tokens get (1, 32)."""
    texts = [" ".join(["walk"] * n) for n in range(2, 14)]  # 4 .. 15 tokens
    text_encoder.embed(texts[:1])
    before = text_encoder.traces
    for text in texts[1:]:
        text_encoder.embed([text])
    assert text_encoder.traces == before
    text_encoder.embed([" ".join(["walk"] * 20)])
    assert text_encoder.traces == before + 1


def test_memory_cache_encodes_each_text_once(text_encoder, monkeypatch):
    calls = []
    real = text_encoder._encode

    def counting(texts):
        calls.append(list(texts))
        return real(texts)

    monkeypatch.setattr(text_encoder, "_encode", counting)
    fresh = ["a person jumps in place", "a person sits down", "a person jumps in place"]
    e = text_encoder.embed(fresh)
    assert calls == [["a person jumps in place", "a person sits down"]]
    np.testing.assert_array_equal(e[0], e[2])
    again = text_encoder.embed(["a person sits down", "a person jumps in place"])
    assert len(calls) == 1
    np.testing.assert_array_equal(again, e[[1, 0]])


def test_disk_cache_is_read_by_a_new_encoder(text_encoder, tmp_path, monkeypatch):
    path = tmp_path / "emb.npz"
    first = TextEncoder(text_encoder.cfg, text_encoder.params, text_encoder.tokenizer,
                        text_encoder.model_id, EmbeddingCache(path))
    want = first.embed([WALK, "a person waves"])
    assert len(EmbeddingCache(path)) == 2
    second = TextEncoder(text_encoder.cfg, text_encoder.params, text_encoder.tokenizer,
                         text_encoder.model_id, EmbeddingCache(path))

    def no_encoding(texts):
        raise AssertionError(f"encoded {texts} although cached")

    monkeypatch.setattr(second, "_encode", no_encoding)
    np.testing.assert_array_equal(second.embed(["a person waves", WALK]), want[[1, 0]])
    other_model = TextEncoder(text_encoder.cfg, text_encoder.params, text_encoder.tokenizer,
                              "another-model", EmbeddingCache(path))
    monkeypatch.setattr(other_model, "_encode", no_encoding)
    with pytest.raises(AssertionError, match="although cached"):
        other_model.embed([WALK])


def test_bad_input_and_long_text(text_encoder):
    with pytest.raises(TextInputError, match="single str"):
        text_encoder.embed(WALK)
    with pytest.raises(TextInputError, match="text 1 is empty"):
        text_encoder.embed([WALK, " "])
    long = "walk " * 300
    with pytest.warns(UserWarning, match="a text of 302 tokens exceeds 256 tokens and was trunc"):
        e = text_encoder.embed([long])
    ids = [101] + [3328] * 254 + [102]  # "walk" is 3328; the first 255 tokens and [SEP]
    assert text_encoder.tokenizer.token_ids(["walk"])[0] == [101, 3328, 102]
    ref = text_encoder.forward(np.array([ids]), np.ones((1, 256), np.int32))
    np.testing.assert_allclose(e, ref, atol=1e-6)
    assert text_encoder.check_prompt(WALK) == 6


def test_precompile_leaves_nothing_to_trace(text_encoder):
    """After ``precompile(32)`` batch-1 texts of up to 32 tokens run compiled programs."""
    assert text_encoder.precompile(32) == [16, 32]
    before = text_encoder.traces
    text_encoder._encode([" ".join(["walk"] * 25)])  # 27 tokens: the (1, 32) bucket
    text_encoder._encode(["walk"])
    assert text_encoder.traces == before
    assert text_encoder.cached("never embedded") is None
    text_encoder.remember("never embedded", np.ones(384, np.float32))
    np.testing.assert_array_equal(text_encoder.embed(["never embedded"])[0], 1.0)
    with pytest.raises(TextInputError, match="expected"):
        text_encoder.remember("bad", np.ones(3))
