"""Causal adaptive sampling: hand-computed weight updates, bin edges, sampling statistics."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.motion.library import bin_edges
from ghost_jax.teacher import SamplerParams, adaptive_sampling, init_sampler
from ghost_jax.teacher.adaptive_sampling import (
    clip_probs,
    sampler_metrics,
    start_probs,
    update,
)

HAND = SamplerParams(increment=0.1, decay=0.5, horizon=3)
NO_MIX = SamplerParams(uniform_mix=0.0)  # draw from the causal weights alone
update_jit = jax.jit(update)
clip_probs_jit = jax.jit(clip_probs)
metrics_jit = jax.jit(sampler_metrics)


def _fail(state, clip, bin_, params=HAND):
    return update_jit(state, jnp.array([clip]), jnp.array([bin_]), jnp.array([True]), params)


def test_update__hand_example_failure_in_bin_3():
    state = init_sampler(jnp.array([50]), num_bins=5)  # uniform 0.2
    new = _fail(state, 0, 3)
    # bins 3, 2, 1 get +0.1, +0.05, +0.025: [0.2, 0.225, 0.25, 0.3, 0.2], sum 1.175
    expected = np.array([0.2, 0.225, 0.25, 0.3, 0.2]) / 1.175
    np.testing.assert_allclose(new.weights[0], expected, rtol=1e-6)
    np.testing.assert_allclose(
        new.weights[0], [0.17021277, 0.19148936, 0.21276596, 0.25531915, 0.17021277], rtol=1e-6)


def test_update__failure_in_bin_0_does_not_wrap():
    state = init_sampler(jnp.array([50, 50]), num_bins=5)
    new = _fail(state, 1, 0)
    # only bin 0 of clip 1 gets +0.1: [0.3, 0.2, 0.2, 0.2, 0.2] / 1.1; the last bin is not raised
    np.testing.assert_allclose(new.weights[1], np.array([0.3, 0.2, 0.2, 0.2, 0.2]) / 1.1,
                               rtol=1e-6)
    np.testing.assert_allclose(new.weights[0], 0.2, rtol=1e-6)  # other clip untouched


def test_update__batch_adds_failures_and_ignores_non_ended_rows():
    state = init_sampler(jnp.array([50]), num_bins=5)
    ids, bins = jnp.zeros(3, jnp.int32), jnp.array([4, 4, 1])
    failed = jnp.array([True, True, True])
    ended = jnp.array([True, True, False])  # the third row is not an episode end
    new = update_jit(state, ids, bins, failed, HAND, ended)
    # two failures in bin 4: +0.2, +0.1, +0.05 on bins 4, 3, 2 → sum 1.35
    expected = np.array([0.2, 0.2, 0.25, 0.3, 0.4]) / 1.35
    np.testing.assert_allclose(new.weights[0], expected, rtol=1e-6)
    assert int(new.end_counts.sum()) == 2 and int(new.fail_counts[0, 4]) == 2


def test_update__floor_keeps_every_bin_reachable():
    state = init_sampler(jnp.array([50]), num_bins=5)
    state = state.replace(weights=jnp.array([[1.0, 0.0, 0.0, 0.0, 0.0]]))
    none = (jnp.array([0]), jnp.array([0]), jnp.array([False]))
    absolute = update_jit(state, *none, SamplerParams(floor=0.01))
    relative = update_jit(state, *none, SamplerParams(floor=0.05, relative_floor=True))
    expected = np.array([1.0, 0.01, 0.01, 0.01, 0.01]) / 1.04  # relative: 0.05 · 1/5 = 0.01
    np.testing.assert_allclose(absolute.weights[0], expected, rtol=1e-6)
    np.testing.assert_allclose(relative.weights[0], expected, rtol=1e-6)


def test_bin_edges__cover_each_clip():
    lengths = jnp.array([50, 7, 3])
    lo, hi = bin_edges(lengths, 5)
    np.testing.assert_array_equal(lo[1], [0, 2, 3, 5, 6])  # ⌈k·7/5⌉
    np.testing.assert_array_equal(hi[1], [2, 3, 5, 6, 7])
    state = init_sampler(lengths, 5)
    np.testing.assert_array_equal(state.bin_mask[2], [True, True, False, True, False])
    np.testing.assert_allclose(state.weights[2], [1 / 3, 1 / 3, 0, 1 / 3, 0], rtol=1e-6)
    # (the env's start_bin puts every frame inside these edges: tests/envs/test_start_sampling)


def test_failure_rates_clip_probs_and_metrics():
    state = init_sampler(jnp.array([50, 50]), 5)
    np.testing.assert_allclose(metrics_jit(state)["clip_entropy"], 1.0, rtol=1e-6)
    params = SamplerParams(ema=0.5)
    # clip 0: two episodes end in bin 2, one failed → β^2 = 0.25: 0.25·0 + 0.75·0.5 = 0.375
    new = update_jit(state, jnp.array([0, 0]), jnp.array([2, 2]), jnp.array([True, False]),
                     params)
    np.testing.assert_allclose(new.clip_failures, [0.375, 0.0], rtol=1e-6)
    np.testing.assert_allclose(new.failures[0, 2], 0.375, rtol=1e-6)
    np.testing.assert_allclose(clip_probs_jit(state, SamplerParams(clip_fail_mix=1.0)), [0.5, 0.5])
    np.testing.assert_allclose(clip_probs_jit(new), [0.5, 0.5])  # uniform by default
    np.testing.assert_allclose(clip_probs_jit(new, SamplerParams(clip_fail_mix=0.5)), [0.75, 0.25])
    np.testing.assert_allclose(clip_probs_jit(new, SamplerParams(clip_fail_mix=1.0)), [1.0, 0.0])
    metrics = metrics_jit(new)
    assert float(metrics["clip_entropy"][0]) < 1.0
    np.testing.assert_allclose(metrics["clip_entropy"][1], 1.0, rtol=1e-6)


def test_update__jits_for_thousands_of_envs_and_vmaps_over_params():
    num_clips, n = 8, 4096
    state = init_sampler(jnp.arange(num_clips) * 13 + 40, 20)
    k1, k2, k3 = jax.random.split(jax.random.key(4), 3)
    ids = jax.random.randint(k1, (n,), 0, num_clips)
    bins = jax.random.randint(k2, (n,), 0, 20)
    failed = jax.random.uniform(k3, (n,)) < 0.3
    new = update_jit(state, ids, bins, failed, SamplerParams())
    np.testing.assert_allclose(new.weights.sum(-1), 1.0, rtol=1e-5)
    params = jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v, jnp.float32) for v in x]),
                          SamplerParams(increment=0.01), SamplerParams(increment=0.02))

    @jax.jit
    def sweep(params):
        swept = jax.vmap(adaptive_sampling.update, in_axes=(None, None, None, None, 0))(
            state, ids, bins, failed, params)
        return swept.weights, jax.vmap(sampler_metrics)(swept)["mean_entropy"]

    weights, entropy = sweep(params)
    assert weights.shape == (2, num_clips, 20)
    assert float(entropy[1]) < float(entropy[0]) < 1.0  # larger increments: sharper


def test_start_probs__uniform_share_over_non_empty_bins():
    lengths = jnp.array([40, 2])  # clip 1 has 2 frames: bins 0 and 2 of 4 hold one each
    state = init_sampler(lengths, 4)
    w = jnp.array([[0.7, 0.1, 0.1, 0.1], [1.0, 0.0, 0.0, 0.0]])
    state = state.replace(weights=w)
    probs = jax.jit(start_probs)(state, SamplerParams(uniform_mix=0.2))
    # clip 0: 0.8·w + 0.2·0.25; clip 1: 0.8·w + 0.2·0.5 on its two non-empty bins
    np.testing.assert_allclose(probs, [[0.61, 0.13, 0.13, 0.13], [0.9, 0.0, 0.1, 0.0]],
                               rtol=1e-6)
    np.testing.assert_allclose(start_probs(state, NO_MIX), w)
    # the default (BeyondMimic's 0.1) keeps a drained first bin at 0.1/K (the env's draw of
    # it: tests/envs/test_start_sampling.py)
    drained = state.replace(weights=jnp.array([[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(start_probs(drained)[0], [0.025, 0.025, 0.025, 0.925], rtol=1e-6)
