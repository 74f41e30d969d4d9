"""The student's inputs (its own proprio history, running normalisation), determinism of DDIM,
DAgger reaching a known teacher on the student probe env (the MLP student), and (slow) a
2-iteration DAgger run on the built-in motions for both students."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.conditioning import MotionAE, encode_library, motion_features
from ghost_jax.envs import observations as O
from ghost_jax.envs.config import TrackingConfig
from ghost_jax.envs.tracking import make_tracking_env
from ghost_jax.motion.builtin import builtin_clips
from ghost_jax.motion.library import build_library
from ghost_jax.nets.actor_critic import NetworkConfig, make_actor_critic
from ghost_jax.robots import load_robot
from ghost_jax.student.dagger import (
    PROPRIO_STD_FLOOR,
    StudentConfig,
    init_proprio_norm,
    make_dagger,
    normalize_proprio,
    student_inputs,
    update_proprio_norm,
)

TEACHER_H, STUDENT_H = 3, 5


@pytest.fixture(scope="module")
def setup():
    """The teacher's env (history 3) with the buffer the student loop gives it (5 frames)."""
    spec = load_robot("g1")
    lib = build_library(builtin_clips(spec)[:2], spec)
    teacher_cfg = TrackingConfig(history=TEACHER_H, future_steps=(1,))
    env = make_tracking_env(spec, lib, teacher_cfg.with_buffer(STUDENT_H))
    features = motion_features(lib)
    ae = MotionAE(num_features=features.shape[-1], latent_dim=16, hidden=(32,))
    latents = encode_library(ae, ae.init(jax.random.PRNGKey(0)), lib)
    teacher = make_actor_critic(NetworkConfig(actor_hidden=(32,), critic_hidden=(32,)),
                                env.actor_spec.size, env.critic_spec.size, env.action_size)
    t_params = teacher.init(jax.random.PRNGKey(1))

    def teacher_policy(params, obs):
        return teacher.actor_apply(params, obs)[0]

    return env, latents, teacher_policy, t_params, O.actor_spec(teacher_cfg, spec.num_joints)


def test_inputs_and_act_without_an_update(setup):
    """What the student reads and how ``act`` applies the statistics, on freshly reset envs
    (``init`` only: the DAgger update's MJX compile is left to the slow test below and to
    tests/student/test_loop.py, whose CLI run makes two DAgger iterations)."""
    env, latents, teacher_policy, _, teacher_spec = setup
    cfg = StudentConfig(kind="diffusion", history=STUDENT_H, num_envs=4, width=32, depth=2)
    dagger = make_dagger(cfg, env, teacher_policy)
    state = jax.jit(dagger.init)(jax.random.PRNGKey(2), env, latents)
    frame = 6 + 3 * env.action_size
    latent, proprio = student_inputs(env, state.env_state, latents, cfg.history)
    assert latent.shape == (4, 16) and proprio.shape == (4, STUDENT_H * frame)
    assert env.actor_spec == teacher_spec  # the longer buffer leaves the teacher's obs alone
    assert state.env_state.obs.actor.shape == (4, teacher_spec.size)
    assert state.env_state.info.history.shape == (4, STUDENT_H, frame)
    with pytest.raises(ValueError, match="keeps 5 proprio frames, the student reads 6"):
        student_inputs(env, state.env_state, latents, STUDENT_H + 1)
    assert int(state.proprio_norm.count.lo) == 0  # identity until a rollout comes in
    rng = np.random.default_rng(3)
    norm = update_proprio_norm(state.proprio_norm, jnp.asarray(
        rng.normal(size=(64, proprio.shape[-1])) * 2.0 + 1.0, jnp.float32))
    # The zero-initialised adaLN and output layers make the untrained student output 0 for any
    # input: perturb every parameter so that the checks below can fail.
    leaves, tree = jax.tree.flatten(state.params)
    keys = jax.random.split(jax.random.PRNGKey(4), len(leaves))
    params = jax.tree.unflatten(tree, [x + 0.1 * jax.random.normal(k, x.shape)
                                       for x, k in zip(leaves, keys, strict=True)])
    a1 = dagger.act(params, norm, latent, proprio, state.seeds, 7)
    assert float(jnp.std(a1)) > 1e-3
    identity = init_proprio_norm(proprio.shape[-1])
    np.testing.assert_allclose(np.asarray(a1), np.asarray(dagger.act(
        params, identity, latent, (proprio - norm.mean) / norm.std, state.seeds, 7)),
        rtol=1e-5, atol=1e-5)
    assert not np.allclose(np.asarray(a1), np.asarray(dagger.act(  # the statistics matter
        params, identity, latent, proprio, state.seeds, 7)))
    a2 = dagger.act(params, norm, latent, proprio, state.seeds, 7)
    np.testing.assert_array_equal(np.asarray(a1), np.asarray(a2))  # same seeds and step
    a3 = dagger.act(params, norm, latent, proprio, state.seeds, 8)
    assert not np.allclose(np.asarray(a1), np.asarray(a3))  # another step: other noise


