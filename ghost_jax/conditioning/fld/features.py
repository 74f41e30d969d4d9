"""FLD state features per frame and the windows FLD trains on.

The FLD report's state (method card C): base linear velocity (3) and angular velocity (3) in
the **base** frame, projected gravity (3) and joint positions (J); base position and
orientation are left out. For the G1 (J = 29), D = 38. Layout (``fld_feature_slices``):

    root_lin_vel (3) | root_ang_vel (3) | gravity (3) | joint_pos (J)

The frames come from a ``MotionLibrary`` (velocities differentiated when it was built), with the
same ``ghost_jax.math`` rotations ``motion_ae.motion_features`` uses; standardisation reuses
``motion_ae.feature_stats``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax import math as gmath
from ghost_jax.motion.library import MotionLibrary

GROUPS = ("root_lin_vel", "root_ang_vel", "gravity", "joint_pos")
# The report's "geometric" loss weights per group.
GROUP_WEIGHTS = {"root_lin_vel": 2.0, "root_ang_vel": 0.5, "gravity": 1.0, "joint_pos": 1.0}


def fld_feature_slices(num_joints: int) -> dict[str, slice]:
    """Where each group sits in an FLD feature vector."""
    sizes = {"root_lin_vel": 3, "root_ang_vel": 3, "gravity": 3, "joint_pos": num_joints}
    out, start = {}, 0
    for name, size in sizes.items():
        out[name] = slice(start, start + size)
        start += size
    return out


def feature_weights(num_joints: int, weights: dict[str, float] | None = None) -> np.ndarray:
    """(D,) per-feature loss weight from per-group weights (``GROUP_WEIGHTS`` by default)."""
    weights = GROUP_WEIGHTS if weights is None else weights
    out = np.zeros(9 + num_joints, np.float32)
    for name, s in fld_feature_slices(num_joints).items():
        out[s] = weights[name]
    return out


@jax.jit
def fld_features(lib: MotionLibrary) -> jax.Array:
    """(N, 9 + J) FLD state of every frame of ``lib`` (layout: ``fld_feature_slices``)."""
    f = lib.frames
    return jnp.concatenate(
        [gmath.inv_rotate(f.root_lin_vel, f.root_quat),
         gmath.inv_rotate(f.root_ang_vel, f.root_quat),
         gmath.gravity_in_frame(f.root_quat),
         f.joint_pos], axis=-1)


def window_starts(lengths: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """(M,) global first frames of every window of ``length`` frames lying inside one clip."""
    parts = [s + np.arange(n - length + 1) for s, n in zip(starts, lengths, strict=True)
             if n >= length]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def fld_windows(lib: MotionLibrary, length: int, features: jax.Array | None = None
                ) -> jax.Array:
    """(M, length, D): every window of ``length`` frames that lies inside one clip of ``lib``.

    Unlike ``motion_ae.library_windows`` no window is edge-padded: a propagated window must be
    real motion. Clips shorter than ``length`` give none (``motion.preprocess`` wraps them).
    """
    features = fld_features(lib) if features is None else features
    first = window_starts(np.asarray(lib.clip_length), np.asarray(lib.clip_start), length)
    if first.size == 0:
        raise ValueError(f"no clip has {length} frames (H + N - 1); wrap short clips first")
    return features[first[:, None] + np.arange(length)[None, :]]
