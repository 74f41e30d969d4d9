"""Sampling latent sequences: guided DDIM windows, chained into clips and prompt switches.

One window (T, L) is sampled with the student's DDIM sampler (``student.sampler.ddim_sample``)
and classifier-free guidance,

    x0_hat = x0_null + s·(x0_text − x0_null)        (s = 0: unconditional, s = 1: conditional)

with the known prefix written back into x_t before every call and into x0_hat after it, so the
window starts exactly from the frames it continues; x0_text and x0_null come from one denoiser
call on the batch doubled. A clip longer than a window is a chain:
window 1 from nothing, each next window from the last ``overlap`` frames of what exists, its
new frames appended. A prompt switch at frame S is a chain whose windows after S take the
second caption; the first of them continues from the last frames of the first prompt.

``switch_jerk`` compares the joint jerk (third difference of joint angles, rad/s³) around a
switch with the jerk elsewhere.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.conditioning.text2motion.model import MotionDenoiser, Text2MotionConfig
from ghost_jax.motion.kinematics import jerk_norm
from ghost_jax.student.sampler import ddim_sample
from ghost_jax.student.schedule import DiffusionSchedule


def guided_x0(
    model: MotionDenoiser, net: Any, x_t: jax.Array, t: jax.Array, known: jax.Array,
    mask: jax.Array, text: jax.Array, guidance: jax.Array | float,
) -> jax.Array:
    """x0_hat (B, T, L) with the prefix (mask (B, T), known (B, T, L)) kept and CFG scale s.

    The conditional and the unconditional pass are one denoiser call on a batch of 2B (the
    rows do not interact: same result, half the dispatched programs of two calls)."""
    m = mask[..., None]
    x_in = m * known + (1.0 - m) * x_t
    batch = x_t.shape[0]

    def twice(a: jax.Array) -> jax.Array:
        return jnp.concatenate([a, a], axis=0)

    drop = jnp.arange(2 * batch) >= batch  # rows B.. are the null-text pass
    both = model.apply(net, twice(x_in), twice(t), twice(known), twice(mask), twice(text), drop)
    cond, null = both[:batch], both[batch:]
    x0 = null + guidance * (cond - null)
    return m * known + (1.0 - m) * x0


def sample_window(
    cfg: Text2MotionConfig, net: Any, sched: DiffusionSchedule, key: jax.Array,
    text: jax.Array, known: jax.Array, mask: jax.Array, guidance: jax.Array | float,
    num_steps: int | None = None,
) -> jax.Array:
    """Standardised windows (B, T, L) for captions text (B, D) continuing ``known`` where
    ``mask`` (B, T) is 1; ``num_steps`` DDIM steps (default ``cfg.sample_steps``), η = 0."""
    model = MotionDenoiser(cfg)

    def model_fn(x_t: jax.Array, t: jax.Array, _: Any) -> jax.Array:
        return guided_x0(model, net, x_t, t[:, 0], known, mask, text, guidance)

    steps = cfg.sample_steps if num_steps is None else num_steps
    return ddim_sample(model_fn, sched, key, None, known.shape, steps)


def plan_windows(lengths: Sequence[int], window: int, overlap: int) -> list[tuple[int, int, int]]:
    """The chain for prompts covering ``lengths`` frames in turn: one (prompt, start, known)
    per window; the window's new frames are [start, start + window − known) ∩ the prompt."""
    plan, done = [], 0
    for p, n in enumerate(lengths):
        end = done + n
        while done < end:
            known = min(overlap, done)
            plan.append((p, done, known))
            done = min(done + window - known, end)
    return plan


# One jitted sampler for every call (a jax.jit made per call would trace and compile again).
_SAMPLE_WINDOW = jax.jit(sample_window, static_argnums=(0, 8))


def generate_latents(
    cfg: Text2MotionConfig, net: Any, sched: DiffusionSchedule, key: jax.Array,
    texts: np.ndarray, lengths: Sequence[int], guidance: float = 2.5,
    num_steps: int | None = None,
) -> tuple[np.ndarray, list[int]]:
    """Standardised latents (sum(lengths), L) for prompt embeddings texts (P, D), prompt p
    covering ``lengths[p]`` frames, and the frames where prompts 2.. begin."""
    sample = _SAMPLE_WINDOW
    total = int(sum(lengths))
    out = np.zeros((total, cfg.latent_dim), np.float32)
    for i, (p, start, known) in enumerate(plan_windows(lengths, cfg.window, cfg.overlap)):
        prefix = np.zeros((1, cfg.window, cfg.latent_dim), np.float32)
        prefix[0, :known] = out[start - known : start]
        mask = (np.arange(cfg.window) < known).astype(np.float32)[None]
        w = np.asarray(sample(cfg, net, sched, jax.random.fold_in(key, i),
                              jnp.asarray(texts[p : p + 1]), jnp.asarray(prefix),
                              jnp.asarray(mask), guidance, num_steps))[0]
        stop = min(start + cfg.window - known, int(sum(lengths[: p + 1])))
        out[start:stop] = w[known : known + stop - start]
    switches = [int(s) for s in np.cumsum(lengths)[:-1]]
    return out, switches


def switch_jerk(joint_pos: np.ndarray, fps: float, switch: int, radius: int = 5) -> dict:
    """Jerk at a switch frame vs elsewhere: ``switch_peak`` (max over stencils touching frames
    switch − radius .. switch + radius), ``within_peak`` and ``within_median`` (over the other
    stencils, i.e. inside one prompt; chain seams of one prompt included), rad/s³."""
    j = jerk_norm(joint_pos, fps)
    first = np.arange(len(j))
    near = (first + 3 >= switch - radius) & (first <= switch + radius)
    far = j[~near]
    return {"switch_frame": int(switch), "switch_peak": float(j[near].max()) if near.any()
            else float("nan"),
            "within_peak": float(far.max()) if far.size else float("nan"),
            "within_median": float(np.median(far)) if far.size else float("nan")}
