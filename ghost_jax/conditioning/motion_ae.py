"""Motion autoencoder over short windows of reference motion: the motion-latent encoder.

Per-frame features (``motion_features``) do not depend on where the robot stands or which
way it faces: velocities and body positions are expressed in the heading (yaw-only) frame of
the root. The layout is given by ``feature_slices``:

    joint_pos (J) | root_lin_vel (3) | root_ang_vel (3) | gravity (3) | root_height (1)
    | body_pos (3K)

with velocities in the heading frame, gravity in the root frame, and body positions relative to
the root, in the heading frame. The control step t is encoded from the window of frames
t .. t+W-1 of its clip (W = 8 at 50 Hz by default: 0.16 s of motion, reaching 0.14 s ahead).
Windows never cross a clip boundary: near the end of a clip the last frame is repeated.

The model is a small VAE with MLPs: encoder (W·F -> hidden -> 2L) gives the posterior mean
and log-variance, decoder (L -> hidden -> W·F) gives the window back (a "motion preview").
The KL term keeps latents near unit scale and makes nearby latents decode to nearby motions,
which a later text or audio model that has to *produce* latents benefits from. β is small
(1e-3) and both terms are per-element means, so reconstruction dominates. ``encode`` returns
the posterior mean, so the latent a student sees is deterministic. Features are standardised
with a mean and std computed from the training windows and stored in the params.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from ghost_jax import math as gmath
from ghost_jax.motion.library import MotionLibrary
from ghost_jax.nets.mlp import MLP

_LOG_VAR_RANGE = (-12.0, 6.0)


def feature_slices(num_joints: int, num_bodies: int) -> dict[str, slice]:
    """Where each group sits in a feature vector of ``motion_features``."""
    sizes = {
        "joint_pos": num_joints,
        "root_lin_vel": 3,
        "root_ang_vel": 3,
        "gravity": 3,
        "root_height": 1,
        "body_pos": 3 * num_bodies,
    }
    out, start = {}, 0
    for name, size in sizes.items():
        out[name] = slice(start, start + size)
        start += size
    return out


def num_motion_features(num_joints: int, num_bodies: int) -> int:
    """F = J + 10 + 3K."""
    return num_joints + 10 + 3 * num_bodies


@jax.jit
def motion_features(lib: MotionLibrary) -> jax.Array:
    """(N, F) heading-invariant features of every frame of ``lib`` (layout: ``feature_slices``)."""
    f = lib.frames
    heading = gmath.yaw_quat(f.root_quat)  # (N, 4)
    body_rel = gmath.inv_rotate(f.body_pos - f.root_pos[:, None], heading[:, None])  # (N, K, 3)
    return jnp.concatenate(
        [
            f.joint_pos,
            gmath.inv_rotate(f.root_lin_vel, heading),
            gmath.inv_rotate(f.root_ang_vel, heading),
            gmath.gravity_in_frame(f.root_quat),
            f.root_pos[:, 2:3],
            body_rel.reshape(body_rel.shape[0], -1),
        ],
        axis=-1,
    )


def window_indices(length: int, window: int) -> np.ndarray:
    """(length, window) frame indices: row t is t .. t+W-1, clamped to the last frame."""
    idx = np.arange(length)[:, None] + np.arange(window)[None, :]
    return np.minimum(idx, length - 1)


def clip_windows(x: jax.Array, window: int) -> jax.Array:
    """(T, F) frames of one clip -> (T, W, F) windows, edge-repeated at the end."""
    return x[window_indices(x.shape[0], window)]


def library_windows(
    lib: MotionLibrary, window: int, features: jax.Array | None = None
) -> jax.Array:
    """(N, W, F): the window starting at every frame of every clip (host-side, not jittable).

    Args:
      lib: the motion library (its clip offsets and lengths must be concrete).
      window: frames per window.
      features: (N, F) per-frame features; ``motion_features(lib)`` when None.
    """
    features = motion_features(lib) if features is None else features
    starts, lengths = np.asarray(lib.clip_start), np.asarray(lib.clip_length)
    idx = np.concatenate(
        [s + window_indices(int(n), window) for s, n in zip(starts, lengths, strict=True)])
    return features[idx]


@struct.dataclass
class FeatureStats:
    """Per-feature mean and std, each (F,)."""

    mean: jax.Array
    std: jax.Array

    def standardize(self, x: jax.Array) -> jax.Array:
        return (x - self.mean) / self.std

    def destandardize(self, x: jax.Array) -> jax.Array:
        return x * self.std + self.mean


def feature_stats(x: jax.Array, min_std: float = 1e-2) -> FeatureStats:
    """Stats of ``x (..., F)`` over all leading axes; std floored at ``min_std``.

    The floor keeps near-constant features (a joint that never moves) from being blown up
    into noise.
    """
    flat = x.reshape(-1, x.shape[-1])
    return FeatureStats(mean=flat.mean(0), std=jnp.maximum(flat.std(0), min_std))


@struct.dataclass
class MotionAEParams:
    """Network weights (``net = {"encoder": ..., "decoder": ...}``) and feature stats."""

    net: dict
    stats: FeatureStats


@dataclasses.dataclass(frozen=True)
class MotionAE:
    """Window VAE implementing ``conditioning.Encoder``.

    Attributes:
      num_features: F, per-frame feature width (``num_motion_features(J, K)``).
      window: W, frames per window.
      latent_dim: L, latent width (64 as in RoboGhost).
      hidden: encoder hidden widths; the decoder uses them reversed.
      activation: hidden activation name (``ghost_jax.nets.mlp.ACTIVATIONS``).
      name: identifier for configs and logs.
    """

    num_features: int
    window: int = 8
    latent_dim: int = 64
    hidden: tuple[int, ...] = (256, 256)
    activation: str = "elu"
    name: str = "motion_ae"

    @property
    def _encoder(self) -> MLP:
        return MLP(self.hidden, out_size=2 * self.latent_dim, activation=self.activation,
                   init_scheme="lecun")

    @property
    def _decoder(self) -> MLP:
        return MLP(self.hidden[::-1], out_size=self.window * self.num_features,
                   activation=self.activation, init_scheme="lecun")

    def init(self, key: jax.Array) -> MotionAEParams:
        """Fresh weights with identity stats (mean 0, std 1)."""
        key_enc, key_dec = jax.random.split(key)
        net = {
            "encoder": self._encoder.init(key_enc, jnp.zeros(self.window * self.num_features)),
            "decoder": self._decoder.init(key_dec, jnp.zeros(self.latent_dim)),
        }
        identity = FeatureStats(mean=jnp.zeros(self.num_features), std=jnp.ones(self.num_features))
        return MotionAEParams(net=net, stats=identity)

    def posterior(self, net: dict, x_std: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Standardised windows (..., W, F) -> posterior (mean, log_var), each (..., L)."""
        flat = x_std.reshape(*x_std.shape[:-2], self.window * self.num_features)
        mean, log_var = jnp.split(self._encoder.apply(net["encoder"], flat), 2, axis=-1)
        return mean, jnp.clip(log_var, *_LOG_VAR_RANGE)

    def decode(self, params: MotionAEParams, z: jax.Array) -> jax.Array:
        """Latents (..., L) -> standardised windows (..., W, F)."""
        out = self._decoder.apply(params.net["decoder"], z)
        return out.reshape(*z.shape[:-1], self.window, self.num_features)

    def preview(self, params: MotionAEParams, z: jax.Array) -> jax.Array:
        """Latents (..., L) -> windows (..., W, F) in feature units (see ``feature_slices``)."""
        return params.stats.destandardize(self.decode(params, z))

    def encode_windows(self, params: MotionAEParams, windows: jax.Array) -> jax.Array:
        """Raw windows (..., W, F) -> posterior means (..., L)."""
        return self.posterior(params.net, params.stats.standardize(windows))[0]

    def encode(self, params: MotionAEParams, x: jax.Array) -> jax.Array:
        """One clip's features (T, F) -> (T, L): step t from the window starting at frame t."""
        return self.encode_windows(params, clip_windows(x, self.window))

    def reconstruct(self, params: MotionAEParams, windows: jax.Array) -> jax.Array:
        """Raw windows (..., W, F) -> their decoded posterior means, in feature units."""
        return self.preview(params, self.encode_windows(params, windows))


