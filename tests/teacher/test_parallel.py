"""Two host devices give the same PPO update as one device with the same global batch."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import json, sys
    import jax, jax.numpy as jnp
    from ghost_jax.teacher.parallel import make_mesh, shard_train_state
    from ghost_jax.teacher.train import TeacherHyper, make_train
    from ghost_jax.testing import ProbeEnv, probe_teacher_config

    env = ProbeEnv.create(jnp.array([0.5, -0.3]))
    cfg = probe_teacher_config(normalize_obs=True)
    teacher = make_train(cfg, env)
    hyper = TeacherHyper()
    out = {}
    for devices in (1, 2):
        state = jax.jit(teacher.init)(jax.random.PRNGKey(0), hyper, env)
        if devices > 1:
            state = shard_train_state(state, make_mesh(devices))
        state, metrics = jax.jit(teacher.update)(state, hyper, env)
        shard_count = len(state.env_state.reward.sharding.device_set)
        out[devices] = {"loss": [float(x) for x in metrics["ppo/loss"]],
                        "reward": [float(x) for x in metrics["train/reward"]],
                        "shards": shard_count}
    print(json.dumps(out))
""")


def test_two_devices_match_one():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    one, two = out["1"], out["2"]
    assert one["shards"] == 1 and two["shards"] == 2
    for a, b in zip(one["loss"], two["loss"], strict=True):
        assert abs(a - b) <= 1e-4 * max(1.0, abs(a)), (one["loss"], two["loss"])
    for a, b in zip(one["reward"], two["reward"], strict=True):
        assert abs(a - b) <= 1e-5, (one["reward"], two["reward"])


TRACKING_SCRIPT = textwrap.dedent("""
    import jax
    from ghost_jax.envs.config import TrackingConfig
    from ghost_jax.nets.actor_critic import NetworkConfig
    from ghost_jax.teacher import loop
    from ghost_jax.teacher.parallel import make_mesh, replicate, shard_train_state
    from ghost_jax.teacher.train import TeacherConfig, TeacherHyper, make_train

    cfg = loop.RunConfig(
        teacher=TeacherConfig(num_envs=4, rollout_steps=2, num_epochs=1, num_minibatches=2,
                              iterations_per_update=1, num_bins=2,
                              network=NetworkConfig(kind="mlp", actor_hidden=(8,),
                                                    critic_hidden=(8,))),
        env=TrackingConfig(future_steps=(1,)), devices=2)
    env = loop.build_env(cfg)
    teacher = make_train(cfg.teacher, env)
    state = jax.jit(teacher.init)(jax.random.PRNGKey(0), TeacherHyper(), env)
    mesh = make_mesh(2)
    state, env = shard_train_state(state, mesh), replicate(env, mesh)
    jax.jit(teacher.update).lower(state, TeacherHyper(), env)  # device sets agree
    print("ok")
""")


def test_tracking_env_lowers_on_two_devices():
    """The real env's arrays (model, library) live on the mesh too: ``--devices 2`` used to
    fail with "incompatible devices" (env.model on device 0, the state on devices 0 and 1)."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, "-c", TRACKING_SCRIPT], env=env, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0 and res.stdout.strip().endswith("ok"), res.stderr[-2000:]
