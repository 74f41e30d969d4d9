"""Skill latents: unit norm and uniform on the sphere, hold intervals within bounds and
resampling on reset, the ε-greedy split's probabilities and fractions."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.skills import (
    epsilon_greedy_actions,
    init_latents,
    sample_latents,
    step_latents,
    stochastic_action_probs,
)
from ghost_jax.skills.latent import LatentConfigError


def test_sample_latents__unit_norm_and_isotropic():
    z = sample_latents(jax.random.PRNGKey(0), 20_000, 7)
    np.testing.assert_allclose(jnp.linalg.norm(z, axis=-1), 1.0, rtol=1e-5)
    # uniform on S^6: E z = 0, E z zᵀ = I/7 (std of a coordinate mean ≈ 0.378/√20000 ≈ 0.003)
    np.testing.assert_allclose(jnp.mean(z, axis=0), 0.0, atol=0.015)
    np.testing.assert_allclose(z.T @ z / z.shape[0], np.eye(7) / 7, atol=0.01)


def test_step_latents__holds_between_redraws_and_intervals_in_bounds():
    num, steps = 256, 400
    state = init_latents(jax.random.PRNGKey(0), num, 7, 1, 150)
    assert int(state.steps_left.min()) >= 1 and int(state.steps_left.max()) <= 150

    def body(s, key):
        new, redrawn = step_latents(s, key)
        held = jnp.all(new.z == s.z, axis=-1)
        return new, (redrawn, held, new.steps_left)

    _, (redrawn, held, left) = jax.jit(lambda s, k: jax.lax.scan(body, s, k))(
        state, jax.random.split(jax.random.PRNGKey(1), steps))
    redrawn, held = np.asarray(redrawn), np.asarray(held)
    assert np.all(held | redrawn) and not np.any(held & redrawn)
    assert int(left.min()) >= 1 and int(left.max()) <= 150
    gaps = np.concatenate([np.diff(np.flatnonzero(redrawn[:, i])) for i in range(num)])
    assert gaps.min() >= 1 and gaps.max() <= 150
    # U{1..150}: mean 75.5; the gaps seen in 400 steps are biased short, but span the range
    assert gaps.min() <= 3 and gaps.max() >= 140


def test_step_latents__reset_redraws_at_once():
    state = init_latents(jax.random.PRNGKey(0), 4, 3, 100, 150)
    reset = jnp.array([True, False, False, True])
    new, redrawn = jax.jit(step_latents, static_argnums=(3, 4))(
        state, jax.random.PRNGKey(1), reset, 100, 150)
    np.testing.assert_array_equal(redrawn, reset)
    np.testing.assert_array_equal(new.z[1:3], state.z[1:3])
    np.testing.assert_array_equal(new.steps_left[1:3], state.steps_left[1:3] - 1)
    assert not np.any(np.all(new.z[reset] == state.z[reset], axis=-1))


def test_stochastic_action_probs__formula_and_ends():
    probs = stochastic_action_probs(11)
    i = np.arange(11)
    expected = 1.0 - np.exp(10.0 * (i / 10.0 - 1.0))
    expected[0], expected[-1] = 1.0, 0.0
    np.testing.assert_allclose(probs, expected, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(stochastic_action_probs(1), [1.0])
    with pytest.raises(LatentConfigError):
        stochastic_action_probs(0)


def test_epsilon_greedy__fractions_and_mean_actions():
    n = 101
    probs = stochastic_action_probs(n)
    sampled, mean = jnp.ones((n, 2)), jnp.zeros((n, 2))
    masks = jax.vmap(lambda k: epsilon_greedy_actions(k, probs, sampled, mean)[1])(
        jax.random.split(jax.random.PRNGKey(0), 2000))
    # per env the stochastic fraction ≈ p_i (Bernoulli, 2000 draws: std ≤ 0.011)
    np.testing.assert_allclose(jnp.mean(masks, axis=0), probs, atol=0.05)
    # overall: mean_i p_i = 1 − mean exp(...) ≈ 0.90 for N = 101
    np.testing.assert_allclose(jnp.mean(masks), jnp.mean(probs), atol=0.005)
    actions, mask = epsilon_greedy_actions(jax.random.PRNGKey(1), probs, sampled, mean)
    np.testing.assert_array_equal(actions[:, 0], mask)


def test_bad_intervals_raise():
    with pytest.raises(LatentConfigError):
        init_latents(jax.random.PRNGKey(0), 2, 7, 0, 150)
    with pytest.raises(LatentConfigError):
        sample_latents(jax.random.PRNGKey(0), 2, 0)
