"""NumPy-only numbers of the student's diffusion: the cosine schedule's ᾱ and DDIM timesteps.

Shared by the JAX student (``ghost_jax.student.schedule`` / ``.sampler``) and its NumPy export
(``ghost_jax.export.numpy_student``), which must run without JAX; so this module imports NumPy
alone.
"""

from __future__ import annotations

import numpy as np


def cosine_alphas_cumprod(num_steps: int = 50, s: float = 0.008, max_beta: float = 0.999
                          ) -> np.ndarray:
    """ᾱ (T,) float64 of the iDDPM cosine schedule.

    ᾱ(u) = cos²((u + s)/(1 + s) · π/2) on u ∈ [0, 1]; β_i = min(1 − ᾱ((i+1)/T)/ᾱ(i/T),
    max_beta); ᾱ_i = Π_{j≤i} (1 − β_j).
    """
    u = np.arange(num_steps + 1, dtype=np.float64) / num_steps
    alpha_bar = np.cos((u + s) / (1.0 + s) * np.pi / 2.0) ** 2
    return np.cumprod(1.0 - np.minimum(1.0 - alpha_bar[1:] / alpha_bar[:-1], max_beta))


def ddim_timesteps(num_train_steps: int, num_sample_steps: int) -> np.ndarray:
    """(k,) int32 descending timesteps of a k-step sampler over T training steps."""
    if not 1 <= num_sample_steps <= num_train_steps:
        raise ValueError(f"need 1 <= sampling steps ({num_sample_steps}) <= T ({num_train_steps})")
    if num_sample_steps == 1:
        return np.array([num_train_steps - 1], dtype=np.int32)
    return np.round(np.linspace(num_train_steps - 1, 0, num_sample_steps)).astype(np.int32)
