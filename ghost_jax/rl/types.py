"""Pytrees that flow between rollout, GAE and the PPO update.

Shapes below are for a time-major rollout of T steps over B environments; a ``PPOBatch`` is the
same data flattened to M = T·B samples (or a minibatch of it).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Transition:
    """One environment step of every env, as stored by the rollout (leaves (T, B, ...)).

    ``next_value`` is V of the **true** next observation, taken before any auto-reset, so that
    time-outs can bootstrap. ``termination``/``truncation`` are 0/1 floats; ``soft_done`` is
    CaT's termination probability δ ∈ [0, 1] (0 when CaT is off).
    """

    obs: jax.Array  # (T, B, obs_size) actor observation
    critic_obs: jax.Array  # (T, B, critic_obs_size) privileged observation
    action: jax.Array  # (T, B, A) sampled action
    log_prob: jax.Array  # (T, B) log π_old(action | obs)
    action_mean: jax.Array  # (T, B, A) mean of π_old (for the exact KL)
    action_log_std: jax.Array  # (T, B, A) log σ of π_old
    value: jax.Array  # (T, B) V_old(s_t)
    next_value: jax.Array  # (T, B) V_old(s_{t+1}), true next obs
    reward: jax.Array  # (T, B)
    termination: jax.Array  # (T, B) 1.0 where the episode failed / ended for real
    truncation: jax.Array  # (T, B) 1.0 where it hit the time limit
    soft_done: jax.Array  # (T, B) CaT δ


@struct.dataclass
class PPOBatch:
    """Flat samples for the PPO loss (leaves (M, ...))."""

    obs: jax.Array  # (M, obs_size)
    critic_obs: jax.Array  # (M, critic_obs_size)
    action: jax.Array  # (M, A)
    log_prob: jax.Array  # (M,) old log-probability
    action_mean: jax.Array  # (M, A) old mean
    action_log_std: jax.Array  # (M, A) old log σ
    value: jax.Array  # (M,) old value (for value clipping)
    advantage: jax.Array  # (M,) GAE advantage (not yet normalised)
    ret: jax.Array  # (M,) value target, advantage + value


def make_ppo_batch(rollout: Transition, advantages: jax.Array, returns: jax.Array) -> PPOBatch:
    """Flatten a (T, B) rollout and its GAE outputs (T, B) into a (T·B,) ``PPOBatch``."""

    def flat(x: jax.Array) -> jax.Array:
        return jnp.reshape(x, (-1, *x.shape[2:]))

    return PPOBatch(
        obs=flat(rollout.obs), critic_obs=flat(rollout.critic_obs), action=flat(rollout.action),
        log_prob=flat(rollout.log_prob), action_mean=flat(rollout.action_mean),
        action_log_std=flat(rollout.action_log_std), value=flat(rollout.value),
        advantage=flat(advantages), ret=flat(returns),
    )
