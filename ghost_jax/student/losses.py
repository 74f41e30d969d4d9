"""Distillation losses: x0-prediction diffusion loss and the plain-regression MLP baseline.

Both regress the teacher's mean action. ``cond`` is any pytree the model's ``apply`` accepts
(e.g. ``(latent, proprio)``); its batch axes match ``action_teacher``'s leading axes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from ghost_jax.student.schedule import DiffusionSchedule, q_sample

Params = Any
# (params, x_t (..., A), t int32 (...), cond) -> x0_hat (..., A)
DenoiserApply = Callable[[Params, jax.Array, jax.Array, Any], jax.Array]
# (params, cond) -> action (..., A)
PolicyApply = Callable[[Params, Any], jax.Array]


def diffusion_loss(
    params: Params, apply: DenoiserApply, sched: DiffusionSchedule, key: jax.Array, cond: Any,
    action_teacher: jax.Array,
) -> jax.Array:
    """Scalar MSE(model(x_t, t, cond), a_teacher) with t ~ U{0..T−1} and x_t = q_sample(a, t, ε).

    Args:
      params: model parameters (the differentiated argument).
      apply: the x0-prediction model.
      sched: noise schedule (T steps).
      key: draws one t and one ε per sample.
      cond: condition pytree with batch axes (...).
      action_teacher: (..., A) target actions (the clean x0).
    """
    key_t, key_eps = jax.random.split(key)
    t = jax.random.randint(key_t, action_teacher.shape[:-1], 0, sched.num_steps)
    eps = jax.random.normal(key_eps, action_teacher.shape)
    x0_hat = apply(params, q_sample(sched, action_teacher, t, eps), t, cond)
    return jnp.mean((x0_hat - action_teacher) ** 2)


def mlp_student_loss(
    params: Params, apply: PolicyApply, cond: Any, action_teacher: jax.Array
) -> jax.Array:
    """Scalar MSE(apply(params, cond), a_teacher); action_teacher (..., A)."""
    return jnp.mean((apply(params, cond) - action_teacher) ** 2)