def test_a_feature_constant_in_the_first_rollout_keeps_a_std_floor():
    """With β = 0 the untrained student acts exactly 0 in its first rollout, so its last-action
    features are all 0 there; the next rollout's small actions must stay small inputs."""
    rng = np.random.default_rng(0)
    batch = np.concatenate([rng.normal(size=(32, 2)), np.zeros((32, 1))], axis=1)
    norm = update_proprio_norm(init_proprio_norm(3), jnp.asarray(batch, jnp.float32))
    assert float(norm.std[2]) == pytest.approx(PROPRIO_STD_FLOOR)
    assert float(norm.std[0]) == pytest.approx(np.std(batch[:, 0]), rel=1e-4)  # no floor hit
    x = normalize_proprio(norm, jnp.asarray([0.0, 0.0, 0.02]))
    assert float(x[2]) == pytest.approx(0.02 / PROPRIO_STD_FLOOR)  # 2, not 2e4


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "normalize"), [("diffusion", True), ("mlp", False)])
def test_two_dagger_iterations(setup, kind, normalize):
    env, latents, teacher_policy, t_params, teacher_spec = setup
    cfg = StudentConfig(kind=kind, history=STUDENT_H, normalize_proprio=normalize, num_envs=4,
                        rollout_steps=4, num_epochs=1, num_minibatches=2,
                        iterations_per_update=2, width=32, depth=2, mlp_hidden=(32,),
                        beta_start=0.5, beta_iterations=2)
    dagger = make_dagger(cfg, env, teacher_policy)
    state = jax.jit(dagger.init)(jax.random.PRNGKey(2), env, latents)
    state, metrics = jax.jit(dagger.update)(state, env, latents, t_params)
    assert int(state.iteration) == 2
    for name in ("student/loss", "student/action_mse", "train/reward"):
        assert np.all(np.isfinite(np.asarray(metrics[name]))), name
    np.testing.assert_allclose(np.asarray(metrics["student/beta"]), [0.5, 0.25])
    # The student sees a latent and its own 5-frame proprio history, never the explicit
    # reference; the teacher's actor observation keeps its 3-frame layout.
    frame = 6 + 3 * env.action_size
    latent, proprio = student_inputs(env, state.env_state, latents, cfg.history)
    assert latent.shape == (4, 16)
    assert proprio.shape == (4, STUDENT_H * frame)
    assert env.actor_spec == teacher_spec
    assert state.env_state.obs.actor.shape == (4, teacher_spec.size)
    buffer = np.asarray(state.env_state.info.history)  # (N, 5, P), newest first
    assert buffer.shape == (4, STUDENT_H, frame)
    np.testing.assert_array_equal(np.asarray(proprio), buffer.reshape(4, -1))
    joint_pos = slice(6, 6 + env.action_size)  # the actor stacks the newest 3 frames only
    np.testing.assert_array_equal(
        np.asarray(teacher_spec.split(state.env_state.obs.actor)["joint_pos"]),
        buffer[:, :TEACHER_H, joint_pos].reshape(4, -1))
    with pytest.raises(ValueError, match="keeps 5 proprio frames, the student reads 6"):
        student_inputs(env, state.env_state, latents, STUDENT_H + 1)
    # Two rollouts of 4 envs x 4 steps went into the statistics, which act applies; with
    # normalisation off they stay the identity.
    norm = state.proprio_norm
    assert norm.mean.shape == (STUDENT_H * frame,)
    if normalize:
        assert int(norm.count.lo) == 2 * 4 * 4
        assert float(jnp.max(norm.std)) > 1.5 * float(jnp.min(norm.std))
    else:
        assert int(norm.count.lo) == 0
        np.testing.assert_array_equal(np.asarray(norm.mean), 0.0)
        np.testing.assert_array_equal(np.asarray(norm.std), 1.0)
    a1 = dagger.act(state.params, norm, latent, proprio, state.seeds, 7)
    identity = init_proprio_norm(proprio.shape[-1])
    np.testing.assert_allclose(np.asarray(a1), np.asarray(dagger.act(
        state.params, identity, latent, (proprio - norm.mean) / norm.std, state.seeds, 7)),
        atol=1e-6)
    # Same seeds, same step: the same actions.
    a2 = dagger.act(state.params, norm, latent, proprio, state.seeds, 7)
    np.testing.assert_array_equal(np.asarray(a1), np.asarray(a2))
    if kind == "diffusion":  # another step draws other noise: other actions
        a3 = dagger.act(state.params, norm, latent, proprio, state.seeds, 8)
        assert not np.allclose(np.asarray(a1), np.asarray(a3))


