"""NumPy-only inference of an exported actor (MLP, dense MoE or ΔMoE); no JAX in this module.

The math mirrors ``ghost_jax.nets`` layer by layer:

* ``Dense``: ``x @ kernel + bias``; hidden layers are Dense -> [LayerNorm] -> activation, the
  ``out`` layer is linear (``ghost_jax.nets.mlp.MLP``);
* ``LayerNorm``: flax defaults, ε = 1e-6, biased variance, then ``scale`` and ``bias``;
* ``MoE``: experts' parameters are stacked on a leading axis (``nn.vmap``), every expert sees the
  whole observation, ``a = Σ_i softmax(gate(obs))_i · e_i(obs)``; the gate is an MLP without
  LayerNorm;
* ``ΔMoE``: expert ``i`` sees ``base ∪ groups[:i]`` gathered in sorted index order
  (``ghost_jax.nets.moe.expert_input_ranges``), ``a = w_1·a_1 + Σ_{i≥2} w_i·(a_i − a_{i−1})`` with
  ``w = 1 + tanh(gate(obs))`` or ``w = 1 + tanh(fusion_logits)``.

Parameters arrive flat, keyed like ``"actor/hidden_0/kernel"`` (see ``policy_file``). Observations
are raw: the policy normalises them with the stored mean/std first, as the teacher does.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

Array = np.ndarray
LAYER_NORM_EPS = 1e-6  # flax.linen.LayerNorm default


def _elu(x: Array) -> Array:
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))


def _swish(x: Array) -> Array:
    return x * (0.5 * (1.0 + np.tanh(0.5 * x)))  # x · sigmoid(x), overflow-free


def _gelu(x: Array) -> Array:
    """flax/jax ``gelu`` default (``approximate=True``): the tanh form."""
    return 0.5 * x * (1.0 + np.tanh(np.sqrt(2.0 / np.pi) * (x + 0.044715 * x**3)))


ACTIVATIONS: dict[str, Callable[[Array], Array]] = {
    "elu": _elu,
    "relu": lambda x: np.maximum(x, 0.0),
    "swish": _swish,
    "silu": _swish,
    "tanh": np.tanh,
    "gelu": _gelu,
}


def unflatten(flat: Mapping[str, Array], prefix: str = "actor") -> dict[str, Any]:
    """``{"actor/a/b": x}`` -> ``{"a": {"b": x}}`` for the keys under ``prefix``."""
    tree: dict[str, Any] = {}
    lead = prefix + "/"
    for key, value in flat.items():
        if not key.startswith(lead):
            continue
        node = tree
        *parents, leaf = key[len(lead):].split("/")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return tree


def _merge(ranges: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    merged: list[list[int]] = []
    for a, b in sorted(ranges):
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged]


def expert_input_ranges(obs_size: int, groups: Sequence[Sequence[Sequence[int]]]
                        ) -> list[list[tuple[int, int]]]:
    """ΔMoE input ranges per expert, as ``ghost_jax.nets.moe.expert_input_ranges``."""
    owner = np.full(obs_size, -1)
    for g, ranges in enumerate(groups):
        for a, b in ranges:
            if b > obs_size or np.any((owner[a:b] != -1) & (owner[a:b] != g)):
                raise ValueError(f"condition group {g} range [{a}, {b}) is invalid for obs size "
                                 f"{obs_size}")
            owner[a:b] = g
    base = _merge([(int(j), int(j) + 1) for j in np.flatnonzero(owner == -1)])
    if not base:
        raise ValueError("the condition groups cover the whole observation: no base left")
    out = []
    for i in range(len(groups) + 1):
        extra = [(int(a), int(b)) for ranges in groups[:i] for a, b in ranges]
        out.append(_merge([*base, *extra]))
    return out


def _layer_norm(x: Array, p: Mapping[str, Array]) -> Array:
    mean = x.mean(axis=-1, keepdims=True)
    var = np.maximum((x * x).mean(axis=-1, keepdims=True) - mean * mean, 0.0)
    return (x - mean) / np.sqrt(var + LAYER_NORM_EPS) * p["scale"] + p["bias"]


def mlp(p: Mapping[str, Any], x: Array, num_hidden: int, act: Callable[[Array], Array],
        layer_norm: bool) -> Array:
    """``ghost_jax.nets.mlp.MLP`` with an output layer: (..., D_in) -> (..., out)."""
    for i in range(num_hidden):
        layer = p[f"hidden_{i}"]
        x = x @ layer["kernel"] + layer["bias"]
        if layer_norm:
            x = _layer_norm(x, p[f"norm_{i}"])
        x = act(x)
    return x @ p["out"]["kernel"] + p["out"]["bias"]


def _softmax(x: Array) -> Array:
    e = np.exp(x - x.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def _index(tree: Any, i: int) -> Any:
    """Entry ``i`` of every array of a stacked (vmapped) parameter tree."""
    if isinstance(tree, Mapping):
        return {k: _index(v, i) for k, v in tree.items()}
    return tree[i]


class NumpyPolicy:
    """Deterministic actor: raw observation (..., obs_size) -> action mean (..., action_size).

    Args:
      network: ``ghost_jax.nets.config_to_dict`` of the actor-critic's ``NetworkConfig``.
      params: flat ``"actor/..."`` arrays (other prefixes are ignored).
      obs_mean, obs_std: (obs_size,) normaliser; the policy sees ``(obs - mean) / std``.
      dtype: compute dtype (float32 matches the JAX teacher).
    """

    def __init__(self, network: Mapping[str, Any], params: Mapping[str, Array],
                 obs_mean: Array, obs_std: Array, dtype: type = np.float32) -> None:
        self.kind = str(network["kind"])
        if self.kind not in ("mlp", "moe", "dmoe"):
            raise ValueError(f"unknown actor kind {self.kind!r}")
        act = str(network["activation"])
        if act not in ACTIVATIONS:
            raise ValueError(f"unknown activation {act!r}; known: {sorted(ACTIVATIONS)}")
        self.act = ACTIVATIONS[act]
        self.dtype = dtype
        self.num_hidden = len(network["actor_hidden"])
        self.num_gate_hidden = len(network.get("gate_hidden", ()))
        self.layer_norm = bool(network.get("layer_norm", False))
        self.fusion = str(network.get("dmoe_fusion", "gate"))
        self.params = unflatten({k: np.asarray(v, dtype) for k, v in params.items()})
        self.obs_mean = np.asarray(obs_mean, dtype)
        self.obs_std = np.asarray(obs_std, dtype)
        self.obs_size = int(self.obs_mean.shape[-1])
        self.ranges: list[list[tuple[int, int]]] = []
        if self.kind == "dmoe":
            groups = [g["slices"] for g in network["condition_groups"]]
            self.ranges = expert_input_ranges(self.obs_size, groups)
        self.num_experts = {"mlp": 1, "moe": int(network.get("num_experts", 1)),
                            "dmoe": len(self.ranges)}[self.kind]

    def normalize(self, obs: Array) -> Array:
        return (np.asarray(obs, self.dtype) - self.obs_mean) / self.obs_std

    def forward(self, obs: Array) -> tuple[Array, dict[str, Array]]:
        """Mean action and the actor's extras (``gate_probs`` or ``fusion_weights``)."""
        x = self.normalize(obs)
        p = self.params
        if x.shape[-1] != self.obs_size:
            raise ValueError(f"observation has {x.shape[-1]} entries, policy expects "
                             f"{self.obs_size}")
        if self.kind == "mlp":
            return mlp(p, x, self.num_hidden, self.act, self.layer_norm), {}
        if self.kind == "moe":
            experts = np.stack([
                mlp(_index(p["experts"], e), x, self.num_hidden, self.act, self.layer_norm)
                for e in range(self.num_experts)], axis=-2)  # (..., n, A)
            probs = _softmax(mlp(p["gate"], x, self.num_gate_hidden, self.act, False))
            return np.einsum("...n,...na->...a", probs, experts), {"gate_probs": probs}
        actions = np.stack([
            mlp(p[f"experts_{e}"], np.concatenate([x[..., a:b] for a, b in r], axis=-1),
                self.num_hidden, self.act, self.layer_norm)
            for e, r in enumerate(self.ranges)], axis=-2)  # (..., n, A)
        if self.fusion == "gate":
            w = 1.0 + np.tanh(mlp(p["gate"], x, self.num_gate_hidden, self.act, False))
        else:
            w = np.broadcast_to(1.0 + np.tanh(p["fusion_logits"]),
                                (*x.shape[:-1], self.num_experts))
        deltas = np.concatenate([actions[..., :1, :], np.diff(actions, axis=-2)], axis=-2)
        return np.sum(w[..., None] * deltas, axis=-2), {"fusion_weights": w}

    def __call__(self, obs: Array) -> Array:
        return self.forward(obs)[0]


__all__ = ["ACTIVATIONS", "NumpyPolicy", "expert_input_ranges", "mlp", "unflatten"]
