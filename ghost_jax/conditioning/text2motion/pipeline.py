"""Prompt -> first latent window as one compiled program: the latency path of text control.

A robot told what to do needs latent 0 of the first window before it can act. ``FirstWindow``
jits, per token-length bucket Lb, the whole way from token ids to that window::

    ids, mask (1, Lb) ─ MiniLM + mean pool ─> e (1, D) ─ guided DDIM from noise ─> z (T, L)
    z · std + mean                                          (destandardised, the student's input)

so a prompt is one host -> device -> host round trip: tokenise (host, ~0.1 ms), one program.
At construction it compiles the buckets of prompts up to ``max_tokens`` tokens and the
generator-only program that a prompt in the encoder's embedding cache takes (``precompile``):
the first prompt after load runs compiled code, never a trace. The sampler is
``sample.sample_window`` (classifier-free guidance as one denoiser call on a doubled batch),
with ``num_steps`` DDIM steps.
"""

from __future__ import annotations

import functools
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.conditioning.text2motion.run import Text2MotionRun
from ghost_jax.conditioning.text2motion.sample import sample_window
from ghost_jax.student.schedule import cosine_schedule


class FirstWindow:
    """``window(prompt, key) -> (T, L)`` float32 destandardised latents of a prompt's first
    window (no prefix), compiled at construction.

    Attributes:
      encoder: the ``TextEncoder`` (``conditioning.text``); its memory cache is used and fed.
      run: the ``Text2MotionRun`` (EMA weights, latent stats).
      guidance: classifier-free guidance scale s.
      num_steps: DDIM steps (default the run's ``sample_steps``).
      compile_s: wall seconds ``precompile`` took; buckets: the token lengths compiled.
    """

    def __init__(self, encoder: Any, run: Text2MotionRun, guidance: float = 2.5,
                 num_steps: int | None = None, max_tokens: int = 32):
        if encoder.dim != run.text_dim:
            raise ValueError(f"text encoder gives {encoder.dim}-d embeddings, the run was "
                             f"trained on {run.text_dim}-d ones")
        cfg = run.cfg.model
        self.num_steps = cfg.sample_steps if num_steps is None else int(num_steps)
        if not 1 <= self.num_steps <= cfg.diffusion_steps:
            raise ValueError(f"num_steps {self.num_steps}: must be in 1..{cfg.diffusion_steps}")
        if guidance < 0:
            raise ValueError(f"guidance {guidance}: must be >= 0")
        self.encoder, self.run, self.guidance = encoder, run, float(guidance)
        self._sched = cosine_schedule(cfg.diffusion_steps)
        self._from_ids = jax.jit(self._from_ids_impl)
        self._from_text = jax.jit(self._from_text_impl)
        t0 = time.perf_counter()
        self.buckets = self.precompile(max_tokens)
        self.compile_s = time.perf_counter() - t0

    def _from_text_impl(self, net: Any, stats: Any, text: jax.Array, key: jax.Array
                        ) -> jax.Array:
        cfg = self.run.cfg.model
        shape = (1, cfg.window, cfg.latent_dim)
        z = sample_window(cfg, net, self._sched, key, text, jnp.zeros(shape),
                          jnp.zeros(shape[:2]), self.guidance, self.num_steps)
        return stats.destandardize(z[0])

    def _from_ids_impl(self, enc_params: Any, net: Any, stats: Any, ids: jax.Array,
                       mask: jax.Array, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        text = self.encoder.pooled(enc_params, ids, mask)  # (1, D)
        return text[0], self._from_text_impl(net, stats, text, key)

    def precompile(self, max_tokens: int) -> list[int]:
        """Compile the fused program for each bucket up to ``max_tokens`` tokens and the
        generator-only one; returns the buckets."""
        from ghost_jax.conditioning.text.tokenize import bucket_lengths

        enc, key = self.encoder, jax.random.PRNGKey(0)
        lengths = bucket_lengths(min(max_tokens, enc.max_tokens), enc.max_tokens)
        for n in lengths:
            ids = np.full((1, n), enc.cfg.pad_token_id, np.int32)
            jax.block_until_ready(self._from_ids(enc.params, self.run.net, self.run.stats,
                                                 ids, np.ones((1, n), np.int32), key))
        text = np.zeros((1, enc.dim), np.float32)
        jax.block_until_ready(self._from_text(self.run.net, self.run.stats, text, key))
        return lengths

    def from_embedding(self, text: np.ndarray, key: jax.Array) -> np.ndarray:
        """The window (T, L) for a caption embedding ``text`` (D,) (the generator alone)."""
        z = self._from_text(self.run.net, self.run.stats, np.asarray(text, np.float32)[None],
                            key)
        return np.asarray(z)

    def window(self, prompt: str, key: jax.Array, use_cache: bool = True) -> np.ndarray:
        """The first window (T, L) of ``prompt``: from its cached embedding when the encoder
        has one (and ``use_cache``), else tokenised and run through the fused program (the
        embedding is then remembered)."""
        hit = self.encoder.cached(prompt) if use_cache else None
        if hit is not None:
            return self.from_embedding(hit, key)
        batch = self.encoder.tokenizer([prompt])
        text, z = self._from_ids(self.encoder.params, self.run.net, self.run.stats,
                                 batch.ids, batch.mask, key)
        z = np.asarray(z)
        self.encoder.remember(prompt, np.asarray(text))
        return z

    @functools.cached_property
    def info(self) -> dict[str, Any]:
        """What the program is, for records."""
        cfg = self.run.cfg.model
        return {"window": cfg.window, "latent_dim": cfg.latent_dim, "width": cfg.width,
                "depth": cfg.depth, "sample_steps": self.num_steps,
                "guidance": self.guidance, "denoiser_calls_per_step": 1,
                "denoiser_batch": 2, "buckets": self.buckets, "compile_s": self.compile_s}
