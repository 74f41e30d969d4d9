"""The env's start draw (``TrackingEnv.sample_start``) from the teacher's sampler outputs.

The adaptive sampler only writes ``start_clip_probs`` / ``start_bin_probs``; the env draws the
clip, the bin and the time. These tests check that draw against the probabilities it is
given, with the sampler's own ``start_probs`` / ``clip_probs`` where the teacher uses them. No
physics runs: the draw compiles in a second.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.envs.config import TrackingConfig, default_params
from ghost_jax.envs.tracking import make_tracking_env
from ghost_jax.motion.builtin import builtin_clips
from ghost_jax.motion.library import bin_edges, build_library
from ghost_jax.robots import load_robot
from ghost_jax.teacher import SamplerParams, init_sampler
from ghost_jax.teacher.adaptive_sampling import clip_probs, start_probs

K = 4
N = 20_000


@pytest.fixture(scope="module")
def env():
    spec = load_robot("g1")
    return make_tracking_env(spec, build_library(builtin_clips(spec), spec), TrackingConfig())


@pytest.fixture(scope="module")
def draw(env):
    @jax.jit
    def draw(key, params):
        clip, t = jax.vmap(env.sample_start, in_axes=(0, None))(jax.random.split(key, N), params)
        return clip, t, env.start_bin(clip, t, K)

    return draw


def _params(env, clip_p, bin_p):
    return default_params(env.lib.num_clips, K).replace(
        start_clip_probs=jnp.asarray(clip_p, jnp.float32),
        start_bin_probs=jnp.asarray(bin_p, jnp.float32))


def test_start_bin_of_every_frame_lies_inside_the_sampler_bin_edges(env):
    """The bin a failure is recorded in (``start_bin`` of the time) is the bin of the frame
    that ``bin_edges`` (the sampler's mask) assigns it: [⌈k·L/K⌉, ⌈(k+1)·L/K⌉).

    The times are 0.001 frame after each frame: a frame exactly on a bin edge (f·K/L whole,
    e.g. frame 117 of 351 at K = 3) is decided by float32 rounding, and episode-end times,
    sums of float32 control steps, are not frame-exact anyway. No edge k·L/K lies in
    (f, f + 0.001] for K < 1000 (its fractional part is a multiple of 1/K).
    """
    lengths = np.asarray(env.lib.clip_length)
    clip = np.repeat(np.arange(len(lengths)), lengths)
    frames = np.concatenate([np.arange(n) for n in lengths])
    times = jnp.asarray((frames + 1e-3) / float(env.lib.fps), jnp.float32)
    for num_bins in (3, K, 20):
        k = np.asarray(env.start_bin(jnp.asarray(clip), times, num_bins))
        lo, hi = map(np.asarray, bin_edges(env.lib.clip_length, num_bins))
        assert np.all((lo[clip, k] <= frames) & (frames < hi[clip, k])), num_bins


def test_one_hot_bin__times_inside_that_bin_of_that_clip(env, draw):
    c = env.lib.num_clips
    bins = np.arange(c) % K  # clip i: bin i mod K only
    clip, t, b = draw(jax.random.key(0), _params(env, np.full(c, 1 / c), np.eye(K)[bins]))
    clip, t, b = map(np.asarray, (clip, t, b))
    assert set(np.unique(clip)) == set(range(c))
    np.testing.assert_array_equal(b, bins[clip])
    duration = np.asarray(env.lib.clip_duration(jnp.asarray(clip)))
    assert np.all((t >= 0) & (t <= duration - env.cfg.control_dt + 1e-6))


def test_heavy_bin_and_uniform_time_inside_it(env, draw):
    c = env.lib.num_clips
    w = np.tile([0.7, 0.1, 0.1, 0.1], (c, 1))
    one = np.eye(c)[0]  # clip 0 only
    clip, t, b = map(np.asarray, draw(jax.random.key(1), _params(env, one, w)))
    assert np.all(clip == 0)
    np.testing.assert_allclose(np.bincount(b, minlength=K) / N, w[0], atol=0.015)  # σ ≈ 0.003
    _, hi = bin_edges(env.lib.clip_length[0], K)  # bin 0: frames [0, hi_0)
    inside = t[b == 0] * float(env.lib.fps) / float(hi[0])  # position inside bin 0, in [0, 1)
    np.testing.assert_allclose(np.histogram(inside, bins=5, range=(0, 1))[0] / N, 0.14,
                               atol=0.01)


def test_drained_first_bin_keeps_the_uniform_share(env, draw):
    """What the teacher feeds the env: ``start_probs`` keeps bin 0 at ≥ u/K (u = 0.1)."""
    state = init_sampler(env.lib.clip_length, K)
    drained = state.replace(weights=jnp.zeros_like(state.weights).at[:, -1].set(1.0))
    params = _params(env, np.eye(env.lib.num_clips)[0], start_probs(drained))
    _, _, b = draw(jax.random.key(2), params)
    np.testing.assert_allclose(np.mean(np.asarray(b) == 0), 0.1 / K, atol=0.005)  # σ ≈ 0.001


def test_clip_draw_follows_clip_probs(env, draw):
    state = init_sampler(env.lib.clip_length, K)
    failing = state.replace(clip_failures=jnp.zeros_like(state.clip_failures).at[1].set(0.5))
    probs = np.asarray(clip_probs(failing, SamplerParams(clip_fail_mix=0.5)))
    c = env.lib.num_clips
    np.testing.assert_allclose(probs[1], 0.5 + 0.5 / c, rtol=1e-6)
    clip, _, _ = draw(jax.random.key(3), _params(env, probs, np.full((c, K), 1 / K)))
    np.testing.assert_allclose(np.bincount(np.asarray(clip), minlength=c) / N, probs, atol=0.015)


def test_a_clip_shorter_than_its_bins():
    """10 frames in 20 bins: every other bin is empty (no frame starts in it). Draws and
    failures land only in bins that hold frames, whatever the time inside a frame."""
    spec = load_robot("g1")
    clip = builtin_clips(spec)[0]
    n = 10
    short = dataclasses.replace(clip, name="short", root_pos=clip.root_pos[:n],
                                root_quat=clip.root_quat[:n], joint_pos=clip.joint_pos[:n])
    lib = build_library([short], spec, clip.fps)
    assert int(lib.clip_length[0]) == n
    short_env = make_tracking_env(spec, lib, TrackingConfig())
    lo, hi = map(np.asarray, bin_edges(lib.clip_length, 20))
    full = hi[0] > lo[0]
    assert full.sum() == n
    frames = np.arange(n)
    for offset in (0.25, 0.5, 0.75):  # the failing case was frame 3.5 -> empty bin 7
        times = jnp.asarray((frames + offset) / lib.fps, jnp.float32)
        k = np.asarray(short_env.start_bin(jnp.zeros(n, jnp.int32), times, 20))
        assert np.all(full[k]) and np.all((lo[0, k] <= frames) & (frames < hi[0, k]))
    params = default_params(1, 20).replace(
        start_bin_probs=jnp.asarray(full / full.sum(), jnp.float32)[None])
    keys = jax.random.split(jax.random.key(4), 2000)
    c, t = jax.vmap(short_env.sample_start, in_axes=(0, None))(keys, params)
    assert np.all(full[np.asarray(short_env.start_bin(c, t, 20))])
