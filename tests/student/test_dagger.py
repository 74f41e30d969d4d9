"""A 2-iteration DAgger run on the built-in motions, for both students; determinism of DDIM."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from ghost_jax.conditioning import MotionAE, encode_library, motion_features
from ghost_jax.envs.config import TrackingConfig
from ghost_jax.envs.tracking import make_tracking_env
from ghost_jax.motion.builtin import builtin_clips
from ghost_jax.motion.library import build_library
from ghost_jax.nets.actor_critic import NetworkConfig, make_actor_critic
from ghost_jax.robots import load_robot
from ghost_jax.student.dagger import StudentConfig, make_dagger, student_inputs


@pytest.fixture(scope="module")
def setup():
    spec = load_robot("g1")
    lib = build_library(builtin_clips(spec)[:2], spec)
    env = make_tracking_env(spec, lib, TrackingConfig(history=3, future_steps=(1,)))
    features = motion_features(lib)
    ae = MotionAE(num_features=features.shape[-1], latent_dim=16, hidden=(32,))
    latents = encode_library(ae, ae.init(jax.random.PRNGKey(0)), lib)
    teacher = make_actor_critic(NetworkConfig(actor_hidden=(32,), critic_hidden=(32,)),
                                env.actor_spec.size, env.critic_spec.size, env.action_size)
    t_params = teacher.init(jax.random.PRNGKey(1))

    def teacher_policy(params, obs):
        return teacher.actor_apply(params, obs)[0]

    return env, latents, teacher_policy, t_params


@pytest.mark.parametrize("kind", ["diffusion", pytest.param("mlp", marks=pytest.mark.slow)])
def test_two_dagger_iterations(setup, kind):
    env, latents, teacher_policy, t_params = setup
    cfg = StudentConfig(kind=kind, num_envs=4, rollout_steps=4, num_epochs=1, num_minibatches=2,
                        iterations_per_update=2, width=32, depth=2, mlp_hidden=(32,),
                        beta_start=0.5, beta_iterations=2)
    dagger = make_dagger(cfg, env, teacher_policy)
    state = jax.jit(dagger.init)(jax.random.PRNGKey(2), env, latents)
    state, metrics = jax.jit(dagger.update)(state, env, latents, t_params)
    assert int(state.iteration) == 2
    for name in ("student/loss", "student/action_mse", "train/reward"):
        assert np.all(np.isfinite(np.asarray(metrics[name]))), name
    np.testing.assert_allclose(np.asarray(metrics["student/beta"]), [0.5, 0.25])
    # The student sees a latent and its proprioceptive history, never the explicit reference.
    latent, proprio = student_inputs(env, state.env_state, latents)
    assert latent.shape == (4, 16)
    assert proprio.shape == (4, 3 * (6 + 3 * env.action_size))
    # Same seeds, same step: the same actions.
    a1 = dagger.act(state.params, latent, proprio, state.seeds, 7)
    a2 = dagger.act(state.params, latent, proprio, state.seeds, 7)
    np.testing.assert_array_equal(np.asarray(a1), np.asarray(a2))
    if kind == "diffusion":  # another step draws other noise: other actions
        a3 = dagger.act(state.params, latent, proprio, state.seeds, 8)
        assert not np.allclose(np.asarray(a1), np.asarray(a3))
