"""The diffusion student's denoiser: an MLP with adaptive LayerNorm (DiT-style) conditioning.

``AdaLNDenoiser`` predicts the clean action x0 from a noisy action x_t, the timestep t and a
condition vector:

    x = Linear(x_t);   y = TimestepEmbed(t) + Linear(cond)
    per block i:  y_i = y + α·Linear_i(style)          (only when a style input is given)
                  (shift, scale, gate) = Linear(SiLU(y_i))
                  x ← x + gate · MLP(LN(x)·(1 + scale) + shift)
    out = Linear(LN(x)·(1 + scale_f) + shift_f),   (shift_f, scale_f) = Linear(SiLU(y))

Every modulation layer and the output layer start at zero, so the untrained model outputs 0
and each block starts as the identity; the other Dense layers use Xavier-uniform. LayerNorms
have no affine parameters (the modulation supplies them). ``DiffusionStudent`` puts the
RoboGhost condition in front: cond = concat(LatentMLP(motion latent), proprio history); with a
style input (RoboPerform's content + style student) the content is that latent and the style
latent is added to every block's y with strength α.
"""

from __future__ import annotations

import math

import flax.linen as nn
import jax
import jax.numpy as jnp

from ghost_jax.nets.mlp import MLP

_XAVIER = nn.initializers.xavier_uniform()
_ZEROS = nn.initializers.zeros_init()


def timestep_embedding(t: jax.Array, dim: int = 256, max_period: float = 10000.0) -> jax.Array:
    """Sinusoidal features of timesteps ``t (...)``: (..., dim) = [cos(t·f_k), sin(t·f_k)].

    Frequencies f_k = max_period^(−k/(dim/2)), k = 0..dim/2−1; ``dim`` must be even.
    """
    half = dim // 2
    freqs = jnp.exp(-math.log(max_period) * jnp.arange(half, dtype=jnp.float32) / half)
    args = jnp.asarray(t, jnp.float32)[..., None] * freqs
    return jnp.concatenate([jnp.cos(args), jnp.sin(args)], axis=-1)


def _modulate(x: jax.Array, shift: jax.Array, scale: jax.Array) -> jax.Array:
    return x * (1.0 + scale) + shift


def _layer_norm(name: str) -> nn.LayerNorm:
    return nn.LayerNorm(epsilon=1e-6, use_bias=False, use_scale=False, name=name)


class TimestepEmbed(nn.Module):
    """Timesteps (...) -> (..., width): sinusoidal ``freq_dim`` features -> Dense, SiLU, Dense."""

    width: int
    freq_dim: int = 256

    @nn.compact
    def __call__(self, t: jax.Array) -> jax.Array:
        h = nn.Dense(self.width, kernel_init=_XAVIER, name="fc_0")(
            timestep_embedding(t, self.freq_dim))
        return nn.Dense(self.width, kernel_init=_XAVIER, name="fc_1")(nn.silu(h))


class AdaLNBlock(nn.Module):
    """Residual block ``x (..., W), y (..., W) -> (..., W)`` gated by a zero-init modulation."""

    width: int

    @nn.compact
    def __call__(self, x: jax.Array, y: jax.Array) -> jax.Array:
        mod = nn.Dense(3 * self.width, kernel_init=_ZEROS, name="adaln")(nn.silu(y))
        shift, scale, gate = jnp.split(mod, 3, axis=-1)
        h = _modulate(_layer_norm("norm")(x), shift, scale)
        h = nn.Dense(self.width, kernel_init=_XAVIER, name="fc_0")(h)
        h = nn.Dense(self.width, kernel_init=_XAVIER, name="fc_1")(nn.silu(h))
        return x + gate * h


class FinalLayer(nn.Module):
    """``x (..., W), y (..., W) -> (..., out_dim)``: adaLN then a zero-init Dense."""

    out_dim: int

    @nn.compact
    def __call__(self, x: jax.Array, y: jax.Array) -> jax.Array:
        mod = nn.Dense(2 * x.shape[-1], kernel_init=_ZEROS, name="adaln")(nn.silu(y))
        shift, scale = jnp.split(mod, 2, axis=-1)
        h = _modulate(_layer_norm("norm")(x), shift, scale)
        return nn.Dense(self.out_dim, kernel_init=_ZEROS, name="out")(h)


