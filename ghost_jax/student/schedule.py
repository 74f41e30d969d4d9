"""The iDDPM cosine noise schedule and the forward-process identities built on it.

With ᾱ(u) = cos²((u + s)/(1 + s) · π/2) on u ∈ [0, 1], step i ∈ {0..T−1} has
β_i = min(1 − ᾱ((i+1)/T)/ᾱ(i/T), max_beta) and ᾱ_i = Π_{j≤i} (1 − β_j), so that

    x_t = √ᾱ_t · x0 + √(1 − ᾱ_t) · ε,   ε ~ N(0, I).

Timesteps index the T training steps (0 = least noise). Coefficients are computed in float64
and stored as float32.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from ghost_jax.diffusion_numbers import cosine_alphas_cumprod


@struct.dataclass
class DiffusionSchedule:
    """Per-step coefficients, each (T,)."""

    betas: jax.Array
    alphas_cumprod: jax.Array
    sqrt_alphas_cumprod: jax.Array
    sqrt_one_minus_alphas_cumprod: jax.Array

    @property
    def num_steps(self) -> int:
        """T (static: it is an array shape)."""
        return self.betas.shape[0]


def schedule_from_alphas_cumprod(alphas_cumprod: np.ndarray) -> DiffusionSchedule:
    """The schedule with the given ᾱ (T,), decreasing in (0, 1]; β_i = 1 − ᾱ_i/ᾱ_{i−1}."""
    ab = np.asarray(alphas_cumprod, dtype=np.float64)
    betas = 1.0 - ab / np.concatenate([[1.0], ab[:-1]])
    return DiffusionSchedule(
        betas=jnp.asarray(betas, jnp.float32),
        alphas_cumprod=jnp.asarray(ab, jnp.float32),
        sqrt_alphas_cumprod=jnp.asarray(np.sqrt(ab), jnp.float32),
        sqrt_one_minus_alphas_cumprod=jnp.asarray(np.sqrt(1.0 - ab), jnp.float32),
    )


def cosine_schedule(num_steps: int = 50, s: float = 0.008, max_beta: float = 0.999
                    ) -> DiffusionSchedule:
    """The iDDPM cosine schedule with ``num_steps`` steps (offset ``s``, β clipped at max_beta)."""
    return schedule_from_alphas_cumprod(cosine_alphas_cumprod(num_steps, s, max_beta))


def extract(coef: jax.Array, t: jax.Array, x: jax.Array) -> jax.Array:
    """``coef[t]`` for int timesteps ``t (...)``, shaped to broadcast against ``x (..., A)``."""
    c = coef[t]
    return c.reshape(c.shape + (1,) * (x.ndim - c.ndim))


def q_sample(sched: DiffusionSchedule, x0: jax.Array, t: jax.Array, eps: jax.Array
             ) -> jax.Array:
    """x_t (..., A) from clean x0 (..., A), int timesteps t (...) and noise eps (..., A)."""
    return (extract(sched.sqrt_alphas_cumprod, t, x0) * x0
            + extract(sched.sqrt_one_minus_alphas_cumprod, t, x0) * eps)


def predict_x0_from_eps(sched: DiffusionSchedule, x_t: jax.Array, t: jax.Array, eps: jax.Array
                        ) -> jax.Array:
    """x0 = (x_t − √(1−ᾱ_t)·ε) / √ᾱ_t; shapes as in ``q_sample``."""
    return ((x_t - extract(sched.sqrt_one_minus_alphas_cumprod, t, x_t) * eps)
            / extract(sched.sqrt_alphas_cumprod, t, x_t))


def predict_eps_from_x0(sched: DiffusionSchedule, x_t: jax.Array, t: jax.Array, x0: jax.Array
                        ) -> jax.Array:
    """ε = (x_t − √ᾱ_t·x0) / √(1−ᾱ_t); shapes as in ``q_sample``."""
    return ((x_t - extract(sched.sqrt_alphas_cumprod, t, x_t) * x0)
            / extract(sched.sqrt_one_minus_alphas_cumprod, t, x_t))
