"""How small a Newton budget our G1 scene can run with: accuracy against a converged solve.

MJX-JAX pays for its solver budget in full on a batch: the line search is a masked ``scan`` of
``ls_iterations`` steps (three cost evaluations each) and the Newton loop runs until the
slowest env of the batch stops, so a batch costs about ``iterations × ls_iterations`` however
early most envs converge. This script measures what a smaller budget costs in accuracy:

1. **States**: our tracking env (built-in motions, no DR) from sampled reference starts,
   ``--envs`` envs for ``--steps`` control steps of uniform random actions of ±``--action``
   (standing, stepping, stumbling and falling states), with the solver warm-start the env
   carried.
2. **Reference**: from each state, one control step (``substeps`` physics steps, ctrl held) in
   double-precision CPU MuJoCo with a converged solve (100 Newton iterations, 50 line-search
   iterations, tolerance 1e-10).
3. **Each budget** ``(iterations, ls_iterations)``: the same control step in MJX (float32, this
   machine's backend, vmapped over the states), and in CPU MuJoCo at that budget (the
   simulator of ``ghost-jax eval --sim mujoco``).

Reported per budget, over the states: the joint-velocity error after the control step (max
over joints, rad/s: median, p90, p99), the root-position error (m), and where ``--time`` is on,
MJX's batched physics steps/s on this machine. Repeated with the foot-floor friction at the DR
range's low end (``--low-friction``), where a solve is hardest.

    python -m experiments.solver_budget --out /tmp/solver_budget.json
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import mujoco
import numpy as np

from experiments.records import device_fields, provenance, versions, write_record

# (20, 8): MJX near convergence, its float32 floor against the float64 reference
BUDGETS = ((4, 8), (4, 4), (4, 3), (3, 4), (5, 4), (5, 3), (5, 2), (6, 3), (20, 8))
CONVERGED = (100, 50, 1e-10)


def collect_states(envs: int, steps: int, action: float, seed: int) -> tuple[Any, Any]:
    """(env, stacked MJX data of ``envs × steps`` states, flattened to one batch axis)."""
    from ghost_jax.envs.config import TrackingConfig, default_params
    from ghost_jax.envs.tracking import make_tracking_env
    from ghost_jax.motion.builtin import builtin_clips
    from ghost_jax.motion.library import build_library
    from ghost_jax.robots import load_robot

    spec = load_robot("g1")
    lib = build_library(builtin_clips(spec), spec)
    env = make_tracking_env(spec, lib, TrackingConfig(domain_randomization=False))
    params = default_params(lib.num_clips)
    k_reset, k_act = jax.random.split(jax.random.PRNGKey(seed))
    state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, envs), params)

    def body(s: Any, k: jax.Array) -> tuple[Any, Any]:
        a = jax.random.uniform(k, (envs, env.action_size), minval=-action, maxval=action)
        s = jax.vmap(env.step, in_axes=(0, 0, None))(s, a, params)
        return s, s.data

    _, data = jax.jit(lambda s: jax.lax.scan(body, s, jax.random.split(k_act, steps)))(state)
    return env, jax.tree.map(lambda x: x.reshape((x.shape[0] * x.shape[1], *x.shape[2:])), data)


def with_budget(mj_model: mujoco.MjModel, iterations: int, ls_iterations: int,
                tolerance: float | None = None, friction: float | None = None,
                foot_pairs: np.ndarray | None = None) -> mujoco.MjModel:
    """A copy of ``mj_model`` with this solver budget (and foot-floor friction)."""
    model = copy.deepcopy(mj_model)
    model.opt.iterations, model.opt.ls_iterations = iterations, ls_iterations
    if tolerance is not None:
        model.opt.tolerance = tolerance
    if friction is not None:
        model.pair_friction[foot_pairs, 0:2] = friction
    return model


def mujoco_step(model: mujoco.MjModel, states: dict[str, np.ndarray], substeps: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(qpos, qvel, Newton iterations of the first substep) after one control step per state."""
    d = mujoco.MjData(model)
    n = states["qpos"].shape[0]
    qpos, qvel, niter = np.zeros((n, model.nq)), np.zeros((n, model.nv)), np.zeros(n, int)
    for i in range(n):
        mujoco.mj_resetData(model, d)
        d.qpos[:], d.qvel[:], d.ctrl[:] = states["qpos"][i], states["qvel"][i], states["ctrl"][i]
        d.qacc_warmstart[:] = states["qacc_warmstart"][i]
        for s in range(substeps):
            mujoco.mj_step(model, d)
            if s == 0:
                niter[i] = d.solver_niter[0]
        qpos[i], qvel[i] = d.qpos, d.qvel
    return qpos, qvel, niter