class AdaLNDenoiser(nn.Module):
    """x0-predicting denoiser (RoboGhost's ``SimpleMLPAdaLN``).

    Attributes:
      action_dim: A, width of x_t and of the output.
      width: hidden width W.
      depth: number of residual blocks.
      freq_dim: sinusoidal timestep features.
      style_strength: default α of the layer-wise style injection (RoboPerform); a call's
        ``alpha`` overrides it (traced: one compile serves every α). Style layers exist only
        when the module is initialised with a ``style`` input. α = 0 leaves every block's y
        as the content-only denoiser's, so the output equals that of the same parameters
        without the style layers.
    """

    action_dim: int
    width: int = 256
    depth: int = 4
    freq_dim: int = 256
    style_strength: float = 1.0

    @nn.compact
    def __call__(
        self, x_t: jax.Array, t: jax.Array, cond: jax.Array, style: jax.Array | None = None,
        alpha: jax.Array | float | None = None,
    ) -> jax.Array:
        """x_t (..., A), int timesteps t (...), cond (..., C), style (..., S), α (scalar or
        (...)) -> x0_hat (..., A)."""
        alpha = self.style_strength if alpha is None else jnp.asarray(alpha)[..., None]
        x = nn.Dense(self.width, kernel_init=_XAVIER, name="in_proj")(x_t)
        y = (TimestepEmbed(self.width, self.freq_dim, name="t_embed")(t)
             + nn.Dense(self.width, kernel_init=_XAVIER, name="cond_proj")(cond))
        for i in range(self.depth):
            y_i = y
            if style is not None:
                y_i = y + alpha * nn.Dense(
                    self.width, kernel_init=_XAVIER, name=f"style_{i}")(style)
            x = AdaLNBlock(self.width, name=f"block_{i}")(x, y_i)
        return FinalLayer(self.action_dim, name="final")(x, y)


class LatentMLP(nn.Module):
    """Motion latent (..., L) -> (..., out): Dense(hidden), ELU, Dense(out) (64 -> 128 -> 64)."""

    hidden: int = 128
    out: int = 64

    @nn.compact
    def __call__(self, latent: jax.Array) -> jax.Array:
        return MLP((self.hidden,), out_size=self.out, activation="elu", init_scheme="lecun",
                   name="mlp")(latent)


def student_condition(latent_embed: jax.Array, proprio: jax.Array) -> jax.Array:
    """cond (..., out + P) = concat(LatentMLP output (..., out), proprio history (..., P))."""
    return jnp.concatenate([latent_embed, proprio], axis=-1)


class DiffusionStudent(nn.Module):
    """The RoboGhost student: ``AdaLNDenoiser`` on concat(LatentMLP(latent), proprio).

    Attributes:
      action_dim: A.
      width, depth, style_strength: passed to ``AdaLNDenoiser``.
      latent_hidden, latent_out: ``LatentMLP`` widths.
    """

    action_dim: int
    width: int = 256
    depth: int = 4
    style_strength: float = 1.0
    latent_hidden: int = 128
    latent_out: int = 64

    @nn.compact
    def __call__(
        self, x_t: jax.Array, t: jax.Array, latent: jax.Array, proprio: jax.Array,
        style: jax.Array | None = None, alpha: jax.Array | float | None = None,
    ) -> jax.Array:
        """x_t (..., A), t (...), latent (..., L), proprio (..., P), style (..., S), α -> (..., A).

        ``latent`` is the content condition (text or motion latent); ``style`` (the audio
        latent, RoboPerform) is injected in every block with strength α."""
        embed = LatentMLP(self.latent_hidden, self.latent_out, name="latent_mlp")(latent)
        denoiser = AdaLNDenoiser(self.action_dim, self.width, self.depth,
                                 style_strength=self.style_strength, name="denoiser")
        return denoiser(x_t, t, student_condition(embed, proprio), style, alpha)
