"""PPO for the skill policy: the teacher's loss plus ASE's diversity loss, and one SGD step.

    loss = ppo_loss + diversity_coef·L_div(π(s, z), π(s, z′))     (coef 0.01, target 1)

The batch's actor observations are ``concat(obs, z)`` (``policy.with_latent``), so z is read
back from their last d columns; z′ is drawn fresh per minibatch. Everything else (clipping,
the adaptive-KL learning rate, the optimiser) is ``ghost_jax.rl.ppo_loss``'s.

Not here: ASE also drops the ε-greedy envs' mean-action samples from the actor loss (a
per-sample weight that ``ppo_loss`` does not take); with them in, the surrogate still uses
the importance ratio of the action taken.
"""

from __future__ import annotations

from typing import Any

import jax
import optax

from ghost_jax.nets.actor_critic import ActorCritic, Params
from ghost_jax.rl.ppo_loss import (
    PPOHyper,
    PPOLossConfig,
    PPOTrainState,
    apply_gradients,
    ppo_loss,
)
from ghost_jax.rl.types import PPOBatch
from ghost_jax.skills.policy import policy_diversity_loss


def skill_ppo_loss(
    params: Params, batch: PPOBatch, network: ActorCritic, hyper: PPOHyper, key: jax.Array,
    latent_size: int, diversity_coef: float = 0.01, diversity_target: float = 1.0,
    cfg: PPOLossConfig = PPOLossConfig(),
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """``ppo_loss`` plus the weighted diversity loss on the minibatch (M samples)."""
    loss, metrics = ppo_loss(params, batch, network, hyper, cfg)
    obs, z = batch.obs[:, :-latent_size], batch.obs[:, -latent_size:]
    diversity = policy_diversity_loss(network, params, obs, z, key, diversity_target)
    total = loss + diversity_coef * diversity
    return total, {**metrics, "loss": jax.lax.stop_gradient(total),
                   "diversity_loss": jax.lax.stop_gradient(diversity)}


def skill_sgd_step(
    train_state: PPOTrainState, minibatch: PPOBatch, hyper: PPOHyper,
    optimizer: optax.GradientTransformation, network: ActorCritic, key: jax.Array,
    latent_size: int, diversity_coef: float = 0.01, cfg: PPOLossConfig = PPOLossConfig(),
) -> tuple[PPOTrainState, dict[str, Any]]:
    """``rl.ppo_loss.sgd_step`` with ``skill_ppo_loss``: its gradients, then ``apply_gradients``."""
    grad_fn = jax.value_and_grad(skill_ppo_loss, has_aux=True)
    (_, metrics), grads = grad_fn(train_state.params, minibatch, network, hyper, key,
                                  latent_size, diversity_coef, 1.0, cfg)
    return apply_gradients(train_state, grads, metrics, hyper, optimizer, cfg)
