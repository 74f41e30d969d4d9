"""CaT: hand-computed termination probabilities, reward scaling, schedules, constraint builders."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.teacher import (
    CaTState,
    cat_reward,
    cat_update,
    foot_force_violation,
    init_cat,
    limit_violation,
    p_max_schedule,
    soft_p_max_schedule,
)

cat_update_jit = jax.jit(cat_update)


def test_cat_update__hand_example_two_constraints_three_envs():
    state = CaTState(running_max=jnp.array([2.0, 0.5]), initialized=jnp.array(True))
    violations = jnp.array([
        [1.0, -0.2],  # env 0: violates constraint 0 only
        [3.0, 0.25],  # env 1: both
        [-1.0, 0.3],  # env 2: constraint 1 only
    ])
    p_max = jnp.array([0.5, 0.2])
    new, delta = cat_update_jit(state, violations, p_max, 0.5)
    # batch max c⁺ = [3.0, 0.3]; running max = 0.5·[2, 0.5] + 0.5·[3, 0.3] = [2.5, 0.4]
    np.testing.assert_allclose(new.running_max, [2.5, 0.4], rtol=1e-6)
    # env 0: 0.5·clip(1/2.5) = 0.2;                0 → δ = 0.2
    # env 1: 0.5·clip(3/2.5 = 1.2 → 1) = 0.5;      0.2·(0.25/0.4) = 0.125 → δ = 0.5
    # env 2: 0;                                    0.2·(0.3/0.4) = 0.15 → δ = 0.15
    np.testing.assert_allclose(delta, [0.2, 0.5, 0.15], rtol=1e-6)


def test_cat_update__first_batch_seeds_running_max_and_floor():
    state = init_cat(2)
    new, delta = cat_update_jit(state, jnp.array([[2.0, -1.0], [1.0, 0.0]]), 1.0, 0.95)
    # first call: running max = batch max c⁺ clamped ≥ 1e-6 → [2, 1e-6]
    np.testing.assert_allclose(new.running_max, [2.0, 1e-6], rtol=1e-6)
    # c = 0 is not a violation: δ stays 0 for constraint 1
    np.testing.assert_allclose(delta, [1.0, 0.5], rtol=1e-6)
    quiet, delta = cat_update_jit(new, jnp.full((2, 2), -1.0), 1.0, 0.95)
    np.testing.assert_allclose(delta, 0.0)
    # 0.95·2 + 0.05·1e-6 for column 0; column 1 stays at the 1e-6 floor
    np.testing.assert_allclose(quiet.running_max, [1.9 + 5e-8, 1e-6], rtol=1e-6)


def test_cat_reward__positive_scaled_penalties_kept_or_clipped():
    r = jnp.array([2.0, -1.0, 0.5])
    delta = jnp.array([0.25, 0.5, 1.0])
    np.testing.assert_allclose(cat_reward(r, delta), [1.5, -1.0, 0.0])
    np.testing.assert_allclose(cat_reward(r, delta, clip_negative=True), [1.5, 0.0, 0.0])


def test_schedules():
    # LaCoLoco: 0.1·min(steps/30000, 1)
    np.testing.assert_allclose(p_max_schedule(jnp.array([0, 15_000, 30_000, 90_000])),
                               [0.0, 0.05, 0.1, 0.1], rtol=1e-6)
    # CaT soft: 1/(20 + ρ·(4 − 20)); ρ = 0.5 → 1/12
    np.testing.assert_allclose(soft_p_max_schedule(jnp.array([0, 12_000, 24_000, 48_000])),
                               [0.05, 1 / 12, 0.25, 0.25], rtol=1e-6)


def test_constraint_builders():
    body_weight = 100.0
    forces = jnp.array([[120.0, 160.0], [0.0, 150.0]])  # (N=2, F=2) magnitudes
    np.testing.assert_allclose(foot_force_violation(forces, body_weight),
                               [[-30.0, 10.0], [-150.0, 0.0]])
    vectors = jnp.array([[[0.0, 90.0, 120.0], [0.0, 0.0, 10.0]]])  # |f| = 150, 10
    np.testing.assert_allclose(foot_force_violation(vectors, body_weight), [[0.0, -140.0]])
    qvel = jnp.array([[1.0, -5.0, 2.0]])
    np.testing.assert_allclose(limit_violation(qvel, jnp.array([2.0, 4.0, 2.0])),
                               [[-1.0, 1.0, 0.0]])
    # columns of several constraints concatenate into the (N, M) matrix cat_update expects
    cols = jnp.concatenate([foot_force_violation(forces, body_weight),
                            limit_violation(jnp.ones((2, 3)), 0.5)], axis=-1)
    _, delta = cat_update_jit(init_cat(cols.shape[1]), cols, 1.0, 0.95)
    assert delta.shape == (2,)


def test_cat_update__hard_columns_ignore_violation_size():
    state = CaTState(running_max=jnp.array([10.0, 10.0]), initialized=jnp.array(True))
    violations = jnp.array([[0.5, 0.5], [-1.0, 0.0], [3.0, -2.0]])
    hard = jnp.array([True, False])
    _, delta = cat_update_jit(state, violations, 1.0, 0.5, hard)
    # column 0 hard: any c > 0 gives p_max = 1; column 1 soft: 1·0.5/(0.5·10 + 0.5·0.5) < 1
    np.testing.assert_allclose(delta, [1.0, 0.0, 1.0], rtol=1e-6)
    _, delta = cat_update_jit(state, violations, jnp.array([0.1, 1.0]), 0.5, True)
    np.testing.assert_allclose(delta, [1.0, 0.0, 0.1], rtol=1e-6)


def test_cat_in_the_rollout_scales_rewards_and_soft_dones_gae(monkeypatch):
    """``TeacherConfig(cat=True)`` end to end on the probe env: its first constraint fires when
    an action leaves ±0.3 (the policy starts at std 1, so often). Every iteration's rollout, as
    GAE and the PPO batch receive it, is recomputed here from the actions alone: the raw reward
    ``1 − mean (a − target)²``, the constraints, CaT's running max and δ (NumPy, p_max ramped by
    iteration), the reward ``r·(1 − δ)`` where r > 0, and GAE with δ as the soft done (episodes
    never end, so δ is the only cut in the bootstrap)."""
    from ghost_jax.teacher import train as train_lib
    from ghost_jax.testing import probe_teacher_config
    from ghost_jax.testing.probe_env import ProbeEnv

    seen = []

    def record(traj, adv, ret):
        jax.debug.callback(lambda *x: seen.append([np.asarray(v) for v in x]), traj.action,
                           traj.reward, traj.soft_done, traj.termination, traj.value,
                           traj.next_value, adv, ret, ordered=True)
        return real(traj, adv, ret)

    real = train_lib.make_ppo_batch
    monkeypatch.setattr(train_lib, "make_ppo_batch", record)
    env = ProbeEnv.create(jnp.array([0.2, -0.1]), constraint_limit=0.3, continuing=True)
    cfg = probe_teacher_config(cat=True, num_envs=8, rollout_steps=3, num_epochs=1,
                               iterations_per_update=3)
    hyper = train_lib.TeacherHyper(cat_p_final=(0.6, 0.6, 0.6), cat_ramp_steps=6.0,
                                   cat_tau=0.8)
    teacher = train_lib.make_train(cfg, env)
    state = jax.jit(teacher.init)(jax.random.PRNGKey(0), hyper, env)
    _, metrics = jax.jit(teacher.update)(state, hyper, env)
    jax.effects_barrier()
    assert len(seen) == 3  # one rollout per iteration

    gamma, lam = float(hyper.ppo.gamma), float(hyper.ppo.lam)
    running, fired = None, 0
    for it, (action, reward, soft, term, value, next_value, adv, ret) in enumerate(seen):
        assert not term.any()
        p_max = 0.6 * min(it * cfg.rollout_steps / 6.0, 1.0)  # per-env steps before this rollout
        delta = np.zeros_like(reward)
        for t in range(cfg.rollout_steps):
            c = np.asarray(env.constraint_values(jnp.asarray(action[t])))  # (N, 3)
            batch_max = np.maximum(np.maximum(c, 0).max(axis=0), 1e-6)
            running = batch_max if running is None else 0.8 * running + 0.2 * batch_max
            per_col = p_max * np.clip(np.maximum(c, 0) / running, 0, 1)
            delta[t] = np.where(c > 0, per_col, 0).max(axis=-1)
        raw = 1.0 - np.mean(np.square(action - np.array([0.2, -0.1])), axis=-1)
        np.testing.assert_allclose(soft, delta, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(reward, np.where(raw > 0, raw * (1 - delta), raw),
                                   rtol=1e-5, atol=1e-6)
        a_next, want = np.zeros_like(reward[0]), np.zeros_like(reward)
        for t in reversed(range(cfg.rollout_steps)):
            keep = 1.0 - delta[t]
            a_next = reward[t] + gamma * keep * next_value[t] - value[t] + gamma * lam * keep \
                * a_next
            want[t] = a_next
        np.testing.assert_allclose(adv, want, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(ret, want + value, rtol=1e-4, atol=1e-5)
        fired += int((delta > 0).sum())
    assert np.all(seen[0][2] == 0)  # p_max starts at 0
    assert fired >= 10  # the check above compared scaled rewards and cut bootstraps
    np.testing.assert_allclose(np.asarray(metrics["cat/mean_delta"]),
                               [s[2].mean() for s in seen], rtol=1e-5)
