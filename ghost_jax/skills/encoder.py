"""ASE's skill encoder q(z | s̄) (a von Mises–Fisher mean) and the diversity loss.

    μ_q(x) = normalize(Linear(MLP(x)))               x = (s, s′) transition features (B, X)
    r_E    = max(μ_qᵀz, 0)·reward_scale               (κ absorbed into the scale, 1)
    L_enc  = −mean(μ_qᵀz)·loss_coef                   (5)

Diversity (ASE): with the actor's means μ = π(s, z), μ′ = π(s, z′) for a second latent z′,

    D_a   = mean_dims (clip(μ, ±1) − clip(μ′, ±1))²,   D_z = 0.5 − 0.5·zᵀz′
    L_div = mean_batch (target − D_a/(D_z + 1e-5))²   (target 1, weight 0.01)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import chex
import jax
import jax.numpy as jnp

from ghost_jax.nets.mlp import ACTIVATIONS, MLP

Params = dict[str, Any]
Metrics = dict[str, jax.Array]


class EncoderConfigError(ValueError):
    """An encoder config or input has a bad value."""


@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """Static description of the vMF encoder (LaCoLoco: a separate MLP [1024, 1024, 512]).

    Attributes:
      hidden: MLP widths before the final Linear(latent_size).
      activation: activation name.
      latent_size: d.
      reward_scale: scale of r_E.
      loss_coef: coefficient of the encoder loss.
    """

    hidden: tuple[int, ...] = (1024, 1024, 512)
    activation: str = "relu"
    latent_size: int = 7
    reward_scale: float = 1.0
    loss_coef: float = 5.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(w) for w in self.hidden))
        if self.activation not in ACTIVATIONS:
            raise EncoderConfigError(f"unknown activation {self.activation!r}")
        if self.latent_size < 1:
            raise EncoderConfigError(f"latent_size must be >= 1, got {self.latent_size}")


@dataclasses.dataclass(frozen=True, eq=False)
class VmfEncoder:
    """Pure functions of the encoder (hashable by identity).

    Attributes:
      init: ``key -> params``.
      mean_direction: ``(params, x (B, X)) -> μ_q (B, d)``, unit rows.
      reward: ``(params, x (B, X), z (B, d)) -> r_E (B,)``.
      loss: ``(params, x, z) -> (L_enc (), metrics)``.
    """

    init: Callable[[jax.Array], Params]
    mean_direction: Callable[[Params, jax.Array], jax.Array]
    reward: Callable[[Params, jax.Array, jax.Array], jax.Array]
    loss: Callable[[Params, jax.Array, jax.Array], tuple[jax.Array, Metrics]]
    config: EncoderConfig
    input_size: int


def normalize(v: jax.Array, eps: float = 1e-6) -> jax.Array:
    """Rows of ``v (..., d)`` scaled to unit norm (norms below ``eps`` divide by ``eps``).

    The squared norm is clamped, not the norm: ``‖v‖``'s gradient is 0/0 at v = 0 (an encoder
    output of exactly zero, e.g. a zero input at initialisation, would give NaN gradients).
    """
    squared = jnp.sum(v * v, axis=-1, keepdims=True)
    return v * jax.lax.rsqrt(jnp.maximum(squared, eps * eps))


def encoder_reward(mu_q: jax.Array, z: jax.Array, scale: float = 1.0) -> jax.Array:
    """``max(μ_qᵀz, 0)·scale``: (B, d), (B, d) -> (B,)."""
    chex.assert_equal_shape([mu_q, z])
    return jnp.maximum(jnp.sum(mu_q * z, axis=-1), 0.0) * scale


def encoder_loss(mu_q: jax.Array, z: jax.Array, coef: float = 5.0) -> jax.Array:
    """``−mean(μ_qᵀz)·coef``: (B, d), (B, d) -> ()."""
    chex.assert_equal_shape([mu_q, z])
    return -jnp.mean(jnp.sum(mu_q * z, axis=-1)) * coef


def make_encoder(cfg: EncoderConfig, input_size: int) -> VmfEncoder:
    """The vMF encoder over transition features of width ``input_size``."""
    if input_size < 1:
        raise EncoderConfigError(f"input_size must be >= 1, got {input_size}")
    net = MLP(cfg.hidden, cfg.latent_size, cfg.activation, "lecun", out_gain=1.0)

    def init(key: jax.Array) -> Params:
        return net.init(key, jnp.zeros((1, input_size)))["params"]

    def mean_direction(params: Params, x: jax.Array) -> jax.Array:
        if x.shape[-1] != input_size:
            raise EncoderConfigError(f"encoder expects (B, {input_size}) input, got {x.shape}")
        return normalize(net.apply({"params": params}, x))

    def reward(params: Params, x: jax.Array, z: jax.Array) -> jax.Array:
        return encoder_reward(mean_direction(params, x), z, cfg.reward_scale)

    def loss(params: Params, x: jax.Array, z: jax.Array) -> tuple[jax.Array, Metrics]:
        mu_q = mean_direction(params, x)
        value = encoder_loss(mu_q, z, cfg.loss_coef)
        return value, {"encoder_loss": value,
                       "encoder_alignment": jnp.mean(jnp.sum(mu_q * z, axis=-1))}

    return VmfEncoder(init, mean_direction, reward, loss, cfg, input_size)


def diversity_loss(mu: jax.Array, mu_other: jax.Array, z: jax.Array, z_other: jax.Array,
                   target: float = 1.0) -> jax.Array:
    """ASE's diversity loss (); actions (B, A) under latents (B, d) z and z′."""
    chex.assert_equal_shape([mu, mu_other])
    chex.assert_equal_shape([z, z_other])
    chex.assert_equal_shape_prefix([mu, z], 1)
    action_gap = jnp.mean((jnp.clip(mu, -1.0, 1.0) - jnp.clip(mu_other, -1.0, 1.0)) ** 2,
                          axis=-1)
    latent_gap = 0.5 - 0.5 * jnp.sum(z * z_other, axis=-1)
    return jnp.mean((target - action_gap / (latent_gap + 1e-5)) ** 2)
