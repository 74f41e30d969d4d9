"""Discriminators: hand-computed GAN terms, DRAIL's logit on a hand-built ε-network, K-draw
variance, antithetic timesteps, the schedule's β clip, config errors."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.skills import (
    DiscriminatorConfigError,
    DrailConfig,
    GanConfig,
    make_discriminator,
    reward_from_logit,
    transition_features,
)
from ghost_jax.skills.drail import antithetic_timesteps, drail_schedule


def softplus(v: np.ndarray) -> np.ndarray:
    return np.log1p(np.exp(v))


def test_gan_loss__linear_network_hand_values():
    cfg = GanConfig(hidden=())
    disc = make_discriminator(cfg, 2)
    params = {"out": {"kernel": jnp.array([[1.0], [-2.0]]), "bias": jnp.array([0.5])}}
    expert = jnp.array([[1.0, 0.0], [0.0, 1.0]])  # logits 1.5, -1.5
    agent = jnp.array([[0.0, 0.0]])  # logit 0.5
    loss, m = jax.jit(disc.loss)(params, expert, agent, jax.random.PRNGKey(0))
    bce_expert = np.mean(softplus(-np.array([1.5, -1.5])))
    bce_agent = softplus(0.5)
    # ∇_x ℓ = w everywhere: ‖w‖² = 5 = GP; ‖w_out‖² = 5; Σ‖W‖² = 5 (the only kernel)
    expected = 0.5 * (bce_expert + bce_agent) + 5.0 * 5.0 + 0.01 * 5.0 + 1e-4 * 5.0
    np.testing.assert_allclose(m["bce_expert"], bce_expert, rtol=1e-6)
    np.testing.assert_allclose(m["bce_agent"], bce_agent, rtol=1e-6)
    np.testing.assert_allclose([m["grad_penalty"], m["logit_reg"], m["weight_decay"]], 5.0,
                               rtol=1e-6)
    np.testing.assert_allclose(loss, expected, rtol=1e-6)
    np.testing.assert_allclose([m["expert_accuracy"], m["agent_accuracy"]], [0.5, 0.0])
    # reward −2·log(max(1 − σ(ℓ), 1e-4)) = 2·softplus(ℓ) while 1 − σ(ℓ) > 1e-4
    np.testing.assert_allclose(jax.jit(disc.reward)(params, expert, jax.random.PRNGKey(0)),
                               2.0 * softplus(np.array([1.5, -1.5])), rtol=1e-6)


def test_gan_grad_penalty__matches_numpy_finite_differences():
    cfg = GanConfig(hidden=(3,), activation="tanh", weight_decay=0.0, logit_reg=0.0)
    disc = make_discriminator(cfg, 2)
    params = disc.init(jax.random.PRNGKey(3))
    p = jax.tree.map(np.asarray, params)
    expert = np.array([[0.3, -0.7], [1.2, 0.4], [-0.5, 0.9]], np.float64)

    def logit(x: np.ndarray) -> np.ndarray:
        h = np.tanh(x @ p["hidden_0"]["kernel"] + p["hidden_0"]["bias"])
        return (h @ p["out"]["kernel"] + p["out"]["bias"])[..., 0]

    h = 1e-5
    grads = np.stack([(logit(expert + h * e) - logit(expert - h * e)) / (2 * h)
                      for e in np.eye(2)], axis=-1)
    _, m = jax.jit(disc.loss)(params, jnp.asarray(expert, jnp.float32),
                     jnp.asarray(expert[:1], jnp.float32), jax.random.PRNGKey(0))
    np.testing.assert_allclose(m["grad_penalty"], np.mean(np.sum(grads**2, -1)), rtol=1e-4)


def _hand_drail(a_scale: float, draws: int, kind: str = "airl"):
    """DRAIL with one ELU hidden unit that sees only the code: ε̂(c−) = 0,
    ε̂(c+) = elu(10·a)·k, independent of x_t and t."""
    cfg = DrailConfig(hidden=(1,), num_steps=10, reward_draws=draws, reward_kind=kind)
    disc = make_discriminator(cfg, 3)
    params = disc.init(jax.random.PRNGKey(0))
    k = jnp.array([[1.0, -2.0, 0.5]])
    kernel = jnp.zeros((3 + 10, 1)).at[3:].set(a_scale)
    params = {**params,
              "hidden_0": {"kernel": kernel, "bias": jnp.zeros((1,))},
              "t_embed_0": {"embedding": jnp.zeros((10, 1))},
              "out": {"kernel": k, "bias": jnp.zeros((3,))}}
    amplitude = float(jax.nn.elu(10.0 * a_scale))
    return disc, params, amplitude * np.asarray(k[0])


def test_drail__zero_network_gives_chance_loss_and_rewards():
    disc, params, _ = _hand_drail(0.0, draws=1)
    x = jnp.ones((4, 3))
    loss, _ = jax.jit(disc.loss)(params, x, -x, jax.random.PRNGKey(1))
    np.testing.assert_allclose(loss, 2.0 * np.log(2.0), rtol=1e-6)  # ℓ = 0 on both halves
    np.testing.assert_allclose(jax.jit(disc.prob)(params, x, jax.random.PRNGKey(2)), 0.5,
                               atol=1e-6)
    np.testing.assert_allclose(reward_from_logit(jnp.zeros(2), "lacoloco", 2.0),
                               2.0 * np.log(2.0), rtol=1e-6)


def test_drail_logit__sign_mean_and_k_draw_variance_match_hand_values():
    # ℓ = L(c−) − L(c+) = mean_j (ε_j² − (ε_j − m_j)²) = mean_j (2 m_j ε_j − m_j²) with m = ε̂(c+)
    x = jnp.zeros((2000, 3))
    for draws in (1, 8):
        disc, params, m = _hand_drail(0.05, draws)
        logit = jax.jit(disc.logit)(params, x, jax.random.PRNGKey(draws))
        mean = -np.mean(m**2)
        var = 4.0 * np.sum(m**2) / 9.0 / draws  # Var(2/X Σ m_j ε_j) / K, X = 3
        np.testing.assert_allclose(np.mean(logit), mean, atol=5 * np.sqrt(var / x.shape[0]))
        np.testing.assert_allclose(np.var(logit), var, rtol=0.15)


def test_antithetic_timesteps__pairs_mirror():
    t = antithetic_timesteps(jax.random.PRNGKey(0), (6, 5), 100)
    np.testing.assert_array_equal(t[3:], 99 - t[:3])
    odd = antithetic_timesteps(jax.random.PRNGKey(0), (5,), 100)
    np.testing.assert_array_equal(odd[3:], 99 - odd[:2])
    assert int(t.min()) >= 0 and int(t.max()) <= 99


def test_drail_schedule__betas_clipped_and_monotone():
    sched = drail_schedule(DrailConfig())
    betas = np.asarray(sched.betas)
    assert sched.num_steps == 1000
    assert betas.min() >= 1e-4 * (1 - 1e-5) and betas.max() <= 0.9999 + 1e-6
    assert np.all(np.diff(np.asarray(sched.alphas_cumprod)) < 0)


def test_bad_configs_and_shapes_raise():
    with pytest.raises(DiscriminatorConfigError):
        DrailConfig(reward_draws=0)
    with pytest.raises(DiscriminatorConfigError):
        GanConfig(reward_kind="bogus")  # type: ignore[arg-type]
    with pytest.raises(DiscriminatorConfigError):
        make_discriminator("gan", 2)  # type: ignore[arg-type]
    disc = make_discriminator(GanConfig(hidden=(4,)), 2)
    params = disc.init(jax.random.PRNGKey(0))
    with pytest.raises(DiscriminatorConfigError, match=r"\(B, 2\)"):
        jax.jit(disc.reward)(params, jnp.zeros((3, 5)), jax.random.PRNGKey(0))
    with pytest.raises(DiscriminatorConfigError):
        transition_features(jnp.zeros((2, 3)), jnp.zeros((2, 4)))
    np.testing.assert_array_equal(transition_features(jnp.zeros((2, 3)), jnp.ones((2, 3)))[0],
                                  [0, 0, 0, 1, 1, 1])
