"""The timing core of the env benchmarks (``bench_env.py``, ``raw_physics.py``).

A ``Job`` is one (variant, batch size) measurement of a bench object (``args``, ``reset(args,
keys)``, ``step(args, state, actions)``, ``substeps``, ``action_size``): lowered on the main
thread, XLA-compiled (possibly in a worker thread), then timed over ``lax.scan`` rollouts of
uniform random actions. ``physics_settings`` describes the simulated model for the report.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

# step_fn(env_args, state, actions (N, A)) -> state with .reward (N,)
StepFn = Callable[[Any, Any, jax.Array], Any]


# --------------------------------------------------------------------------- timing core
def make_rollout(step_fn: StepFn, num_envs: int, action_size: int, steps: int) -> Callable:
    """``rollout(env_args, state, key) -> (state, key, reward_sum)``: ``steps`` env steps."""

    def rollout(env_args: Any, state: Any, key: jax.Array) -> tuple[Any, jax.Array, jax.Array]:
        def body(carry: tuple, _: None) -> tuple[tuple, None]:
            s, k, total = carry
            k, k_act = jax.random.split(k)
            actions = jax.random.uniform(k_act, (num_envs, action_size), minval=-1.0, maxval=1.0)
            s = step_fn(env_args, s, actions)
            return (s, k, total + jnp.sum(s.reward)), None

        (state, key, total), _ = jax.lax.scan(
            body, (state, key, jnp.float32(0.0)), None, length=steps
        )
        return state, key, total

    return rollout


def _block(x: Any) -> Any:
    return jax.block_until_ready(x)


class Job:
    """One (env variant, batch size) measurement: lowered, then compiled, then timed."""

    def __init__(self, name: str, num_envs: int, bench: Any, steps: int, seed: int,
                 compiler_options: dict[str, Any] | None = None) -> None:
        self.name, self.num_envs, self.bench, self.steps = name, num_envs, bench, steps
        self.compiler_options = compiler_options
        self.substeps, self.action_size = bench.substeps, bench.action_size
        k_reset, self.k_run = jax.random.split(jax.random.PRNGKey(seed))
        self.keys = jax.random.split(k_reset, num_envs)
        self.timings: dict[str, Any] = {}

    def lower(self) -> None:
        """Trace and lower reset and rollout (Python, holds the GIL: main thread only)."""
        args = self.bench.args
        t0 = time.perf_counter()
        self._reset_lowered = jax.jit(self.bench.reset).lower(args, self.keys)
        self.timings["reset_lower_s"] = time.perf_counter() - t0
        state_shape = self._reset_lowered.out_info
        rollout = make_rollout(self.bench.step, self.num_envs, self.action_size, self.steps)
        t0 = time.perf_counter()
        self._lowered = jax.jit(rollout, donate_argnums=(1,)).lower(args, state_shape,
                                                                     self.k_run)
        self.timings["lower_s"] = time.perf_counter() - t0

    def compile(self, mode: str) -> None:
        """XLA-compile both programs (releases the GIL: may run in a worker thread)."""
        t0 = time.perf_counter()
        self._reset_c = self._reset_lowered.compile(self.compiler_options)
        self.timings["reset_xla_compile_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self._rollout_c = self._lowered.compile(self.compiler_options)
        self.timings["xla_compile_s"] = time.perf_counter() - t0
        t = self.timings
        t["compile_s"] = t["lower_s"] + t["xla_compile_s"]
        t["reset_compile_s"] = t["reset_lower_s"] + t["reset_xla_compile_s"]
        t["compile_mode"] = mode
        del self._lowered, self._reset_lowered

    def run(self, repeats: int) -> tuple[dict[str, Any], Any]:
        """Reset, one warm-up call, then ``repeats`` timed calls; returns (timings, state)."""
        args, k = self.bench.args, self.k_run
        t0 = time.perf_counter()
        state = _block(self._reset_c(args, self.keys))
        self.timings["reset_run_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        state, k, total = _block(self._rollout_c(args, state, k))
        self.timings["first_run_s"] = time.perf_counter() - t0
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            state, k, total = _block(self._rollout_c(args, state, k))
            walls.append(time.perf_counter() - t0)
        median = statistics.median(walls)
        self.timings.update(
            env_sps=self.num_envs * self.steps / median,
            wall_s=walls,
            median_wall_s=median,
            reward_sum_finite=bool(np.isfinite(float(total))),
        )
        del self._rollout_c, self._reset_c
        return self.timings, state


# --------------------------------------------------------------------------- settings
def _static_int(x: Any) -> int | None:
    if x is None:
        return None
    return int(np.asarray(x).reshape(-1)[0])


def physics_settings(mj_model: mujoco.MjModel, mjx_model: Any, data: Any, substeps: int) -> dict:
    """Solver options of the model and the static sizes of the (batched) MJX data."""
    opt = mj_model.opt
    impl = getattr(data, "_impl", data)
    contact = getattr(impl, "contact", None)
    ncon = _static_int(getattr(impl, "ncon", None))
    if ncon is None and contact is not None:
        ncon = int(contact.dist.shape[-1])
    efc_j = getattr(impl, "efc_J", None)
    nefc = _static_int(getattr(impl, "nefc", None))
    if nefc is None and efc_j is not None:
        nefc = int(efc_j.shape[-2])
    disabled = [
        name for name, bit in mujoco.mjtDisableBit.__members__.items()
        if name.startswith("mjDSBL_") and int(opt.disableflags) & int(bit)
    ]
    return {
        "timestep": float(opt.timestep),
        "substeps": int(substeps),
        "control_dt": float(opt.timestep) * int(substeps),
        "solver": mujoco.mjtSolver(int(opt.solver)).name,
        "iterations": int(opt.iterations),
        "ls_iterations": int(opt.ls_iterations),
        "integrator": mujoco.mjtIntegrator(int(opt.integrator)).name,
        "cone": mujoco.mjtCone(int(opt.cone)).name,
        "disabled": disabled,
        "impl": str(getattr(getattr(mjx_model, "impl", ""), "value", "")),
        "nq": int(mj_model.nq), "nv": int(mj_model.nv), "nu": int(mj_model.nu),
        "nbody": int(mj_model.nbody), "ngeom": int(mj_model.ngeom),
        "npair": int(mj_model.npair),
        "ncon": ncon,
        "nefc": nefc,
    }
