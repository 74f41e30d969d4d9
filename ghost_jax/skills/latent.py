"""Skill latents on the unit sphere, their random-interval resampling, and ε-greedy rollouts.

ASE: z = n/‖n‖ with n ~ N(0, I_d) (uniform on S^(d−1); d = 7 in LaCoLoco), held for a random
number of low-level steps drawn from U{min_interval..max_interval} (1..150), then redrawn.
Envs that reset draw a new latent at once.

ε-greedy rollouts (ASE): env i acts stochastically with probability
``p_i = 1 − exp(10·(i/(N − 1) − 1))`` (p_0 = 1, p_{N−1} = 0, as ASE pins them); the others
take the policy's mean action. PPO's actor loss should then average over the stochastic
samples only (the mask this module returns).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


class LatentConfigError(ValueError):
    """A latent size or resampling interval is invalid."""


@struct.dataclass
class LatentState:
    """Each env's current latent and the steps until it is redrawn."""

    z: jax.Array  # (N, d) unit vectors
    steps_left: jax.Array  # (N,) int32 ≥ 1


def sample_latents(key: jax.Array, num: int, size: int) -> jax.Array:
    """``num`` latents (num, size) uniform on the unit sphere S^(size−1)."""
    if size < 1:
        raise LatentConfigError(f"latent size must be >= 1, got {size}")
    n = jax.random.normal(key, (num, size))
    return n / jnp.linalg.norm(n, axis=-1, keepdims=True)


def _check_interval(min_interval: int, max_interval: int) -> None:
    if not 1 <= min_interval <= max_interval:
        raise LatentConfigError(
            f"need 1 <= min_interval <= max_interval, got {min_interval}, {max_interval}")


def sample_intervals(key: jax.Array, num: int, min_interval: int = 1,
                     max_interval: int = 150) -> jax.Array:
    """(num,) int32 hold lengths from U{min_interval..max_interval}."""
    _check_interval(min_interval, max_interval)
    return jax.random.randint(key, (num,), min_interval, max_interval + 1, jnp.int32)


def init_latents(key: jax.Array, num: int, size: int = 7, min_interval: int = 1,
                 max_interval: int = 150) -> LatentState:
    """Fresh latents and hold lengths for ``num`` envs."""
    key_z, key_n = jax.random.split(key)
    return LatentState(sample_latents(key_z, num, size),
                       sample_intervals(key_n, num, min_interval, max_interval))


def step_latents(state: LatentState, key: jax.Array, reset: jax.Array | None = None,
                 min_interval: int = 1, max_interval: int = 150
                 ) -> tuple[LatentState, jax.Array]:
    """Advance every env's hold by one step; redraw where it ran out or the env reset.

    Args:
      state: latents (N, d) and steps left (N,).
      reset: optional (N,) bool, envs that reset this step (they redraw at once).

    Returns:
      ``(new_state, redrawn)`` with redrawn (N,) bool.
    """
    num, size = state.z.shape
    steps_left = state.steps_left - 1
    redraw = steps_left <= 0
    if reset is not None:
        redraw = redraw | reset.astype(bool)
    fresh = init_latents(key, num, size, min_interval, max_interval)
    z = jnp.where(redraw[:, None], fresh.z, state.z)
    steps_left = jnp.where(redraw, fresh.steps_left, steps_left)
    return LatentState(z, steps_left), redraw


def stochastic_action_probs(num_envs: int) -> jax.Array:
    """(N,) probability that env i samples its action: 1 − exp(10·(i/(N−1) − 1)), ends 1, 0."""
    if num_envs < 1:
        raise LatentConfigError(f"num_envs must be >= 1, got {num_envs}")
    if num_envs == 1:
        return jnp.ones((1,), jnp.float32)
    i = jnp.arange(num_envs, dtype=jnp.float32)
    probs = 1.0 - jnp.exp(10.0 * (i / (num_envs - 1.0) - 1.0))
    return probs.at[0].set(1.0).at[-1].set(0.0)


def epsilon_greedy_actions(key: jax.Array, probs: jax.Array, sampled: jax.Array,
                           mean: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Per env, the sampled action with probability ``probs (N,)``, else the mean.

    Args:
      sampled, mean: (N, A) actions.

    Returns:
      ``(actions (N, A), stochastic (N,) float 0/1)``; the mask weights PPO's actor loss.
    """
    stochastic = jax.random.bernoulli(key, probs)
    actions = jnp.where(stochastic[:, None], sampled, mean)
    return actions, stochastic.astype(jnp.float32)
