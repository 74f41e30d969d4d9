"""Training the audio adapter: windows of paired (audio features, motion latents), InfoNCE, Adam.

``make_windows`` cuts each pair of equal-rate sequences into fixed windows (the motion side is
frozen, so their embeddings are computed once); ``make_sequences`` keeps whole pairs for random
crops (training). ``make_update(adapter, cfg, data)`` returns one
jitted update (``steps_per_update`` Adam steps in a ``lax.scan``) and ``make_train`` the whole
training as one function of a key, both pure: batches are drawn with replacement from the
windows by the keys they are given.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from ghost_jax.conditioning.audio.adapter import (
    AdapterParams,
    AudioAdapter,
    info_nce,
    window_embedding,
)
from ghost_jax.conditioning.motion_ae import feature_stats


@dataclasses.dataclass(frozen=True)
class AdapterTrainConfig:
    """Settings of the adapter's training.

    Attributes:
      steps: Adam steps in all.
      steps_per_update: steps per compiled update (one metrics row, checkpoints between).
      batch_size: windows per step.
      learning_rate, weight_decay: AdamW.
      temperature: InfoNCE τ.
      window_s, hop_s: window length, and stride (s) of the evaluation windows.
      crop_stride: training crops may start at every crop_stride-th frame (random crops, so
        the adapter cannot learn fixed windows by heart).
      pool_frames, center: the window embedding (``adapter.window_embedding``).
    """

    steps: int = 2000
    steps_per_update: int = 50
    batch_size: int = 64
    learning_rate: float = 3e-4
    weight_decay: float = 1e-4
    temperature: float = 0.1
    window_s: float = 4.0
    hop_s: float = 1.0
    crop_stride: int = 1
    pool_frames: int = 5
    center: bool = True


@struct.dataclass
class WindowData:
    """Fixed windows: audio (N, W, F), motion embeddings (N, D), clip ids (N,) int32."""

    audio: jax.Array
    motion: jax.Array
    clip: jax.Array

    def batch(self, key: jax.Array, size: int, cfg: AdapterTrainConfig
              ) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``size`` windows drawn with replacement: audio (B, W, F), motion (B, D), clip (B,)."""
        idx = jax.random.randint(key, (size,), 0, self.clip.shape[0])
        return self.audio[idx], self.motion[idx], self.clip[idx]


