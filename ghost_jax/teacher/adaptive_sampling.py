"""Causal adaptive sampling of reference-motion start frames (RoboGhost).

Each clip ``c`` of length ``L_c`` frames is cut into ``K`` bins; bin ``k`` covers the frames
``f`` with ``k·L_c/K ≤ f < (k+1)·L_c/K``. Every clip has a categorical distribution over its
bins (uniform at start). When an episode fails in bin ``k``, the bins that *led* to the failure
are made likelier starts: bins ``k, k−1, …, k−s`` (``s = horizon − 1``, clipped at 0, never
wrapping) get ``+p·γ^u`` (``u`` = bins back), then every reachable bin is floored and each clip
renormalised. At reset the env (``TrackingEnv.sample_start``) draws a clip from ``clip_probs``,
a bin from its clip's start distribution (``start_probs``: the weights mixed with a uniform
share, as BeyondMimic does) and the start time uniformly inside it; this module only makes the
probabilities.

Failures of one batch are added together before a single renormalisation. Clips shorter than
``K`` frames have empty bins; those are masked out (weight 0) and never drawn.

All functions are pure and jittable; the per-episode updates are scatter-adds, so thousands of
envs update in one call.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from ghost_jax.motion.library import bin_edges  # the bins' frames, shared with the env

Scalar = float | jax.Array


@struct.dataclass
class SamplerParams:
    """Traced knobs of the sampler (RoboGhost's causal update; BeyondMimic's uniform share of
    start draws) plus two static ones.

    ``floor`` is absolute (every reachable bin keeps weight ≥ floor before renormalising)
    unless ``relative_floor``: then it is a fraction of the uniform share, ``floor / K_valid``
    (e.g. 0.05 keeps every bin at ≥ 5 % of its uniform probability).
    """

    increment: Scalar = 0.005  # p: weight added to the failed bin
    decay: Scalar = 0.8  # γ: geometric decay per bin back in time
    floor: Scalar = 1e-6
    ema: Scalar = 0.99  # per-episode EMA factor of the failure rates
    clip_fail_mix: Scalar = 0.0  # 0: draw clips uniformly; 1: ∝ clip failure rate
    # Share of start-bin draws that are uniform over the clip's bins (BeyondMimic: 0.1). The
    # causal weights alone drain the bins before the hard part, the clip's first frames
    # included, where every evaluation starts (RoboGhost's sampler: 0).
    uniform_mix: Scalar = 0.1
    horizon: int = struct.field(pytree_node=False, default=4)  # bins raised per failure
    relative_floor: bool = struct.field(pytree_node=False, default=False)


DEFAULT_PARAMS = SamplerParams()


@struct.dataclass
class SamplerState:
    """Per-clip, per-bin sampling state for C clips of K bins."""

    weights: jax.Array  # (C, K) start-bin probabilities; rows sum to 1, empty bins 0
    bin_mask: jax.Array  # (C, K) bool, bin holds at least one frame
    failures: jax.Array  # (C, K) EMA of the failure rate of episodes ending in each bin
    clip_failures: jax.Array  # (C,) EMA of the failure rate of episodes of each clip
    end_counts: jax.Array  # (C, K) int32 episodes ended in each bin
    fail_counts: jax.Array  # (C, K) int32 of those, failures


def _uniform(mask: jax.Array) -> jax.Array:
    """Uniform probabilities over each clip's non-empty bins: (C, K) bool -> (C, K)."""
    return mask / jnp.sum(mask, axis=-1, keepdims=True)


def init_sampler(clip_lengths: jax.Array, num_bins: int = 20) -> SamplerState:
    """Uniform weights over each clip's non-empty bins: (C,) lengths -> state of (C, K)."""
    lo, hi = bin_edges(clip_lengths, num_bins)
    mask = hi > lo
    weights = _uniform(mask)
    zeros = jnp.zeros(mask.shape, jnp.float32)
    counts = jnp.zeros(mask.shape, jnp.int32)
    return SamplerState(weights.astype(jnp.float32), mask, zeros, zeros[:, 0], counts, counts)


def floor_and_normalize(weights: jax.Array, mask: jax.Array, params: SamplerParams) -> jax.Array:
    """Raise reachable bins to the floor, zero empty bins, renormalise rows: (C, K) -> (C, K)."""
    floor = params.floor
    if params.relative_floor:
        floor = floor / jnp.sum(mask, axis=-1, keepdims=True)
    w = jnp.where(mask, jnp.maximum(weights, floor), 0.0)
    return w / jnp.sum(w, axis=-1, keepdims=True)


