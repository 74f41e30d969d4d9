"""The text -> motion-latent denoiser: a small DiT over a fixed window of latents.

A sample is a window of T consecutive motion latents (T, L) at the control rate (50 Hz), the
latents of the motion VAE (``conditioning.motion_ae``), standardised per dimension. The model
predicts the clean window x0 from

* the noisy window x_t (T, L) and the diffusion timestep t;
* a known prefix: ``known`` (T, L) holds clean latents where ``mask`` (T,) is 1 (the first k
  frames, k = 0 for an unconditional start), zeros elsewhere. Training draws prefixes, so one
  model both starts a motion and continues one: long clips are generated in overlapping
  windows, and a second prompt continues from the end of the first (``sample.py``);
* the caption embedding e (D,) (unit norm, e.g. MiniLM's 384-d), replaced by a learned null
  embedding when dropped (classifier-free guidance).

Layout (P latents per token, N = T / P tokens)::

    tokens = Dense(patch(concat(x_t, known, mask)))  + sinusoidal position      (N, W)
    y      = TimestepEmbed(t) + MLP(LN(e or null))                              (W,)
    per block: (shift, scale, gate) x 2 = Dense_0(SiLU(y))
               h ← h + gate_a · SelfAttention(LN(h)·(1 + scale_a) + shift_a)
               h ← h + gate_m · MLP(LN(h)·(1 + scale_m) + shift_m)
    x0_hat = ConvT_0(LN(h)·(1 + scale_f) + shift_f)                             (T, L)

Modulation and output layers start at zero (adaLN-Zero), so the untrained model predicts 0
(the standardised mean) and each block starts as the identity. The output is a transposed
convolution of stride P and kernel 2P: every frame mixes its token and a neighbour, so windows
have no seam every P frames (a per-token Dense head gave the jerk a period of P frames).
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp

from ghost_jax.student.denoiser import TimestepEmbed

_XAVIER = nn.initializers.xavier_uniform()
_ZEROS = nn.initializers.zeros_init()


@dataclasses.dataclass(frozen=True)
class Text2MotionConfig:
    """Static shape of the generator (``config.json`` keeps it).

    Attributes:
      latent_dim: L, width of a motion latent (the latent run's).
      text_dim: D, width of a caption embedding (384 for MiniLM).
      window: T, latents per generated window (100 = 2 s at 50 Hz).
      patch: P, latents per transformer token (T must be a multiple).
      width, depth, heads: transformer width, blocks and attention heads.
      diffusion_steps: training steps of the cosine schedule.
      sample_steps: DDIM steps at generation.
      max_prefix: longest known prefix drawn in training (frames; generation uses ``overlap``).
      overlap: known frames a continuation window starts from (<= max_prefix).
    """

    latent_dim: int = 64
    text_dim: int = 384
    window: int = 100
    patch: int = 4
    width: int = 128
    depth: int = 4
    heads: int = 4
    diffusion_steps: int = 100
    sample_steps: int = 10
    max_prefix: int = 50
    overlap: int = 25

    def check(self) -> None:
        """ValueError naming the first setting that cannot build or sample."""
        if min(self.latent_dim, self.text_dim, self.window, self.patch, self.width, self.depth,
               self.heads, self.diffusion_steps, self.sample_steps) < 1:
            raise ValueError("text2motion sizes and step counts must be >= 1")
        if self.window % self.patch:
            raise ValueError(f"window {self.window} is not a multiple of patch {self.patch}")
        if self.width % self.heads:
            raise ValueError(f"width {self.width} does not split into {self.heads} heads")
        if not 0 <= self.overlap <= self.max_prefix < self.window:
            raise ValueError(f"need 0 <= overlap ({self.overlap}) <= max_prefix "
                             f"({self.max_prefix}) < window ({self.window})")
        if self.sample_steps > self.diffusion_steps:
            raise ValueError(f"sample steps {self.sample_steps} > diffusion steps "
                             f"{self.diffusion_steps}")


def position_embedding(num: int, dim: int) -> jax.Array:
    """(num, dim) fixed sinusoidal positions: [sin(n·f_k), cos(n·f_k)], f_k = 10000^(−2k/dim)."""
    half = dim // 2
    freqs = jnp.exp(-jnp.log(10000.0) * jnp.arange(half, dtype=jnp.float32) / half)
    args = jnp.arange(num, dtype=jnp.float32)[:, None] * freqs
    return jnp.concatenate([jnp.sin(args), jnp.cos(args)], axis=-1)


def _modulate(x: jax.Array, shift: jax.Array, scale: jax.Array) -> jax.Array:
    return x * (1.0 + scale[..., None, :]) + shift[..., None, :]


def _norm(name: str) -> nn.LayerNorm:
    return nn.LayerNorm(epsilon=1e-6, use_bias=False, use_scale=False, name=name)


class DiTBlock(nn.Module):
    """``h (..., N, W), y (..., W) -> (..., N, W)``: gated attention and MLP, adaLN-modulated."""

    width: int
    heads: int

    @nn.compact
    def __call__(self, h: jax.Array, y: jax.Array) -> jax.Array:
        mod = nn.Dense(6 * self.width, kernel_init=_ZEROS, name="adaln")(nn.silu(y))
        sa, ca, ga, sm, cm, gm = jnp.split(mod, 6, axis=-1)
        a = _modulate(_norm("norm_a")(h), sa, ca)
        a = nn.MultiHeadDotProductAttention(num_heads=self.heads, kernel_init=_XAVIER,
                                            name="attn")(a, a)
        h = h + ga[..., None, :] * a
        m = _modulate(_norm("norm_m")(h), sm, cm)
        m = nn.Dense(4 * self.width, kernel_init=_XAVIER, name="fc_0")(m)
        m = nn.Dense(self.width, kernel_init=_XAVIER, name="fc_1")(nn.gelu(m))
        return h + gm[..., None, :] * m


class MotionDenoiser(nn.Module):
    """x0-predicting denoiser over a latent window (see the module docstring).

    ``__call__(x_t (B, T, L), t (B,) int, known (B, T, L), mask (B, T), text (B, D),
    drop (B,) bool) -> x0_hat (B, T, L)``; ``drop`` swaps the text for the null embedding.
    """

    cfg: Text2MotionConfig

    @nn.compact
    def __call__(self, x_t: jax.Array, t: jax.Array, known: jax.Array, mask: jax.Array,
                 text: jax.Array, drop: jax.Array) -> jax.Array:
        c = self.cfg
        batch, frames = x_t.shape[:2]
        tokens = frames // c.patch
        inp = jnp.concatenate([x_t, known, mask[..., None]], axis=-1)  # (B, T, 2L + 1)
        inp = inp.reshape(batch, tokens, c.patch * inp.shape[-1])
        h = nn.Dense(c.width, kernel_init=_XAVIER, name="in_proj")(inp)
        h = h + position_embedding(tokens, c.width)
        null = self.param("null_text", nn.initializers.normal(0.02), (c.text_dim,))
        text = jnp.where(drop[:, None], null, text)
        # A unit-norm D-d embedding has entries of ~1/sqrt(D): normalised to unit variance,
        # the caption signal starts as large as the timestep's instead of ~30x smaller.
        text = nn.LayerNorm(epsilon=1e-6, name="text_norm")(text)
        e = nn.Dense(c.width, kernel_init=_XAVIER, name="text_0")(text)
        e = nn.Dense(c.width, kernel_init=_XAVIER, name="text_1")(nn.silu(e))
        y = TimestepEmbed(c.width, name="t_embed")(t) + e
        for i in range(c.depth):
            h = DiTBlock(c.width, c.heads, name=f"block_{i}")(h, y)
        mod = nn.Dense(2 * c.width, kernel_init=_ZEROS, name="final_adaln")(nn.silu(y))
        shift, scale = jnp.split(mod, 2, axis=-1)
        h = _modulate(_norm("final_norm")(h), shift, scale)  # (B, N, W)
        # Each token's kernel spans 2P frames, so neighbouring tokens share every frame.
        out = nn.ConvTranspose(c.latent_dim, (2 * c.patch,), strides=(c.patch,),
                               padding="SAME", kernel_init=_ZEROS, name="out")(h)
        return out[:, :frames]


def init_denoiser(cfg: Text2MotionConfig, key: jax.Array) -> dict:
    """Fresh denoiser parameters for ``cfg`` (traced on a batch of one)."""
    t, latent = cfg.window, cfg.latent_dim
    return MotionDenoiser(cfg).init(
        key, jnp.zeros((1, t, latent)), jnp.zeros((1,), jnp.int32), jnp.zeros((1, t, latent)),
        jnp.zeros((1, t)), jnp.zeros((1, cfg.text_dim)), jnp.zeros((1,), bool))