def encode_library(ae: MotionAE, params: MotionAEParams, lib: MotionLibrary) -> jax.Array:
    """(N, L) latent of every frame of ``lib``, in library order (host-side, like its windows).

    Row ``lib.clip_start[c] + t`` is the latent of control step t of clip c, so an env can
    look latents up with the same global frame index it uses for the reference.
    """
    return ae.encode_windows(params, library_windows(lib, ae.window))


def motion_ae_loss(
    ae: MotionAE, net: dict, stats: FeatureStats, key: jax.Array, windows: jax.Array,
    beta: float,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """β-VAE loss on raw windows (B, W, F): mean squared error (standardised) + β·mean KL.

    Returns ``(loss, {"recon": ..., "kl": ...})``; both terms average over elements (the KL
    over batch and latent dims), so β is relative to a per-feature reconstruction error.
    """
    x = stats.standardize(windows)
    mean, log_var = ae.posterior(net, x)
    z = mean + jnp.exp(0.5 * log_var) * jax.random.normal(key, mean.shape)
    recon = ae.decode(MotionAEParams(net=net, stats=stats), z)
    rec = jnp.mean((recon - x) ** 2)
    kl = jnp.mean(0.5 * (mean**2 + jnp.exp(log_var) - 1.0 - log_var))
    return rec + beta * kl, {"recon": rec, "kl": kl}


@dataclasses.dataclass(frozen=True)
class MotionAETrainConfig:
    """Adam on minibatches drawn with replacement (the whole set when it is smaller).

    Attributes:
      steps: gradient steps.
      batch_size: windows per step.
      learning_rate: Adam step size.
      beta: KL weight.
      min_std: floor of the feature std used for standardisation.
    """

    steps: int = 2000
    batch_size: int = 256
    learning_rate: float = 1e-3
    beta: float = 1e-3
    min_std: float = 1e-2


class _TrainState(NamedTuple):
    net: dict
    opt_state: optax.OptState


def _train_step(
    ae: MotionAE, optimizer: optax.GradientTransformation, cfg: MotionAETrainConfig,
    stats: FeatureStats, windows: jax.Array, state: _TrainState, key: jax.Array,
) -> tuple[_TrainState, dict[str, jax.Array]]:
    """One Adam step on a minibatch of ``windows (M, W, F)``."""
    key_batch, key_noise = jax.random.split(key)
    if cfg.batch_size < windows.shape[0]:
        windows = windows[jax.random.randint(key_batch, (cfg.batch_size,), 0, windows.shape[0])]
    grad_fn = jax.value_and_grad(motion_ae_loss, argnums=1, has_aux=True)
    (loss, metrics), grads = grad_fn(ae, state.net, stats, key_noise, windows, cfg.beta)
    updates, opt_state = optimizer.update(grads, state.opt_state, state.net)
    return _TrainState(optax.apply_updates(state.net, updates), opt_state), {
        "loss": loss, **metrics}


def train_motion_ae(
    key: jax.Array, ae: MotionAE, windows: jax.Array, cfg: MotionAETrainConfig | None = None
) -> tuple[MotionAEParams, dict[str, jax.Array]]:
    """Fit ``ae`` to raw windows ``(M, W, F)`` (e.g. ``library_windows``).

    Returns ``(params, losses)``: params carry the feature stats (``params.stats``), and
    ``losses`` maps ``"loss"``, ``"recon"``, ``"kl"`` to (steps,) per-step training values.
    All steps run in one jitted ``lax.scan``.
    """
    cfg = MotionAETrainConfig() if cfg is None else cfg
    key_init, key_train = jax.random.split(key)
    stats = feature_stats(windows, cfg.min_std)
    net = ae.init(key_init).net
    optimizer = optax.adam(cfg.learning_rate)
    step = functools.partial(_train_step, ae, optimizer, cfg)

    @jax.jit
    def run(state: _TrainState, stats: FeatureStats, windows: jax.Array, keys: jax.Array):
        return jax.lax.scan(lambda s, k: step(stats, windows, s, k), state, keys)

    state, losses = run(_TrainState(net, optimizer.init(net)), stats, windows,
                        jax.random.split(key_train, cfg.steps))
    return MotionAEParams(net=state.net, stats=stats), losses
