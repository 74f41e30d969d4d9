"""Our side of the PPO-throughput benchmark (``experiments/bench_ppo.py``).

``OursJob`` builds our teacher (``ghost_jax.teacher.train.make_train``) for one row, AOT-lowers
``init`` and ``jit(update)``, compiles them (alone or in a worker thread beside other rows) and
times the steady-state update calls; the brax side is ``experiments/brax_ppo.py``.
"""

from __future__ import annotations

import gc
import statistics
import time
from typing import Any

import jax
import numpy as np

HIDDEN = (512, 256, 128)  # actor and critic sizes of every row, ours and brax


def free_compiled() -> None:
    """Drop compiled programs and unreferenced buffers between rows (no explicit delete: an
    output buffer may be shared with the env, which every row reuses)."""
    jax.clear_caches()
    gc.collect()


def ours_teacher_config(env: Any, network: str, num_envs: int, iterations: int) -> Any:
    """Our ``TeacherConfig`` (defaults: 24 steps, 5 epochs × 4 minibatches) for one row."""
    from ghost_jax.nets.actor_critic import NetworkConfig
    from ghost_jax.teacher.train import TeacherConfig, dmoe_groups

    extra = {"condition_groups": dmoe_groups(env)} if network == "dmoe" else {}
    net = NetworkConfig(kind=network, actor_hidden=HIDDEN, critic_hidden=HIDDEN,
                        activation="elu", **extra)
    return TeacherConfig(num_envs=num_envs, iterations_per_update=iterations, network=net)


class OursJob:
    """One row of ours: lowered (main thread), compiled (may be a worker thread), timed.

    ``teacher.init`` and ``jit(teacher.update, donate_argnums=0)`` (k iterations per call)
    are AOT-lowered against the init's output shapes, so every stage but the timed runs can
    happen before any device work.
    """

    def __init__(self, env: Any, network: str, num_envs: int, iterations: int,
                 seed: int) -> None:
        from ghost_jax.teacher.train import TeacherHyper, make_train

        self.env, self.network, self.num_envs, self.iterations = env, network, num_envs, iterations
        self.cfg = ours_teacher_config(env, network, num_envs, iterations)
        self.teacher = make_train(self.cfg, env)
        self.hyper = TeacherHyper()
        self.key = jax.random.PRNGKey(seed)
        self.t: dict[str, Any] = {}

    @property
    def name(self) -> str:
        return f"ours-{self.network}@{self.num_envs}"

    def lower(self) -> None:
        """Trace and lower init and update (Python, holds the GIL: main thread only)."""
        t0 = time.perf_counter()
        self._init_lowered = jax.jit(self.teacher.init).lower(self.key, self.hyper, self.env)
        self.t["init_lower_s"] = time.perf_counter() - t0
        state_shape = self._init_lowered.out_info
        t0 = time.perf_counter()
        self._lowered = jax.jit(self.teacher.update, donate_argnums=(0,)).lower(
            state_shape, self.hyper, self.env)
        self.t["lower_s"] = time.perf_counter() - t0

    def compile(self, mode: str) -> None:
        """XLA-compile init and update (releases the GIL: may run in a worker thread)."""
        t0 = time.perf_counter()
        self._init_c = self._init_lowered.compile()
        self.t["init_xla_compile_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self._update_c = self._lowered.compile()
        self.t["xla_compile_s"] = time.perf_counter() - t0
        self.t["compile_mode"] = mode
        del self._init_lowered, self._lowered

    def run(self, repeats: int) -> dict[str, Any]:
        """Init, the first update call, then ``repeats`` timed calls; returns the row."""
        t0 = time.perf_counter()
        state = jax.block_until_ready(self._init_c(self.key, self.hyper, self.env))
        init_run_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        state, metrics = jax.block_until_ready(self._update_c(state, self.hyper, self.env))
        first_run_s = time.perf_counter() - t0
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            state, metrics = jax.block_until_ready(self._update_c(state, self.hyper, self.env))
            walls.append(time.perf_counter() - t0)
        median = statistics.median(walls)
        t = self.t
        first_call_s = t["lower_s"] + t["xla_compile_s"] + first_run_s
        reward = float(np.mean(np.asarray(metrics["train/reward"])))
        row = {
            "impl": "ours", "network": self.network, "num_envs": self.num_envs,
            "steps_per_s": self.iterations * self.cfg.steps_per_iteration / median,
            "compile_s": first_call_s - median,
            "iterations_timed": self.iterations * repeats,
            "iterations_per_call": self.iterations,
            "timed_calls": repeats,
            "median_call_s": median,
            "wall_s": walls,
            "first_call_s": first_call_s,
            "lower_s": t["lower_s"],
            "xla_compile_s": t["xla_compile_s"],
            "first_run_s": first_run_s,
            "compile_mode": t["compile_mode"],
            "setup_s": t["init_lower_s"] + t["init_xla_compile_s"] + init_run_s,
            "train_reward_finite": bool(np.isfinite(reward)),
            "network_params": int(sum(x.size for x in jax.tree.leaves(state.ppo.params))),
        }
        del state, metrics, self._init_c, self._update_c
        free_compiled()
        return row


def time_ours(env: Any, network: str, num_envs: int, iterations: int, repeats: int,
              seed: int) -> dict[str, Any]:
    """Lower, compile (alone) and time one row of ours."""
    job = OursJob(env, network, num_envs, iterations, seed)
    job.lower()
    job.compile("sequential")
    return job.run(repeats)
