"""Training the text -> latent denoiser: x0-prediction loss, condition dropout, EMA, one program.

Each step draws a batch of (caption embedding, standardised latent window, prefix mask) with
``data.sample_windows``, a timestep t ~ U{0..T_d−1} and noise ε per window, and minimises

    mean over unknown frames of ‖model(x̃_t, t, known, mask, e, drop) − x0‖²,
    x̃_t = mask·x0 + (1 − mask)·(√ᾱ_t·x0 + √(1−ᾱ_t)·ε),   drop ~ Bernoulli(cond_drop),

with AdamW (global-norm clipping, linear warm-up), then moves the EMA copy of the parameters:
ema ← d_k·ema + (1 − d_k)·net with d_k = min(decay, (1 + k)/(10 + k)) at step k (the warm-up
keeps early EMA weights from lagging far behind). ``make_train`` returns pure functions; the
run loop compiles ``update`` (``steps_per_update`` steps in one ``lax.scan``) once.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from ghost_jax.conditioning.motion_ae import FeatureStats
from ghost_jax.conditioning.text2motion.data import SegmentTable, sample_windows
from ghost_jax.conditioning.text2motion.model import (
    MotionDenoiser,
    Text2MotionConfig,
    init_denoiser,
)
from ghost_jax.student.schedule import DiffusionSchedule, cosine_schedule, q_sample


@dataclasses.dataclass(frozen=True)
class T2MTrainConfig:
    """Optimiser and data settings.

    Attributes:
      batch_size: windows per step.
      learning_rate: AdamW peak step size (after ``warmup_steps``).
      weight_decay: AdamW decoupled weight decay.
      grad_clip: global-norm clip.
      ema_decay: EMA decay d (the warm-up rule caps it early on).
      cond_drop: probability of replacing the caption with the null embedding (CFG).
      prefix_prob: probability that a window has a known prefix (1..max_prefix frames).
      steps_per_update: steps per compiled update (one metrics row).
      eval_batch: windows of the held-out (eval-caption) loss.
    """

    batch_size: int = 64
    learning_rate: float = 2e-4
    weight_decay: float = 1e-6
    warmup_steps: int = 200
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    cond_drop: float = 0.1
    prefix_prob: float = 0.5
    steps_per_update: int = 50
    eval_batch: int = 128


class Data(NamedTuple):
    """What a step samples from: the caption table and standardised latents (N, L)."""

    table: SegmentTable
    latents: jax.Array


@struct.dataclass
class T2MState:
    """Training state: weights, their EMA, optimiser state, latent stats, key and step."""

    net: Any
    ema: Any
    opt_state: Any
    stats: FeatureStats
    key: jax.Array
    step: jax.Array


class Trainer(NamedTuple):
    """``init(key, stats) -> T2MState``; ``update(state, data) -> (state, metrics)`` runs
    ``steps_per_update`` steps (metrics: (steps,) arrays); ``held_out(state, data, key) ->
    ()`` the EMA weights' loss on ``data``; ``sched`` the diffusion schedule."""

    init: Any
    update: Any
    held_out: Any
    sched: DiffusionSchedule


def ema_decay(step: jax.Array, decay: float) -> jax.Array:
    """d_k = min(decay, (1 + k)/(10 + k))."""
    k = jnp.asarray(step, jnp.float32)
    return jnp.minimum(decay, (1.0 + k) / (10.0 + k))


def ema_update(ema: Any, net: Any, step: jax.Array, decay: float) -> Any:
    """ema ← d_k·ema + (1 − d_k)·net, leaf by leaf."""
    return optax.incremental_update(net, ema, 1.0 - ema_decay(step, decay))


def denoise_loss(
    apply: Any, net: Any, sched: DiffusionSchedule, key: jax.Array, text: jax.Array,
    x0: jax.Array, mask: jax.Array, cond_drop: float,
) -> jax.Array:
    """Scalar masked x0 MSE (module docstring) of windows x0 (B, T, L), mask (B, T), text (B, D)."""
    key_t, key_eps, key_drop = jax.random.split(key, 3)
    t = jax.random.randint(key_t, x0.shape[:1], 0, sched.num_steps)
    x_t = q_sample(sched, x0, t, jax.random.normal(key_eps, x0.shape))
    m = mask[..., None]
    x_in = m * x0 + (1.0 - m) * x_t
    drop = jax.random.uniform(key_drop, x0.shape[:1]) < cond_drop
    x0_hat = apply(net, x_in, t, m * x0, mask, text, drop)
    w = 1.0 - m
    return jnp.sum(w * (x0_hat - x0) ** 2) / jnp.maximum(jnp.sum(w) * x0.shape[-1], 1.0)


def make_optimizer(cfg: T2MTrainConfig) -> optax.GradientTransformation:
    lr = optax.warmup_constant_schedule(0.0, cfg.learning_rate, max(cfg.warmup_steps, 1))
    return optax.chain(optax.clip_by_global_norm(cfg.grad_clip),
                       optax.adamw(lr, weight_decay=cfg.weight_decay))


def make_train(cfg: Text2MotionConfig, train: T2MTrainConfig) -> Trainer:
    """The generator's pure training functions for static ``cfg`` and ``train``."""
    model = MotionDenoiser(cfg)
    sched = cosine_schedule(cfg.diffusion_steps)
    optimizer = make_optimizer(train)

    def apply(net: Any, *args: jax.Array) -> jax.Array:
        return model.apply(net, *args)

    def init(key: jax.Array, stats: FeatureStats) -> T2MState:
        key_net, key_train = jax.random.split(key)
        net = init_denoiser(cfg, key_net)
        return T2MState(net=net, ema=net, opt_state=optimizer.init(net), stats=stats,
                        key=key_train, step=jnp.zeros((), jnp.int32))

    def loss_on(net: Any, key: jax.Array, data: Data, batch: int, drop: float) -> jax.Array:
        key_batch, key_loss = jax.random.split(key)
        text, x0, mask = sample_windows(key_batch, data.table, data.latents, batch, cfg.window,
                                        cfg.max_prefix, train.prefix_prob)
        return denoise_loss(apply, net, sched, key_loss, text, x0, mask, drop)

    def step(state: T2MState, data: Data) -> tuple[T2MState, dict[str, jax.Array]]:
        key, key_step = jax.random.split(state.key)
        loss, grads = jax.value_and_grad(loss_on)(state.net, key_step, data, train.batch_size,
                                                  train.cond_drop)
        updates, opt_state = optimizer.update(grads, state.opt_state, state.net)
        net = optax.apply_updates(state.net, updates)
        ema = ema_update(state.ema, net, state.step, train.ema_decay)
        new = state.replace(net=net, ema=ema, opt_state=opt_state, key=key, step=state.step + 1)
        return new, {"loss": loss, "grad_norm": optax.global_norm(grads)}

    def update(state: T2MState, data: Data) -> tuple[T2MState, dict[str, jax.Array]]:
        return jax.lax.scan(lambda s, _: step(s, data), state, None, train.steps_per_update)

    def held_out(state: T2MState, data: Data, key: jax.Array) -> jax.Array:
        return loss_on(state.ema, key, data, train.eval_batch, 0.0)

    return Trainer(init=init, update=update, held_out=held_out, sched=sched)