def test_proprio_statistics_by_hand():
    """Two batches in: the running mean and (population) std of all rows, as NumPy gives."""
    rng = np.random.default_rng(0)
    scale = np.array([0.1, 1.0, 3.0], np.float32)  # gravity-, position-, velocity-like
    a = (rng.normal(size=(64, 3)) * scale + [0.0, 0.5, -1.0]).astype(np.float32)
    b = (rng.normal(size=(32, 3)) * scale * 2).astype(np.float32)
    norm = init_proprio_norm(3)
    np.testing.assert_array_equal(np.asarray(normalize_proprio(norm, a)), a)  # identity first
    norm = update_proprio_norm(update_proprio_norm(norm, jnp.asarray(a)), jnp.asarray(b))
    both = np.concatenate([a, b])
    assert int(norm.count.lo) == 96
    np.testing.assert_allclose(np.asarray(norm.mean), both.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(norm.std), both.std(0), rtol=1e-4)
    z = np.asarray(normalize_proprio(norm, jnp.asarray(both)))
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-5)
    np.testing.assert_allclose(z.std(0), 1.0, rtol=1e-4)


def test_dagger_reaches_a_known_teacher_on_the_probe():
    """Distillation learns: on ``StudentProbeEnv`` (fresh random proprio history and frame
    every step) the teacher is a fixed function of what the student sees, ``tanh(W·[h, z_f])``;
    50 DAgger iterations (β from 0.5 to 0) bring the MLP student's actions on held-out inputs
    from an error the size of the teacher's actions to under 6% of it."""
    from ghost_jax.envs.config import default_params
    from ghost_jax.testing.probe_env import StudentProbeEnv

    rng = np.random.default_rng(0)
    latents = jnp.asarray(rng.uniform(-1.0, 1.0, (8, 4)), jnp.float32)  # 8 frames, 4-D latents
    env = StudentProbeEnv.create(latents, history_frames=2, proprio_size=3, action_size=2)
    w = jnp.asarray(2.0 * rng.normal(size=(env.actor_size, 2)) / np.sqrt(env.actor_size),
                    jnp.float32)

    def teacher_policy(params, obs):
        return jnp.tanh(obs @ params)

    cfg = StudentConfig(kind="mlp", history=2, num_envs=32, rollout_steps=4, num_epochs=4,
                        num_minibatches=4, iterations_per_update=50, mlp_hidden=(64,),
                        learning_rate=3e-3, beta_start=0.5, beta_iterations=10)
    dagger = make_dagger(cfg, env, teacher_policy)

    @jax.jit
    def held_out_error(state):
        """(student's mean squared error to the teacher, mean squared teacher action) on 256
        fresh inputs."""
        fresh = jax.vmap(env.reset, in_axes=(0, None))(
            jax.random.split(jax.random.PRNGKey(9), 256), default_params(1))
        latent, proprio = student_inputs(env, fresh, latents, cfg.history)
        label = teacher_policy(w, fresh.obs.actor)
        action = dagger.act(state.params, state.proprio_norm, latent, proprio,
                            jax.random.split(jax.random.PRNGKey(3), 256), 0)
        return jnp.mean(jnp.square(action - label)), jnp.mean(jnp.square(label))

    state = jax.jit(dagger.init)(jax.random.PRNGKey(0), env, latents)
    before, scale = map(float, held_out_error(state))
    state, metrics = jax.jit(dagger.update)(state, env, latents, w)
    after, _ = map(float, held_out_error(state))
    assert int(state.iteration) == 50
    assert before > 0.5 * scale  # the untrained student is as far off as the actions are big
    assert after < 0.06 * scale, (before, after, scale)
    mse = np.asarray(metrics["student/action_mse"])  # on the rollouts, as training went
    assert mse[-5:].mean() < 0.1 * mse[:5].mean()
    np.testing.assert_allclose(np.asarray(metrics["student/beta"])[[0, 5, 10, 49]],
                               [0.5, 0.25, 0.0, 0.0], atol=1e-6)
