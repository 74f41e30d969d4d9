"""A 2-D toy with a known expert distribution: expert on a ring, agent a blob steered by z."""

from __future__ import annotations

import jax
import jax.numpy as jnp

RING_RADIUS = 1.5


def expert_ring(key: jax.Array, n: int) -> jax.Array:
    """(n, 2) points on the ring of radius 1.5 (radial noise σ = 0.05)."""
    key_a, key_r = jax.random.split(key)
    angle = jax.random.uniform(key_a, (n,), maxval=2 * jnp.pi)
    radius = RING_RADIUS + 0.05 * jax.random.normal(key_r, (n,))
    return jnp.stack([radius * jnp.cos(angle), radius * jnp.sin(angle)], axis=-1)


def agent_blob(key: jax.Array, z: jax.Array) -> jax.Array:
    """(n, 2) agent points 0.5·z + N(0, 0.1²): a blob inside the ring whose point tells z."""
    return 0.5 * z + 0.1 * jax.random.normal(key, z.shape)


def auc(positive: jax.Array, negative: jax.Array) -> float:
    """P(score of a positive > score of a negative) over all pairs."""
    return float(jnp.mean(positive[:, None] > negative[None, :]))
