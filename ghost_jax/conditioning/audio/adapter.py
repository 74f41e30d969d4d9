"""The audio adapter: a temporal transformer from audio features to the motion-latent space.

``AudioAdapter`` implements ``conditioning.Encoder``: audio features of a clip ``(T, F)`` at the
control rate (``features.py``) become one motion-space latent per control step ``(T, L)``. It
is trained against a frozen motion autoencoder's latents (``motion_ae.py``) with a symmetric
InfoNCE over window-level embeddings (RoboPerform's audio -> motion-latent alignment):

* **Window embedding** (``window_embedding``): the W per-step latents of a window (2-5 s) are
  average-pooled over bins of ``pool_frames`` steps, optionally centred on the window's mean
  (``center``: what is left is how the latents move inside the window, which is what beats can
  tell; the average pose cannot be heard), flattened and L2-normalised. The same function
  embeds the audio adapter's outputs and the motion latents.
* **InfoNCE** (``info_nce``): with u_i, m_i the audio and motion embeddings of window i of a
  batch and s_ij = u_i·m_j / τ (τ = 0.1), L = ½ [ -1/B Σ_i log softmax_j(s_ij)_i
  - 1/B Σ_j log softmax_i(s_ij)_j ]. **Same-clip mask**: a pair (i, j), i ≠ j, whose windows
  come from the same clip is left out of both softmaxes (its logit is -∞): it is neither a
  positive (only the diagonal is) nor a negative (windows of one clip share its music, tempo
  and style, and may overlap, so pushing them apart would fight the positives).

The transformer: a linear stem on standardised features plus sinusoidal positions, ``layers``
pre-LayerNorm blocks (multi-head self-attention, GELU MLP) and a LayerNorm + linear head to L.
Attention spans ``chunk`` frames: ``encode`` cuts a long clip into chunks of that length
(the windows it is trained on fit in one chunk).
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from ghost_jax.conditioning.motion_ae import FeatureStats

MASKED = -1e9  # the logit of a pair the same-clip mask leaves out


def sinusoidal_positions(length: int, dim: int) -> jax.Array:
    """(length, dim) transformer positional encoding (sin on even, cos on odd channels)."""
    pos = np.arange(length)[:, None]
    freq = np.exp(-np.log(10000.0) * np.arange(0, dim, 2) / dim)[None]
    out = np.zeros((length, dim), np.float32)
    out[:, 0::2] = np.sin(pos * freq)
    out[:, 1::2] = np.cos(pos * freq)[:, : dim // 2]
    return jnp.asarray(out)


class _Block(nn.Module):
    heads: int
    mlp_ratio: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        width = x.shape[-1]
        h = nn.LayerNorm()(x)
        x = x + nn.MultiHeadDotProductAttention(num_heads=self.heads, qkv_features=width)(h, h)
        h = nn.LayerNorm()(x)
        h = nn.Dense(self.mlp_ratio * width)(h)
        return x + nn.Dense(width)(nn.gelu(h))


class _Transformer(nn.Module):
    width: int
    layers: int
    heads: int
    mlp_ratio: int
    out_size: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        """(..., T, F) -> (..., T, out_size)."""
        h = nn.Dense(self.width)(x) + sinusoidal_positions(x.shape[-2], self.width)
        for _ in range(self.layers):
            h = _Block(self.heads, self.mlp_ratio)(h)
        return nn.Dense(self.out_size)(nn.LayerNorm()(h))


@struct.dataclass
class AdapterParams:
    """Transformer weights and the audio feature stats (each (F,))."""

    net: dict
    stats: FeatureStats


@dataclasses.dataclass(frozen=True)
class AudioAdapter:
    """Audio features (T, F) -> motion-space latents (T, L); implements ``conditioning.Encoder``.

    Attributes:
      num_features: F (``AudioFeatureConfig.num_features``).
      latent_dim: L, the motion latent run's width.
      width, layers, heads, mlp_ratio: the transformer (6 layers by default).
      chunk: frames one attention span covers (``encode`` cuts clips into such chunks).
      name: identifier for configs and logs.
    """

    num_features: int
    latent_dim: int = 64
    width: int = 128
    layers: int = 6
    heads: int = 4
    mlp_ratio: int = 2
    chunk: int = 250
    name: str = "audio_adapter"

    @property
    def _net(self) -> _Transformer:
        return _Transformer(self.width, self.layers, self.heads, self.mlp_ratio,
                            self.latent_dim)

    def init(self, key: jax.Array) -> AdapterParams:
        """Fresh weights with identity stats."""
        net = self._net.init(key, jnp.zeros((1, 8, self.num_features)))
        identity = FeatureStats(mean=jnp.zeros(self.num_features),
                                std=jnp.ones(self.num_features))
        return AdapterParams(net=net, stats=identity)

    def apply_windows(self, params: AdapterParams, x: jax.Array) -> jax.Array:
        """Raw feature windows (..., W, F) -> latents (..., W, L), attention within each."""
        return self._net.apply(params.net, params.stats.standardize(x))

    def encode(self, params: AdapterParams, x: jax.Array) -> jax.Array:
        """One clip's features (T, F) -> (T, L), in chunks of ``chunk`` frames."""
        t = x.shape[0]
        n = -(-t // self.chunk)
        padded = jnp.concatenate([x, jnp.repeat(x[-1:], n * self.chunk - t, axis=0)])
        z = self.apply_windows(params, padded.reshape(n, self.chunk, -1))
        return z.reshape(n * self.chunk, -1)[:t]


def window_embedding(z: jax.Array, pool_frames: int, center: bool) -> jax.Array:
    """Latent windows (..., W, L) -> unit embeddings (..., (W // pool_frames) * L).

    Bins of ``pool_frames`` steps are averaged (a trailing partial bin is dropped); ``center``
    subtracts the mean over the window's bins first (needs at least two bins).
    """
    w, dim = z.shape[-2], z.shape[-1]
    bins = w // pool_frames
    if bins < 1 or (center and bins < 2):
        raise ValueError(f"a window of {w} steps makes {bins} bins of {pool_frames}; need "
                         f"{'2' if center else '1'} or more")
    z = z[..., : bins * pool_frames, :].reshape(*z.shape[:-2], bins, pool_frames, dim).mean(-2)
    if center:
        z = z - z.mean(-2, keepdims=True)
    flat = z.reshape(*z.shape[:-2], bins * dim)
    return flat / jnp.maximum(jnp.linalg.norm(flat, axis=-1, keepdims=True), 1e-8)


def same_clip_mask(clip: jax.Array) -> jax.Array:
    """(B, B) bool: True where i ≠ j come from the same clip (left out of the InfoNCE)."""
    same = clip[:, None] == clip[None, :]
    return same & ~jnp.eye(clip.shape[0], dtype=bool)


def info_nce(u: jax.Array, m: jax.Array, clip: jax.Array, temperature: float = 0.1
             ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Symmetric InfoNCE of unit embeddings ``u, m (B, D)`` with the same-clip mask.

    Args:
      u: audio embeddings; row i pairs with row i of ``m``.
      m: motion embeddings.
      clip: (B,) int clip id of each window.
      temperature: τ.

    Returns ``(loss, {"audio_to_motion", "motion_to_audio", "accuracy"})``; accuracy is the
    fraction of rows whose positive has the largest (unmasked) logit.
    """
    logits = jnp.where(same_clip_mask(clip), MASKED, u @ m.T / temperature)
    diag = jnp.arange(u.shape[0])
    a2m = -jnp.mean(jax.nn.log_softmax(logits, axis=1)[diag, diag])
    m2a = -jnp.mean(jax.nn.log_softmax(logits, axis=0)[diag, diag])
    acc = jnp.mean(jnp.argmax(logits, axis=1) == diag)
    return 0.5 * (a2m + m2a), {"audio_to_motion": a2m, "motion_to_audio": m2a, "accuracy": acc}


def retrieval_recall(queries: np.ndarray, gallery: np.ndarray, targets: np.ndarray,
                     ks: tuple[int, ...] = (1, 5, 10)) -> dict[str, float]:
    """Audio -> motion R@k: the fraction of queries whose target is among the k most similar.

    Args:
      queries: (Q, D) unit audio embeddings.
      gallery: (G, D) unit motion embeddings.
      targets: (Q,) index into ``gallery`` of each query's own motion window.
      ks: the k of each R@k.

    Returns ``{"R@k": ..., "chance@k": min(k, G) / G, "median_rank": ...}`` (ranks from 1; a
    tie counts against the query).
    """
    sims = np.asarray(queries, np.float64) @ np.asarray(gallery, np.float64).T  # (Q, G)
    own = sims[np.arange(len(targets)), targets]
    rank = np.sum(sims >= own[:, None], axis=1)  # items at least as similar, itself included
    g = gallery.shape[0]
    out: dict[str, float] = {}
    for k in ks:
        out[f"R@{k}"] = float(np.mean(rank <= k))
        out[f"chance@{k}"] = min(k, g) / g
    out["median_rank"] = float(np.median(rank))
    return out
