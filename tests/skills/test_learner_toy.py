"""The discriminator + encoder learner on the 2-D toy (expert ring vs. agent blob steered by
z): both discriminators separate them, rewards favour expert points, the encoder recovers z,
and DRAIL's K-draw reward has a lower variance than one draw."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.skills import (
    DrailConfig,
    EncoderConfig,
    GanConfig,
    SkillUpdateConfig,
    make_discriminator,
    make_encoder,
    make_skill_learner,
    sample_latents,
)
from ghost_jax.testing.skill_toy import agent_blob, auc, expert_ring

BATCH = 128
STEPS = 200
CONFIGS = {
    "drail": DrailConfig(hidden=(32, 32), num_steps=1000, reward_draws=8),
    "gan": GanConfig(hidden=(32, 32)),
}


@functools.cache
def _train(kind: str):
    disc = make_discriminator(CONFIGS[kind], 2)
    encoder = make_encoder(EncoderConfig(hidden=(16,), latent_size=2), 2)
    learner = make_skill_learner(disc, encoder, SkillUpdateConfig(
        disc_lr=3e-3, enc_lr=3e-3, replay_capacity=1024, replay_keep_prob=0.5))

    def step(state, key):
        key_e, key_z, key_a, key_u = jax.random.split(key, 4)
        z = sample_latents(key_z, BATCH, 2)
        agent = agent_blob(key_a, z)
        state, metrics = learner.update(state, expert_ring(key_e, BATCH), agent, z, key_u)
        return learner.store(state, agent, jax.random.fold_in(key_u, 1)), metrics

    @jax.jit
    def train(key):
        key_init, key_steps = jax.random.split(key)
        return jax.lax.scan(step, learner.init(key_init), jax.random.split(key_steps, STEPS))

    state, metrics = train(jax.random.PRNGKey(0))
    return disc, encoder, state, metrics


@pytest.mark.parametrize("kind", ["drail", "gan"])
def test_learner__separates_toy_and_encoder_recovers_latent(kind):
    disc, encoder, state, metrics = _train(kind)
    assert int(state.step) == STEPS
    # replay: every sample kept until the buffer (1024) fills, then half of them
    assert int(state.replay.count) > 1024
    assert np.all(np.isfinite(np.asarray(metrics["disc/loss"])))
    key_e, key_z, key_a, key_r1, key_r2 = jax.random.split(jax.random.PRNGKey(7), 5)
    z = sample_latents(key_z, 512, 2)
    expert, agent = expert_ring(key_e, 512), agent_blob(key_a, z)
    logit = jax.jit(disc.logit)
    # measured on this toy: AUC 0.95–0.96 for both after 200 steps (2-core CPU)
    assert auc(logit(state.disc_params, expert, key_r1),
               logit(state.disc_params, agent, key_r2)) > 0.9
    reward = jax.jit(disc.reward)
    assert (float(jnp.mean(reward(state.disc_params, expert, key_r1)))
            > float(jnp.mean(reward(state.disc_params, agent, key_r2))))
    alignment = jnp.mean(jnp.sum(encoder.mean_direction(state.enc_params, agent) * z, -1))
    assert float(alignment) > 0.8
    enc_reward = encoder.reward(state.enc_params, agent, z)
    assert float(jnp.min(enc_reward)) >= 0.0


def test_drail_reward__k_draws_lower_variance_than_one():
    _, _, state, _ = _train("drail")
    points = jnp.concatenate([expert_ring(jax.random.PRNGKey(1), 32),
                              agent_blob(jax.random.PRNGKey(2), 0.5 * jnp.ones((32, 2)))])

    def reward_variance(draws: int) -> float:
        d = make_discriminator(DrailConfig(hidden=(32, 32), reward_draws=draws), 2)
        keys = jax.random.split(jax.random.PRNGKey(3), 64)
        rewards = jax.jit(jax.vmap(d.reward, in_axes=(None, None, 0)))(
            state.disc_params, points, keys)  # (64 keys, 64 points)
        return float(jnp.mean(jnp.var(rewards, axis=0)))

    one, eight = reward_variance(1), reward_variance(8)
    assert eight < 0.5 * one, (one, eight)
