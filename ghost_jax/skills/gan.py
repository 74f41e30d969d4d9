"""The ASE / AMP GAN discriminator: an MLP logit ℓ(x) over transition features x (B, X).

    loss = 0.5·(BCE(ℓ(expert), 1) + BCE(ℓ(agent), 0))
         + gp_coef·mean_expert ‖∇_x ℓ‖²           (gradient penalty on expert samples, 5)
         + logit_reg·‖w_out‖²                      (output-layer kernel, 0.01)
         + weight_decay·Σ_layers ‖W‖²              (every kernel, biases excluded, 1e-4)

and the reward is ``−scale·log(max(1 − σ(ℓ), 1e-4))`` (scale 2 in ASE) or ``ℓ`` ("airl").
The agent half normally mixes in replayed samples (``ghost_jax.skills.replay``).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from ghost_jax.nets.mlp import ACTIVATIONS, MLP, InitScheme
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


@dataclasses.dataclass(frozen=True)
class GanConfig:
    """Static description of the GAN discriminator.

    Attributes:
      hidden: trunk widths (ASE 1024-1024-512).
      activation: activation name (ASE ReLU).
      init_scheme: kernel init of the trunk and output (``"orthogonal"`` or ``"lecun"``).
      grad_penalty: coefficient of the expert gradient penalty.
      logit_reg: coefficient of ‖w_out‖².
      weight_decay: coefficient of the sum of squared kernels.
      reward_kind: ``"lacoloco"`` (−scale·log(max(1 − D, 1e-4))) or ``"airl"`` (ℓ).
      reward_scale: scale of the ``"lacoloco"`` reward.
    """

    hidden: tuple[int, ...] = (1024, 1024, 512)
    activation: str = "relu"
    init_scheme: InitScheme = "lecun"
    grad_penalty: float = 5.0
    logit_reg: float = 0.01
    weight_decay: float = 1e-4
    reward_kind: RewardKind = "lacoloco"
    reward_scale: float = 2.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(w) for w in self.hidden))
        if self.hidden and min(self.hidden) < 1:
            raise DiscriminatorConfigError(f"GAN hidden widths must be >= 1, got {self.hidden}")
        if self.activation not in ACTIVATIONS:
            raise DiscriminatorConfigError(f"unknown activation {self.activation!r}")
        if min(self.grad_penalty, self.logit_reg, self.weight_decay) < 0:
            raise DiscriminatorConfigError("GAN regularisation coefficients must be >= 0")
        if self.reward_kind not in REWARD_KINDS:
            raise DiscriminatorConfigError(f"unknown reward kind {self.reward_kind!r}")


def sum_squared_kernels(params: Params) -> jax.Array:
    """Σ ‖W‖² over every Dense ``kernel`` leaf of ``params`` (biases excluded)."""
    leaves = jax.tree_util.tree_leaves_with_path(params)
    squares = [jnp.sum(leaf**2) for path, leaf in leaves
               if getattr(path[-1], "key", None) == "kernel"]
    return sum(squares, jnp.zeros(()))


def make_gan(cfg: GanConfig, input_size: int) -> Discriminator:
    """The GAN discriminator over transition features of width ``input_size``."""
    if input_size < 1:
        raise DiscriminatorConfigError(f"input_size must be >= 1, got {input_size}")
    net = MLP(cfg.hidden, 1, cfg.activation, cfg.init_scheme, out_gain=1.0)

    def init(key: jax.Array) -> Params:
        return net.init(key, jnp.zeros((1, input_size)))["params"]

    def apply_logit(params: Params, x: jax.Array) -> jax.Array:
        return net.apply({"params": params}, x)[..., 0]

    def loss(params: Params, expert: jax.Array, agent: jax.Array, key: jax.Array
             ) -> tuple[jax.Array, Metrics]:
        del key
        check_batch(expert, input_size, "GAN loss (expert)")
        check_batch(agent, input_size, "GAN loss (agent)")
        expert_logit, expert_grad = jax.vmap(
            jax.value_and_grad(lambda v: apply_logit(params, v)))(expert)
        agent_logit = apply_logit(params, agent)
        bce_expert, bce_agent = bce_terms(expert_logit, agent_logit)
        bce = 0.5 * (bce_expert + bce_agent)
        grad_penalty = jnp.mean(jnp.sum(expert_grad**2, axis=-1))
        logit_reg = jnp.sum(params["out"]["kernel"] ** 2)
        weight_decay = sum_squared_kernels(params)
        total = (bce + cfg.grad_penalty * grad_penalty + cfg.logit_reg * logit_reg
                 + cfg.weight_decay * weight_decay)
        metrics = {"loss": total, "bce": bce, "bce_expert": bce_expert, "bce_agent": bce_agent,
                   "grad_penalty": grad_penalty, "logit_reg": logit_reg,
                   "weight_decay": weight_decay,
                   **separation_metrics(expert_logit, agent_logit)}
        return total, metrics

    def logit(params: Params, x: jax.Array, key: jax.Array) -> jax.Array:
        del key
        check_batch(x, input_size, "GAN logit")
        return apply_logit(params, x)

    def prob(params: Params, x: jax.Array, key: jax.Array) -> jax.Array:
        return jax.nn.sigmoid(logit(params, x, key))

    def reward(params: Params, x: jax.Array, key: jax.Array) -> jax.Array:
        return reward_from_logit(logit(params, x, key), cfg.reward_kind, cfg.reward_scale)

    return Discriminator(init, loss, logit, prob, reward, cfg, input_size)
