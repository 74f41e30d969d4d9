"""The skill reward through CaT (hard foot-force constraint) and the learner's checks."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.skills import (
    EncoderConfig,
    GanConfig,
    SkillRewardConfig,
    SkillUpdateConfig,
    foot_force_termination,
    make_discriminator,
    make_encoder,
    make_skill_learner,
    skill_reward,
)
from ghost_jax.skills.update import SkillUpdateConfigError
from ghost_jax.teacher import init_cat

FORCES = jnp.array([[120.0, 160.0], [0.0, 150.0], [400.0, 10.0]])  # (N=3, F=2), N
BODY_WEIGHT = 100.0  # limit 1.5·100 = 150 N per foot


def test_foot_force_termination__hard_constraint_delta():
    terminate = jax.jit(foot_force_termination, static_argnums=(2, 4))
    cfg = SkillRewardConfig(p_final=1.0)
    # p_max = 1 (ramp done): δ = 1 wherever a foot exceeds 150 N, whatever the excess
    _, delta = terminate(init_cat(2), FORCES, BODY_WEIGHT, 30_000, cfg)
    np.testing.assert_allclose(delta, [1.0, 0.0, 1.0])
    # LaCoLoco's ramp: p_max = 0.1·min(15 000/30 000, 1) = 0.05
    _, delta = terminate(init_cat(2), FORCES, BODY_WEIGHT, 15_000, SkillRewardConfig())
    np.testing.assert_allclose(delta, [0.05, 0.0, 0.05], rtol=1e-6)
    # force vectors (N, F, 3) work too
    vectors = jnp.stack([jnp.zeros_like(FORCES), jnp.zeros_like(FORCES), FORCES], axis=-1)
    _, delta = terminate(init_cat(2), vectors, BODY_WEIGHT, 60_000, cfg)
    np.testing.assert_allclose(delta, [1.0, 0.0, 1.0])


def test_skill_reward__both_terms_scaled_by_one_minus_delta():
    disc = make_discriminator(GanConfig(hidden=()), 3)
    disc_params = {"out": {"kernel": jnp.array([[1.0], [0.0], [0.0]]), "bias": jnp.zeros(1)}}
    enc = make_encoder(EncoderConfig(hidden=(), latent_size=3), 3)
    enc_params = {"out": {"kernel": jnp.eye(3), "bias": jnp.zeros(3)}}
    x = jnp.array([[0.0, 1.0, 0.0], [2.0, 0.0, 0.0]])  # ℓ = 0, 2; μ_q = e1, e0
    z = jnp.array([[0.0, 0.8, 0.6], [1.0, 0.0, 0.0]])  # μ_qᵀz = 0.8, 1
    delta = jnp.array([0.25, 1.0])
    reward, parts = jax.jit(skill_reward, static_argnums=(0, 2, 8))(
        disc, disc_params, enc, enc_params, x, z, delta, jax.random.PRNGKey(0),
        SkillRewardConfig())
    r_disc = -2.0 * np.log(1.0 - 1.0 / (1.0 + np.exp(-np.array([0.0, 2.0]))))
    r_enc = np.array([0.8, 1.0])
    np.testing.assert_allclose(parts["reward_disc"], r_disc * [0.75, 0.0], rtol=1e-6)
    np.testing.assert_allclose(parts["reward_enc"], r_enc * [0.75, 0.0], rtol=1e-6)
    np.testing.assert_allclose(reward, 0.5 * (r_disc + r_enc) * [0.75, 0.0], rtol=1e-6)


def test_learner__checks_widths_and_configs():
    disc = make_discriminator(GanConfig(hidden=(4,)), 3)
    with pytest.raises(SkillUpdateConfigError, match="differ"):
        make_skill_learner(disc, make_encoder(EncoderConfig(hidden=(4,)), 5),
                           SkillUpdateConfig())
    with pytest.raises(SkillUpdateConfigError):
        SkillUpdateConfig(replay_keep_prob=2.0)
    with pytest.raises(SkillUpdateConfigError):
        SkillRewardConfig(p_final=1.5)
    learner = make_skill_learner(disc, make_encoder(EncoderConfig(hidden=(4,), latent_size=2),
                                                    3), SkillUpdateConfig(replay_capacity=16))
    state = learner.init(jax.random.PRNGKey(0))
    with pytest.raises(AssertionError):  # z has 3 columns, the latent 2
        learner.update(state, jnp.zeros((4, 3)), jnp.zeros((4, 3)), jnp.zeros((4, 3)),
                       jax.random.PRNGKey(1))


def test_learner__store_fills_replay_and_update_mixes_it():
    disc = make_discriminator(GanConfig(hidden=(4,)), 3)
    enc = make_encoder(EncoderConfig(hidden=(4,), latent_size=2), 3)
    learner = make_skill_learner(disc, enc, SkillUpdateConfig(replay_capacity=8,
                                                              replay_keep_prob=0.0))
    state = jax.jit(learner.init)(jax.random.PRNGKey(0))
    update, store = jax.jit(learner.update), jax.jit(learner.store)
    z = jnp.tile(jnp.array([[1.0, 0.0]]), (4, 1))
    new, metrics = update(state, jnp.ones((4, 3)), jnp.zeros((4, 3)), z, jax.random.PRNGKey(1))
    assert int(new.step) == 1 and int(new.replay.count) == 0  # update stores nothing
    assert float(metrics["disc/grad_norm"]) > 0 and float(metrics["enc/grad_norm"]) > 0
    new = store(store(new, jnp.full((6, 3), 2.0), jax.random.PRNGKey(2)),
                jnp.full((6, 3), 3.0), jax.random.PRNGKey(3))
    # not yet full before either store: both batches are kept whole and the ring wraps
    assert int(new.replay.count) == 12 and int(new.replay.pointer) == 4
    np.testing.assert_array_equal(new.replay.data[:, 0], [3, 3, 3, 3, 2, 2, 3, 3])
    full = store(new, jnp.full((6, 3), 4.0), jax.random.PRNGKey(4))  # full: keep_prob 0
    np.testing.assert_array_equal(full.replay.data, new.replay.data)
    off = make_skill_learner(disc, enc, SkillUpdateConfig(use_replay=False))
    off_state = off.init(jax.random.PRNGKey(0))
    assert off.store(off_state, jnp.ones((4, 3)), jax.random.PRNGKey(0)) is off_state
