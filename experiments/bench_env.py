"""Environment throughput: our G1 tracking env against MuJoCo Playground's G1 joystick env.

For each batch size N the benchmark jits one call that runs ``--steps`` control steps of N
envs in a ``lax.scan`` (uniform random actions in [-1, 1] drawn inside from a key, auto-reset
on, rewards summed so nothing is dead code) and reports

* env steps/s = N · steps / median wall time of one call (after a warm-up call),
* physics steps/s = env steps/s · physics substeps per control step,
* compile time = wall time of ``jit(...).lower(...).compile()`` of that call (the first-call
  cost; the reset program is compiled and timed apart as ``*_reset_compile_s``).

Ours is measured with domain randomisation (the default ``TrackingConfig``, main columns) and
without (``ours_nodr_*``); Playground's ``G1JoystickFlatTerrain`` (impl="jax", brax training
wrappers, see ``experiments/playground_g1.py``) with or without its training-time randomiser
(``--playground-no-dr``). Results go to ``experiments/results/env_throughput.json`` (``--out``)
and are rewritten after every measurement, so a run cut short still leaves what it measured.

    python -m experiments.bench_env --num-envs 1024 4096 8192 --steps 50 --repeats 5 --playground
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import jax

from experiments.env_timing import Job, physics_settings
from experiments.records import (
    device_fields,
    env_vars,
    package_version,
    provenance,
    versions,
    write_record,
)

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "env_throughput.json"

# --------------------------------------------------------------------------- the two envs
class OursBench:
    """Our tracking env (``make_tracking_env``), vmapped; env/params are jit arguments."""

    def __init__(self, domain_randomization: bool, physics_impl: str = "jax",
                 num_envs: int = 1) -> None:
        from ghost_jax.envs.config import TrackingConfig, default_params
        from ghost_jax.envs.tracking import make_tracking_env
        from ghost_jax.motion.builtin import builtin_clips
        from ghost_jax.motion.library import build_library
        from ghost_jax.robots import load_robot

        self.spec = load_robot("g1")
        lib = build_library(builtin_clips(self.spec), self.spec)
        self.cfg = TrackingConfig(domain_randomization=domain_randomization,
                                  physics_impl=physics_impl)
        # MJX-Warp sizes its batch-wide contact pool by the batch: one env object per size
        self.env = make_tracking_env(self.spec, lib, self.cfg, num_envs=num_envs)
        self.params = default_params(lib.num_clips)
        self.num_clips = int(lib.num_clips)
        self.substeps = int(self.env.substeps)
        self.action_size = int(self.env.action_size)

    @property
    def args(self) -> tuple:
        return (self.env, self.params)

    @staticmethod
    def reset(args: tuple, keys: jax.Array) -> Any:
        env, params = args
        return jax.vmap(env.reset, in_axes=(0, None))(keys, params)

    @staticmethod
    def step(args: tuple, state: Any, actions: jax.Array) -> Any:
        env, params = args
        return jax.vmap(env.step, in_axes=(0, 0, None))(state, actions, params)

    def describe(self, state: Any) -> dict[str, Any]:
        from ghost_jax.envs.physics import tracking_model

        s = physics_settings(tracking_model(self.spec), self.env.model, state.data,
                             self.env.substeps)
        s.update({
            "env": "ghost_jax.envs.tracking.TrackingEnv (G1 motion tracking)",
            "auto_reset": "built into TrackingEnv.step (full reset: fresh sampled start state "
                          "computed every step, selected where done)",
            "domain_randomization": self.cfg.domain_randomization,
            "physics_impl": self.cfg.physics_impl,
            "refresh_kinematics": self.cfg.refresh_kinematics,
            "episode_steps": self.cfg.episode_steps,
            "num_clips": self.num_clips,
            "action_size": self.env.action_size,
            "actor_obs": int(self.env.actor_spec.size),
            "critic_obs": int(self.env.critic_spec.size),
        })
        return s


class PlaygroundBench:
    """Playground's G1 joystick env, batched and auto-reset by brax's training wrappers."""

    def __init__(self, num_envs: int, domain_randomization: bool, full_reset: bool) -> None:
        from experiments import playground_g1

        self.env, self.info = playground_g1.load_env(
            num_envs, jax.random.PRNGKey(1), domain_randomization=domain_randomization,
            full_reset=full_reset,
        )
        self._models = playground_g1.model_settings(self.env)
        self.substeps = int(self.info["substeps"])
        self.action_size = int(self.info["action_size"])
        # The wrapped env is a plain Python object: close over it, as brax PPO does.
        env = self.env
        self.reset = lambda _args, keys: env.reset(keys)
        self.step = lambda _args, state, actions: env.step(state, actions)

    args = None

    def describe(self, state: Any) -> dict[str, Any]:
        mj_model, mjx_model = self._models
        s = physics_settings(mj_model, mjx_model, state.data, self.info["substeps"])
        s.update(self.info)
        return s


# --------------------------------------------------------------------------- run + report


def _free(*objs: Any) -> None:
    for o in objs:
        for leaf in jax.tree.leaves(o):
            if isinstance(leaf, jax.Array):
                leaf.delete()
    gc.collect()


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m experiments.bench_env",
        description="Env steps/s and physics steps/s of our G1 tracking env (and Playground's "
                    "G1 joystick env) at several batch sizes, with first-call compile times.",
    )
    p.add_argument("--num-envs", type=int, nargs="+", default=[1024, 4096, 8192])
    p.add_argument("--steps", type=int, default=50, help="env steps per timed jitted call")
    p.add_argument("--repeats", type=int, default=5, help="timed calls (median reported)")
    p.add_argument("--playground", action="store_true",
                   help="also measure MuJoCo Playground's G1JoystickFlatTerrain (impl=jax)")
    p.add_argument("--playground-no-dr", action="store_true",
                   help="Playground without its training-time domain randomiser (raw physics "
                        "throughput); default wraps it with registry.get_domain_randomizer")
    p.add_argument("--playground-full-reset", action="store_true",
                   help="Playground auto-reset calls env.reset (default: cached first state, "
                        "as brax PPO trains)")
    p.add_argument("--no-ours-nodr", action="store_true",
                   help="skip our env without domain randomisation")
    p.add_argument("--compile-workers", type=int, default=1,
                   help="K > 1: compile every size after the first in K threads at once "
                        "(their compile_s is then contended, marked compile_mode)")
    p.add_argument("--time-budget", type=float, default=None,
                   help="seconds; start no new compile after this (partial JSON is kept)")
    p.add_argument("--raw-physics", action="store_true",
                   help="also time bare batched mjx.step of our model, two variants of it and "
                        "Playground's model at the largest --num-envs (experiments/raw_physics)")
    p.add_argument("--no-ours", action="store_true",
                   help="skip our MJX-JAX env (e.g. a short call that times only --ours-warp "
                        "against Playground)")
    p.add_argument("--ours-warp", action="store_true",
                   help="also time our env on MJX-Warp (physics_impl='warp', needs warp-lang) "
                        "at every --num-envs, beside the MJX-JAX columns")
    p.add_argument("--raw-variants", nargs="+", default=None, metavar="NAME",
                   help="the --raw-physics variants to time (default: the MJX-JAX ones; the "
                        "MJX-Warp ones, raw_ours_warp and raw_playground_warp, need warp-lang)")
    p.add_argument("--no-autotune-variant", action="store_true",
                   help="also time ours at the largest --num-envs compiled with XLA's GPU GEMM "
                        "autotuning off (xla_gpu_autotune_level=0): compile time vs speed")
    p.add_argument("--extras-only", action="store_true",
                   help="time only the extras (--raw-physics, --no-autotune-variant) at the "
                        "largest --num-envs, without the head-to-head rows")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    if args.extras_only:
        if not (args.raw_physics or args.no_autotune_variant):
            p.error("--extras-only needs --raw-physics or --no-autotune-variant")
        # the extras run at the largest size only; no head-to-head rows, no ours-without-DR
        args.num_envs, args.no_ours_nodr = [max(args.num_envs)], True
    return args


def _report(args: argparse.Namespace, argv: Sequence[str]) -> dict[str, Any]:
    """The record before any row: provenance, device, timing method, versions."""
    report: dict[str, Any] = {
        **device_fields(),
        **provenance("experiments.bench_env", argv),
        "steps_timed": args.steps,
        "repeats": args.repeats,
        "timing": "jit(lax.scan over steps of the batched step, random uniform[-1,1] actions "
                  "drawn inside); median wall of repeats after one warm-up call; compile_s = "
                  "trace+lower+compile of that call",
        "versions": versions(("mujoco", "mujoco-mjx", "brax")),
        "rows": [],
        "complete": False,
    }
    report["versions"]["playground"] = package_version("playground") if args.playground else None
    if flags := env_vars():
        report["env_vars"] = flags
    if args.playground:
        from experiments import playground_g1

        report["playground_stub_meshes_dynamics_check"] = (
            playground_g1.stub_meshes_leave_dynamics_unchanged())
    return report


@dataclasses.dataclass
class _Plan:
    """What to measure: a bench builder per variant name, the variants timed at the largest
    size only, XLA options per variant, and the (num_envs, variant) order."""

    builders: dict[str, Callable[[int], Any]]
    main_names: list[str]
    largest_only: list[str]
    compiler_options: dict[str, dict[str, Any]]
    order: list[tuple[int, str]]


def _plan(args: argparse.Namespace) -> _Plan:
    # One TrackingEnv per variant, reused for every size: its static fields hold numpy
    # arrays, so jit's cache cannot compare two separately built envs of equal config.
    ours_cache: dict[bool, OursBench] = {}

    def ours(dr: bool) -> OursBench:
        if dr not in ours_cache:
            ours_cache[dr] = OursBench(dr)
        return ours_cache[dr]

    variants: list[tuple[str, Callable[[int], Any]]] = []
    if not args.no_ours:
        variants.append(("ours", lambda n: ours(True)))
    if not args.no_ours_nodr:
        variants.append(("ours_nodr", lambda n: ours(False)))
    if args.playground:
        variants.append(("playground", lambda n: PlaygroundBench(
            n, not args.playground_no_dr, args.playground_full_reset)))
    if args.ours_warp:  # after the anchor: a warp failure cannot cost the Playground column
        variants.append(("ours_warp", lambda n: OursBench(True, "warp", n)))

    largest_only: list[str] = []  # jobs timed at the largest --num-envs only
    if args.raw_physics:
        from experiments.raw_physics import VARIANTS, WARP_VARIANTS, RawPhysicsBench

        chosen = args.raw_variants or list(VARIANTS)
        unknown = sorted(set(chosen) - {*VARIANTS, *WARP_VARIANTS})
        if unknown:
            raise SystemExit(f"unknown --raw-variants {unknown}; known: "
                             f"{[*VARIANTS, *WARP_VARIANTS]}")
        largest_only = [v for v in chosen if args.playground or "playground" not in v]
        for v in largest_only:
            variants.append((v, lambda n, v=v: RawPhysicsBench(v, n)))

    compiler_options: dict[str, dict[str, Any]] = {}
    if args.no_autotune_variant:
        variants.append(("ours_noautotune", lambda n: ours(True)))
        compiler_options["ours_noautotune"] = {"xla_gpu_autotune_level": 0}
        largest_only.append("ours_noautotune")

    builders = dict(variants)
    # The head-to-head columns (ours with DR, playground) first at every size, then ours
    # without DR, so that a --time-budget cut loses the least important numbers.
    main_names = [] if args.extras_only else [v for v, _ in variants
                                              if v != "ours_nodr" and v not in largest_only]
    order = [(n, v) for n in args.num_envs for v in main_names]
    order += [(max(args.num_envs), v) for v in largest_only]
    order += [(n, "ours_nodr") for n in args.num_envs if "ours_nodr" in builders]
    return _Plan(builders, main_names, largest_only, compiler_options, order)


def _empty_rows(args: argparse.Namespace, plan: _Plan) -> dict[int, dict[str, Any]]:
    """One row per size with a None column for every figure it will get (and Playground's)."""
    rows: dict[int, dict[str, Any]] = {}
    for n in args.num_envs:
        row: dict[str, Any] = {"num_envs": n}
        names = [v for v in plan.builders if v not in plan.largest_only or n == max(args.num_envs)]
        for name in dict.fromkeys([*names, "playground"]):
            for col in ("env_sps", "physics_sps", "compile_s"):
                row[f"{name}_{col}"] = None
        rows[n] = row
    return rows


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the benchmark, write the JSON report, return it."""
    args = parse_args(argv)
    t_start = time.perf_counter()
    report = _report(args, list(sys.argv[1:] if argv is None else argv))
    plan = _plan(args)
    rows = _empty_rows(args, plan)
    report["rows"] = list(rows.values())
    skipped: list[str] = []

    def over_budget() -> bool:
        return args.time_budget is not None and time.perf_counter() - t_start > args.time_budget

    def measure(job: Job) -> None:
        """Time a compiled job. The budget gates compiles only: a compiled job always runs
        (its runs take seconds; skipping them would throw its compile away)."""
        print(f"[bench_env] run {job.name} num_envs={job.num_envs} ...", flush=True)
        timings, state = job.run(args.repeats)
        row, name = rows[job.num_envs], job.name
        row[f"{name}_env_sps"] = timings["env_sps"]
        row[f"{name}_physics_sps"] = timings["env_sps"] * job.substeps
        row[f"{name}_compile_s"] = timings["compile_s"]
        row[f"{name}_reset_compile_s"] = timings["reset_compile_s"]
        row[f"{name}_detail"] = timings
        if f"{name}_settings" not in report:
            report[f"{name}_settings"] = job.bench.describe(state)
        print(f"[bench_env]   {timings['env_sps']:,.0f} env steps/s, "
              f"{timings['env_sps'] * job.substeps:,.0f} physics steps/s, "
              f"compile {timings['compile_s']:.1f} s ({timings['compile_mode']})", flush=True)
        _free(state)
        job.bench = None
        write_record(args.out, report)

    def new_job(n: int, name: str) -> Job:
        print(f"[bench_env] lower {name} num_envs={n} ...", flush=True)
        job = Job(name, n, plan.builders[name](n), args.steps, args.seed,
                  plan.compiler_options.get(name))
        job.lower()
        return job

    if args.compile_workers <= 1:
        for n, name in plan.order:
            if over_budget():
                skipped.append(f"{name}@{n}")
                continue
            job = new_job(n, name)
            job.compile("sequential")
            measure(job)
    else:
        # Compile times of the head-to-head pair at the first size are measured alone
        # ("sequential"); every other job is compiled together in worker threads (XLA
        # compiles release the GIL), and every timed run happens with no compile in flight.
        first = [(n, v) for n, v in plan.order if n == args.num_envs[0] and v in plan.main_names]
        rest = [job for job in plan.order if job not in first]
        for n, name in first:
            job = new_job(n, name)
            job.compile("sequential")
            measure(job)
        # Then two concurrent groups, the head-to-head sizes before the extras, so that a cut
        # run keeps the table's rows.
        groups = [[j for j in rest if j[1] not in plan.largest_only],
                  [j for j in rest if j[1] in plan.largest_only]]
        report["concurrent_compile_wall_s"] = []
        for group in filter(None, groups):
            if over_budget():
                skipped.extend(f"{v}@{n}" for n, v in group)
                continue
            jobs = [new_job(n, name) for n, name in group]
            mode = f"concurrent ({args.compile_workers} threads, {len(jobs)} jobs)"
            t0 = time.perf_counter()
            with ThreadPoolExecutor(args.compile_workers) as pool:
                list(pool.map(lambda j, m=mode: j.compile(m), jobs))
            report["concurrent_compile_wall_s"].append(time.perf_counter() - t0)
            for job in jobs:
                measure(job)
    report["skipped_over_time_budget"] = skipped
    report["complete"] = not skipped
    report["total_wall_s"] = time.perf_counter() - t_start
    write_record(args.out, report)
    print(f"[bench_env] wrote {args.out}", flush=True)
    return report


if __name__ == "__main__":
    main()
