"""The MJX tracking env on the built-in motions: rollout, terminations, time-outs, recompiles.

One batch size (4 envs) and one pair of jitted functions serve every test in this file, so the
MJX step compiles once (it takes about two minutes on a 2-core CPU).
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.envs.config import TrackingConfig, default_params
from ghost_jax.envs.physics import identity_domain
from ghost_jax.envs.tracking import make_tracking_env
from ghost_jax.motion.builtin import builtin_clips
from ghost_jax.motion.library import build_library
from ghost_jax.robots import load_robot

pytestmark = pytest.mark.heavy(seconds=70)  # alone, 2-core dev CPU, cold cache (f9b7402)

N = 4


@pytest.fixture(scope="module")
def setup():
    spec = load_robot("g1")
    lib = build_library(builtin_clips(spec), spec)
    env = make_tracking_env(spec, lib, TrackingConfig())
    params = default_params(lib.num_clips)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def reset(env, keys, params):
        return jax.vmap(env.reset, in_axes=(0, None))(keys, params)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(env, state, actions, params):
        return jax.vmap(env.step, in_axes=(0, 0, None))(state, actions, params)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def reset_at(env, keys, params, clips, times):
        return jax.vmap(env.reset_at, in_axes=(0, None, 0, 0))(keys, params, clips, times)

    return spec, lib, env, params, reset, step, reset_at


def _finite(tree) -> bool:
    leaves = [x for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating)]
    return all(bool(jnp.all(jnp.isfinite(x))) for x in leaves)


def test_rollout_100_steps_is_finite_and_rewards_in_range(setup):
    _, _, env, params, reset, step, _ = setup
    state = reset(env, jax.random.split(jax.random.PRNGKey(0), N), params)
    assert state.obs.actor.shape == (N, env.actor_spec.size)
    assert state.obs.critic.shape == (N, env.critic_spec.size)
    key = jax.random.PRNGKey(1)
    rewards, dones = [], []
    for _ in range(100):
        key, k = jax.random.split(key)
        action = 0.3 * jax.random.uniform(k, (N, env.action_size), minval=-1, maxval=1)
        state = step(env, state, action, params)
        rewards.append(np.asarray(state.reward))
        dones.append(np.asarray(state.done))
        # The step reward is control_dt times the sum of the logged (unscaled) terms.
        terms = sum(np.asarray(v) for k, v in state.metrics.items() if k.startswith("reward/"))
        np.testing.assert_allclose(rewards[-1], env.cfg.control_dt * terms, rtol=1e-5,
                                   atol=1e-7)
    assert _finite(state)
    assert env.cfg.reward_dt_scale
    rewards = np.stack(rewards) / env.cfg.control_dt
    # Tracking terms lie in [0, Σ weights] = [0, 5.5]; penalties only subtract.
    assert rewards.max() <= 5.5 + 1e-4
    assert rewards.mean() > 1.0  # small random actions around the reference track it roughly
    assert np.all(np.isin(np.stack(dones), [0.0, 1.0]))


def test_pushed_over_terminates_and_resets(setup):
    _, _, env, params, reset, step, _ = setup
    state = reset(env, jax.random.split(jax.random.PRNGKey(2), N), params)
    # Tip the robot onto its side and drop it: anchor orientation and height terminate.
    side = jnp.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
    qpos = state.data.qpos.at[:, 3:7].set(side).at[:, 2].set(0.3)
    state = state.replace(data=state.data.replace(qpos=qpos))
    out = step(env, state, jnp.zeros((N, env.action_size)), params)
    np.testing.assert_array_equal(np.asarray(out.termination), 1.0)
    np.testing.assert_array_equal(np.asarray(out.truncation), 0.0)
    assert float(out.metrics["termination/anchor_orientation"].min()) == 1.0
    assert float(out.metrics["termination/anchor_height"].min()) == 1.0
    np.testing.assert_array_equal(np.asarray(out.info.step), 0)  # auto-reset happened
    assert _finite(out)


def test_nan_physics_is_reset_and_counted(setup):
    _, _, env, params, reset, step, _ = setup
    state = reset(env, jax.random.split(jax.random.PRNGKey(3), N), params)
    qvel = state.data.qvel.at[0, 7].set(jnp.nan)
    out = step(env, state.replace(data=state.data.replace(qvel=qvel)),
               jnp.zeros((N, env.action_size)), params)
    assert float(out.metrics["termination/nan"][0]) == 1.0
    assert float(out.metrics["termination/nan"][1:].sum()) == 0.0
    assert float(out.termination[0]) == 1.0
    assert _finite(out)  # the NaN env continues from a fresh reset


def test_clip_end_is_a_time_out_with_bootstrap_obs(setup):
    _, lib, env, params, _, step, reset_at = setup
    clips = jnp.arange(N, dtype=jnp.int32)
    times = lib.clip_duration(clips) - env.cfg.control_dt
    state = reset_at(env, jax.random.split(jax.random.PRNGKey(4), N), params, clips, times)
    out = step(env, state, jnp.zeros((N, env.action_size)), params)
    np.testing.assert_array_equal(np.asarray(out.truncation), 1.0)
    np.testing.assert_array_equal(np.asarray(out.termination), 0.0)
    # final_critic_obs is the pre-reset observation; obs.critic is the fresh episode's.
    assert not np.allclose(np.asarray(out.final_critic_obs), np.asarray(out.obs.critic))
    assert float(out.metrics["episode/length"].min()) == 1.0


def test_clip_played_from_its_start_ends_at_its_control_step_count(setup):
    """Played from t = 0 with terminations off, every clip times out exactly at
    ``clip_control_steps`` (what the MuJoCo runner and completion count): the reference time
    comes from the step count, not from a float32 running sum that can miss the end."""
    _, lib, env, params, _, step, reset_at = setup
    clips = jnp.arange(N, dtype=jnp.int32)
    expected = np.asarray(lib.clip_control_steps(env.cfg.control_dt))[:N]
    off = params.task.termination.replace(anchor_height=1e6, anchor_gravity_z=1e6,
                                     end_effector_height=1e6, body_pos_error=1e6)
    free = params.replace(task=params.task.replace(termination=off))
    state = reset_at(env, jax.random.split(jax.random.PRNGKey(6), N), free, clips,
                     jnp.zeros(N))
    first_truncation = np.zeros(N, int)
    for k in range(1, int(expected.max()) + 1):
        state = step(env, state, jnp.zeros((N, env.action_size)), free)
        assert float(state.termination.max()) == 0.0
        hit = (np.asarray(state.truncation) > 0) & (first_truncation == 0)
        first_truncation[hit] = k
    np.testing.assert_array_equal(first_truncation, expected)


def test_cat_torque_uses_the_target_as_mujoco_clamps_it(setup):
    """The CaT torque constraint: max |kp (q* - q) - kd q̇| / (fraction·τmax) - 1 with q* clamped
    to the actuators' control range (= joint range), checked by hand on a saturating action."""
    _, _, env, params, reset, step, _ = setup
    state = reset(env, jax.random.split(jax.random.PRNGKey(7), N), params)
    # The ankle roll's target, 5 action units up, lies far past its range (the unclamped
    # target would demand 1.25 x its torque limit; the clamped one 0.15 x).
    spec = setup[0]
    j = spec.joint_names.index("left_ankle_roll_joint")
    action = jnp.zeros((N, env.action_size)).at[:, j].set(env.cfg.action_clip)
    out = step(env, state, action, params)
    assert float(out.done.max()) == 0.0  # one step: the stepped data is this episode's
    ctrl = np.asarray(env.default_joint_pos + env.action_scale * action[0])
    lo, hi = np.asarray(env.joint_range).T
    assert ctrl[j] > hi[j] + 0.5
    q = np.asarray(out.data.qpos)[:, np.asarray(env.ids.qpos_adr)]
    qd = np.asarray(out.data.qvel)[:, np.asarray(env.ids.dof_adr)]
    c = params.task.constraints
    torque = np.abs(np.asarray(env.kp) * (np.clip(ctrl, lo, hi) - q) - np.asarray(env.kd) * qd)
    expected = (torque / (c.torque_fraction * np.asarray(env.torque_limit))).max(axis=1) - 1
    np.testing.assert_allclose(np.asarray(out.constraints)[:, 2], expected, rtol=1e-4,
                               atol=1e-5)


