"""Deterministic DDIM sampling of an x0-predicting model over a respaced schedule.

Respacing: k sampling steps over a T-step schedule use the timesteps

    k = 1:  [T−1]
    k ≥ 2:  round(linspace(T−1, 0, k))     (descending; 2 over 50 -> [49, 0])

which for k = 2 (the default) is iDDPM's ``space_timesteps(T, [k])``; for larger k a kept
timestep can differ from iDDPM's by one where the spacing lands on .5 (iDDPM sums the stride
in floats; e.g. T = 50, k = 23). (For k = 1 iDDPM keeps t = 0; we keep T−1 so that the one
step starts from the noise level x_T actually has.) The model is
called with the original timestep index, and each step moves from t to the next kept
timestep t' (ᾱ_{t'} = 1 after the last one):

    x0_hat = model(x_t, t, cond)              (optionally clipped to [−c, c])
    eps_hat = (x_t − √ᾱ_t·x0_hat) / √(1−ᾱ_t)
    x_{t'} = √ᾱ_{t'}·x0_hat + √(1−ᾱ_{t'}−σ²)·eps_hat + σ·z,
    σ = η·√((1−ᾱ_{t'})/(1−ᾱ_t))·√(1−ᾱ_t/ᾱ_{t'})      (η = 0: no fresh noise)

so the last step returns x0_hat itself. x_T ~ N(0, I) is drawn from ``key``, making a sample a
deterministic function of (params, cond, key).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from ghost_jax.diffusion_numbers import ddim_timesteps
from ghost_jax.student.schedule import DiffusionSchedule, extract, predict_eps_from_x0

# (x_t (..., A), t int32 (...), cond pytree) -> x0_hat (..., A)
ModelFn = Callable[[jax.Array, jax.Array, Any], jax.Array]


def ddim_step(
    sched: DiffusionSchedule, x_t: jax.Array, t: jax.Array, x0_hat: jax.Array,
    alpha_bar_prev: jax.Array | float, eta: float = 0.0, noise: jax.Array | None = None,
) -> jax.Array:
    """x_{t'} (..., A) from x_t (..., A) at timestep t (scalar or (...)) and the model's x0_hat.

    ``alpha_bar_prev`` is ᾱ_{t'} of the next kept timestep (1.0 after the last); ``noise``
    (..., A) is needed only when ``eta > 0``.
    """
    eps_hat = predict_eps_from_x0(sched, x_t, t, x0_hat)
    if eta == 0.0:
        return jnp.sqrt(alpha_bar_prev) * x0_hat + jnp.sqrt(1.0 - alpha_bar_prev) * eps_hat
    if noise is None:
        raise ValueError("eta > 0 needs noise")
    ab = extract(sched.alphas_cumprod, t, x_t)
    sigma = eta * jnp.sqrt((1.0 - alpha_bar_prev) / (1.0 - ab) * (1.0 - ab / alpha_bar_prev))
    return (jnp.sqrt(alpha_bar_prev) * x0_hat
            + jnp.sqrt(jnp.maximum(1.0 - alpha_bar_prev - sigma**2, 0.0)) * eps_hat
            + sigma * noise)


def ddim_sample(
    model_fn: ModelFn, sched: DiffusionSchedule, key: jax.Array, cond: Any,
    shape: tuple[int, ...], num_steps: int = 2, eta: float = 0.0, clip_x0: float | None = None,
) -> jax.Array:
    """Sample (..., A) = ``shape`` with ``num_steps`` DDIM steps (see the module docstring).

    Args:
      model_fn: x0-prediction model, ``(x_t, t, cond) -> x0_hat``; t is int32 of shape[:-1].
      sched: the training schedule (T steps).
      key: x_T = ``jax.random.normal(key, shape)``; step i's noise (η > 0) uses
        ``fold_in(key, i + 1)``.
      cond: condition pytree, passed through to ``model_fn``.
      shape: (..., A) of the sample; leading axes must match cond's batch axes.
      num_steps: k, static.
      eta: DDIM η, a static float (0 = deterministic).
      clip_x0: clip each x0_hat to [−clip_x0, clip_x0] when set.
    """
    timesteps = ddim_timesteps(sched.num_steps, num_steps)

    def predict(x_t: jax.Array, t: int) -> jax.Array:
        x0_hat = model_fn(x_t, jnp.full(shape[:-1], t, dtype=jnp.int32), cond)
        return x0_hat if clip_x0 is None else jnp.clip(x0_hat, -clip_x0, clip_x0)

    x = jax.random.normal(key, shape)
    for i, (t, t_next) in enumerate(itertools.pairwise(timesteps)):
        noise = jax.random.normal(jax.random.fold_in(key, i + 1), shape) if eta > 0 else None
        x = ddim_step(sched, x, t, predict(x, t), sched.alphas_cumprod[t_next], eta, noise)
    return predict(x, timesteps[-1])
