"""A sweep trains its members as independent runs in one vmapped program."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.teacher import sweep as sw
from ghost_jax.teacher.train import TeacherHyper, make_train
from ghost_jax.testing import ProbeEnv, probe_teacher_config


def test_grid_is_the_product_of_its_axes():
    combos = sw.grid(sw.parse_grid(["ppo.lr=[1e-3, 3e-4]",
                                    "task.reward.body_pos_sigma=[0.2,0.3,0.4]"]))
    assert len(combos) == 6
    assert combos[0] == {"ppo.lr": 1e-3, "task.reward.body_pos_sigma": 0.2}
    assert combos[-1] == {"ppo.lr": 3e-4, "task.reward.body_pos_sigma": 0.4}
    for bad in (["ppo.lr=1e-3"], ["ppo.lr=[]"], ["=[1]"]):
        with pytest.raises(ValueError, match="KEY=\\[V1,V2"):
            sw.parse_grid(bad)


def test_members_must_share_static_settings():
    a = sw.member_hyper(TeacherHyper(), {"sampler.horizon": 2})
    with pytest.raises(ValueError, match="static setting"):
        sw.stack([TeacherHyper(), a])


def test_vmapped_members_equal_their_single_runs():
    env = ProbeEnv.create(jnp.array([0.5, -0.3]))
    cfg = probe_teacher_config()
    teacher = make_train(cfg, env)
    combos = [{"ppo.lr": 1e-3, "task.reward.body_pos_sigma": 0.2},
              {"ppo.lr": 1e-2, "task.reward.body_pos_sigma": 0.4}]
    hypers = [sw.member_hyper(TeacherHyper(), c) for c in combos]
    seeds = (0, 7)
    sweep = sw.make_sweep(teacher)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    stacked = sw.stack(hypers)
    state = sweep.init(keys, stacked, env)
    good = jax.tree.map(jnp.copy, sw.loop.checkpoint_tree(state))
    for _ in range(2):
        state, metrics = sweep.update(state, stacked, env)
        good, finite = sweep.keep_good(good, state)
    assert np.asarray(finite).tolist() == [True, True]
    assert metrics["train/reward"].shape == (2, cfg.iterations_per_update)

    init, update = jax.jit(teacher.init), jax.jit(teacher.update)
    for i, (hyper, seed) in enumerate(zip(hypers, seeds, strict=True)):
        single = init(jax.random.PRNGKey(seed), hyper, env)
        for _ in range(2):
            single, single_metrics = update(single, hyper, env)
        chex.assert_trees_all_close(sw.member(good["ppo"].params, i), single.ppo.params,
                                    rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(metrics["train/reward"][i], single_metrics["train/reward"],
                                   rtol=1e-4, atol=1e-5)
        # each member's task parameters are its own hyperparameters', in its env params
        sigma = sw.member(state.env_params, i).task.reward.body_pos_sigma
        assert float(sigma) == pytest.approx(hyper.task.reward.body_pos_sigma)
    # members differ (different seeds and learning rates): no member copies another
    p = good["ppo"].params
    assert not np.allclose(jax.tree.leaves(p)[0][0], jax.tree.leaves(p)[0][1])


def test_keep_good_holds_a_diverged_members_last_finite_state():
    env = ProbeEnv.create(jnp.array([0.1]))
    cfg = probe_teacher_config(num_envs=4, rollout_steps=2, num_epochs=1, num_minibatches=1,
                               iterations_per_update=1)
    teacher = make_train(cfg, env)
    sweep = sw.make_sweep(teacher)
    stacked = sw.stack([TeacherHyper(), TeacherHyper()])
    state = sweep.init(jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)]), stacked, env)
    good = jax.tree.map(jnp.copy, sw.loop.checkpoint_tree(state))
    # member 1's parameters turn NaN: its kept state stays the one before, member 0 moves on
    bad = state.replace(ppo=state.ppo.replace(params=jax.tree.map(
        lambda x: (x + 1.0).at[1].set(jnp.nan), state.ppo.params)))
    kept, finite = sweep.keep_good(good, bad)
    assert np.asarray(finite).tolist() == [True, False]
    for k, b, g in zip(jax.tree.leaves(kept["ppo"].params), jax.tree.leaves(bad.ppo.params),
                       jax.tree.leaves(good["ppo"].params), strict=True):
        np.testing.assert_array_equal(k[0], b[0])
        np.testing.assert_array_equal(k[1], g[1])
