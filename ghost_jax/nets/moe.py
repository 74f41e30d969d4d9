"""Mixture-of-experts actors: a dense softmax MoE (RoboGhost) and the nested ΔMoE (RoboPerform).

``MoE``: ``a = Σ_i p_i(obs)·e_i(obs)`` with ``p = softmax(gate(obs))``; every expert sees the
whole observation. No top-k, no load-balancing loss.

``DeltaMoE``: the observation is ``[base | c_1 | … | c_G]`` (groups given as index ranges, in
any position). Expert ``i`` (1-based, ``n = G + 1`` experts) is fed only ``base`` and the first
``i − 1`` groups, so expert 1 is an unconditional prior and expert ``n`` sees everything. The
outputs are fused as a chain of residuals

    a = w_1·a_1 + Σ_{i≥2} w_i·(a_i − a_{i−1}),

which telescopes to ``a_n`` when all ``w_i = 1``; with two experts it is classifier-free
guidance, ``a_1 + w_2·(a_2 − a_1)``.

Fusion weights (a design choice; the papers do not pin it down): ``w = 1 + tanh(g(obs))`` from a
small gate over the whole observation, so ``w_i ∈ (0, 2)`` — 0 switches a condition's residual
off, 2 doubles it (guidance-style extrapolation), and no softmax couples the groups. The gate's
output layer starts with gain 0.01, so at initialisation ``w ≈ 1`` and the actor is ≈ the fully
conditioned expert. Caveat: at exactly ``w ≡ 1`` the gradient reaching expert ``j < n`` is
``w_j − w_{j+1} = 0``; the lower experts learn as the weights move away from one.
``fusion="constant"`` instead learns observation-independent weights ``w = 1 + tanh(θ)``,
``θ ∈ R^n`` starting at 0. ``DeltaMoE.__call__`` accepts explicit weights (tests, guidance
sweeps at evaluation).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Literal

import flax.linen as nn
import jax
import jax.numpy as jnp

from ghost_jax.nets.mlp import MLP, InitScheme

Slice = tuple[int, int]  # half-open index range [start, stop) into the last observation axis


@dataclasses.dataclass(frozen=True)
class ConditionGroup:
    """A named part of the observation: the union of half-open ranges ``[start, stop)``.

    ``slices`` may be given as one pair, ``(10, 40)``, or several, ``((10, 40), (90, 93))``;
    it is stored as a tuple of int pairs.
    """

    name: str
    slices: tuple[Slice, ...]

    def __post_init__(self) -> None:
        raw = self.slices
        if len(raw) == 2 and all(isinstance(v, int) for v in raw):
            raw = (raw,)
        pairs = tuple((int(a), int(b)) for a, b in raw)
        for a, b in pairs:
            if not 0 <= a < b:
                raise ValueError(f"condition group {self.name!r}: bad range [{a}, {b})")
        object.__setattr__(self, "slices", pairs)


def merge_ranges(ranges: Sequence[Slice]) -> tuple[Slice, ...]:
    """Sort half-open ranges and merge those that touch or overlap."""
    merged: list[list[int]] = []
    for a, b in sorted(ranges):
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return tuple((a, b) for a, b in merged)


def expert_input_ranges(
    obs_size: int, groups: Sequence[Sequence[Slice]]
) -> tuple[tuple[Slice, ...], ...]:
    """Index ranges fed to each ΔMoE expert.

    Args:
      obs_size: width of the observation.
      groups: the ordered condition groups, each a sequence of ``(start, stop)`` ranges.

    Returns:
      ``G + 1`` tuples of merged ranges: entry ``i`` (0-based) is ``base ∪ groups[:i]``, where
      ``base`` is every index not in any group.

    Raises:
      ValueError: a range leaves the observation, two groups overlap, or ``base`` is empty.
    """
    owner = [-1] * obs_size
    for g, ranges in enumerate(groups):
        for a, b in ranges:
            if b > obs_size:
                raise ValueError(f"group {g} range [{a}, {b}) exceeds obs size {obs_size}")
            for j in range(a, b):
                if owner[j] not in (-1, g):
                    raise ValueError(f"groups {owner[j]} and {g} overlap at index {j}")
                owner[j] = g
    base = merge_ranges([(j, j + 1) for j in range(obs_size) if owner[j] == -1])
    if not base:
        raise ValueError("the condition groups cover the whole observation: no base left")
    out = []
    for i in range(len(groups) + 1):
        extra = [r for ranges in groups[:i] for r in ranges]
        out.append(merge_ranges([*base, *extra]))
    return tuple(out)


def gather_ranges(x: jax.Array, ranges: Sequence[Slice]) -> jax.Array:
    """``(..., D) -> (..., Σ (stop − start))``: concatenate ``x[..., start:stop]`` in order."""
    return jnp.concatenate([x[..., a:b] for a, b in ranges], axis=-1)


def delta_fuse(expert_actions: jax.Array, weights: jax.Array) -> jax.Array:
    """ΔMoE fusion ``w_1·a_1 + Σ_{i≥2} w_i·(a_i − a_{i−1})``.

    Args:
      expert_actions: (..., n, A) outputs of the nested experts, least conditioned first.
      weights: (..., n) fusion weights (broadcast against the leading axes).

    Returns:
      (..., A) fused action.
    """
    first = expert_actions[..., :1, :]
    deltas = jnp.concatenate([first, jnp.diff(expert_actions, axis=-2)], axis=-2)
    return jnp.sum(weights[..., None] * deltas, axis=-2)


class MoE(nn.Module):
    """Dense softmax mixture: ``obs (..., D) -> (mean (..., A), gate_probs (..., n))``.

    The experts are one vmapped MLP (parameters stacked on a leading expert axis), so they run
    as batched matmuls. The gate is ``MLP(gate_hidden)`` over ``obs`` (linear when empty).
    """

    num_experts: int
    hidden: tuple[int, ...]
    out_size: int
    activation: str = "elu"
    init_scheme: InitScheme = "orthogonal"
    out_gain: float = 0.01
    layer_norm: bool = False
    gate_hidden: tuple[int, ...] = ()
    gate_gain: float = 1.0

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        experts = nn.vmap(
            MLP,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None,
            out_axes=-2,
            axis_size=self.num_experts,
        )
        actions = experts(
            hidden=self.hidden, out_size=self.out_size, activation=self.activation,
            init_scheme=self.init_scheme, out_gain=self.out_gain, layer_norm=self.layer_norm,
            name="experts",
        )(obs)  # (..., n, A)
        logits = MLP(
            self.gate_hidden, self.num_experts, self.activation, self.init_scheme, self.gate_gain,
            name="gate",
        )(obs)
        probs = jax.nn.softmax(logits, axis=-1)
        return jnp.einsum("...n,...na->...a", probs, actions), probs


class DeltaMoE(nn.Module):
    """Nested-condition ΔMoE: ``obs (..., D) -> (mean (..., A), fusion_weights (..., n))``.

    Attributes:
      groups: the ordered condition groups, each a tuple of ``(start, stop)`` ranges into the
        observation; ``n = len(groups) + 1`` experts. Everything outside the groups is base.
      hidden, out_size, activation, init_scheme, out_gain, layer_norm: per-expert MLP settings.
      gate_hidden: hidden widths of the fusion gate (linear when empty).
      fusion: ``"gate"`` (``w = 1 + tanh(gate(obs))``) or ``"constant"`` (``w = 1 + tanh(θ)``).
      gate_gain: gain of the gate's output layer (small: ``w`` starts near 1).
    """

    groups: tuple[tuple[Slice, ...], ...]
    hidden: tuple[int, ...]
    out_size: int
    activation: str = "elu"
    init_scheme: InitScheme = "orthogonal"
    out_gain: float = 0.01
    layer_norm: bool = False
    gate_hidden: tuple[int, ...] = ()
    fusion: Literal["gate", "constant"] = "gate"
    gate_gain: float = 0.01

    @property
    def num_experts(self) -> int:
        return len(self.groups) + 1

    def setup(self) -> None:
        self.experts = [
            MLP(self.hidden, self.out_size, self.activation, self.init_scheme, self.out_gain,
                self.layer_norm)
            for _ in range(self.num_experts)
        ]
        if self.fusion == "gate":
            self.gate = MLP(self.gate_hidden, self.num_experts, self.activation, self.init_scheme,
                            self.gate_gain)
        elif self.fusion == "constant":
            self.fusion_logits = self.param("fusion_logits", nn.initializers.zeros,
                                            (self.num_experts,))
        else:
            raise ValueError(f"unknown fusion {self.fusion!r}; expected 'gate' or 'constant'")

    def expert_actions(self, obs: jax.Array) -> jax.Array:
        """(..., D) -> (..., n, A): every expert's output on its own slice of ``obs``."""
        ranges = expert_input_ranges(obs.shape[-1], self.groups)
        outs = [e(gather_ranges(obs, r)) for e, r in zip(self.experts, ranges, strict=True)]
        return jnp.stack(outs, axis=-2)

    def fusion_weights(self, obs: jax.Array) -> jax.Array:
        """(..., D) -> (..., n) weights in (0, 2)."""
        if self.fusion == "gate":
            return 1.0 + jnp.tanh(self.gate(obs))
        w = 1.0 + jnp.tanh(self.fusion_logits)
        return jnp.broadcast_to(w, (*obs.shape[:-1], self.num_experts))

    def __call__(
        self, obs: jax.Array, weights: jax.Array | None = None
    ) -> tuple[jax.Array, jax.Array]:
        """Fused action; ``weights`` (n,) or (..., n) overrides the learned fusion weights."""
        actions = self.expert_actions(obs)
        w = self.fusion_weights(obs)  # always built, so init creates the gate parameters
        if weights is not None:
            w = jnp.broadcast_to(jnp.asarray(weights, actions.dtype), w.shape)
        return delta_fuse(actions, w), w
