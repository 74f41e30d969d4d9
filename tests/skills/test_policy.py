"""The skill actor-critic: style branch in the actor only, shapes, the PPO interface."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.nets import act
from ghost_jax.skills import (
    SkillNetworkConfig,
    make_skill_actor_critic,
    policy_diversity_loss,
    sample_latents,
    with_latent,
)
from ghost_jax.skills.policy import SkillNetworkConfigError

CFG = SkillNetworkConfig(latent_size=7, style_hidden=(16, 8), actor_hidden=(32, 16),
                         critic_hidden=(24,), init_scheme="lecun")


def test_skill_actor_critic__style_branch_in_actor_only_and_shapes():
    net = make_skill_actor_critic(CFG, obs_size=10, critic_obs_size=13, action_size=5)
    params = jax.jit(net.init)(jax.random.PRNGKey(0))
    assert (net.obs_size, net.critic_obs_size) == (17, 20)
    actor, critic = params["actor"], params["critic"]
    assert set(actor) == {"style", "trunk"}
    assert actor["style"]["hidden_0"]["kernel"].shape == (7, 16)
    assert actor["style"]["out"]["kernel"].shape == (8, 7)
    assert actor["trunk"]["hidden_0"]["kernel"].shape == (10 + 7, 32)
    assert actor["trunk"]["out"]["kernel"].shape == (16, 5)
    assert "style" not in critic and critic["hidden_0"]["kernel"].shape == (13 + 7, 24)
    np.testing.assert_allclose(params["log_std"], -2.9)
    obs = jax.random.normal(jax.random.PRNGKey(1), (4, 10))
    z = sample_latents(jax.random.PRNGKey(2), 4, 7)
    out = jax.jit(act, static_argnums=0)(net, params, jax.random.PRNGKey(3),
                                         with_latent(obs, z))
    assert out.action.shape == (4, 5) and out.log_prob.shape == (4,)
    assert jax.jit(net.critic_apply)(params, jnp.zeros((4, 20))).shape == (4,)


def test_skill_actor__latent_enters_through_tanh_style():
    net = make_skill_actor_critic(CFG, 3, 3, 2)
    params = jax.jit(net.init)(jax.random.PRNGKey(0))
    obs = jnp.ones((1, 3))
    z1, z2 = sample_latents(jax.random.PRNGKey(1), 2, 7)
    apply = jax.jit(net.actor_apply)
    mu1, _ = apply(params, with_latent(obs, z1[None]))
    mu2, _ = apply(params, with_latent(obs, z2[None]))
    assert not np.allclose(mu1, mu2)
    # replacing the style MLP's output with its tanh bound shows it is squashed: a huge output
    # bias gives the same μ as a slightly smaller huge one
    big = jax.tree.map(lambda v: v, params)
    big["actor"]["style"]["out"]["bias"] = jnp.full((7,), 50.0)
    bigger = jax.tree.map(lambda v: v, big)
    bigger["actor"]["style"]["out"]["bias"] = jnp.full((7,), 80.0)
    np.testing.assert_allclose(apply(big, with_latent(obs, z1[None]))[0],
                               apply(bigger, with_latent(obs, z1[None]))[0],
                               rtol=1e-6)


def test_policy_diversity_loss__finite_with_actor_gradient():
    net = make_skill_actor_critic(CFG, 4, 4, 3)
    params = jax.jit(net.init)(jax.random.PRNGKey(0))
    obs = jax.random.normal(jax.random.PRNGKey(1), (8, 4))
    z = sample_latents(jax.random.PRNGKey(2), 8, 7)
    loss, grad = jax.jit(jax.value_and_grad(
        lambda p: policy_diversity_loss(net, p, obs, z, jax.random.PRNGKey(3))))(params)
    assert np.isfinite(float(loss))
    assert float(jnp.abs(grad["actor"]["style"]["hidden_0"]["kernel"]).sum()) > 0
    assert float(jnp.abs(grad["critic"]["hidden_0"]["kernel"]).sum()) == 0


def test_skill_network_config_errors():
    with pytest.raises(SkillNetworkConfigError):
        SkillNetworkConfig(latent_size=0)
    with pytest.raises(SkillNetworkConfigError):
        make_skill_actor_critic(CFG, 0, 3, 2)
