"""Networks of the PPO teacher: MLP, dense MoE, ΔMoE and the actor-critic interface."""

from ghost_jax.nets.actor_critic import (
    ActorCritic,
    NetworkConfig,
    Params,
    PolicyOutput,
    act,
    config_from_dict,
    config_to_dict,
    entropy,
    gaussian_kl,
    log_prob,
    make_actor,
    make_actor_critic,
    sample_action,
)
from ghost_jax.nets.mlp import ACTIVATIONS, MLP, activation_fn, kernel_init
from ghost_jax.nets.moe import (
    ConditionGroup,
    DeltaMoE,
    MoE,
    delta_fuse,
    expert_input_ranges,
    gather_ranges,
    merge_ranges,
)

__all__ = [
    "ACTIVATIONS",
    "MLP",
    "ActorCritic",
    "ConditionGroup",
    "DeltaMoE",
    "MoE",
    "NetworkConfig",
    "Params",
    "PolicyOutput",
    "act",
    "activation_fn",
    "config_from_dict",
    "config_to_dict",
    "delta_fuse",
    "entropy",
    "expert_input_ranges",
    "gather_ranges",
    "gaussian_kl",
    "kernel_init",
    "log_prob",
    "make_actor",
    "make_actor_critic",
    "merge_ranges",
    "sample_action",
]