def mjx_stepper(substeps: int) -> Any:
    """jit(vmap) of one control step of MJX physics (each state's ctrl held), model and data
    as arguments."""
    from ghost_jax.envs.physics import physics_step

    def one(model: Any, data: Any) -> Any:
        return physics_step(model, data, data.ctrl, substeps)

    return jax.jit(jax.vmap(one, in_axes=(None, 0)))


def errors(qpos: np.ndarray, qvel: np.ndarray, ref_qpos: np.ndarray, ref_qvel: np.ndarray
           ) -> dict[str, float]:
    """Percentiles of the joint-velocity (rad/s, max over joints) and root-position (m) error."""
    dv = np.max(np.abs(qvel[:, 6:] - ref_qvel[:, 6:]), axis=1)
    dp = np.linalg.norm(qpos[:, :3] - ref_qpos[:, :3], axis=1)
    out = {f"joint_vel_err_p{p}": float(np.percentile(dv, p)) for p in (50, 90, 99)}
    out.update({f"root_pos_err_p{p}_m": float(np.percentile(dp, p)) for p in (50, 99)})
    return out


def time_mjx(step: Any, model: Any, data: Any, substeps: int, repeats: int = 5) -> float:
    """Physics steps/s of ``step`` over the batch (median of ``repeats`` calls)."""
    jax.block_until_ready(step(model, data))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(step(model, data))
        times.append(time.perf_counter() - t0)
    return data.qpos.shape[0] * substeps / float(np.median(times))


def run(args: argparse.Namespace) -> dict[str, Any]:
    from ghost_jax.envs.physics import mjx, tracking_model
    from ghost_jax.robots import load_robot

    env, data = collect_states(args.envs, args.steps, args.action, args.seed)

    base = tracking_model(load_robot("g1"))
    states = {k: np.asarray(getattr(data, k), np.float64)
              for k in ("qpos", "qvel", "ctrl", "qacc_warmstart")}
    finite = np.all([np.all(np.isfinite(v), axis=1) for v in states.values()], axis=0)
    states = {k: v[finite] for k, v in states.items()}
    data = jax.tree.map(lambda x: x[np.flatnonzero(finite)], data)
    step = mjx_stepper(env.substeps)
    foot_pairs = np.asarray(env.ids.foot_floor_pairs)
    record: dict[str, Any] = {
        **device_fields(), **provenance("experiments.solver_budget", sys.argv[1:]),
        "versions": versions(("jax", "mujoco", "mujoco-mjx")),
        "states": int(finite.sum()), "substeps": int(env.substeps),
        "settings": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "converged": list(CONVERGED), "cases": [],
    }
    for friction in (None, args.low_friction):
        ref = with_budget(base, *CONVERGED, friction=friction, foot_pairs=foot_pairs)
        ref_qpos, ref_qvel, ref_iter = mujoco_step(ref, states, env.substeps)
        case: dict[str, Any] = {
            "foot_friction": friction if friction is not None else float(
                base.pair_friction[foot_pairs[0], 0]),
            "converged_newton_iterations": {f"p{p}": float(np.percentile(ref_iter, p))
                                            for p in (50, 90, 99, 100)},
            "rows": [],
        }
        for it, ls in BUDGETS:
            m = with_budget(base, it, ls, friction=friction, foot_pairs=foot_pairs)
            mx = mjx.put_model(m)
            out = step(mx, data)
            row = {"iterations": it, "ls_iterations": ls,
                   "mjx": errors(np.asarray(out.qpos), np.asarray(out.qvel), ref_qpos, ref_qvel)}
            q, v, _ = mujoco_step(m, states, env.substeps)
            row["mujoco"] = errors(q, v, ref_qpos, ref_qvel)
            if args.time:
                row["mjx_physics_steps_per_s"] = time_mjx(step, mx, data, env.substeps)
            case["rows"].append(row)
            print(f"[solver_budget] friction {case['foot_friction']:.2f} budget {it}/{ls}: "
                  f"MJX joint-vel err p50 {row['mjx']['joint_vel_err_p50']:.4f} "
                  f"p99 {row['mjx']['joint_vel_err_p99']:.4f} rad/s, MuJoCo p99 "
                  f"{row['mujoco']['joint_vel_err_p99']:.4f}"
                  + (f", {row['mjx_physics_steps_per_s']:,.0f} physics steps/s"
                     if args.time else ""), flush=True)
        record["cases"].append(case)
        write_record(args.out, record)
    return record


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m experiments.solver_budget",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=30, help="control steps of states per env")
    p.add_argument("--action", type=float, default=0.5, help="random actions in ±this")
    p.add_argument("--low-friction", type=float, default=0.3,
                   help="second case's foot-floor friction (the DR range's low end)")
    p.add_argument("--time", action=argparse.BooleanOptionalAction, default=True,
                   help="also time MJX's batched control step at each budget")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("experiments/results/solver_budget.json"))
    run(p.parse_args(argv))


if __name__ == "__main__":
    main()