def _ema(old: jax.Array, fails: jax.Array, ends: jax.Array, beta: Scalar) -> jax.Array:
    """Batch EMA, ``β^n·old + (1 − β^n)·rate``: n = ends (exact when all n outcomes agree)."""
    keep = jnp.power(beta, ends)
    return keep * old + (1.0 - keep) * fails / jnp.maximum(ends, 1.0)


def update(
    state: SamplerState,
    clip_ids: jax.Array,
    bins: jax.Array,
    failed: jax.Array,
    params: SamplerParams = DEFAULT_PARAMS,
    ended: jax.Array | None = None,
) -> SamplerState:
    """Fold a batch of episode outcomes into the sampler.

    Args:
      state: current state, (C, K).
      clip_ids: (N,) clip of each episode.
      bins: (N,) bin where each episode ended (``TrackingEnv.start_bin`` of its time).
      failed: (N,) bool, the episode failed (terminated, not timed out / completed).
      params: sampler knobs.
      ended: (N,) bool, which rows are real episode ends (default: all). Rows with
        ``ended = False`` change nothing, so a fixed-size per-step batch can be passed.

    Returns:
      The new state: weights raised causally and renormalised, failure EMAs and counts updated.
    """
    ended = jnp.ones(clip_ids.shape, bool) if ended is None else ended
    fail = jnp.logical_and(failed, ended)

    back = jnp.arange(params.horizon)  # (H,)
    targets = bins[:, None] - back[None, :]  # (N, H)
    valid = fail[:, None] & (targets >= 0)
    amount = jnp.where(valid, params.increment * params.decay ** back, 0.0)
    rows = jnp.broadcast_to(clip_ids[:, None], targets.shape)
    weights = state.weights.at[rows, jnp.maximum(targets, 0)].add(amount)
    weights = floor_and_normalize(weights, state.bin_mask, params)

    ends = jnp.zeros(state.weights.shape, jnp.float32).at[clip_ids, bins].add(ended)
    fails = jnp.zeros(state.weights.shape, jnp.float32).at[clip_ids, bins].add(fail)
    return SamplerState(
        weights=weights,
        bin_mask=state.bin_mask,
        failures=_ema(state.failures, fails, ends, params.ema),
        clip_failures=_ema(state.clip_failures, fails.sum(-1), ends.sum(-1), params.ema),
        end_counts=state.end_counts + ends.astype(jnp.int32),
        fail_counts=state.fail_counts + fails.astype(jnp.int32),
    )


def start_probs(state: SamplerState, params: SamplerParams = DEFAULT_PARAMS) -> jax.Array:
    """Start-bin probabilities ``(1 − u)·weights + u·uniform`` over each clip's non-empty bins
    (``u = params.uniform_mix``): (C, K), rows sum to 1, empty bins 0."""
    return ((1.0 - params.uniform_mix) * state.weights
            + params.uniform_mix * _uniform(state.bin_mask))


def clip_probs(state: SamplerState, params: SamplerParams = DEFAULT_PARAMS) -> jax.Array:
    """Which clip to draw: ``(1 − α)·uniform + α·failure_rate/Σ failure_rate`` (C,).

    ``α = params.clip_fail_mix``; while no clip has failed yet the draw is uniform.
    """
    num_clips = state.clip_failures.shape[0]
    uniform = jnp.full((num_clips,), 1.0 / num_clips)
    total = jnp.sum(state.clip_failures)
    by_failure = jnp.where(total > 0, state.clip_failures / jnp.maximum(total, 1e-12), uniform)
    return (1.0 - params.clip_fail_mix) * uniform + params.clip_fail_mix * by_failure


def sampler_metrics(state: SamplerState) -> dict[str, jax.Array]:
    """Logging metrics.

    Returns:
      ``clip_failure_rate`` (C,) EMA, ``clip_entropy`` (C,) sampling entropy normalised by
      ``log K_valid`` (1 = uniform; clips with a single bin report 1), and their means.
    """
    w = state.weights
    ent = -jnp.sum(jnp.where(w > 0, w * jnp.log(jnp.where(w > 0, w, 1.0)), 0.0), axis=-1)
    n_valid = jnp.sum(state.bin_mask, axis=-1)
    norm = jnp.where(n_valid > 1, ent / jnp.log(jnp.maximum(n_valid, 2)), 1.0)
    return {
        "clip_failure_rate": state.clip_failures,
        "clip_entropy": norm,
        "mean_failure_rate": jnp.mean(state.clip_failures),
        "mean_entropy": jnp.mean(norm),
        "min_entropy": jnp.min(norm),
    }

