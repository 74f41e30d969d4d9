"""A sweep trains its members as independent runs in one vmapped program."""

from __future__ import annotations

import dataclasses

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
    with pytest.raises(ValueError, match="given twice"):
        sw.parse_grid(["ppo.lr=[1e-3]", "ppo.lr=[3e-4]"])


def test_members_must_share_static_settings():
    a = sw.member_hyper(TeacherHyper(), {"sampler.horizon": 2})
    with pytest.raises(ValueError, match="static setting"):
        sw.stack([TeacherHyper(), a])


def test_vmapped_members_equal_their_single_runs():
    env = ProbeEnv.create(jnp.array([0.5, -0.3]))
    cfg = probe_teacher_config()
    # the vmapped and the single-run update below trace it once each over three calls (a
    # retrace, e.g. from weak types in the state, would recompile the whole env program)
    teacher = make_train(cfg, env)
    teacher = dataclasses.replace(teacher, update=chex.assert_max_traces(teacher.update, n=2))
    combos = [{"ppo.lr": 1e-3, "task.reward.body_pos_sigma": 0.2},
              {"ppo.lr": 1e-2, "task.reward.body_pos_sigma": 0.4}]
    hypers = [sw.member_hyper(TeacherHyper(), c) for c in combos]
    seeds = (0, 7)
    sweep = sw.make_sweep(teacher)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    stacked = sw.stack(hypers)
    state = sweep.init(keys, stacked, env)
    good = jax.tree.map(jnp.copy, sw.loop.checkpoint_tree(state))
    for _ in range(3):
        state, metrics = sweep.update(state, stacked, env)
        good, finite = sweep.keep_good(good, state)
    assert np.asarray(finite).tolist() == [True, True]
    assert metrics["train/reward"].shape == (2, cfg.iterations_per_update)

    init, update = jax.jit(teacher.init), jax.jit(teacher.update)
    for i, (hyper, seed) in enumerate(zip(hypers, seeds, strict=True)):
        single = init(jax.random.PRNGKey(seed), hyper, env)
        for _ in range(3):
            single, single_metrics = update(single, hyper, env)
        chex.assert_trees_all_close(sw.member(good["ppo"].params, i), single.ppo.params,
                                    rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(metrics["train/reward"][i], single_metrics["train/reward"],
                                   rtol=1e-4, atol=1e-5)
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
    before = jax.device_get(good["ppo"].params)  # keep_good donates good
    # member 1's parameters turn NaN: its kept state stays the one before, member 0 moves on
    bad = state.replace(ppo=state.ppo.replace(params=jax.tree.map(
        lambda x: (x + 1.0).at[1].set(jnp.nan), state.ppo.params)))
    kept, finite = sweep.keep_good(good, bad)
    assert np.asarray(finite).tolist() == [True, False]
    for k, b, g in zip(jax.tree.leaves(kept["ppo"].params), jax.tree.leaves(bad.ppo.params),
                       jax.tree.leaves(before), strict=True):
        np.testing.assert_array_equal(k[0], b[0])
        np.testing.assert_array_equal(k[1], g[1])


def test_env_params_carry_the_task_and_the_samplers_starts():
    """What the env reads in training: the hyperparameters' task, the sampler's start bins."""
    from ghost_jax.teacher import adaptive_sampling as sampling

    env = ProbeEnv.create(jnp.array([0.1]))
    teacher = make_train(probe_teacher_config(num_bins=4), env)
    hyper = sw.member_hyper(TeacherHyper(), {"task.reward.body_pos_sigma": 0.25,
                                             "sampler.uniform_mix": 0.0})
    sampler = sampling.init_sampler(jnp.array([100]), 4)
    sampler = sampler.replace(weights=jnp.array([[0.7, 0.1, 0.1, 0.1]]))
    params = teacher.env_params(env, sampler, hyper)
    assert params.task.reward.body_pos_sigma == 0.25
    chex.assert_trees_all_close(params.start_bin_probs,
                                sampling.start_probs(sampler, hyper.sampler))
    assert float(params.start_bin_probs[0, 0]) > 0.5  # the sampler's weights, not uniform
