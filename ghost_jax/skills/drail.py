"""DRAIL's diffusion discriminator (Lai et al. 2024), as LaCoLoco uses it.

A conditional DDPM ε-network ε_φ(x_t, t, c) over transition features x (B, X), with condition
codes c+ = 1·1_10 (expert) and c− = 0·1_10 (agent). For one draw (t, ε),

    x_t     = √ᾱ_t·x + √(1 − ᾱ_t)·ε                 (cosine ᾱ, T = 1000, β ∈ [1e-4, 0.9999])
    L(x, c) = mean_dims ‖ε − ε_φ(x_t, t, c)‖²
    ℓ(x)    = L̄(x, c−) − L̄(x, c+),   D = σ(ℓ) = softmax(−L̄(c+), −L̄(c−))[0]

where L̄ averages K draws (``reward_draws``) for the reward and probability (the single-sample
estimate is noisy; LaCoLoco's pitfall) and is one draw in the loss; both codes share each
draw's (t, ε). Timesteps are antithetic: half the draws take t ~ U{0..T−1}, the other half
T − 1 − t (along the batch in the loss, along the K draws in the reward). The loss is
BCE(D(expert), 1) + BCE(D(agent), 0) (no gradient penalty, as in LaCoLoco).

The network is an MLP over concat(x_t, c); after each hidden Dense a learned timestep
embedding ``Embed(T, width)`` is added before the activation.
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.diffusion_numbers import cosine_alphas_cumprod
from ghost_jax.nets.mlp import ACTIVATIONS, activation_fn
from ghost_jax.skills.disc_common import (
    REWARD_KINDS,
    Discriminator,
    DiscriminatorConfigError,
    Metrics,
    Params,
    RewardKind,
    bce_terms,
    check_batch,
    reward_from_logit,
    separation_metrics,
)
from ghost_jax.student.schedule import DiffusionSchedule, q_sample, schedule_from_alphas_cumprod


@dataclasses.dataclass(frozen=True)
class DrailConfig:
    """Static description of the diffusion discriminator.

    Attributes:
      hidden: hidden widths of the ε-network (LaCoLoco: 4×256; DRAIL: 4×1024).
      activation: activation name (LaCoLoco ELU, DRAIL ReLU).
      num_steps: diffusion steps T.
      label_dim: width of the condition code (c+ = ones, c− = zeros).
      reward_draws: K, draws of (t, ε) averaged in ``logit`` / ``prob`` / ``reward``.
      reward_kind: ``"lacoloco"`` (−scale·log(max(1 − D, 1e-4))) or ``"airl"`` (ℓ).
      reward_scale: the scale of the ``"lacoloco"`` reward (2 in LaCoLoco).
      beta_min, beta_max: clip of the cosine schedule's β.
    """

    hidden: tuple[int, ...] = (256, 256, 256, 256)
    activation: str = "elu"
    num_steps: int = 1000
    label_dim: int = 10
    reward_draws: int = 8
    reward_kind: RewardKind = "lacoloco"
    reward_scale: float = 2.0
    beta_min: float = 1e-4
    beta_max: float = 0.9999

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(w) for w in self.hidden))
        if not self.hidden or min(self.hidden) < 1:
            raise DiscriminatorConfigError(f"DRAIL needs positive hidden widths, got "
                                           f"{self.hidden}")
        if self.activation not in ACTIVATIONS:
            raise DiscriminatorConfigError(f"unknown activation {self.activation!r}")
        if self.num_steps < 2 or self.label_dim < 1 or self.reward_draws < 1:
            raise DiscriminatorConfigError(
                f"DRAIL needs num_steps >= 2, label_dim >= 1, reward_draws >= 1; got "
                f"{self.num_steps}, {self.label_dim}, {self.reward_draws}")
        if self.reward_kind not in REWARD_KINDS:
            raise DiscriminatorConfigError(f"unknown reward kind {self.reward_kind!r}")
        if not 0.0 < self.beta_min < self.beta_max < 1.0:
            raise DiscriminatorConfigError(
                f"need 0 < beta_min < beta_max < 1, got {self.beta_min}, {self.beta_max}")


def drail_schedule(cfg: DrailConfig) -> DiffusionSchedule:
    """The cosine schedule (s = 0.008) with β clipped to [beta_min, beta_max]."""
    alphas_cumprod = cosine_alphas_cumprod(cfg.num_steps, 0.008, cfg.beta_max)
    betas = 1.0 - alphas_cumprod / np.concatenate([[1.0], alphas_cumprod[:-1]])
    betas = np.clip(betas, cfg.beta_min, cfg.beta_max)
    return schedule_from_alphas_cumprod(np.cumprod(1.0 - betas))


class EpsNetwork(nn.Module):
    """ε_φ: ``(x_t (..., X), t (...) int, c (..., label_dim)) -> ε̂ (..., X)``."""

    hidden: tuple[int, ...]
    out_size: int
    num_steps: int
    activation: str = "elu"

    @nn.compact
    def __call__(self, x_t: jax.Array, t: jax.Array, code: jax.Array) -> jax.Array:
        act = activation_fn(self.activation)
        h = jnp.concatenate([x_t, code], axis=-1)
        for i, width in enumerate(self.hidden):
            h = nn.Dense(width, name=f"hidden_{i}")(h)
            h = act(h + nn.Embed(self.num_steps, width, name=f"t_embed_{i}")(t))
        return nn.Dense(self.out_size, name="out")(h)


def antithetic_timesteps(key: jax.Array, shape: tuple[int, ...], num_steps: int) -> jax.Array:
    """Int timesteps of ``shape``, antithetic along axis 0: the first ⌈n/2⌉ rows are
    U{0..T−1}, the rest are T − 1 minus them (n = shape[0]; one row is plain uniform)."""
    half = (shape[0] + 1) // 2
    t = jax.random.randint(key, (half, *shape[1:]), 0, num_steps)
    return jnp.concatenate([t, num_steps - 1 - t], axis=0)[: shape[0]]


def make_drail(cfg: DrailConfig, input_size: int) -> Discriminator:
    """The diffusion discriminator over transition features of width ``input_size``."""
    if input_size < 1:
        raise DiscriminatorConfigError(f"input_size must be >= 1, got {input_size}")
    net = EpsNetwork(cfg.hidden, input_size, cfg.num_steps, cfg.activation)
    sched = drail_schedule(cfg)
    plus = jnp.ones((cfg.label_dim,), jnp.float32)
    minus = jnp.zeros((cfg.label_dim,), jnp.float32)

    def init(key: jax.Array) -> Params:
        x = jnp.zeros((1, input_size))
        return net.init(key, x, jnp.zeros((1,), jnp.int32), plus[None])["params"]

    def denoising_loss(params: Params, x: jax.Array, t: jax.Array, eps: jax.Array,
                       code: jax.Array) -> jax.Array:
        """L(x, c) for draws t (K, B), ε (K, B, X) of x (B, X): (K, B)."""
        x_t = q_sample(sched, jnp.broadcast_to(x, eps.shape), t, eps)
        code = jnp.broadcast_to(code, (*t.shape, cfg.label_dim))
        eps_hat = net.apply({"params": params}, x_t, t, code)
        return jnp.mean((eps - eps_hat) ** 2, axis=-1)

    def logit_from_draws(params: Params, x: jax.Array, t: jax.Array, eps: jax.Array
                         ) -> tuple[jax.Array, Metrics]:
        loss_plus = jnp.mean(denoising_loss(params, x, t, eps, plus), axis=0)
        loss_minus = jnp.mean(denoising_loss(params, x, t, eps, minus), axis=0)
        return loss_minus - loss_plus, {"denoise_plus": jnp.mean(loss_plus),
                                        "denoise_minus": jnp.mean(loss_minus)}

    def batch_draws(key: jax.Array, x: jax.Array) -> tuple[jax.Array, jax.Array]:
        key_t, key_eps = jax.random.split(key)
        t = antithetic_timesteps(key_t, (x.shape[0],), cfg.num_steps)[None]
        return t, jax.random.normal(key_eps, (1, *x.shape), x.dtype)

    def loss(params: Params, expert: jax.Array, agent: jax.Array, key: jax.Array
             ) -> tuple[jax.Array, Metrics]:
        check_batch(expert, input_size, "DRAIL loss (expert)")
        check_batch(agent, input_size, "DRAIL loss (agent)")
        key_expert, key_agent = jax.random.split(key)
        expert_logit, expert_info = logit_from_draws(params, expert,
                                                     *batch_draws(key_expert, expert))
        agent_logit, agent_info = logit_from_draws(params, agent, *batch_draws(key_agent, agent))
        bce_expert, bce_agent = bce_terms(expert_logit, agent_logit)
        total = bce_expert + bce_agent
        metrics = {"loss": total, "bce_expert": bce_expert, "bce_agent": bce_agent,
                   "expert_denoise_plus": expert_info["denoise_plus"],
                   "agent_denoise_minus": agent_info["denoise_minus"],
                   **separation_metrics(expert_logit, agent_logit)}
        return total, metrics

    def logit(params: Params, x: jax.Array, key: jax.Array) -> jax.Array:
        check_batch(x, input_size, "DRAIL logit")
        key_t, key_eps = jax.random.split(key)
        t = antithetic_timesteps(key_t, (cfg.reward_draws, x.shape[0]), cfg.num_steps)
        eps = jax.random.normal(key_eps, (cfg.reward_draws, *x.shape), x.dtype)
        return logit_from_draws(params, x, t, eps)[0]

    def prob(params: Params, x: jax.Array, key: jax.Array) -> jax.Array:
        return jax.nn.sigmoid(logit(params, x, key))

    def reward(params: Params, x: jax.Array, key: jax.Array) -> jax.Array:
        return reward_from_logit(logit(params, x, key), cfg.reward_kind, cfg.reward_scale)

    return Discriminator(init, loss, logit, prob, reward, cfg, input_size)
