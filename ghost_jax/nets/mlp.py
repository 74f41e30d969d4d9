"""Multi-layer perceptron (flax.linen) and the small lookups it is built from.

Activations and initialisers are chosen by name so that a JSON network config can rebuild the
module exactly (see ``ghost_jax.nets.actor_critic.config_to_dict``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import flax.linen as nn
import jax

Activation = Callable[[jax.Array], jax.Array]
InitScheme = Literal["orthogonal", "lecun"]

ACTIVATIONS: dict[str, Activation] = {
    "elu": nn.elu,
    "relu": nn.relu,
    "swish": nn.swish,
    "silu": nn.silu,
    "tanh": nn.tanh,
    "gelu": nn.gelu,
}


def activation_fn(name: str) -> Activation:
    """The activation called ``name`` (one of ``ACTIVATIONS``)."""
    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; known: {sorted(ACTIVATIONS)}") from None


def kernel_init(scheme: InitScheme, gain: float) -> nn.initializers.Initializer:
    """A Dense kernel initialiser.

    Args:
      scheme: ``"orthogonal"`` (orthogonal matrix times ``gain``, the PPO convention) or
        ``"lecun"`` (variance scaling ``gain²/fan_in``, uniform; ``gain=1`` is LeCun uniform).
      gain: multiplicative gain of the weights.
    """
    if scheme == "orthogonal":
        return nn.initializers.orthogonal(gain)
    if scheme == "lecun":
        return nn.initializers.variance_scaling(gain**2, "fan_in", "uniform")
    raise ValueError(f"unknown init scheme {scheme!r}; expected 'orthogonal' or 'lecun'")


def hidden_gain(scheme: InitScheme) -> float:
    """Gain of hidden layers: √2 for orthogonal (ReLU-family convention), 1 for LeCun."""
    return math.sqrt(2.0) if scheme == "orthogonal" else 1.0


class MLP(nn.Module):
    """Dense stack: ``(..., D_in) -> (..., hidden[-1])`` or ``(..., out_size)``.

    Each hidden layer is Dense -> [LayerNorm] -> activation. When ``out_size`` is set a final
    Dense without activation (unless ``activate_final``) is appended, initialised with gain
    ``out_gain`` (0.01 for a policy head makes the initial policy near-zero-mean).

    Attributes:
      hidden: widths of the hidden layers, e.g. ``(512, 256, 128)``.
      out_size: width of the final linear layer, or None for no output layer.
      activation: activation name (see ``ACTIVATIONS``).
      init_scheme: kernel init scheme, ``"orthogonal"`` or ``"lecun"``; biases start at zero.
      out_gain: gain of the output layer kernel.
      layer_norm: insert LayerNorm before each hidden activation (off by default).
      activate_final: apply the activation after the output layer too.
    """

    hidden: tuple[int, ...]
    out_size: int | None = None
    activation: str = "elu"
    init_scheme: InitScheme = "orthogonal"
    out_gain: float = 1.0
    layer_norm: bool = False
    activate_final: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = activation_fn(self.activation)
        h_init = kernel_init(self.init_scheme, hidden_gain(self.init_scheme))
        for i, width in enumerate(self.hidden):
            x = nn.Dense(width, kernel_init=h_init, name=f"hidden_{i}")(x)
            if self.layer_norm:
                x = nn.LayerNorm(name=f"norm_{i}")(x)
            x = act(x)
        if self.out_size is not None:
            x = nn.Dense(self.out_size, kernel_init=kernel_init(self.init_scheme, self.out_gain),
                         name="out")(x)
            if self.activate_final:
                x = act(x)
        return x
