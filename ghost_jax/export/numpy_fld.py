"""NumPy-only FLD encoder of an exported FLD-conditioned student; no JAX in this module.

The math mirrors ``ghost_jax.conditioning.fld`` (H window, D features, C channels):

* ``Conv`` (flax, kernel = H, stride 1, "SAME"): cross-correlation of the zero-padded window,
  (H - 1) // 2 frames before and H // 2 after; hidden convolutions are followed by LayerNorm
  (ε = 1e-6, over channels at each frame) and ELU, the latent convolution by ELU alone, the
  decoder's last by nothing;
* periodic parameters: rfft of each latent channel, f = Σ ν_k P_k / Σ P_k (Hz, DC left out),
  a = 2 sqrt(Σ P_k) / H, b = Re(rfft_0) / H, phase = atan2 of the per-channel Linear(H -> 2)
  over 2π, moved from the window's middle frame to its first (φ - f·dt·(H - 1)/2);
* latent: [sin 2πφ | cos 2πφ | (θ - mean) / std], θ = (f, a, b);
* the online fallback (``fallback_steps`` k > 0): a step keeps the previous θ and advances its
  phase by f·dt when the k-step dynamics error of its H + k - 1 frames is not below the
  threshold (a clip's first step always takes its window).

Parameters arrive flat (``"net/params/encoder/Conv_0/kernel"``, ``"stats/mean"``,
``"theta/std"``, ...), as ``student_file`` stores them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ghost_jax.export.numpy_policy import ACTIVATIONS, _layer_norm, unflatten

Array = np.ndarray
_ELU = ACTIVATIONS["elu"]


def conv_same(x: Array, kernel: Array, bias: Array) -> Array:
    """flax ``Conv(padding="SAME")``, stride 1: (..., T, D_in) -> (..., T, D_out)."""
    k = kernel.shape[0]
    lo = (k - 1) // 2
    pad = [(0, 0)] * (x.ndim - 2) + [(lo, k - 1 - lo), (0, 0)]
    xp = np.pad(x, pad)
    t = x.shape[-2]
    return sum(xp[..., i : i + t, :] @ kernel[i] for i in range(k)) + bias


def conv_stack(p: Mapping[str, Any], x: Array, layers: int, last_activation: bool) -> Array:
    """``fld.model._ConvStack`` of ``layers`` convolutions."""
    for i in range(layers):
        x = conv_same(x, p[f"Conv_{i}"]["kernel"], p[f"Conv_{i}"]["bias"])
        if i < layers - 1:
            x = _ELU(_layer_norm(x, p[f"LayerNorm_{i}"]))
        elif last_activation:
            x = _ELU(x)
    return x


class NumpyFLD:
    """The FLD encoder of a student file: ``meta`` (its ``encoder`` section) and flat params."""

    def __init__(self, meta: Mapping[str, Any], flat: Mapping[str, Array]) -> None:
        self.window, self.channels = int(meta["window"]), int(meta["channels"])
        self.layers = len(meta["hidden"]) + 1
        self.dt = float(meta["dt"])
        self.fallback_steps = int(meta["fallback_steps"])
        self.threshold = float(meta["fallback_threshold"])
        self.net = unflatten(flat, "net")["params"]
        self.mean, self.std = flat["stats/mean"], flat["stats/std"]
        self.theta_mean, self.theta_std = flat["theta/mean"], flat["theta/std"]

    def centred(self, x: Array) -> tuple[Array, Array, Array, Array]:
        """Standardised windows (..., H, D) -> (f, a, b, φ at the middle frame), each (..., C)."""
        z = conv_stack(self.net["encoder"], x, self.layers, True)
        h = self.window
        spec = np.fft.rfft(np.swapaxes(z, -1, -2), axis=-1)
        power = np.abs(spec[..., 1 : h // 2 + 1]) ** 2
        total = power.sum(-1)
        f = (np.arange(1, h // 2 + 1) / (h * self.dt) * power).sum(-1) / np.maximum(total, 1e-12)
        s = np.einsum("...hc,chk->...ck", z, self.net["phase_w"]) + self.net["phase_b"]
        return (f, 2.0 * np.sqrt(total) / h, spec[..., 0].real / h,
                np.arctan2(s[..., 1], s[..., 0]) / (2 * np.pi))

    def parameters(self, windows: Array) -> tuple[Array, Array, Array, Array]:
        """Raw windows (..., H, D) -> (f, a, b, φ at the window's first frame)."""
        f, a, b, phase = self.centred((np.asarray(windows, np.float32) - self.mean) / self.std)
        return f, a, b, phase - f * self.dt * (self.window - 1) / 2

    def latent(self, f: Array, a: Array, b: Array, phase: Array) -> Array:
        """(..., 5C) policy latent of periodic parameters."""
        theta = np.concatenate([f, a, b], axis=-1)
        arg = 2 * np.pi * phase
        return np.concatenate([np.sin(arg), np.cos(arg),
                               (theta - self.theta_mean) / self.theta_std], axis=-1)

    def dynamics_error(self, sequences: Array) -> Array:
        """(...,) k-step dynamics error of raw sequences (..., H + k - 1, D)."""
        k, h = self.fallback_steps, self.window
        x = (np.asarray(sequences, np.float32) - self.mean) / self.std
        f, a, b, phase = self.centred(x[..., :h, :])
        t = (np.arange(h) - (h - 1) / 2) * self.dt  # the window's centred time grid (H,)
        ahead = t[:, None] + self.dt * np.arange(k)[:, None, None]  # (k, H, 1): φ + f·dt·i
        z = (a[..., None, None, :] * np.sin(2 * np.pi * (f[..., None, None, :] * ahead
                                                          + phase[..., None, None, :]))
             + b[..., None, None, :])  # (..., k, H, C)
        pred = conv_stack(self.net["decoder"], z, self.layers, False)  # (..., k, H, D)
        idx = np.arange(k)[:, None] + np.arange(h)[None, :]
        return ((pred - x[..., idx, :]) ** 2).mean(axis=(-3, -2, -1))

    def library_latents(self, features: Array, starts: Array, lengths: Array) -> Array:
        """(N, 5C) latents of every frame of a library's FLD features (N, D), clip by clip
        (windows edge-repeated at a clip's end), with the fallback where k > 0."""
        h, k = self.window, self.fallback_steps
        span = h + max(k, 1) - 1
        idx = np.concatenate([s + np.minimum(np.arange(n)[:, None] + np.arange(span), n - 1)
                              for s, n in zip(starts, lengths, strict=True)])
        seqs = np.asarray(features, np.float32)[idx]
        f, a, b, phase = self.parameters(seqs[:, :h])
        if k > 0:
            first = np.zeros(len(idx), bool)
            first[np.concatenate([[0], np.cumsum(lengths)[:-1]])] = True
            ok = (self.dynamics_error(seqs) < self.threshold) | first
            for i in np.flatnonzero(~ok):  # in time order: a kept θ may be kept again
                f[i], a[i], b[i] = f[i - 1], a[i - 1], b[i - 1]
                phase[i] = phase[i - 1] + f[i - 1] * self.dt
        return self.latent(f, a, b, phase)
