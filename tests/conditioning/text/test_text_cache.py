"""The on-disk embedding cache: keys, round trip, bad files."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from ghost_jax.conditioning.text import EmbeddingCache, EmbeddingCacheError, cache_key


def test_cache_key_is_sha256_of_model_nul_text():
    assert cache_key("m", "a") == hashlib.sha256(b"m\x00a").hexdigest()
    assert cache_key("m1", "a") != cache_key("m2", "a")
    assert cache_key("m", "ab") != cache_key("ma", "b")


def test_round_trip(tmp_path):
    path = tmp_path / "sub" / "emb.npz"
    cache = EmbeddingCache(path)
    rows = np.arange(6, dtype=np.float32).reshape(2, 3)
    cache.put(["k1", "k2"], rows)
    assert not path.exists()
    cache.flush()
    again = EmbeddingCache(path)
    assert len(again) == 2 and again.dim == 3 and "k1" in again
    got = again.get(["k2", "k3", "k1"])
    assert sorted(got) == ["k1", "k2"]
    np.testing.assert_array_equal(got["k2"], rows[1])
    again.put(["k3"], np.ones((1, 3)))
    again.flush()
    assert len(EmbeddingCache(path)) == 3
    mtime = path.stat().st_mtime_ns
    again.flush()  # nothing new: no rewrite
    assert path.stat().st_mtime_ns == mtime
    assert not list(tmp_path.glob("sub/.*tmp*"))


def test_bad_caches(tmp_path):
    with pytest.raises(EmbeddingCacheError, match=r"must be an \.npz"):
        EmbeddingCache(tmp_path / "emb.json")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(EmbeddingCacheError, match="cannot read embedding cache"):
        EmbeddingCache(bad)
    odd = tmp_path / "odd.npz"
    np.savez(odd, keys=np.array(["a", "b"]), embeddings=np.zeros((3, 4), np.float32))
    with pytest.raises(EmbeddingCacheError, match="do not pair up"):
        EmbeddingCache(odd)
    ok = tmp_path / "ok.npz"
    np.savez(ok, keys=np.array(["a"]), embeddings=np.zeros((1, 4), np.float32))
    with pytest.raises(EmbeddingCacheError, match="rows are 4-d, the encoder makes 384-d"):
        EmbeddingCache(ok, dim=384)
    cache = EmbeddingCache(tmp_path / "new.npz", dim=4)
    with pytest.raises(EmbeddingCacheError, match="2 keys for rows of shape"):
        cache.put(["a", "b"], np.zeros((3, 4)))
    with pytest.raises(EmbeddingCacheError, match="rows are 5-d"):
        cache.put(["a"], np.zeros((1, 5)))
