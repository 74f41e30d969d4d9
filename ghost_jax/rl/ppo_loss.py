"""PPO loss, one SGD step, and the adaptive-KL learning-rate rule (rsl_rl conventions).

Hyperparameters are split in two: ``PPOHyper`` is a pytree of traced scalars (a sweep can
``vmap`` over it), ``PPOLossConfig`` holds the static switches that change the graph.

Conventions (as rsl_rl, which RoboGhost trains with): the value loss is the plain squared error
(no ½) and, with clipping, ``max((V − R)², (V_clip − R)²)``; the entropy of the
state-independent Gaussian is summed over action dimensions; the KL that drives the adaptive
learning rate is the exact ``KL(π_old ‖ π_new)`` of the diagonal Gaussians, measured on the
minibatch before the update. Two differences from rsl_rl's defaults, kept because the GPU
teacher runs in BENCHMARKS.md used them: advantages are normalised per minibatch with the
population std (rsl_rl: once over the rollout, unbiased std), and a KL of exactly 0 (the first
minibatch of an iteration, still on-policy) raises the rate like any KL below target/2 (rsl_rl
also requires KL > 0).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from ghost_jax.nets.actor_critic import ActorCritic, Params, entropy, gaussian_kl, log_prob
from ghost_jax.rl.types import PPOBatch

Scalar = float | jax.Array


@struct.dataclass
class PPOHyper:
    """Traced PPO hyperparameters (RoboGhost teacher defaults). Every field is a pytree leaf."""

    clip_eps: Scalar = 0.2  # surrogate clip ε
    value_clip_eps: Scalar = 0.2  # value clip, used when PPOLossConfig.clip_value
    value_coef: Scalar = 1.0
    entropy_coef: Scalar = 0.005
    lr: Scalar = 1e-3  # initial learning rate (the live one sits in the optimizer state)
    desired_kl: Scalar = 0.01  # adaptive-KL target
    lr_min: Scalar = 1e-5
    lr_max: Scalar = 1e-2
    gamma: Scalar = 0.99
    lam: Scalar = 0.95


@dataclasses.dataclass(frozen=True)
class PPOLossConfig:
    """Static switches of the PPO update (hashable; pass as a static argument)."""

    clip_value: bool = True
    normalize_advantages: bool = True
    adaptive_kl: bool = True  # adapt the lr from each minibatch's KL before stepping
    max_grad_norm: float = 1.0  # used by make_optimizer


@struct.dataclass
class PPOTrainState:
    """Parameters and optimizer state; the current learning rate lives in ``opt_state``."""

    params: Params
    opt_state: optax.OptState
    step: jax.Array  # () int32, SGD steps taken


def make_optimizer(cfg: PPOLossConfig = PPOLossConfig(), learning_rate: float = 1e-3
                   ) -> optax.GradientTransformation:
    """``clip_by_global_norm → adam`` with the learning rate injected (so it can be adapted)."""
    return optax.inject_hyperparams(
        lambda learning_rate: optax.chain(
            optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(learning_rate)
        )
    )(learning_rate=learning_rate)


def get_learning_rate(opt_state: optax.OptState) -> jax.Array:
    """The injected ``learning_rate`` anywhere in an optax state."""
    return optax.tree_utils.tree_get(opt_state, "learning_rate")


def set_learning_rate(opt_state: optax.OptState, lr: Scalar) -> optax.OptState:
    """A copy of ``opt_state`` with the injected ``learning_rate`` replaced."""
    old = get_learning_rate(opt_state)
    return optax.tree_utils.tree_set(opt_state, learning_rate=jnp.asarray(lr, old.dtype))


def init_train_state(
    params: Params, optimizer: optax.GradientTransformation, hyper: PPOHyper
) -> PPOTrainState:
    """Fresh optimizer state with the learning rate set to ``hyper.lr``."""
    opt_state = set_learning_rate(optimizer.init(params), hyper.lr)
    return PPOTrainState(params, opt_state, jnp.zeros((), jnp.int32))


def adaptive_kl_lr(
    lr: Scalar, kl: Scalar, target: Scalar, lo: Scalar = 1e-5, hi: Scalar = 1e-2,
    factor: float = 1.5,
) -> jax.Array:
    """rsl_rl's rule: ``kl > 2·target → lr/1.5``; ``kl < target/2 → lr·1.5`` (rsl_rl: and
    ``kl > 0``; see the module docstring); clip to [lo, hi]."""
    lr = jnp.asarray(lr)
    new = jnp.where(kl > 2.0 * target, lr / factor, jnp.where(kl < 0.5 * target, lr * factor, lr))
    return jnp.clip(new, lo, hi)


def normalize(x: jax.Array, eps: float = 1e-8) -> jax.Array:
    """``(x − mean) / (std + eps)`` over all entries (population std)."""
    return (x - jnp.mean(x)) / (jnp.std(x) + eps)


def ppo_loss(
    params: Params,
    batch: PPOBatch,
    network: ActorCritic,
    hyper: PPOHyper,
    cfg: PPOLossConfig = PPOLossConfig(),
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Clipped-surrogate PPO loss on a (minibatch of M) ``PPOBatch``.

    ``loss = −mean(min(ρ·Â, clip(ρ, 1±ε)·Â)) + c_v·L_V − c_H·H`` with ``ρ = π/π_old``.

    Returns:
      ``(loss, metrics)``; metrics are scalars (``actor/<key>`` are (n,) means of the actor's
      extras, e.g. MoE gate probabilities).
    """
    mean, extras = network.actor_apply(params, batch.obs)
    log_std = jnp.broadcast_to(params["log_std"], mean.shape)
    new_log_prob = log_prob(mean, log_std, batch.action)
    log_ratio = new_log_prob - batch.log_prob
    ratio = jnp.exp(log_ratio)

    adv = normalize(batch.advantage) if cfg.normalize_advantages else batch.advantage
    clipped_ratio = jnp.clip(ratio, 1.0 - hyper.clip_eps, 1.0 + hyper.clip_eps)
    surrogate = jnp.minimum(ratio * adv, clipped_ratio * adv)
    policy_loss = -jnp.mean(surrogate)

    value = network.critic_apply(params, batch.critic_obs)
    value_err = jnp.square(value - batch.ret)
    if cfg.clip_value:
        eps = hyper.value_clip_eps
        clipped_value = batch.value + jnp.clip(value - batch.value, -eps, eps)
        value_err = jnp.maximum(value_err, jnp.square(clipped_value - batch.ret))
    value_loss = jnp.mean(value_err)

    ent = jnp.mean(entropy(log_std))
    loss = policy_loss + hyper.value_coef * value_loss - hyper.entropy_coef * ent

    metrics = {
        "loss": loss,
        "policy_loss": policy_loss,
        "value_loss": value_loss,
        "entropy": ent,
        "approx_kl": jnp.mean(ratio - 1.0 - log_ratio),  # Schulman's k3 estimator
        "kl": jnp.mean(gaussian_kl(batch.action_mean, batch.action_log_std, mean, log_std)),
        "clip_fraction": jnp.mean((jnp.abs(ratio - 1.0) > hyper.clip_eps).astype(jnp.float32)),
        "std": jnp.mean(jnp.exp(params["log_std"])),
    }
    for name, x in extras.items():
        metrics[f"actor/{name}"] = jnp.mean(jnp.reshape(x, (-1, x.shape[-1])), axis=0)
    return loss, jax.lax.stop_gradient(metrics)


