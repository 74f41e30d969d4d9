"""The one discriminator interface shared by DRAIL and the GAN, and the formulas both use.

A discriminator scores transition features ``x = (s, s′)`` (B, X) with a logit
``ℓ(x) = log D(x) − log(1 − D(x))``; expert data is the positive class. Its policy reward is
one of

    "airl":     r = ℓ = log D − log(1 − D)                     (DRAIL's default)
    "lacoloco": r = −scale·log(max(1 − D, 1e-4))                (ASE / AMP, LaCoLoco; scale 2)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Literal

import jax
import jax.numpy as jnp
import optax

Params = dict[str, Any]
Metrics = dict[str, jax.Array]
RewardKind = Literal["airl", "lacoloco"]
REWARD_KINDS = ("airl", "lacoloco")
MIN_ONE_MINUS_D = 1e-4


class DiscriminatorConfigError(ValueError):
    """A discriminator config or input has a bad value."""


@dataclasses.dataclass(frozen=True, eq=False)
class Discriminator:
    """Pure functions of one discriminator (hashable by identity, usable as a static arg).

    Attributes:
      init: ``key -> params``.
      loss: ``(params, expert (B, X), agent (B', X), key) -> (loss (), metrics)``; the agent
        half may already hold replayed samples (``replay.replay_sample``).
      logit: ``(params, x (B, X), key) -> ℓ (B,)`` (DRAIL averages K draws; the GAN ignores
        the key).
      prob: ``(params, x, key) -> D = σ(ℓ) (B,)``.
      reward: ``(params, x, key) -> r (B,)``, the config's ``reward_kind``.
      config: the frozen config it was built from.
      input_size: X.
    """

    init: Callable[[jax.Array], Params]
    loss: Callable[[Params, jax.Array, jax.Array, jax.Array], tuple[jax.Array, Metrics]]
    logit: Callable[[Params, jax.Array, jax.Array], jax.Array]
    prob: Callable[[Params, jax.Array, jax.Array], jax.Array]
    reward: Callable[[Params, jax.Array, jax.Array], jax.Array]
    config: Any
    input_size: int


def reward_from_logit(logit: jax.Array, kind: RewardKind, scale: float) -> jax.Array:
    """The policy reward (B,) from discriminator logits (B,); see the module docstring."""
    if kind == "airl":
        return logit
    if kind == "lacoloco":
        return -scale * jnp.log(jnp.maximum(1.0 - jax.nn.sigmoid(logit), MIN_ONE_MINUS_D))
    raise DiscriminatorConfigError(f"unknown reward kind {kind!r}; known: {REWARD_KINDS}")


def bce_terms(expert_logit: jax.Array, agent_logit: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Mean BCE of expert logits against label 1 and of agent logits against label 0."""
    expert = jnp.mean(optax.sigmoid_binary_cross_entropy(expert_logit, 1.0))
    agent = jnp.mean(optax.sigmoid_binary_cross_entropy(agent_logit, 0.0))
    return expert, agent


def separation_metrics(expert_logit: jax.Array, agent_logit: jax.Array) -> Metrics:
    """Accuracy (ℓ > 0 for expert, ℓ < 0 for agent) and mean D of each half."""
    return {
        "expert_accuracy": jnp.mean(expert_logit > 0),
        "agent_accuracy": jnp.mean(agent_logit < 0),
        "expert_prob": jnp.mean(jax.nn.sigmoid(expert_logit)),
        "agent_prob": jnp.mean(jax.nn.sigmoid(agent_logit)),
    }


def check_batch(x: jax.Array, input_size: int, where: str) -> None:
    """Static shape check: ``x`` must be (B, input_size)."""
    if x.ndim != 2 or x.shape[-1] != input_size:
        raise DiscriminatorConfigError(
            f"{where}: expected transition features of shape (B, {input_size}), got {x.shape}")


def transition_features(state: jax.Array, next_state: jax.Array) -> jax.Array:
    """``x = concat(s, s′)``: (B, S), (B, S) -> (B, 2S), the input of both discriminators."""
    if state.shape != next_state.shape:
        raise DiscriminatorConfigError(
            f"s and s′ differ in shape: {state.shape} vs {next_state.shape}")
    return jnp.concatenate([state, next_state], axis=-1)
