"""Conditioning encoders: feature sequence (T, F) -> one latent per control step (T, L)."""

from ghost_jax.conditioning.base import Encoder
from ghost_jax.conditioning.motion_ae import (
    FeatureStats,
    MotionAE,
    MotionAEParams,
    MotionAETrainConfig,
    clip_windows,
    encode_library,
    feature_slices,
    feature_stats,
    library_windows,
    motion_ae_loss,
    motion_features,
    num_motion_features,
    train_motion_ae,
    window_indices,
)

__all__ = [
    "Encoder",
    "FeatureStats",
    "MotionAE",
    "MotionAEParams",
    "MotionAETrainConfig",
    "clip_windows",
    "encode_library",
    "feature_slices",
    "feature_stats",
    "library_windows",
    "motion_ae_loss",
    "motion_features",
    "num_motion_features",
    "train_motion_ae",
    "window_indices",
]
