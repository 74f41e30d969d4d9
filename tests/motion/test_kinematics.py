"""Offline motion kinematics: finite-difference jerk (hand-computed)."""

from __future__ import annotations

import numpy as np

from ghost_jax.motion.kinematics import jerk_norm


def test_jerk_norm_of_a_cubic_is_its_third_derivative():
    fps = 20.0
    t = np.arange(10) / fps
    x = np.stack([t**3, -2.0 * t**3], axis=-1)  # d³x/dt³ = (6, -12): norm 6·√5
    np.testing.assert_allclose(jerk_norm(x, fps), np.full(7, 6.0 * np.sqrt(5.0)), rtol=1e-9)
    bodies = np.repeat(x[:, None, :], 3, axis=1)  # (T, K, D): one norm per body
    assert jerk_norm(bodies, fps).shape == (7, 3)
