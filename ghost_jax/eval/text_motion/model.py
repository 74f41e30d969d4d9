"""The TMR-style dual encoder of the text-motion evaluator, its contrastive loss and training.

Text side: the frozen sentence embedding (MiniLM, 384-d) → MLP → unit-norm joint space (d).
Motion side: (W, F) FK feature window (``features``), standardised with the training windows'
mean and std → Dense → residual 1-D conv blocks over time → mean over time → Dense → unit norm.
Loss: symmetric InfoNCE with a learnable (or fixed) temperature τ, logits ``t_i·m_j / τ``;
a batch element of the same caption segment as the anchor is neither positive nor negative
(masked out), so two windows of one segment never push each other apart.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from ghost_jax.eval.text_motion.data import WindowConfig
from ghost_jax.nets.mlp import MLP

MAX_LOGIT_SCALE = 100.0
APPLY_CHUNK = 512


@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """Dual-encoder architecture (static)."""

    text_dim: int = 384
    embed_dim: int = 128
    text_hidden: tuple[int, ...] = (256,)
    motion_width: int = 128
    motion_layers: int = 3
    kernel: int = 5
    temperature: float = 0.1
    """Initial τ (the fixed τ when ``learn_temperature`` is off)."""
    learn_temperature: bool = True


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Contrastive training (static)."""

    steps: int = 3000
    batch_size: int = 64
    learning_rate: float = 3e-4
    weight_decay: float = 1e-4
    log_every: int = 100
    seed: int = 0


DEFAULT_ENCODER = EncoderConfig()
DEFAULT_TRAIN = TrainConfig()


class MotionEncoder(nn.Module):
    """(..., W, F) standardised features → (..., d) unit-norm embedding."""

    width: int
    layers: int
    kernel: int
    embed_dim: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        h = nn.Dense(self.width, name="inp")(x)
        for i in range(self.layers):
            y = nn.gelu(nn.LayerNorm(name=f"norm_{i}")(h))
            h = h + nn.Conv(self.width, (self.kernel,), padding="SAME", name=f"conv_{i}")(y)
        h = nn.LayerNorm(name="norm_out")(h.mean(axis=-2))
        return _unit(nn.Dense(self.embed_dim, name="out")(h))


class DualEncoder(nn.Module):
    """Text projection and motion encoder into one joint space, plus the logit scale 1/τ."""

    cfg: EncoderConfig

    def setup(self) -> None:
        c = self.cfg
        self.text = MLP(c.text_hidden, out_size=c.embed_dim, activation="gelu",
                        init_scheme="lecun", layer_norm=True)
        self.motion = MotionEncoder(c.motion_width, c.motion_layers, c.kernel, c.embed_dim)
        self.log_scale = self.param("log_scale", nn.initializers.constant(-math.log(c.temperature)),
                                    ())

    def encode_text(self, text_emb: jax.Array) -> jax.Array:
        return _unit(self.text(text_emb))

    def encode_motion(self, features: jax.Array) -> jax.Array:
        return self.motion(features)

    def logit_scale(self) -> jax.Array:
        if not self.cfg.learn_temperature:
            return jnp.asarray(1.0 / self.cfg.temperature)
        return jnp.minimum(jnp.exp(self.log_scale), MAX_LOGIT_SCALE)

    def __call__(self, text_emb: jax.Array, features: jax.Array):
        return self.encode_text(text_emb), self.encode_motion(features), self.logit_scale()


def _unit(x: jax.Array) -> jax.Array:
    return x / jnp.maximum(jnp.linalg.norm(x, axis=-1, keepdims=True), 1e-8)


def info_nce(text: jax.Array, motion: jax.Array, scale: jax.Array, group: jax.Array) -> jax.Array:
    """Symmetric InfoNCE of (B, d) matched text/motion rows; (B,) ``group`` (segment) ids.

    ``0.5 (CE(L, I) + CE(Lᵀ, I))`` with ``L_ij = scale · t_i·m_j``, entries with
    ``group_i == group_j, i != j`` removed from both softmaxes."""
    logits = scale * text @ motion.T
    same = (group[:, None] == group[None, :]) & ~jnp.eye(len(group), dtype=bool)
    logits = jnp.where(same, -jnp.inf, logits)
    labels = jnp.arange(len(group))
    t2m = optax.softmax_cross_entropy_with_integer_labels(logits, labels)
    m2t = optax.softmax_cross_entropy_with_integer_labels(logits.T, labels)
    return 0.5 * (t2m.mean() + m2t.mean())


@struct.dataclass
class TrainData:
    """Training windows and captions grouped by segment (S segments with both).

    windows (N, W, F) standardised, sorted by segment; win_start, win_count (S,);
    captions (M, 384) sorted by segment; cap_start, cap_count (S,)."""

    windows: jax.Array
    win_start: jax.Array
    win_count: jax.Array
    captions: jax.Array
    cap_start: jax.Array
    cap_count: jax.Array


