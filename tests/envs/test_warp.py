"""The tracking env on MJX-Warp against MJX-JAX (CPU; skipped where warp-lang is absent).

MJX-Warp's CPU backend needs warp-lang's full wheel (its warp-clang library compiles the CPU
kernels). Without domain randomisation both backends start from the same states and take the
same actions; they differ only by solver arithmetic (float32, contact order), so states agree
to centimetres over 20 steps and rewards to a few per cent.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("warp", reason="MJX-Warp needs warp-lang (pip install warp-lang)")

from ghost_jax.envs.config import TrackingConfig, default_params
from ghost_jax.envs.tracking import make_tracking_env
from ghost_jax.motion.builtin import builtin_clips
from ghost_jax.motion.library import build_library
from ghost_jax.robots import load_robot

N, STEPS = 4, 20


def _rollout(impl: str) -> dict[str, np.ndarray]:
    spec = load_robot("g1")
    lib = build_library(builtin_clips(spec), spec)
    env = make_tracking_env(spec, lib, TrackingConfig(physics_impl=impl,
                                                      domain_randomization=False), num_envs=N)
    params = default_params(lib.num_clips)
    reset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, None)))
    state = reset(jax.random.split(jax.random.PRNGKey(0), N), params)
    out: dict[str, list] = {"qpos": [], "reward": [], "foot_force": []}
    for i in range(STEPS):
        action = 0.2 * jnp.sin(0.1 * i + jnp.arange(N * env.action_size).reshape(N, -1))
        state = step(state, action, params)
        out["qpos"].append(np.asarray(state.data.qpos))
        out["reward"].append(np.asarray(state.reward))
        foot = env.critic_spec.slices()["foot_force"]
        out["foot_force"].append(np.asarray(state.obs.critic[:, foot]))
    return {k: np.stack(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def rollouts():
    return _rollout("jax"), _rollout("warp")


def test_warp_env_tracks_the_jax_env(rollouts):
    ours_jax, ours_warp = rollouts
    assert all(np.all(np.isfinite(v)) for v in ours_warp.values())
    np.testing.assert_allclose(ours_warp["qpos"], ours_jax["qpos"], atol=0.05)
    np.testing.assert_allclose(ours_warp["reward"], ours_jax["reward"], rtol=0.05, atol=1e-3)


def test_warp_feet_carry_the_robot(rollouts):
    """Foot forces (in body weights, critic observation) from warp's contact sensors."""
    ours_jax, ours_warp = rollouts
    total = ours_warp["foot_force"].sum(axis=-1)  # (T, N) both feet
    assert np.median(total) > 0.5  # standing on its feet: about one body weight
    np.testing.assert_allclose(np.median(total), np.median(ours_jax["foot_force"].sum(-1)),
                               rtol=0.2)


@pytest.fixture(scope="module")
def warp_teacher_run(tmp_path_factory):
    """``ghost-jax train teacher --physics warp``: two PPO iterations and the evaluation."""
    from ghost_jax.cli.main import main

    out = tmp_path_factory.mktemp("warp") / "teacher"
    rc = main(["train", "teacher", "--out", str(out), "--num-envs", "8", "--steps", "384",
               "--iterations-per-update", "1", "--hidden", "32", "32", "--network", "mlp",
               "--physics", "warp", "--eval-every", "0"])
    assert rc == 0
    return out


def test_teacher_trains_and_evaluates_on_warp(warp_teacher_run):
    """A checkpoint and MJX-Warp evaluation of every built-in clip (the contact pool sized by
    build_env for 8 envs)."""
    import json

    config = json.loads((warp_teacher_run / "config.json").read_text())
    assert config["env"]["physics_impl"] == "warp"
    result = json.loads((warp_teacher_run / "eval.json").read_text())
    assert len(result["clips"]) == 6
    assert all(np.isfinite(c["e_mpkpe"]) for c in result["clips"].values())


def test_student_distils_from_a_warp_teacher(warp_teacher_run, tmp_path):
    """DAgger on the teacher run's MJX-Warp env, at the student's own batch (16 envs, twice
    the teacher's: build_env sizes the contact pool for it)."""
    import csv

    from ghost_jax.cli.main import main
    from ghost_jax.conditioning import MotionAETrainConfig
    from ghost_jax.conditioning.latent_run import LatentRunConfig, train_latent

    latent = tmp_path / "latent"
    train_latent(LatentRunConfig(latent_dim=8, window=4, hidden=(32,),
                                 train=MotionAETrainConfig(steps=5, batch_size=16)),
                 latent, log=lambda *_: None)
    out = tmp_path / "student"
    rc = main(["train", "student", "--teacher", str(warp_teacher_run), "--latent", str(latent),
               "--out", str(out), "--num-envs", "16", "--rollout-steps", "2",
               "--num-epochs", "1", "--num-minibatches", "2", "--iterations-per-update", "1",
               "--width", "32", "--depth", "1", "--diffusion-steps", "10", "--history", "3",
               "--steps", "64", "--no-evaluate"])
    assert rc == 0
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert len(rows) == 2 and all(np.isfinite(float(r["student/loss"])) for r in rows)
