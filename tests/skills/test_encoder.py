"""vMF encoder reward and loss, and the diversity loss, on hand examples."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.skills import (
    EncoderConfig,
    diversity_loss,
    encoder_loss,
    encoder_reward,
    make_encoder,
)
from ghost_jax.skills.encoder import EncoderConfigError


def test_encoder_reward_and_loss__hand_example():
    mu_q = jnp.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    z = jnp.array([[0.6, 0.8, 0.0], [0.0, -1.0, 0.0]])  # μᵀz = 0.6, −1
    np.testing.assert_allclose(encoder_reward(mu_q, z, 2.0), [1.2, 0.0], rtol=1e-6)
    np.testing.assert_allclose(encoder_loss(mu_q, z, 5.0), -5.0 * (0.6 - 1.0) / 2, rtol=1e-6)


def test_make_encoder__linear_identity_normalises_its_input():
    enc = make_encoder(EncoderConfig(hidden=(), latent_size=3, reward_scale=1.0,
                                     loss_coef=5.0), 3)
    params = {"out": {"kernel": jnp.eye(3), "bias": jnp.zeros(3)}}
    x = jnp.array([[3.0, 4.0, 0.0], [0.0, 0.0, -2.0]])  # μ_q = (0.6, 0.8, 0), (0, 0, −1)
    z = jnp.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(enc.mean_direction(params, x),
                               [[0.6, 0.8, 0.0], [0.0, 0.0, -1.0]], rtol=1e-6)
    np.testing.assert_allclose(enc.reward(params, x, z), [0.6, 0.0], rtol=1e-6)
    loss, metrics = enc.loss(params, x, z)
    np.testing.assert_allclose(loss, -5.0 * (0.6 - 1.0) / 2, rtol=1e-6)
    np.testing.assert_allclose(metrics["encoder_alignment"], -0.2, rtol=1e-6)
    with pytest.raises(EncoderConfigError, match=r"\(B, 3\)"):
        enc.mean_direction(params, jnp.zeros((2, 4)))


def test_diversity_loss__hand_example():
    mu = jnp.array([[0.5, 2.0], [0.3, -0.3]])
    mu_other = jnp.array([[-0.5, 0.0], [0.3, -0.3]])
    z = jnp.array([[1.0, 0.0], [0.0, 1.0]])
    z_other = jnp.array([[0.0, 1.0], [0.0, 1.0]])
    # row 0: clip → (0.5, 1) vs (−0.5, 0): D_a = (1 + 1)/2 = 1; D_z = 0.5 − 0 = 0.5
    #        (1 − 1/(0.5 + 1e-5))²;  row 1: D_a = 0, D_z = 0 → (1 − 0)² = 1
    row0 = (1.0 - 1.0 / (0.5 + 1e-5)) ** 2
    np.testing.assert_allclose(diversity_loss(mu, mu_other, z, z_other), (row0 + 1.0) / 2,
                               rtol=1e-6)
    # target 2 makes row 0 almost exact: (2 − 1.99996)² ≈ 0; row 1: (2 − 0)² = 4
    np.testing.assert_allclose(diversity_loss(mu, mu_other, z, z_other, target=2.0),
                               ((2.0 - 1.0 / (0.5 + 1e-5)) ** 2 + 4.0) / 2, rtol=1e-5)


def test_encoder_config_errors():
    with pytest.raises(EncoderConfigError):
        EncoderConfig(latent_size=0)
    with pytest.raises(EncoderConfigError):
        EncoderConfig(activation="nope")
    with pytest.raises(EncoderConfigError):
        make_encoder(EncoderConfig(), 0)
    # the loss pulls μ_q toward z: one gradient step raises the alignment
    enc = make_encoder(EncoderConfig(hidden=(8,), latent_size=3), 4)
    params = jax.jit(enc.init)(jax.random.PRNGKey(0))
    x = jax.random.normal(jax.random.PRNGKey(1), (16, 4))
    z = jnp.tile(jnp.array([[1.0, 0.0, 0.0]]), (16, 1))
    loss = jax.jit(lambda p: enc.loss(p, x, z)[0])
    stepped = jax.tree.map(lambda p, g: p - 0.05 * g, params, jax.jit(jax.grad(loss))(params))
    assert float(loss(stepped)) < float(loss(params))


def test_encoder__zero_output_has_finite_gradient():
    enc = make_encoder(EncoderConfig(hidden=(4,), latent_size=3), 2)
    params = jax.jit(enc.init)(jax.random.PRNGKey(0))
    z = jnp.array([[1.0, 0.0, 0.0]])
    grad = jax.jit(jax.grad(lambda p: enc.loss(p, jnp.zeros((1, 2)), z)[0]))(params)
    assert all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree.leaves(grad))
