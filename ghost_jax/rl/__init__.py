"""Shared RL pieces: rollout pytrees, GAE, the PPO loss and SGD step."""

from ghost_jax.rl.gae import compute_gae
from ghost_jax.rl.ppo_loss import (
    PPOHyper,
    PPOLossConfig,
    PPOTrainState,
    adaptive_kl_lr,
    get_learning_rate,
    init_train_state,
    make_optimizer,
    normalize,
    ppo_loss,
    set_learning_rate,
    sgd_step,
)
from ghost_jax.rl.types import PPOBatch, Transition, make_ppo_batch

__all__ = [
    "PPOBatch",
    "PPOHyper",
    "PPOLossConfig",
    "PPOTrainState",
    "Transition",
    "adaptive_kl_lr",
    "compute_gae",
    "get_learning_rate",
    "init_train_state",
    "make_optimizer",
    "make_ppo_batch",
    "normalize",
    "ppo_loss",
    "set_learning_rate",
    "sgd_step",
]
