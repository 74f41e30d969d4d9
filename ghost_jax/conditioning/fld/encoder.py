"""The FLD latent as a conditioning encoder (``conditioning.base.Encoder``), and the online
fallback of FLD's motion tracking.

``FLDEncoder.encode(params, x (T, D)) -> (T, 5C)``: control step t reads the window of frames
t .. t+H-1 of the clip's FLD features (edge-repeated at the end, ``motion_ae.clip_windows``),
whose phase is that of the window's middle frame; it is moved back to frame t,
φ_t = φ - f·dt·(H-1)/2, and the latent is

    [sin 2πφ_t (C) | cos 2πφ_t (C) | (θ - mean) / std (3C)],   θ = (f, a, b)

(pitfall iv: sin/cos, never the raw wrapped phase), with the dataset θ statistics of the
run's ``theta.npz``.

**Fallback.** Online, a new window sequence (H + k - 1 frames) is accepted only if its k-step
dynamics error, the mean squared standardised error of the k propagated windows against the
frames (``dynamics_error``), is below a threshold (the report: 1.0); otherwise the previous θ
is kept and its phase advanced (``fallback_update``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
from flax import struct

from ghost_jax.conditioning.fld.model import PAE, PeriodicParams, advance
from ghost_jax.conditioning.fld.train import FLDParams
from ghost_jax.conditioning.motion_ae import FeatureStats, clip_windows

FALLBACK_THRESHOLD = 1.0  # the report's k-step dynamics error bound (standardised units)


@struct.dataclass
class FLDEncoderParams:
    """FLD weights and feature stats, plus the dataset θ mean and std, each (3C,)."""

    fld: FLDParams
    theta_mean: jax.Array
    theta_std: jax.Array


@dataclasses.dataclass(frozen=True)
class FLDEncoder:
    """``Encoder`` over FLD features (layout ``features.fld_feature_slices``).

    Attributes:
      model: the trained network's settings.
      name: identifier for configs and logs.
    """

    model: PAE
    name: str = "fld"

    @property
    def latent_dim(self) -> int:
        return 5 * self.model.channels

    def init(self, key: jax.Array) -> FLDEncoderParams:
        """Fresh weights, identity feature stats and θ stats."""
        d, c = self.model.num_features, self.model.channels
        stats = FeatureStats(mean=jnp.zeros(d), std=jnp.ones(d))
        return FLDEncoderParams(FLDParams(self.model.init(key), stats), jnp.zeros(3 * c),
                                jnp.ones(3 * c))

    def parameters(self, params: FLDEncoderParams, windows: jax.Array) -> PeriodicParams:
        """Raw windows (..., H, D) -> periodic parameters, phase at the window's first frame."""
        p = self.model.parameters(params.fld.net, params.fld.stats.standardize(windows))
        back = p.f * self.model.dt * (self.model.window - 1) / 2
        return p._replace(phase=p.phase - back)

    def latent(self, params: FLDEncoderParams, p: PeriodicParams) -> jax.Array:
        """(..., 5C) policy latent of periodic parameters."""
        theta = jnp.concatenate([p.f, p.a, p.b], axis=-1)
        arg = 2 * jnp.pi * p.phase
        return jnp.concatenate([jnp.sin(arg), jnp.cos(arg),
                                (theta - params.theta_mean) / params.theta_std], axis=-1)

    def encode(self, params: FLDEncoderParams, x: jax.Array) -> jax.Array:
        """One clip's FLD features (T, D) -> (T, 5C)."""
        return self.latent(params, self.parameters(params, clip_windows(x, self.model.window)))


def encoder_from_run(run_dir: Path) -> tuple[FLDEncoder, FLDEncoderParams]:
    """The encoder and params of a finished FLD run (its newest checkpoint and theta.npz)."""
    from ghost_jax.conditioning.fld.run import load_fld_run, load_theta

    model, fld, _ = load_fld_run(run_dir)
    theta = load_theta(run_dir)
    std = jnp.maximum(jnp.asarray(theta["std"], jnp.float32), 1e-6)
    return FLDEncoder(model), FLDEncoderParams(fld, jnp.asarray(theta["mean"], jnp.float32), std)


def dynamics_error(model: PAE, params: FLDParams, sequence: jax.Array, steps: int
                   ) -> tuple[jax.Array, PeriodicParams]:
    """k-step dynamics error of one raw sequence (H + k - 1, D), and its parameters.

    The first window is encoded, advanced i = 0 .. k-1 frames and decoded; the error is the
    mean over windows, frames and features of the squared standardised difference.
    """
    x = params.stats.standardize(sequence)
    if x.shape[0] != model.window + steps - 1:
        raise ValueError(f"the fallback needs H + k - 1 = {model.window + steps - 1} frames, "
                         f"got {x.shape[0]}")
    p = model.parameters(params.net, x[: model.window])
    pred = model.propagate(params.net, p, jnp.arange(steps))  # (k, H, D)
    idx = jnp.arange(steps)[:, None] + jnp.arange(model.window)[None, :]
    return jnp.mean((pred - x[idx]) ** 2), p


def fallback_update(model: PAE, params: FLDParams, previous: PeriodicParams,
                    elapsed: jax.Array, sequence: jax.Array, steps: int,
                    threshold: float = FALLBACK_THRESHOLD
                    ) -> tuple[PeriodicParams, jax.Array, jax.Array]:
    """The latent to track after a new window: ``(params, accepted (), error ())``.

    Accepted (error < threshold): the new window's parameters. Rejected: the previous θ, its
    phase advanced by ``elapsed`` frames (f·dt·elapsed).
    """
    error, new = dynamics_error(model, params, sequence, steps)
    kept = jax.tree.map(lambda x: x[0], advance(previous, jnp.reshape(elapsed, (1,)), model.dt))
    accepted = error < threshold
    out = jax.tree.map(lambda a, b: jnp.where(accepted, a, b), new, kept)
    return PeriodicParams(*out), accepted, error
