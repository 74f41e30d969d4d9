"""PPO on a probe environment learns the known optimal action and value."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.nets.actor_critic import NetworkConfig
from ghost_jax.teacher.train import TeacherConfig, TeacherHyper, make_train
from ghost_jax.testing import ProbeEnv


def test_ppo_learns_probe_action_and_value():
    target = jnp.array([0.5, -0.3])
    env = ProbeEnv.create(target)
    cfg = TeacherConfig(
        num_envs=64, rollout_steps=8, num_epochs=4, num_minibatches=4,
        iterations_per_update=50, num_bins=1, normalize_obs=False,
        network=NetworkConfig(kind="mlp", actor_hidden=(16,), critic_hidden=(16,),
                              actor_out_gain=1.0),
    )
    teacher = make_train(cfg, env)
    state, metrics = jax.jit(teacher.train, static_argnums=(3,))(
        jax.random.PRNGKey(0), TeacherHyper(), env, 2)
    params = state.ppo.params
    obs = jnp.ones((1, 2))
    mean, _ = teacher.network.actor_apply(params, obs)
    np.testing.assert_allclose(np.asarray(mean[0]), np.asarray(target), atol=0.1)
    sigma2 = np.exp(2 * np.asarray(params["log_std"]))
    expected = 1.0 - np.mean((np.asarray(mean[0]) - np.asarray(target)) ** 2 + sigma2)
    value = float(teacher.network.critic_apply(params, obs)[0])
    assert abs(value - expected) < 0.1, (value, expected)
    # The policy got better than the initial one (σ = 1 gives reward ≈ 1 - 1 - mse ≈ -0.2).
    assert float(metrics["train/reward"][-1, -1]) > float(metrics["train/reward"][0, 0]) + 0.3