RANDOMISED = {"pair_friction", "body_mass", "body_inertia", "body_ipos", "actuator_gainprm",
              "actuator_biasprm"}


def test_domain_randomisation_changes_exactly_its_fields_per_episode(setup):
    """Each episode draws its physics (DR on by default) within ``RandomizationParams``' ranges,
    differently for every env and every episode (an auto-reset draws again); the env's model
    then differs from the nominal one in exactly the randomised entries, by exactly the drawn
    amounts, and the step integrates that model."""
    _, _, env, params, reset, step, _ = setup
    p = params.task.randomization
    state = reset(env, jax.random.split(jax.random.PRNGKey(8), N), params)
    dom = jax.tree.map(np.asarray, state.info.domain)
    ranges = {"friction": p.friction, "mass_scale": p.mass_scale, "kp_scale": p.kp_scale,
              "kd_scale": p.kd_scale}
    for name, (lo, hi) in ranges.items():
        x = getattr(dom, name)
        assert np.all((x >= lo) & (x <= hi)), name
        assert np.unique(x.reshape(N, -1), axis=0).shape[0] == N, name  # one draw per env
    assert np.all(np.abs(dom.torso_com_offset) <= np.asarray(p.torso_com_offset))
    assert np.ptp(dom.mass_scale[0]) > 0.05  # drawn per link, not one scale for all

    nominal = env.model
    ids = env.ids
    for i in range(N):
        model = env._model(jax.tree.map(lambda x, i=i: x[i], state.info.domain))
        changed = set()
        for (path, a), b in zip(jax.tree_util.tree_flatten_with_path(model)[0],
                                jax.tree.leaves(nominal), strict=True):
            if not np.array_equal(np.asarray(a), np.asarray(b)):
                changed.add(jax.tree_util.keystr(path).strip("."))
        assert changed == RANDOMISED, changed
        pf, pf0 = np.asarray(model.pair_friction), np.asarray(nominal.pair_friction)
        feet = np.asarray(ids.foot_floor_pairs)
        np.testing.assert_allclose(pf[feet, :2], dom.friction[i], rtol=1e-6)
        others = np.ones(pf.shape, bool)
        others[feet, :2] = False
        np.testing.assert_array_equal(pf[others], pf0[others])
        np.testing.assert_allclose(np.asarray(model.body_mass),
                                   np.asarray(nominal.body_mass) * dom.mass_scale[i], rtol=1e-6)
        np.testing.assert_allclose(np.asarray(model.body_inertia), np.asarray(
            nominal.body_inertia) * dom.mass_scale[i][:, None], rtol=1e-6)
        shift = np.asarray(model.body_ipos) - np.asarray(nominal.body_ipos)
        np.testing.assert_allclose(shift[ids.torso_body_id], dom.torso_com_offset[i],
                                   atol=1e-7)
        assert not np.delete(shift, ids.torso_body_id, axis=0).any()
        gain, gain0 = np.asarray(model.actuator_gainprm), np.asarray(nominal.actuator_gainprm)
        bias, bias0 = np.asarray(model.actuator_biasprm), np.asarray(nominal.actuator_biasprm)
        np.testing.assert_allclose(gain[:, 0], gain0[:, 0] * dom.kp_scale[i], rtol=1e-6)
        np.testing.assert_allclose(bias[:, 1], bias0[:, 1] * dom.kp_scale[i], rtol=1e-6)
        np.testing.assert_allclose(bias[:, 2], bias0[:, 2] * dom.kd_scale[i], rtol=1e-6)
        np.testing.assert_array_equal(gain[:, 1:], gain0[:, 1:])
        np.testing.assert_array_equal(bias[:, [0, *range(3, bias.shape[1])]],
                                      bias0[:, [0, *range(3, bias.shape[1])]])

    # A new episode (an auto-reset after a fall) draws new physics.
    side = jnp.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
    fallen = state.replace(data=state.data.replace(
        qpos=state.data.qpos.at[:, 3:7].set(side).at[:, 2].set(0.3)))
    out = step(env, fallen, jnp.zeros((N, env.action_size)), params)
    assert float(out.done.min()) == 1.0
    assert not np.isclose(np.asarray(out.info.domain.friction), dom.friction).any()
    assert not np.isclose(np.asarray(out.info.domain.kp_scale), dom.kp_scale).all(axis=1).any()
    # The step integrates each env's own model: the nominal physics moves it elsewhere.
    identity = state.info.replace(domain=jax.tree.map(
        lambda x: jnp.broadcast_to(x, (N, *x.shape)),
        identity_domain(env.model, env.num_joints, ids.nominal_friction)))
    action = 0.3 * jnp.ones((N, env.action_size))
    drawn = step(env, state, action, params)
    plain = step(env, state.replace(info=identity), action, params)
    assert float(jnp.abs(drawn.data.qpos - plain.data.qpos).max()) > 1e-5


def test_compiled_once(setup):
    _, _, env, params, reset, step, _ = setup
    # A second call with new values (same shapes) must not retrace: assert_max_traces(n=1).
    state = reset(env, jax.random.split(jax.random.PRNGKey(5), N), params)
    p2 = params.replace(task=params.task.replace(
        reward=params.task.reward.replace(body_pos_sigma=0.5)))
    step(env, state, jnp.ones((N, env.action_size)) * 0.1, p2)
