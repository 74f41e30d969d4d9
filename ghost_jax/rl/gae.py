"""Generalised advantage estimation with hard terminations, time-outs and CaT soft dones."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def compute_gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminations: jax.Array,
    soft_dones: jax.Array,
    truncations: jax.Array,
    gamma: float | jax.Array,
    lam: float | jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """GAE(γ, λ) over a time-major rollout.

    With ``keep_t = (1 − term_t)·(1 − soft_t)`` and ``done_t = max(term_t, trunc_t)``:

        δ_t = r_t + γ·keep_t·V(s_{t+1}) − V(s_t)
        A_t = δ_t + γ·λ·(1 − done_t)·(1 − soft_t)·A_{t+1},   A_T = 0 beyond the rollout

    ``next_values[t]`` must be V of the true next observation (before auto-reset), so a
    time-out bootstraps from it while the trace is still cut there (the next step belongs to a
    new episode). A soft done δ scales both the bootstrap and the trace by (1 − δ).

    Args:
      rewards: (T, B) rewards.
      values: (T, B) V(s_t).
      next_values: (T, B) V(s_{t+1}) of the true next observation.
      terminations: (T, B) 1 where the episode terminated (no bootstrap), else 0.
      soft_dones: (T, B) CaT termination probabilities in [0, 1] (zeros to disable).
      truncations: (T, B) 1 where the episode hit its time limit, else 0.
      gamma: discount.
      lam: GAE λ.

    Returns:
      ``(advantages, returns)``, both (T, B); ``returns = advantages + values``.
    """
    term = terminations.astype(rewards.dtype)
    soft = soft_dones.astype(rewards.dtype)
    done = jnp.maximum(term, truncations.astype(rewards.dtype))
    deltas = rewards + gamma * (1.0 - term) * (1.0 - soft) * next_values - values
    trace = gamma * lam * (1.0 - done) * (1.0 - soft)

    def step(next_adv: jax.Array, x: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        delta_t, trace_t = x
        adv = delta_t + trace_t * next_adv
        return adv, adv

    _, advantages = jax.lax.scan(step, jnp.zeros_like(values[0]), (deltas, trace), reverse=True)
    return advantages, advantages + values
