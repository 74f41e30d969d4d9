"""The skill-conditioned actor-critic: ASE's style branch in the actor, z appended for the critic.

    actor:  style = tanh(Linear_d(MLP_style(z)));  μ = trunk(concat(obs, style))
    critic: V = MLP(concat(critic_obs, z))          (no style branch, by design: ASE issue #5)

It is built as the teacher's ``ActorCritic`` so the PPO loss and ``act`` plug in unchanged: the
actor's input is ``concat(obs, z)`` (the last d columns are z) and the critic's is
``concat(critic_obs, z)``. ``log_std`` is learnable and starts at −2.9 (LaCoLoco).
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp

from ghost_jax.nets.actor_critic import ActorCritic, Params
from ghost_jax.nets.mlp import ACTIVATIONS, MLP, InitScheme
from ghost_jax.skills.encoder import diversity_loss
from ghost_jax.skills.latent import sample_latents


class SkillNetworkConfigError(ValueError):
    """A skill network config has a bad value."""


@dataclasses.dataclass(frozen=True)
class SkillNetworkConfig:
    """Static description of the skill actor-critic (LaCoLoco defaults).

    Attributes:
      latent_size: d.
      style_hidden: widths of the style MLP (ReLU in ASE).
      style_activation: activation of the style MLP.
      actor_hidden, critic_hidden: trunk widths.
      activation: trunk activation.
      init_scheme: kernel init scheme.
      init_log_std: initial log σ of every action.
      actor_out_gain, critic_out_gain: output-layer gains.
    """

    latent_size: int = 7
    style_hidden: tuple[int, ...] = (512, 256)
    style_activation: str = "relu"
    actor_hidden: tuple[int, ...] = (512, 256, 128)
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    activation: str = "relu"
    init_scheme: InitScheme = "orthogonal"
    init_log_std: float = -2.9
    actor_out_gain: float = 0.01
    critic_out_gain: float = 1.0

    def __post_init__(self) -> None:
        for field in ("style_hidden", "actor_hidden", "critic_hidden"):
            object.__setattr__(self, field, tuple(int(w) for w in getattr(self, field)))
        for name in (self.style_activation, self.activation):
            if name not in ACTIVATIONS:
                raise SkillNetworkConfigError(f"unknown activation {name!r}")
        if self.latent_size < 1:
            raise SkillNetworkConfigError(f"latent_size must be >= 1, got {self.latent_size}")


class StyleActor(nn.Module):
    """``concat(obs, z) (..., O + d) -> μ (..., A)`` through the style branch."""

    latent_size: int
    style_hidden: tuple[int, ...]
    style_activation: str
    trunk_hidden: tuple[int, ...]
    action_size: int
    activation: str
    init_scheme: InitScheme
    out_gain: float

    @nn.compact
    def __call__(self, obs_z: jax.Array) -> jax.Array:
        obs, z = obs_z[..., : -self.latent_size], obs_z[..., -self.latent_size:]
        style = MLP(self.style_hidden, self.latent_size, self.style_activation,
                    self.init_scheme, name="style")(z)
        trunk_in = jnp.concatenate([obs, jnp.tanh(style)], axis=-1)
        return MLP(self.trunk_hidden, self.action_size, self.activation, self.init_scheme,
                   self.out_gain, name="trunk")(trunk_in)


def make_skill_actor_critic(cfg: SkillNetworkConfig, obs_size: int, critic_obs_size: int,
                            action_size: int) -> ActorCritic:
    """The skill actor-critic; ``obs_size`` / ``critic_obs_size`` exclude the latent.

    The returned ``ActorCritic`` has ``obs_size + d`` and ``critic_obs_size + d`` inputs (see
    ``with_latent``) and carries ``cfg`` as its config.
    """
    if min(obs_size, critic_obs_size, action_size) < 1:
        raise SkillNetworkConfigError(
            f"sizes must be >= 1, got obs {obs_size}, critic {critic_obs_size}, "
            f"action {action_size}")
    d = cfg.latent_size
    actor = StyleActor(d, cfg.style_hidden, cfg.style_activation, cfg.actor_hidden,
                       action_size, cfg.activation, cfg.init_scheme, cfg.actor_out_gain)
    critic = MLP(cfg.critic_hidden, 1, cfg.activation, cfg.init_scheme, cfg.critic_out_gain)

    def init(key: jax.Array) -> Params:
        key_actor, key_critic = jax.random.split(key)
        return {
            "actor": actor.init(key_actor, jnp.zeros((1, obs_size + d)))["params"],
            "critic": critic.init(key_critic, jnp.zeros((1, critic_obs_size + d)))["params"],
            "log_std": jnp.full((action_size,), cfg.init_log_std, jnp.float32),
        }

    def actor_apply(params: Params, obs_z: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        return actor.apply({"params": params["actor"]}, obs_z), {}

    def critic_apply(params: Params, critic_obs_z: jax.Array) -> jax.Array:
        return critic.apply({"params": params["critic"]}, critic_obs_z)[..., 0]

    return ActorCritic(init, actor_apply, critic_apply, cfg, obs_size + d, critic_obs_size + d,
                       action_size)


def with_latent(obs: jax.Array, z: jax.Array) -> jax.Array:
    """``concat(obs (..., O), z (..., d))``: the skill network's actor / critic input."""
    return jnp.concatenate([obs, z], axis=-1)


def policy_diversity_loss(network: ActorCritic, params: Params, obs: jax.Array, z: jax.Array,
                          key: jax.Array, target: float = 1.0) -> jax.Array:
    """ASE's diversity loss of the actor on ``obs (B, O)`` under ``z`` and a fresh z′ (B, d)."""
    z_other = sample_latents(key, z.shape[0], z.shape[1])
    mu, _ = network.actor_apply(params, with_latent(obs, z))
    mu_other, _ = network.actor_apply(params, with_latent(obs, z_other))
    return diversity_loss(mu, mu_other, z, z_other, target)
