"""Audio adapter: InfoNCE on hand examples, the same-clip mask, window embeddings, R@k, the
Encoder protocol, and two synthetic songs told apart after short training."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.conditioning import Encoder
from ghost_jax.conditioning.audio.adapter import (
    AudioAdapter,
    info_nce,
    retrieval_recall,
    same_clip_mask,
    window_embedding,
)
from ghost_jax.conditioning.audio.train import (
    AdapterTrainConfig,
    make_sequences,
    make_train,
    make_windows,
)


def test_info_nce_2x2_by_hand():
    u = jnp.array([[1.0, 0.0], [0.0, 1.0]])
    m = jnp.array([[1.0, 0.0], [0.6, 0.8]])
    # logits u m^T / 0.1 = [[10, 6], [0, 8]]
    # audio->motion rows: -log softmax([10, 6])_0 = log(1 + e^-4); row 2: log(1 + e^-8)
    # motion->audio columns: [10, 0] -> log(1 + e^-10); [6, 8] -> log(1 + e^-2)
    a2m = (np.log1p(np.exp(-4.0)) + np.log1p(np.exp(-8.0))) / 2
    m2a = (np.log1p(np.exp(-10.0)) + np.log1p(np.exp(-2.0))) / 2
    loss, aux = info_nce(u, m, jnp.array([0, 1]), 0.1)
    np.testing.assert_allclose(aux["audio_to_motion"], a2m, rtol=1e-5)
    np.testing.assert_allclose(aux["motion_to_audio"], m2a, rtol=1e-5)
    np.testing.assert_allclose(loss, (a2m + m2a) / 2, rtol=1e-5)
    assert float(aux["accuracy"]) == 1.0


def test_info_nce_3x3_same_clip_mask_by_hand():
    eye = jnp.eye(3)
    clip = jnp.array([0, 0, 1])
    # tau = 1, logits = I. Windows 0 and 1 share a clip: each leaves the other out, so rows
    # 0, 1 see [1, 0] (-log e/(e+1) = log(1 + e^-1)) and row 2 sees [0, 0, 1] (log(1 + 2/e)).
    expected = (2 * np.log1p(np.exp(-1.0)) + np.log1p(2 * np.exp(-1.0))) / 3
    _, aux = info_nce(eye, eye, clip, 1.0)
    np.testing.assert_allclose(aux["audio_to_motion"], expected, rtol=1e-6)
    np.testing.assert_allclose(aux["motion_to_audio"], expected, rtol=1e-6)
    unmasked, _ = info_nce(eye, eye, jnp.arange(3), 1.0)
    np.testing.assert_allclose(unmasked, np.log1p(2 * np.exp(-1.0)), rtol=1e-6)
    # a same-clip window that looks exactly like the positive does not change the loss
    m = eye.at[1].set(eye[0])
    masked_rows, _ = info_nce(eye[:2], m[:2], jnp.array([0, 0]), 1.0)
    np.testing.assert_allclose(masked_rows, 0.0, atol=1e-6)


def test_same_clip_mask():
    mask = same_clip_mask(jnp.array([3, 3, 1, 3]))
    expected = np.array([[0, 1, 0, 1], [1, 0, 0, 1], [0, 0, 0, 0], [1, 1, 0, 0]], bool)
    np.testing.assert_array_equal(mask, expected)


def test_window_embedding():
    z = jnp.arange(2 * 10 * 3, dtype=jnp.float32).reshape(2, 10, 3)
    e = window_embedding(z, 5, center=False)
    chex.assert_shape(e, (2, 6))
    np.testing.assert_allclose(jnp.linalg.norm(e, axis=-1), 1.0, rtol=1e-6)
    bins = np.asarray(z).reshape(2, 2, 5, 3).mean(2)
    flat = (bins - bins.mean(1, keepdims=True)).reshape(2, 6)
    np.testing.assert_allclose(window_embedding(z, 5, center=True),
                               flat / np.linalg.norm(flat, axis=-1, keepdims=True), rtol=1e-5)
    with pytest.raises(ValueError, match=r"need 2 or more"):
        window_embedding(z, 10, center=True)


def test_retrieval_recall_by_hand():
    g = np.eye(4)
    q = np.array([[1.0, 0, 0, 0], [0.9, 0.1, 0, 0], [0, 0, 0, 1.0]])
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    r = retrieval_recall(q, g, np.array([0, 1, 2]), ks=(1, 2))
    # ranks: 1 (own best), 2 (gallery 0 is closer), 2 or more: query 3 is orthogonal to its
    # target 2 and ties with 0 and 1 -> rank 4 (ties count against)
    assert r["R@1"] == pytest.approx(1 / 3) and r["R@2"] == pytest.approx(2 / 3)
    assert r["chance@1"] == 0.25 and r["chance@2"] == 0.5 and r["median_rank"] == 2.0


def test_adapter_is_an_encoder():
    adapter = AudioAdapter(num_features=7, latent_dim=5, width=16, layers=1, heads=2, chunk=20)
    assert isinstance(adapter, Encoder)
    params = adapter.init(jax.random.PRNGKey(0))
    x = jax.random.normal(jax.random.PRNGKey(1), (47, 7))
    z = jax.jit(adapter.encode)(params, x)
    chex.assert_shape(z, (47, 5))
    chex.assert_tree_all_finite(z)
    np.testing.assert_allclose(z[:20], jax.jit(adapter.apply_windows)(params, x[:20]),
                               rtol=1e-5, atol=1e-6)


def _song(period: int, frames: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Audio features (onset impulses every ``period`` frames, noise) and motion latents
    (a dip of speed at each beat, the phase as sin/cos)."""
    t = np.arange(frames)
    beats = t % period == 0
    audio = 0.1 * rng.standard_normal((frames, 4))
    audio[:, 0] += beats
    dist = np.minimum(t % period, period - t % period)
    phase = 2 * np.pi * (t % period) / period
    latents = np.stack([np.exp(-(dist**2) / 8.0), np.sin(phase), np.cos(phase)], axis=1)
    return audio.astype(np.float32), latents.astype(np.float32)


