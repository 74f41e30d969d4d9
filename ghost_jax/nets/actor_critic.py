"""The one actor-critic interface of the PPO teacher, and its diagonal Gaussian policy.

``make_actor_critic(cfg, obs_size, critic_obs_size, action_size)`` returns an ``ActorCritic``:
three pure functions over a params dict ``{"actor", "critic", "log_std"}``. The actor is an MLP,
a dense MoE or a ΔMoE (``NetworkConfig.kind``); the critic is always an MLP over the privileged
observation. The policy is ``N(mean(obs), diag(exp(log_std))²)`` with a state-independent,
learnable ``log_std`` of shape (A,) (RoboGhost / rsl_rl style). Actions are unsquashed (PD
offsets), so no tanh correction appears in ``log_prob`` or ``entropy``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any, Literal

import jax
import jax.numpy as jnp
from flax import struct

from ghost_jax.nets.mlp import ACTIVATIONS, MLP, InitScheme
from ghost_jax.nets.moe import ConditionGroup, DeltaMoE, MoE, expert_input_ranges

Params = dict[str, Any]
ActorKind = Literal["mlp", "moe", "dmoe"]

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """Static description of the actor-critic; JSON round-trips via ``config_to_dict``.

    Attributes:
      kind: actor type: ``"mlp"``, ``"moe"`` (dense softmax MoE) or ``"dmoe"`` (ΔMoE).
      actor_hidden: hidden widths of the actor MLP, or of each expert.
      critic_hidden: hidden widths of the critic MLP.
      activation: activation name (``"elu"``, ``"relu"``, ``"swish"``, ``"tanh"``, ...).
      init_scheme: kernel init scheme, ``"orthogonal"`` or ``"lecun"``.
      layer_norm: LayerNorm before each hidden activation (actor and critic).
      num_experts: experts of the ``"moe"`` actor (``"dmoe"`` uses ``len(condition_groups)+1``).
      gate_hidden: hidden widths of the MoE gate / ΔMoE fusion gate (linear when empty).
      condition_groups: ΔMoE's ordered groups of actor-observation indices.
      dmoe_fusion: ΔMoE weights, ``"gate"`` (1 + tanh(gate(obs))) or ``"constant"``.
      dmoe_layout: the named layout the teacher fills empty ``condition_groups`` from
        (``teacher.train.DMOE_LAYOUTS``): ``"reference"`` (reference joints, then anchor) or
        ``"perform"`` (RoboPerform: proprioception, + content, + style).
      init_log_std: initial value of every entry of ``log_std`` (0 ⇒ std 1, as RoboGhost).
      actor_out_gain: gain of the actor output layer (small ⇒ near-zero initial mean).
      critic_out_gain: gain of the critic output layer.
    """

    kind: ActorKind = "mlp"
    actor_hidden: tuple[int, ...] = (512, 256, 128)
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    activation: str = "elu"
    init_scheme: InitScheme = "orthogonal"
    layer_norm: bool = False
    num_experts: int = 5
    gate_hidden: tuple[int, ...] = ()
    condition_groups: tuple[ConditionGroup, ...] = ()
    dmoe_fusion: Literal["gate", "constant"] = "gate"
    dmoe_layout: Literal["reference", "perform"] = "reference"
    init_log_std: float = 0.0
    actor_out_gain: float = 0.01
    critic_out_gain: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("mlp", "moe", "dmoe"):
            raise ValueError(f"unknown actor kind {self.kind!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {self.activation!r}")
        if self.kind == "moe" and self.num_experts < 1:
            raise ValueError("a MoE actor needs num_experts >= 1")
        if self.dmoe_layout not in ("reference", "perform"):
            raise ValueError(f"unknown ΔMoE layout {self.dmoe_layout!r}; expected 'reference' "
                             "or 'perform'")
        if self.kind == "dmoe" and not self.condition_groups:
            raise ValueError("a ΔMoE actor needs at least one condition group")
        for field in ("actor_hidden", "critic_hidden", "gate_hidden"):
            object.__setattr__(self, field, tuple(int(w) for w in getattr(self, field)))
        groups = tuple(
            g if isinstance(g, ConditionGroup) else ConditionGroup(**g)
            for g in self.condition_groups
        )
        object.__setattr__(self, "condition_groups", groups)


def config_to_dict(cfg: NetworkConfig) -> dict[str, Any]:
    """JSON-ready dict of ``cfg`` (tuples become lists)."""
    return json_ready(dataclasses.asdict(cfg))


def json_ready(x: Any) -> Any:
    """Recursively turn tuples into lists so ``json.dumps`` output is canonical."""
    if isinstance(x, Mapping):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_ready(v) for v in x]
    return x


def config_from_dict(d: Mapping[str, Any]) -> NetworkConfig:
    """Inverse of ``config_to_dict``; unknown keys raise ``TypeError``."""
    d = dict(d)
    groups = tuple(
        ConditionGroup(g["name"], tuple(tuple(s) for s in g["slices"]))
        for g in d.pop("condition_groups", ())
    )
    return NetworkConfig(condition_groups=groups, **d)


@dataclasses.dataclass(frozen=True, eq=False)
class ActorCritic:
    """Pure functions of the teacher network (hashable by identity, usable as a static arg).

    Attributes:
      init: ``key -> params``, ``{"actor": ..., "critic": ..., "log_std": (A,)}``.
      actor_apply: ``(params, obs (..., obs_size)) -> (mean (..., A), extras)``. ``extras`` is
        a dict of per-sample arrays for logging: ``{}`` (mlp), ``{"gate_probs": (..., n)}``
        (moe) or ``{"fusion_weights": (..., n)}`` (dmoe).
      critic_apply: ``(params, critic_obs (..., critic_obs_size)) -> value (...,)``.
      config, obs_size, critic_obs_size, action_size: what it was built from.
    """

    init: Callable[[jax.Array], Params]
    actor_apply: Callable[[Params, jax.Array], tuple[jax.Array, dict[str, jax.Array]]]
    critic_apply: Callable[[Params, jax.Array], jax.Array]
    config: NetworkConfig
    obs_size: int
    critic_obs_size: int
    action_size: int


def make_actor(cfg: NetworkConfig, action_size: int) -> MLP | MoE | DeltaMoE:
    """The linen actor module described by ``cfg``."""
    common = dict(
        hidden=cfg.actor_hidden, out_size=action_size, activation=cfg.activation,
        init_scheme=cfg.init_scheme, out_gain=cfg.actor_out_gain, layer_norm=cfg.layer_norm,
    )
    if cfg.kind == "mlp":
        return MLP(**common)
    if cfg.kind == "moe":
        return MoE(num_experts=cfg.num_experts, gate_hidden=cfg.gate_hidden, **common)
    return DeltaMoE(groups=tuple(g.slices for g in cfg.condition_groups),
                    gate_hidden=cfg.gate_hidden, fusion=cfg.dmoe_fusion, **common)


def make_actor_critic(
    cfg: NetworkConfig, obs_size: int, critic_obs_size: int, action_size: int
) -> ActorCritic:
    """Build the actor-critic for observations of the given widths.

    Raises:
      ValueError: for ``"dmoe"``, when the condition groups do not fit ``obs_size``.
    """
    if cfg.kind == "dmoe":
        expert_input_ranges(obs_size, [g.slices for g in cfg.condition_groups])
    actor = make_actor(cfg, action_size)
    critic = MLP(cfg.critic_hidden, 1, cfg.activation, cfg.init_scheme, cfg.critic_out_gain,
                 cfg.layer_norm)
    extras_key = {"mlp": None, "moe": "gate_probs", "dmoe": "fusion_weights"}[cfg.kind]

    def init_actor(key: jax.Array) -> Params:
        obs = jnp.zeros((1, obs_size))
        if not isinstance(actor, MoE):
            return actor.init(key, obs)["params"]
        # The MoE's stacked experts are initialised one after another (lax.map) rather than
        # under nn.vmap: several vmapped orthogonal (QR) initialisers in one jit deadlock
        # XLA's CPU runtime (jax 0.10/0.11). Same parameter tree as ``actor.init``.
        key_experts, key_gate = jax.random.split(key)
        expert = MLP(actor.hidden, actor.out_size, actor.activation, actor.init_scheme,
                     actor.out_gain, actor.layer_norm)
        experts = jax.lax.map(lambda k: expert.init(k, obs)["params"],
                              jax.random.split(key_experts, actor.num_experts))
        gate = MLP(actor.gate_hidden, actor.num_experts, actor.activation, actor.init_scheme,
                   actor.gate_gain)
        params = {"experts": experts, "gate": gate.init(key_gate, obs)["params"]}
        expected = jax.tree.structure(jax.eval_shape(actor.init, key, obs)["params"])
        if jax.tree.structure(params) != expected:
            raise AssertionError("MoE parameter tree differs from its module's")
        return params

    def init(key: jax.Array) -> Params:
        key_actor, key_critic = jax.random.split(key)
        actor_params = init_actor(key_actor)
        critic_params = critic.init(key_critic, jnp.zeros((1, critic_obs_size)))["params"]
        log_std = jnp.full((action_size,), cfg.init_log_std, jnp.float32)
        return {"actor": actor_params, "critic": critic_params, "log_std": log_std}

    def actor_apply(params: Params, obs: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        out = actor.apply({"params": params["actor"]}, obs)
        if extras_key is None:
            return out, {}
        mean, aux = out
        return mean, {extras_key: aux}

    def critic_apply(params: Params, critic_obs: jax.Array) -> jax.Array:
        return critic.apply({"params": params["critic"]}, critic_obs)[..., 0]

    return ActorCritic(init, actor_apply, critic_apply, cfg, obs_size, critic_obs_size,
                       action_size)


def sample_action(key: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """``mean (..., A)``, ``log_std (A,)`` or (..., A) -> action (..., A) ~ N(mean, σ²)."""
    return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)


def log_prob(mean: jax.Array, log_std: jax.Array, action: jax.Array) -> jax.Array:
    """Log density of ``action (..., A)``, summed over the action axis: (...,)."""
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - _HALF_LOG_2PI, axis=-1)


def entropy(log_std: jax.Array) -> jax.Array:
    """Entropy ``Σ_a (½·log(2πe) + log σ_a)`` of the Gaussian: ``(..., A) -> (...,)``."""
    return jnp.sum(0.5 + _HALF_LOG_2PI + log_std, axis=-1)


def gaussian_kl(
    mean_old: jax.Array, log_std_old: jax.Array, mean_new: jax.Array, log_std_new: jax.Array
) -> jax.Array:
    """``KL(old ‖ new)`` of diagonal Gaussians, summed over the action axis: (...,)."""
    var_ratio = jnp.exp(2.0 * (log_std_old - log_std_new))
    mahalanobis = ((mean_old - mean_new) * jnp.exp(-log_std_new)) ** 2
    return jnp.sum(log_std_new - log_std_old + 0.5 * (var_ratio + mahalanobis) - 0.5, axis=-1)


@struct.dataclass
class PolicyOutput:
    """What one policy step returns (every field (N, ...) for N observations)."""

    action: jax.Array  # (N, A) sampled (or mean, when deterministic)
    mean: jax.Array  # (N, A)
    log_std: jax.Array  # (N, A) broadcast copy of params["log_std"]
    log_prob: jax.Array  # (N,) log density of `action`
    extras: dict[str, jax.Array]


def act(
    network: ActorCritic, params: Params, key: jax.Array, obs: jax.Array,
    deterministic: bool = False,
) -> PolicyOutput:
    """One policy step on ``obs (N, obs_size)``: the sampled action and what PPO stores."""
    mean, extras = network.actor_apply(params, obs)
    log_std = jnp.broadcast_to(params["log_std"], mean.shape)
    action = mean if deterministic else sample_action(key, mean, log_std)
    return PolicyOutput(action, mean, log_std, log_prob(mean, log_std, action), extras)
