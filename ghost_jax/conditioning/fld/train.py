"""Training the PAE / FLD with optax: ``make_train`` builds one compiled update.

Every update runs ``steps_per_update`` Adam steps in a ``lax.scan``; each step draws a
minibatch of sequences of H + N - 1 frames (global first frames from ``starts``, gathered from
the standardised per-frame features, so the M windows are never materialised), adds Gaussian
noise σ to the encoder's input window, and, when ``horizon_samples`` k < N, draws k distinct
window offsets for the N-step loss (``model.fld_loss``).

Weight decay is the reference's (torch ``Adam(weight_decay=...)``: an L2 term added to the
gradient before Adam), ``optax.add_decayed_weights`` then ``optax.adam``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from ghost_jax.conditioning.fld.model import PAE, fld_loss
from ghost_jax.conditioning.motion_ae import FeatureStats


@dataclasses.dataclass(frozen=True)
class FLDTrainConfig:
    """Optimisation settings (the report's in brackets).

    Attributes:
      horizon: N, forecast horizon of the propagation loss (50; 1 is the PAE).
      horizon_samples: k window offsets per step for the loss (None: all N).
      batch_size: sequences per step.
      learning_rate: Adam step size (1e-4; higher for short CPU runs).
      weight_decay: L2 weight (5e-4).
      noise: std of the Gaussian noise on the standardised input window (0.1).
      steps: gradient steps in all.
      steps_per_update: gradient steps per compiled update (one metrics row, checkpoint unit).
      min_std: floor of the feature std (the report adds 1e-6; a floor keeps a joint that
        never moves from being blown up into noise).
    """

    horizon: int = 50
    horizon_samples: int | None = 8
    batch_size: int = 32
    learning_rate: float = 1e-3
    weight_decay: float = 5e-4
    noise: float = 0.1
    steps: int = 2000
    steps_per_update: int = 100
    min_std: float = 1e-2

    def __post_init__(self) -> None:
        bad = [f"{k} = {v}" for k, v in (("horizon", self.horizon),
                                         ("batch_size", self.batch_size),
                                         ("steps", self.steps),
                                         ("steps_per_update", self.steps_per_update)) if v < 1]
        if self.horizon_samples is not None and not 1 <= self.horizon_samples <= self.horizon:
            bad.append(f"horizon_samples = {self.horizon_samples} (1 .. horizon)")
        if not (self.learning_rate > 0 and self.weight_decay >= 0 and self.noise >= 0):
            bad.append("learning_rate > 0, weight_decay >= 0 and noise >= 0 are required")
        if bad:
            raise ValueError(f"FLD training config: {', '.join(bad)}")


@struct.dataclass
class FLDParams:
    """What a trained FLD holds: network weights and the feature standardisation."""

    net: dict
    stats: FeatureStats


@struct.dataclass
class FLDData:
    """Training data: standardised frames (N, D) and the first frames (M,) of every sequence
    of H + N - 1 frames inside one clip."""

    features: jax.Array
    starts: jax.Array


class TrainState(NamedTuple):
    """Network, optimiser state and the number of gradient steps taken (int32 ())."""

    net: dict
    opt_state: optax.OptState
    step: jax.Array


def optimizer(cfg: FLDTrainConfig) -> optax.GradientTransformation:
    return optax.chain(optax.add_decayed_weights(cfg.weight_decay), optax.adam(cfg.learning_rate))


def init_state(model: PAE, cfg: FLDTrainConfig, key: jax.Array) -> TrainState:
    net = model.init(key)
    return TrainState(net, optimizer(cfg).init(net), jnp.zeros((), jnp.int32))


def make_train(model: PAE, cfg: FLDTrainConfig, std: jax.Array, weights: jax.Array
               ) -> Callable[[TrainState, FLDData, jax.Array], tuple[TrainState, jax.Array]]:
    """A jitted ``update(state, data, key) -> (state, losses (steps_per_update,))``.

    Args:
      model: the network.
      cfg: optimisation settings.
      std: (D,) feature std (the loss is in feature units).
      weights: (D,) per-feature loss weights (``features.feature_weights``).
    """
    opt = optimizer(cfg)
    length = model.window + cfg.horizon - 1
    std, weights = jnp.asarray(std), jnp.asarray(weights)

    def step(state: TrainState, data: FLDData, key: jax.Array) -> tuple[TrainState, jax.Array]:
        key_batch, key_noise, key_offsets = jax.random.split(key, 3)
        first = jax.random.choice(key_batch, data.starts, (cfg.batch_size,))
        seq = data.features[first[:, None] + jnp.arange(length)[None, :]]  # (B, L, D)
        noise = cfg.noise * jax.random.normal(key_noise, (cfg.batch_size, model.window,
                                                          seq.shape[-1]))
        offsets = None
        if cfg.horizon_samples is not None and cfg.horizon_samples < cfg.horizon:
            offsets = jax.random.choice(key_offsets, cfg.horizon, (cfg.horizon_samples,),
                                        replace=False)
        loss, grads = jax.value_and_grad(
            lambda net: fld_loss(model, net, seq, std, weights, cfg.horizon, noise, offsets)
        )(state.net)
        updates, opt_state = opt.update(grads, state.opt_state, state.net)
        return TrainState(optax.apply_updates(state.net, updates), opt_state,
                          state.step + 1), loss

    @jax.jit
    def update(state: TrainState, data: FLDData, key: jax.Array
               ) -> tuple[TrainState, jax.Array]:
        keys = jax.random.split(key, cfg.steps_per_update)
        return jax.lax.scan(lambda s, k: step(s, data, k), state, keys)

    return update


def training_data(features: jax.Array, starts: np.ndarray, stats: FeatureStats) -> FLDData:
    """``FLDData`` of raw frames (N, D) and sequence starts (M,)."""
    if len(starts) == 0:
        raise ValueError("no training sequence: every clip is shorter than H + N - 1 frames")
    return FLDData(stats.standardize(jnp.asarray(features)), jnp.asarray(starts, jnp.int32))
