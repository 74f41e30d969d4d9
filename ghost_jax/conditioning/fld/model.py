"""Periodic autoencoder (PAE) and Fourier Latent Dynamics (FLD) in JAX (method card C).

A window of H frames of D standardised features, ``x (B, H, D)``, is encoded by 1-D
convolutions (kernel = H, stride 1, "same" zero padding) to C latent channels ``z (B, H, C)``.
Each channel is summarised by four periodic parameters (``fft_parameters``, ``phase``):

* frequency f = Σ_k ν_k P_k / Σ_k P_k in **Hz**, ν_k = k / (H·dt), P_k = |rfft(z)_k|² for
  k = 1 .. H//2 (DC left out). The reference code uses ν_k = k, which is Hz only because its
  window lasts ≈ 1 s (pitfall i); here any H and dt give Hz.
* amplitude a = 2·sqrt(Σ_k P_k) / H, offset b = Re(rfft(z)_0) / H;
* phase φ = atan2(s_y, s_x) / 2π ∈ (-0.5, 0.5], with (s_x, s_y) = a per-channel Linear(H → 2).

The decoder sees the parameterised latent ẑ(t) = a·sin(2π(f·t + φ)) + b on the window's time
grid t_j = (j - (H-1)/2)·dt (centred, so φ is the phase at the window's middle frame).

**Latent dynamics.** FLD keeps θ = (f, a, b) frozen and advances the phase, φ_i = φ + f·dt·i;
window i (frames i .. i+H-1 of a sequence of H + N - 1) is predicted as Dec(ẑ_i). The loss
(``fld_loss``) sums over i = 0 .. N-1 the per-window mean over batch and time of
Σ_d [w_d·(X̂_i - X_i)]², in de-standardised units; N = 1 is the PAE.

**Normalisation (pitfall ii).** The reference uses BatchNorm after every convolution and in the
phase head. Here the hidden convolutions use **LayerNorm** over channels at each frame instead
(per window: no batch statistics, so training and inference compute the same function, and a
single window can be encoded online). The latent convolution is followed by the ELU alone (a
LayerNorm across the C latent channels would tie their offsets and amplitudes together), and
the phase head has no norm (atan2 ignores the scale of (s_x, s_y); its bias does the
centring).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp


class PeriodicParams(NamedTuple):
    """Per-channel periodic parameters, each (..., C): frequency (Hz), amplitude, offset,
    phase (cycles, in (-0.5, 0.5])."""

    f: jax.Array
    a: jax.Array
    b: jax.Array
    phase: jax.Array


def time_grid(window: int, dt: float) -> jax.Array:
    """(H,) window times t_j = (j - (H-1)/2)·dt, s (centred on the middle frame)."""
    return (jnp.arange(window) - (window - 1) / 2) * dt


def fft_parameters(z: jax.Array, dt: float) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Frequency (Hz), amplitude and offset of each latent channel.

    Args:
      z: (..., H, C) latent curves over a window.
      dt: seconds per frame.

    Returns:
      ``(f, a, b)``, each (..., C).
    """
    window = z.shape[-2]
    spec = jnp.fft.rfft(jnp.swapaxes(z, -1, -2), axis=-1)  # (..., C, H//2 + 1)
    power = jnp.abs(spec[..., 1 : window // 2 + 1]) ** 2  # DC excluded
    freqs = jnp.arange(1, window // 2 + 1) / (window * dt)  # Hz (pitfall i)
    total = jnp.sum(power, axis=-1)
    f = jnp.sum(freqs * power, axis=-1) / jnp.maximum(total, 1e-12)
    a = 2.0 * jnp.sqrt(total) / window
    b = spec[..., 0].real / window
    return f, a, b


def periodic_latent(p: PeriodicParams, t: jax.Array) -> jax.Array:
    """ẑ(t) = a·sin(2π(f·t + φ)) + b: params (..., C), times (H,) -> (..., H, C)."""
    arg = p.f[..., None, :] * t[:, None] + p.phase[..., None, :]
    return p.a[..., None, :] * jnp.sin(2 * jnp.pi * arg) + p.b[..., None, :]


def advance(p: PeriodicParams, steps: jax.Array, dt: float) -> PeriodicParams:
    """The latent ``steps`` frames later: φ + f·dt·steps, θ = (f, a, b) frozen.

    ``steps`` (N,) gives params with a new leading axis, each (N, ..., C); phases unwrapped
    (sin/cos of 2πφ are what consumers read, pitfall iv).
    """
    steps = jnp.asarray(steps, p.f.dtype).reshape((-1,) + (1,) * p.f.ndim)
    phase = p.phase + p.f * dt * steps
    shape = phase.shape
    return PeriodicParams(*(jnp.broadcast_to(x, shape) for x in (p.f, p.a, p.b)), phase)


def wrap_phase(phase: jax.Array) -> jax.Array:
    """Phase in [-0.5, 0.5) cycles."""
    return phase - jnp.floor(phase + 0.5)


class _ConvStack(nn.Module):
    """Convolutions with kernel = window and "same" padding, LayerNorm + ELU between."""

    widths: tuple[int, ...]
    window: int
    last_activation: bool

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for i, width in enumerate(self.widths):
            x = nn.Conv(width, kernel_size=(self.window,), padding="SAME")(x)
            last = i == len(self.widths) - 1
            if not last:
                x = nn.elu(nn.LayerNorm()(x))
            elif self.last_activation:
                x = nn.elu(x)
        return x


class _Net(nn.Module):
    """Encoder, phase head and decoder of the PAE (see the module docstring)."""

    num_features: int
    window: int
    channels: int
    hidden: tuple[int, ...]

    def setup(self) -> None:
        self.encoder = _ConvStack((*self.hidden, self.channels), self.window, True)
        self.decoder = _ConvStack((*self.hidden[::-1], self.num_features), self.window, False)
        init = nn.initializers.lecun_normal(in_axis=-2, out_axis=-1)
        self.phase_w = self.param("phase_w", lambda k: init(k, (self.channels, self.window, 2)))
        self.phase_b = self.param("phase_b", nn.initializers.zeros, (self.channels, 2))

    def encode(self, x: jax.Array) -> jax.Array:
        return self.encoder(x)

    def phase_head(self, z: jax.Array) -> jax.Array:
        """(..., H, C) -> (..., C, 2): (s_x, s_y) per channel."""
        return jnp.einsum("...hc,chk->...ck", z, self.phase_w) + self.phase_b

    def decode(self, z: jax.Array) -> jax.Array:
        return self.decoder(z)

    def __call__(self, x: jax.Array) -> jax.Array:  # for init: touches every parameter
        z = self.encode(x)
        return self.decode(z) + self.phase_head(z).sum()


@dataclasses.dataclass(frozen=True)
class PAE:
    """The periodic autoencoder / FLD network (static settings; weights in a params dict).

    Attributes:
      num_features: D, per-frame features.
      window: H, frames per window (= every convolution's kernel).
      channels: C, latent channels (θ has 3C entries).
      hidden: widths of the hidden convolutions (the report: (64, 64)).
      dt: seconds per frame (the frequency unit is Hz through it).
    """

    num_features: int
    window: int = 31
    channels: int = 8
    hidden: tuple[int, ...] = (64, 64)
    dt: float = 0.02

    @property
    def _net(self) -> _Net:
        return _Net(self.num_features, self.window, self.channels, self.hidden)

    def init(self, key: jax.Array) -> dict:
        """Fresh network weights."""
        return self._net.init(key, jnp.zeros((1, self.window, self.num_features)))

    def latent(self, net: dict, x: jax.Array) -> jax.Array:
        """Standardised windows (..., H, D) -> latent curves (..., H, C)."""
        return self._net.apply(net, x, method=_Net.encode)

    def parameters(self, net: dict, x: jax.Array) -> PeriodicParams:
        """Standardised windows (..., H, D) -> periodic parameters, each (..., C)."""
        z = self.latent(net, x)
        f, a, b = fft_parameters(z, self.dt)
        s = self._net.apply(net, z, method=_Net.phase_head)
        return PeriodicParams(f, a, b, jnp.arctan2(s[..., 1], s[..., 0]) / (2 * jnp.pi))

    def decode(self, net: dict, p: PeriodicParams) -> jax.Array:
        """Periodic parameters (..., C) -> standardised windows (..., H, D)."""
        z = periodic_latent(p, time_grid(self.window, self.dt))
        return self._net.apply(net, z, method=_Net.decode)

    def propagate(self, net: dict, p: PeriodicParams, steps: jax.Array) -> jax.Array:
        """Decoded windows ``steps`` (N,) frames on: (N, ..., H, D), standardised."""
        return self.decode(net, advance(p, steps, self.dt))


def fld_loss(model: PAE, net: dict, sequences: jax.Array, std: jax.Array, weights: jax.Array,
             horizon: int, noise: jax.Array | None = None, offsets: jax.Array | None = None
             ) -> jax.Array:
    """The N-step propagation loss on standardised sequences (B, H + N - 1, D).

    L = Σ_{i<N} mean_{batch, time} Σ_d [w_d (X̂_i - X_i)]², with X_i = frames i .. i+H-1 and
    X̂_i the decoded latent of the first window advanced by i frames; errors in feature units
    (de-standardised by ``std``: the mean cancels in a difference).

    Args:
      sequences: (B, H + N - 1, D) standardised.
      std: (D,) the standardisation's std.
      weights: (D,) per-feature weights w_d.
      horizon: N (1: the PAE loss).
      noise: (B, H, D) added to the encoder's input window only (None: none).
      offsets: (k,) distinct window offsets i to evaluate (None: all N); the sum over them is
        scaled by N / k, an unbiased estimate of L when they are drawn uniformly without
        replacement (k decodings instead of N: what makes N = 50 trainable on a CPU).
    """
    window = model.window
    if sequences.shape[-2] != window + horizon - 1:
        raise ValueError(f"sequences have {sequences.shape[-2]} frames, H + N - 1 = "
                         f"{window + horizon - 1}")
    offsets = jnp.arange(horizon) if offsets is None else offsets
    x0 = sequences[:, :window]
    p = model.parameters(net, x0 if noise is None else x0 + noise)
    pred = model.propagate(net, p, offsets)  # (k, B, H, D)
    idx = offsets[:, None] + jnp.arange(window)[None, :]  # (k, H)
    target = jnp.moveaxis(sequences[:, idx], 1, 0)  # (k, B, H, D)
    err = (pred - target) * std * weights
    per_window = jnp.mean(jnp.sum(err**2, axis=-1), axis=(1, 2))  # (k,)
    return jnp.sum(per_window) * (horizon / offsets.shape[0])