def test_adapter_separates_two_songs():
    rng = np.random.default_rng(0)
    songs = [_song(25, 400, rng), _song(16, 400, rng)]
    cfg = AdapterTrainConfig(steps=150, batch_size=16, learning_rate=3e-3, window_s=1.0,
                             pool_frames=5, center=True)
    data, origin = make_windows([a for a, _ in songs], [z for _, z in songs], [0, 1], 50, 10,
                                cfg.pool_frames, cfg.center)
    adapter = AudioAdapter(num_features=4, latent_dim=3, width=16, layers=1, heads=2,
                           chunk=50)
    state, metrics = make_train(adapter, cfg, data)(jax.random.PRNGKey(0))
    loss = np.asarray(metrics["loss"])
    assert np.all(np.isfinite(loss)) and loss[-20:].mean() < 0.5 * loss[:20].mean()
    u = window_embedding(adapter.apply_windows(state.params, data.audio), 5, True)
    sims = np.asarray(u @ data.motion.T)  # (N, N)
    clip = np.asarray(data.clip)
    best = np.argmax(sims, axis=1)
    assert np.mean(clip[best] == clip) == 1.0  # every window's best motion is its own song's
    before = window_embedding(adapter.apply_windows(adapter.init(jax.random.PRNGKey(0)).replace(
        stats=state.params.stats), data.audio), 5, True)
    assert np.mean(clip[np.argmax(np.asarray(before @ data.motion.T), 1)] == clip) < 1.0
    assert len(origin) == len(clip) == 2 * len(range(0, 400 - 50 + 1, 10))


def test_random_crops_match_their_slices():
    rng = np.random.default_rng(1)
    audio = [rng.standard_normal((30, 4)).astype(np.float32),
             rng.standard_normal((22, 4)).astype(np.float32)]
    latents = [rng.standard_normal((28, 3)).astype(np.float32),  # audio longer: cut to 28
               rng.standard_normal((25, 3)).astype(np.float32)]
    data = make_sequences(audio, latents, [0, 1], window=10, stride=2)
    chex.assert_shape(data.audio, (28 + 22, 4))
    # starts: 0, 2, ..., 18 in pair 0 (28 frames), then 28 + 0, 2, ..., 12 in pair 1 (22)
    np.testing.assert_array_equal(data.starts, [*range(0, 19, 2), *(28 + np.arange(0, 13, 2))])
    np.testing.assert_array_equal(data.clip, [0] * 10 + [1] * 7)
    cfg = AdapterTrainConfig(pool_frames=5, center=True)
    a, m, c = data.batch(jax.random.PRNGKey(0), 6, cfg)
    chex.assert_shape((a, m, c), ((6, 10, 4), (6, 6), (6,)))
    for i in range(6):
        match = [k for k in range(data.starts.shape[0])
                 if np.array_equal(np.asarray(a[i]), np.asarray(
                     data.audio[int(data.starts[k]) : int(data.starts[k]) + 10]))]
        assert len(match) == 1
        start = int(data.starts[match[0]])
        np.testing.assert_allclose(m[i], window_embedding(data.latents[start : start + 10],
                                                          5, True), rtol=1e-5, atol=1e-6)
        assert int(c[i]) == int(data.clip[match[0]])
