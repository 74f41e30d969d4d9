"""The high-level tasks' pure pieces on hand examples: target boxes, rewards, observations."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.skills.hlc import (
    HlcConfig,
    HlcConfigError,
    box_at,
    heading_reward,
    reach_reward,
    reach_target,
    task_obs,
)

YAW90 = jnp.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # wxyz, +90° about z


def test_box_interpolates_with_the_level():
    easy = ((0.0, 1.0), (0.0, 2.0), (1.0, 1.0))
    full = ((2.0, 3.0), (-2.0, 2.0), (0.0, 2.0))
    lo, hi = box_at(jnp.float32(0.5), easy, full)
    np.testing.assert_allclose(lo, [1.0, -1.0, 0.5])
    np.testing.assert_allclose(hi, [2.0, 2.0, 1.5])
    lo, hi = box_at(jnp.float32(7.0), easy, full)  # clipped to the full box
    np.testing.assert_allclose(lo, [2.0, -2.0, 0.0])


def test_reach_target_is_in_the_heading_frame():
    cfg = HlcConfig(easy_box=((1.0, 1.0), (0.5, 0.5), (0.9, 0.9)))  # a point box at level 0
    root = jnp.array([1.0, 2.0, 0.8])
    target = reach_target(jax.random.PRNGKey(0), root, YAW90, jnp.float32(0.0), cfg)
    # facing +y: 1 m ahead is +y, 0.5 m to the left is -x; the height is absolute
    np.testing.assert_allclose(target, [0.5, 3.0, 0.9], atol=1e-6)
    np.testing.assert_allclose(task_obs("reach", root, YAW90, target, jnp.zeros(3)),
                               [1.0, 0.5, 0.1], atol=1e-6)


def test_reach_reward_uses_the_plain_distance():
    reward, dist = reach_reward(jnp.array([0.0, 0.0, 1.0]), jnp.array([0.03, 0.04, 1.0]), 0.1)
    assert float(dist) == pytest.approx(0.05)
    assert float(reward) == pytest.approx(np.exp(-0.5), rel=1e-6)


def test_heading_reward_and_observation():
    command = jnp.array([0.0, 1.0, 0.8])  # walk along +y at 0.8 m/s
    assert float(heading_reward(jnp.array([0.0, 0.8, 0.0]), command)) == pytest.approx(1.0)
    # standing still: 0.7·exp(−0.64/0.25) + 0.3
    assert float(heading_reward(jnp.zeros(3), command)) == pytest.approx(
        0.7 * np.exp(-0.64 / 0.25) + 0.3, rel=1e-6)
    # a robot facing +y sees the command straight ahead
    np.testing.assert_allclose(task_obs("heading", jnp.zeros(3), YAW90, jnp.zeros(3), command),
                               [1.0, 0.0, 0.8], atol=1e-6)


def test_bad_task_is_refused():
    with pytest.raises(HlcConfigError, match="task"):
        HlcConfig(task="dance")