def sgd_step(
    train_state: PPOTrainState,
    minibatch: PPOBatch,
    hyper: PPOHyper,
    optimizer: optax.GradientTransformation,
    network: ActorCritic,
    cfg: PPOLossConfig = PPOLossConfig(),
) -> tuple[PPOTrainState, dict[str, Any]]:
    """One gradient step on ``minibatch``; jit with ``optimizer, network, cfg`` static/closed.

    With ``cfg.adaptive_kl`` the learning rate is first adapted from this minibatch's KL
    (``adaptive_kl_lr``) and the step is taken with the new rate, as rsl_rl does.
    """
    grad_fn = jax.value_and_grad(ppo_loss, has_aux=True)
    (_, metrics), grads = grad_fn(train_state.params, minibatch, network, hyper, cfg)
    return apply_gradients(train_state, grads, metrics, hyper, optimizer, cfg)


def apply_gradients(
    train_state: PPOTrainState,
    grads: Any,
    metrics: dict[str, Any],
    hyper: PPOHyper,
    optimizer: optax.GradientTransformation,
    cfg: PPOLossConfig = PPOLossConfig(),
) -> tuple[PPOTrainState, dict[str, Any]]:
    """The update half of ``sgd_step`` for the gradients of any PPO-style loss whose metrics
    hold its ``kl``: the adaptive-KL rate (with ``cfg.adaptive_kl``), then the optimizer step;
    ``metrics`` gain ``learning_rate`` and ``grad_norm``."""
    opt_state = train_state.opt_state
    lr = get_learning_rate(opt_state)
    if cfg.adaptive_kl:
        lr = adaptive_kl_lr(lr, metrics["kl"], hyper.desired_kl, hyper.lr_min, hyper.lr_max)
        opt_state = set_learning_rate(opt_state, lr)
    updates, opt_state = optimizer.update(grads, opt_state, train_state.params)
    params = optax.apply_updates(train_state.params, updates)
    metrics = {**metrics, "learning_rate": lr, "grad_norm": optax.global_norm(grads)}
    return PPOTrainState(params, opt_state, train_state.step + 1), metrics
