"""The MJX skill env on the built-in clips: observation layout, latent holds, foot force, falls.

One jitted program (reset, an optional drop of the root, then K steps) serves every test, so the
MJX step compiles once. Default-pose starts and zero actions (PD targets at q0) keep the robot
standing, so its feet carry its weight.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.envs.config import TrackingConfig, default_params
from ghost_jax.skills.env import SkillEnvConfig, build_skill_env
from ghost_jax.skills.features import skill_frame_size

pytestmark = pytest.mark.heavy(seconds=100)  # 98 s setup (one MJX compile), dev CPU suite run

N, K = 2, 8


@pytest.fixture(scope="module")
def rollout():
    cfg = SkillEnvConfig(min_interval=2, max_interval=3, reference_start_prob=0.0)
    env = build_skill_env(tracking_cfg=TrackingConfig(domain_randomization=False), cfg=cfg)
    params = default_params(env.lib.num_clips)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def run(env, key, params, drop):
        state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, N), params)
        # a dropped env starts with its root 0.3 m above the floor: it must fail at once
        qpos = state.data.qpos.at[:, 2].set(jnp.where(drop, 0.3, state.data.qpos[:, 2]))
        state = state.replace(data=state.data.replace(qpos=qpos))
        actions = jnp.zeros((N, env.action_size))

        def body(s, _):
            nxt = jax.vmap(env.step, in_axes=(0, 0, None))(s, actions, params)
            return nxt, nxt

        return state, jax.lax.scan(body, state, None, length=K)[1]

    first, states = run(env, jax.random.PRNGKey(0), params, jnp.array([False, True]))
    return env, first, states


def test_observations_have_no_reference(rollout):
    env, _first, states = rollout
    assert not any(n.startswith("ref_") for n in env.actor_spec.names + env.critic_spec.names)
    assert env.actor_spec.names == ("gravity", "ang_vel", "joint_pos", "joint_vel",
                                    "last_action")
    j = env.action_size
    chex.assert_shape(states.obs.actor, (K, N, 6 + 3 * j))
    chex.assert_shape(states.obs.critic, (K, N, env.critic_spec.size))
    chex.assert_shape(states.step_frame, (K, N, skill_frame_size(j)))
    assert np.all(np.isfinite(np.asarray(states.obs.critic)))


def test_latent_is_held_then_redrawn(rollout):
    _env, first, states = rollout
    z = np.concatenate([np.asarray(first.info.z)[None], np.asarray(states.info.z)])  # (K+1,N,d)
    np.testing.assert_allclose(np.linalg.norm(z, axis=-1), 1.0, atol=1e-5)
    changed = np.any(z[1:] != z[:-1], axis=-1)
    redrawn = np.asarray(states.redrawn) > 0
    np.testing.assert_array_equal(changed, redrawn)  # z changes exactly where it is redrawn
    # held 2..3 steps: every env redraws at least twice in 8 steps, never two steps running
    # (unless an episode ends)
    standing = np.asarray(states.done)[:, 0] == 0
    assert redrawn[:, 0].sum() >= 2
    assert not np.any(redrawn[1:, 0] & redrawn[:-1, 0] & standing[1:] & standing[:-1])


def test_foot_force_carries_the_weight(rollout):
    env, _, states = rollout
    force = np.asarray(states.foot_force)[:, 0]  # the standing env
    total = force.sum(-1)[-3:] / env.body_weight
    assert np.all((total > 0.5) & (total < 2.0)), total
    expected = force.max(-1) / (1.5 * env.body_weight) - 1.0
    np.testing.assert_allclose(np.asarray(states.constraints)[:, 0, 0], expected, rtol=1e-5)


def test_a_fall_terminates_and_resets(rollout):
    env, _first, states = rollout
    assert float(states.termination[0, 1]) == 1.0 and float(states.done[0, 1]) == 1.0
    assert float(states.metrics["termination/fall"][0, 1]) == 1.0
    assert float(states.done[:, 0].max()) == 0.0  # the standing env lives on
    # the step frame is the fallen state (root height first), the next frame a fresh reset
    assert float(states.step_frame[0, 1, 0]) < env.cfg.min_anchor_height
    assert float(states.frame[0, 1, 0]) == pytest.approx(env.default_root_height, abs=0.02)
    assert float(states.redrawn[0, 1]) == 1.0  # a reset draws a new latent
