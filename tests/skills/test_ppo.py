"""Skill PPO: the teacher's loss plus the weighted diversity loss, and one SGD step."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.rl.ppo_loss import (
    PPOHyper,
    PPOLossConfig,
    init_train_state,
    make_optimizer,
    ppo_loss,
)
from ghost_jax.rl.types import PPOBatch
from ghost_jax.skills import (
    SkillNetworkConfig,
    make_skill_actor_critic,
    policy_diversity_loss,
    sample_latents,
    with_latent,
)
from ghost_jax.skills.ppo import skill_ppo_loss, skill_sgd_step

D = 3
CFG = SkillNetworkConfig(latent_size=D, style_hidden=(8,), actor_hidden=(16,),
                         critic_hidden=(16,), init_scheme="lecun", init_log_std=-1.0)


def _batch(key: jax.Array, m: int = 32) -> PPOBatch:
    k = jax.random.split(key, 6)
    obs = with_latent(jax.random.normal(k[0], (m, 4)), sample_latents(k[1], m, D))
    critic_obs = with_latent(jax.random.normal(k[2], (m, 5)), obs[:, -D:])
    action = jax.random.normal(k[3], (m, 2))
    return PPOBatch(obs=obs, critic_obs=critic_obs, action=action,
                    log_prob=jnp.full((m,), -2.0), action_mean=jnp.zeros((m, 2)),
                    action_log_std=jnp.full((m, 2), -1.0), value=jnp.zeros((m,)),
                    advantage=jax.random.normal(k[4], (m,)),
                    ret=jax.random.normal(k[5], (m,)))


def test_skill_ppo_loss__adds_weighted_diversity():
    net = make_skill_actor_critic(CFG, 4, 5, 2)
    params = jax.jit(net.init)(jax.random.PRNGKey(0))
    batch, hyper, key = _batch(jax.random.PRNGKey(1)), PPOHyper(), jax.random.PRNGKey(2)

    @jax.jit
    def parts(p):
        skill, metrics = skill_ppo_loss(p, batch, net, hyper, key, D, 0.5)
        base, _ = ppo_loss(p, batch, net, hyper)
        div = policy_diversity_loss(net, p, batch.obs[:, :-D], batch.obs[:, -D:], key)
        return skill, metrics["diversity_loss"], base, div

    skill, logged, base, div = parts(params)
    np.testing.assert_allclose(logged, div, rtol=1e-6)
    np.testing.assert_allclose(skill, base + 0.5 * div, rtol=1e-6)


def test_skill_sgd_step__updates_actor_critic_and_style():
    net = make_skill_actor_critic(CFG, 4, 5, 2)
    params = jax.jit(net.init)(jax.random.PRNGKey(0))
    cfg = PPOLossConfig(adaptive_kl=False)
    optimizer = make_optimizer(cfg, 1e-3)
    state = init_train_state(params, optimizer, PPOHyper(lr=1e-3))
    step = jax.jit(skill_sgd_step, static_argnums=(3, 4, 6, 7, 8))
    new, metrics = step(state, _batch(jax.random.PRNGKey(1)), PPOHyper(lr=1e-3), optimizer,
                        net, jax.random.PRNGKey(2), D, 0.01, cfg)
    assert int(new.step) == 1 and np.isfinite(float(metrics["loss"]))
    for path in (("actor", "style", "hidden_0", "kernel"), ("critic", "hidden_0", "kernel")):
        old_leaf, new_leaf = params, new.params
        for k in path:
            old_leaf, new_leaf = old_leaf[k], new_leaf[k]
        assert not np.allclose(old_leaf, new_leaf), path
    np.testing.assert_allclose(metrics["learning_rate"], 1e-3, rtol=1e-6)
