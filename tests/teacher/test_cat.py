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
