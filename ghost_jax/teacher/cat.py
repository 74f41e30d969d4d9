"""Constraints as Terminations (CaT, Chane-Sane et al. 2024) as pure functions.

A constraint column ``c_j ≤ 0`` is satisfied; ``c_j⁺ = max(c_j, 0)`` is its violation. Each
step, per column, the running maximum violation is updated and every env gets a termination
probability

    c_max_j ← τ·c_max_j + (1 − τ)·max(max_batch c_j⁺, 1e-6)   (the first batch sets it)
    δ_ij = p_max_j·clip(c_ij⁺ / c_max_j, 0, 1)   if c_ij > 0, else 0   (soft column)
    δ_ij = p_max_j                               if c_ij > 0, else 0   (hard column)
    δ_i  = max_j δ_ij

(running max updated first, then used — as the reference code does). ``δ`` is used twice: it
scales the reward (``cat_reward``) and it is GAE's soft done (``ghost_jax.rl.compute_gae``).

Constraint builders return one column per limited quantity, ``(N, D)``; concatenate the columns
of every constraint along the last axis to get the ``(N, M)`` violations matrix.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

Scalar = float | jax.Array
MIN_RUNNING_MAX = 1e-6


@struct.dataclass
class CaTState:
    """Running maximum violation per constraint column."""

    running_max: jax.Array  # (M,) ≥ 1e-6
    initialized: jax.Array  # () bool, false until the first update


def init_cat(num_constraints: int) -> CaTState:
    """State for M constraint columns; the first ``cat_update`` seeds the running max."""
    return CaTState(jnp.full((num_constraints,), MIN_RUNNING_MAX, jnp.float32),
                    jnp.zeros((), bool))


def cat_update(
    state: CaTState, violations: jax.Array, p_max: Scalar | jax.Array, tau: Scalar = 0.95,
    hard: bool | jax.Array = False,
) -> tuple[CaTState, jax.Array]:
    """Update the running maxima and compute each env's termination probability.

    Args:
      state: running maxima (M,).
      violations: (N, M) constraint values ``c``; positive means violated.
      p_max: (M,) or scalar maximum termination probability per column (1 for hard
        constraints; see ``p_max_schedule`` / ``soft_p_max_schedule``).
      tau: Polyak factor of the running maximum.
      hard: (M,) bool or a scalar: hard columns ignore the violation's size (CaT's boolean
        constraints, e.g. LaCoLoco's foot force): any violation gives ``δ_ij = p_max_j``.
        Their running max is still tracked (for logging).

    Returns:
      ``(new_state, delta)`` with delta (N,) in [0, max p_max].
    """
    positive = jnp.maximum(violations, 0.0)
    batch_max = jnp.maximum(jnp.max(positive, axis=0), MIN_RUNNING_MAX)
    running = jnp.where(state.initialized, tau * state.running_max + (1.0 - tau) * batch_max,
                        batch_max)
    running = jnp.maximum(running, MIN_RUNNING_MAX)
    scale = jnp.where(jnp.asarray(hard), 1.0, jnp.clip(positive / running, 0.0, 1.0))
    per_column = jnp.asarray(p_max) * scale
    delta = jnp.max(jnp.where(violations > 0, per_column, 0.0), axis=-1)
    return CaTState(running, jnp.ones((), bool)), delta


def cat_reward(reward: jax.Array, delta: jax.Array, clip_negative: bool = False) -> jax.Array:
    """Scale rewards by the survival probability ``1 − δ``.

    Default: ``r·(1 − δ)`` for positive rewards only; negative rewards (penalties) are left
    as they are, because shrinking a penalty when a constraint is violated would reward the
    violation. ``clip_negative=True`` gives the paper's ``max(r·(1 − δ), 0)`` instead (which
    drops penalties altogether; CaT's tasks have non-negative total rewards).

    Args:
      reward: (N,) rewards.
      delta: (N,) termination probabilities from ``cat_update``.
    """
    if clip_negative:
        return jnp.maximum(reward * (1.0 - delta), 0.0)
    return jnp.where(reward > 0, reward * (1.0 - delta), reward)


def p_max_schedule(env_steps: Scalar, p_final: Scalar = 0.1, ramp_steps: Scalar = 30_000
                   ) -> jax.Array:
    """Linear ramp ``p_final·min(env_steps / ramp_steps, 1)`` (LaCoLoco's hard constraint)."""
    return p_final * jnp.minimum(jnp.asarray(env_steps, jnp.float32) / ramp_steps, 1.0)


def soft_p_max_schedule(
    env_steps: Scalar, t0: Scalar = 20.0, t1: Scalar = 4.0, ramp_steps: Scalar = 24_000
) -> jax.Array:
    """CaT's soft-constraint schedule ``1 / (T0 + ρ·(T1 − T0))``, ``ρ = min(steps/ramp, 1)``.

    ``T`` is the expected survival (steps) under a fully violated constraint: with the defaults
    ``p_max`` goes from 1/20 = 0.05 to 1/4 = 0.25 over 24 000 per-env steps (1000 iterations
    of 24 steps).
    """
    rho = jnp.minimum(jnp.asarray(env_steps, jnp.float32) / ramp_steps, 1.0)
    return 1.0 / (t0 + rho * (t1 - t0))


def foot_force_violation(forces: jax.Array, body_weight: Scalar, factor: Scalar = 1.5
                         ) -> jax.Array:
    """``|F| − factor·body_weight`` per foot: (N, F) (or (N, F, 3) vectors) -> (N, F), N.

    Args:
      forces: (N, F) contact-force magnitudes, or (N, F, 3) force vectors, N.
      body_weight: m·g of the robot, N.
      factor: allowed multiple of the body weight (1.5 in LaCoLoco).
    """
    magnitude = jnp.linalg.norm(forces, axis=-1) if forces.ndim == 3 else jnp.abs(forces)
    return magnitude - factor * body_weight


def limit_violation(x: jax.Array, limit: Scalar | jax.Array) -> jax.Array:
    """Symmetric limit ``|x| − limit`` per entry: (N, D), limit (D,) or scalar -> (N, D).

    Use for joint velocities (rad/s) and torques (N·m) against their limits.
    """
    return jnp.abs(x) - limit
