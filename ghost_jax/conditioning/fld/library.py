"""FLD latents of a whole motion library, one per control step, with or without the online
fallback.

``library_latents(encoder, params, lib)`` is the FLD counterpart of
``motion_ae.encode_library``: row ``lib.clip_start[c] + t`` is the latent of control step t of
clip c, read from the window of frames t .. t+H-1 of that clip (edge-repeated at its end,
``motion_ae.library_windows``), so an env looks latents up with the index it uses for the
reference.

**Streaming with the fallback** (``fallback_steps`` k > 0): step t reads the H + k - 1 frames
from t and computes their k-step dynamics error (``encoder.dynamics_error``). The first step of
a clip always takes its window's parameters; a later step takes them when the error is below
``threshold``, else it keeps the previous step's θ and advances its phase by one frame
(f·dt), exactly ``encoder.fallback_update`` applied step after step. The errors do not depend
on what was kept, so they are computed for every step at once and only the choice is a scan.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.conditioning.fld.encoder import (
    FALLBACK_THRESHOLD,
    FLDEncoder,
    FLDEncoderParams,
    dynamics_error,
)
from ghost_jax.conditioning.fld.features import fld_features
from ghost_jax.conditioning.fld.model import PeriodicParams
from ghost_jax.conditioning.motion_ae import library_windows
from ghost_jax.motion.library import MotionLibrary

BATCH = 2048  # windows per compiled call (the last chunk is padded: one compile per library)


def _batched(fn, x: np.ndarray, batch: int = BATCH):
    """``fn`` over the leading axis of ``x`` in fixed-size chunks; outputs concatenated."""
    n = x.shape[0]
    size = min(batch, n)
    pad = (-n) % size
    x = np.concatenate([x, np.repeat(x[-1:], pad, axis=0)]) if pad else x
    outs = [fn(x[i : i + size]) for i in range(0, x.shape[0], size)]
    return jax.tree.map(lambda *parts: jnp.concatenate(parts)[:n], *outs)


def clip_firsts(lib: MotionLibrary) -> np.ndarray:
    """(N,) bool: True at the first frame of every clip of ``lib``."""
    first = np.zeros(int(lib.frames.joint_pos.shape[0]), bool)
    first[np.asarray(lib.clip_start)] = True
    return first


@jax.jit
def hold_rejected(p: PeriodicParams, accepted: jax.Array, dt: float) -> PeriodicParams:
    """Per step (N leading axis, in time order): ``p[i]`` where ``accepted[i]``, else the
    previous step's output with its phase advanced by f·dt (θ kept)."""

    def step(prev: PeriodicParams, x: tuple[PeriodicParams, jax.Array]):
        new, ok = x
        kept = prev._replace(phase=prev.phase + prev.f * dt)
        out = PeriodicParams(*(jnp.where(ok, a, b) for a, b in zip(new, kept, strict=True)))
        return out, out

    first = PeriodicParams(*(x[0] for x in p))
    _, out = jax.lax.scan(step, first, (p, accepted))
    return out


def library_parameters(
    encoder: FLDEncoder, params: FLDEncoderParams, lib: MotionLibrary,
    fallback_steps: int = 0, threshold: float = FALLBACK_THRESHOLD,
) -> tuple[PeriodicParams, np.ndarray]:
    """Periodic parameters (each (N, C), phase at the step's frame) of every frame of ``lib``,
    and (N,) bool whether each step took its own window (all True without the fallback)."""
    if fallback_steps < 0:
        raise ValueError(f"fallback steps {fallback_steps}: expected >= 0 (0: no fallback)")
    model = encoder.model
    features = np.asarray(fld_features(lib))
    if features.shape[-1] != model.num_features:
        raise ValueError(f"the motions give {features.shape[-1]} FLD features per frame, the "
                         f"FLD run was trained on {model.num_features}")
    if fallback_steps == 0:
        windows = np.asarray(library_windows(lib, model.window, features))
        p = _batched(jax.jit(lambda w: encoder.parameters(params, w)), windows)
        return p, np.ones(windows.shape[0], bool)
    seqs = np.asarray(library_windows(lib, model.window + fallback_steps - 1, features))

    @jax.jit
    def errors(x: jax.Array) -> tuple[jax.Array, PeriodicParams]:
        err, _ = jax.vmap(lambda s: dynamics_error(model, params.fld, s, fallback_steps))(x)
        return err, encoder.parameters(params, x[:, : model.window])

    err, p = _batched(errors, seqs)
    accepted = (np.asarray(err) < threshold) | clip_firsts(lib)
    return hold_rejected(p, jnp.asarray(accepted), model.dt), accepted


def library_latents(
    encoder: FLDEncoder, params: FLDEncoderParams, lib: MotionLibrary,
    fallback_steps: int = 0, threshold: float = FALLBACK_THRESHOLD,
) -> jax.Array:
    """(N, 5C) FLD latent of every frame of ``lib``, in library order (module docstring)."""
    p, _ = library_parameters(encoder, params, lib, fallback_steps, threshold)
    return jax.jit(encoder.latent)(params, p)