def make_train_data(windows: np.ndarray, window_seg: np.ndarray, captions: np.ndarray,
                    caption_seg: np.ndarray) -> TrainData:
    """Group (N, W, F) windows and (M, D) caption embeddings by their segment ids; segments
    lacking either are dropped."""
    keep = np.intersect1d(np.unique(window_seg), np.unique(caption_seg))
    if len(keep) < 2:
        raise ValueError(f"contrastive training needs at least 2 segments with both windows and "
                         f"training captions, got {len(keep)}")

    def group(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        order = np.argsort(ids, kind="stable")
        order = order[np.isin(ids[order], keep)]
        counts = np.array([np.sum(ids == s) for s in keep], np.int32)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)
        return order, starts, counts

    w_order, w_start, w_count = group(window_seg)
    c_order, c_start, c_count = group(caption_seg)
    return TrainData(jnp.asarray(windows[w_order]), jnp.asarray(w_start), jnp.asarray(w_count),
                     jnp.asarray(captions[c_order]), jnp.asarray(c_start), jnp.asarray(c_count))


def sample_batch(data: TrainData, key: jax.Array, batch: int):
    """(captions (B, D), windows (B, W, F), segment (B,)): uniform segments, then a uniform
    window and a uniform training caption of each."""
    k_seg, k_win, k_cap = jax.random.split(key, 3)
    seg = jax.random.randint(k_seg, (batch,), 0, data.win_start.shape[0])
    w = data.win_start[seg] + jnp.floor(
        jax.random.uniform(k_win, (batch,)) * data.win_count[seg]).astype(jnp.int32)
    c = data.cap_start[seg] + jnp.floor(
        jax.random.uniform(k_cap, (batch,)) * data.cap_count[seg]).astype(jnp.int32)
    return data.captions[c], data.windows[w], seg


@struct.dataclass
class TrainState:
    params: Any
    opt_state: Any
    step: jax.Array


def make_train(enc: EncoderConfig, cfg: TrainConfig
               ) -> tuple[Callable[[jax.Array, TrainData], TrainState],
                          Callable[[TrainState, TrainData, jax.Array], tuple[TrainState, dict]]]:
    """(init(key, data) -> state, run(state, data, key) -> (state, metrics)); ``run`` is jitted
    and does ``cfg.log_every`` optimiser steps (a scan), metrics averaged over them."""
    model = DualEncoder(enc)
    tx = optax.chain(optax.clip_by_global_norm(1.0),
                     optax.adamw(cfg.learning_rate, weight_decay=cfg.weight_decay))

    def init(key: jax.Array, data: TrainData) -> TrainState:
        params = model.init(key, data.captions[:1], data.windows[:1])
        return TrainState(params, tx.init(params), jnp.zeros((), jnp.int32))

    def loss_fn(params: Any, captions: jax.Array, windows: jax.Array, seg: jax.Array):
        text, motion, scale = model.apply(params, captions, windows)
        return info_nce(text, motion, scale, seg), scale

    def step(state: TrainState, key: jax.Array, data: TrainData):
        captions, windows, seg = sample_batch(data, key, cfg.batch_size)
        (loss, scale), grads = jax.value_and_grad(loss_fn, has_aux=True)(
            state.params, captions, windows, seg)
        updates, opt_state = tx.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        return TrainState(params, opt_state, state.step + 1), {"loss": loss, "logit_scale": scale}

    @jax.jit
    def run(state: TrainState, data: TrainData, key: jax.Array):
        keys = jax.random.split(key, cfg.log_every)
        state, metrics = jax.lax.scan(lambda s, k: step(s, k, data), state, keys)
        return state, jax.tree.map(jnp.mean, metrics)

    return init, run


@struct.dataclass
class TextMotionEvaluator:
    """A trained evaluator: parameters, feature standardisation and what it was trained on.

    feat_mean, feat_std: (F,) of the training windows. ``train_clips``: the clips whose
    captions it saw; the protocol refuses to evaluate on them."""

    params: Any
    feat_mean: jax.Array
    feat_std: jax.Array
    encoder: EncoderConfig = struct.field(pytree_node=False)
    windows: WindowConfig = struct.field(pytree_node=False)
    train_clips: tuple[str, ...] = struct.field(pytree_node=False)

    def embed_motion(self, features: np.ndarray) -> np.ndarray:
        """(N, W, F) raw window features → (N, d) unit-norm float64 embeddings."""
        features = np.asarray(features, np.float32)
        if features.ndim != 3 or features.shape[2] != self.feat_mean.shape[0]:
            raise ValueError(f"motion windows must be (N, W, {self.feat_mean.shape[0]}), got "
                             f"{features.shape}")
        x = (features - np.asarray(self.feat_mean)) / np.asarray(self.feat_std)
        return _chunked(lambda b: _apply(self.encoder, "encode_motion", self.params, b), x)

    def embed_text(self, text_emb: np.ndarray) -> np.ndarray:
        """(N, 384) sentence embeddings → (N, d) unit-norm float64 embeddings."""
        text_emb = np.asarray(text_emb, np.float32)
        if text_emb.ndim != 2 or text_emb.shape[1] != self.encoder.text_dim:
            raise ValueError(f"text embeddings must be (N, {self.encoder.text_dim}), got "
                             f"{text_emb.shape}")
        return _chunked(lambda b: _apply(self.encoder, "encode_text", self.params, b), text_emb)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _apply(enc: EncoderConfig, method: str, params: Any, x: jax.Array) -> jax.Array:
    model = DualEncoder(enc)
    return model.apply(params, x, method=getattr(DualEncoder, method))


def _chunked(fn: Callable[[np.ndarray], jax.Array], x: np.ndarray) -> np.ndarray:
    if len(x) == 0:
        raise ValueError("nothing to embed: 0 rows")
    return np.concatenate([np.asarray(fn(x[i:i + APPLY_CHUNK]), np.float64)
                           for i in range(0, len(x), APPLY_CHUNK)])