@struct.dataclass
class SequenceData:
    """Whole pairs, concatenated, for random crops: audio (N, F), latents (N, L) frame by frame,
    and the allowed window starts (M,) with their clip ids (M,); ``window`` frames per crop."""

    audio: jax.Array
    latents: jax.Array
    starts: jax.Array
    clip: jax.Array
    window: int = struct.field(pytree_node=False)

    def batch(self, key: jax.Array, size: int, cfg: AdapterTrainConfig
              ) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``size`` crops at random allowed starts; the motion side embedded on the fly."""
        idx = jax.random.randint(key, (size,), 0, self.starts.shape[0])

        def crop(x: jax.Array, s: jax.Array) -> jax.Array:
            return jax.lax.dynamic_slice_in_dim(x, s, self.window, axis=0)

        starts = self.starts[idx]
        audio = jax.vmap(crop, (None, 0))(self.audio, starts)
        lat = jax.vmap(crop, (None, 0))(self.latents, starts)
        return audio, window_embedding(lat, cfg.pool_frames, cfg.center), self.clip[idx]


def make_sequences(audio: Sequence[np.ndarray], latents: Sequence[np.ndarray],
                   clips: Sequence[int], window: int, stride: int = 1) -> SequenceData:
    """Pairs as one ``SequenceData`` (each cut to its shorter side); a crop may start at every
    ``stride``-th frame of a pair from which ``window`` frames fit."""
    a_all, z_all, starts, ids, offset = [], [], [], [], 0
    for a, z, c in zip(audio, latents, clips, strict=True):
        n = min(len(a), len(z))
        s = window_starts(n, window, stride)
        a_all.append(a[:n])
        z_all.append(z[:n])
        starts.append(offset + s)
        ids.append(np.full(len(s), c))
        offset += n
    if not sum(len(s) for s in starts):
        raise ValueError(f"no pair is {window} frames long; shorten the window")
    return SequenceData(audio=jnp.asarray(np.concatenate(a_all), jnp.float32),
                        latents=jnp.asarray(np.concatenate(z_all), jnp.float32),
                        starts=jnp.asarray(np.concatenate(starts), jnp.int32),
                        clip=jnp.asarray(np.concatenate(ids), jnp.int32), window=window)


class Window(NamedTuple):
    """Where a window comes from: pair index, clip id, first frame."""

    pair: int
    clip: int
    start: int


def window_starts(length: int, window: int, hop: int) -> np.ndarray:
    """First frames of the windows of a sequence of ``length`` frames (none if too short)."""
    return np.arange(0, max(length - window + 1, 0), hop)


def make_windows(audio: Sequence[np.ndarray], latents: Sequence[np.ndarray],
                 clips: Sequence[int], window: int, hop: int, pool_frames: int, center: bool
                 ) -> tuple[WindowData, list[Window]]:
    """Cut pairs into windows.

    Args:
      audio: per pair, features (T_a, F) at the control rate.
      latents: per pair, motion latents (T_m, L) at the same rate (frame t is the same instant).
      clips: per pair, its clip id (pairs of one clip share it).
      window, hop: window length and stride (frames).
      pool_frames, center: the motion window embedding.

    Both sides are cut to the shorter length. Returns the data and each window's origin.
    """
    a_win, m_win, ids, origin = [], [], [], []
    for p, (a, z, c) in enumerate(zip(audio, latents, clips, strict=True)):
        n = min(len(a), len(z))
        for s in window_starts(n, window, hop):
            a_win.append(a[s : s + window])
            m_win.append(z[s : s + window])
            ids.append(c)
            origin.append(Window(p, int(c), int(s)))
    if not a_win:
        raise ValueError(f"no pair is {window} frames long; shorten the window")
    motion = window_embedding(jnp.asarray(np.stack(m_win)), pool_frames, center)
    data = WindowData(audio=jnp.asarray(np.stack(a_win), jnp.float32), motion=motion,
                      clip=jnp.asarray(ids, jnp.int32))
    return data, origin


Data = WindowData | SequenceData


class TrainState(NamedTuple):
    """Adapter parameters, optimiser state and the step count."""

    params: AdapterParams
    opt_state: optax.OptState
    step: jax.Array


def _optimizer(cfg: AdapterTrainConfig) -> optax.GradientTransformation:
    return optax.adamw(cfg.learning_rate, weight_decay=cfg.weight_decay)


def init_state(adapter: AudioAdapter, cfg: AdapterTrainConfig, data: Data,
               key: jax.Array) -> TrainState:
    """Fresh weights, with the audio feature stats of ``data``."""
    params = adapter.init(key).replace(stats=feature_stats(data.audio))
    return TrainState(params, _optimizer(cfg).init(params.net), jnp.zeros((), jnp.int32))


def adapter_loss(adapter: AudioAdapter, cfg: AdapterTrainConfig, net: dict,
                 params: AdapterParams, audio: jax.Array, motion: jax.Array, clip: jax.Array
                 ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """InfoNCE of a batch: audio (B, W, F), motion embeddings (B, D), clip ids (B,)."""
    z = adapter.apply_windows(params.replace(net=net), audio)
    u = window_embedding(z, cfg.pool_frames, cfg.center)
    return info_nce(u, motion, clip, cfg.temperature)


def _step(adapter: AudioAdapter, cfg: AdapterTrainConfig, data: Data,
          state: TrainState, key: jax.Array) -> tuple[TrainState, dict[str, jax.Array]]:
    audio, motion, clip = data.batch(key, cfg.batch_size, cfg)
    grad_fn = jax.value_and_grad(functools.partial(adapter_loss, adapter, cfg), has_aux=True)
    (loss, metrics), grads = grad_fn(state.params.net, state.params, audio, motion, clip)
    updates, opt_state = _optimizer(cfg).update(grads, state.opt_state, state.params.net)
    params = state.params.replace(net=optax.apply_updates(state.params.net, updates))
    return TrainState(params, opt_state, state.step + 1), {"loss": loss, **metrics}


def make_update(adapter: AudioAdapter, cfg: AdapterTrainConfig, data: Data
                ) -> Callable[[TrainState, jax.Array], tuple[TrainState, dict]]:
    """``update(state, key) -> (state, metrics)``: ``steps_per_update`` steps, jitted; metrics
    are (steps_per_update,) arrays."""

    @jax.jit
    def update(state: TrainState, key: jax.Array) -> tuple[TrainState, dict]:
        step = functools.partial(_step, adapter, cfg, data)
        return jax.lax.scan(step, state, jax.random.split(key, cfg.steps_per_update))

    return update


def make_train(adapter: AudioAdapter, cfg: AdapterTrainConfig, data: Data
               ) -> Callable[[jax.Array], tuple[TrainState, dict]]:
    """``train(key) -> (state, metrics)``: all ``cfg.steps`` steps in one jitted scan."""

    @jax.jit
    def train(key: jax.Array) -> tuple[TrainState, dict]:
        key_init, key_steps = jax.random.split(key)
        state = init_state(adapter, cfg, data, key_init)
        step = functools.partial(_step, adapter, cfg, data)
        return jax.lax.scan(step, state, jax.random.split(key_steps, cfg.steps))

    return train


def embed_audio(adapter: AudioAdapter, params: AdapterParams, audio: jax.Array,
                cfg: AdapterTrainConfig, batch: int = 64) -> np.ndarray:
    """(N, D) unit audio embeddings of windows ``audio (N, W, F)``, in batches."""
    fn = jax.jit(lambda x: window_embedding(adapter.apply_windows(params, x), cfg.pool_frames,
                                            cfg.center))
    return np.concatenate([np.asarray(fn(audio[i : i + batch]))
                           for i in range(0, audio.shape[0], batch)])
