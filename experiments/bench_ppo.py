"""End-to-end PPO training throughput: our teacher against brax's PPO on the same env.

Both learners train on our G1 tracking env (``ghost_jax.envs.tracking``, default
``TrackingConfig``, i.e. with domain randomisation, and the built-in clip set, built as
``ghost_jax.teacher.loop.build_env`` builds it) with the same network sizes (actor and critic
MLPs 512-256-128, ELU) and the same PPO iteration: N envs × 24 steps of rollout, then 5 epochs
× 4 minibatches of SGD. Brax sees the env through ``experiments/brax_adapter.py``
(``wrap_env=False``: our env batches via brax's ``VmapWrapper`` and auto-resets itself).
The brax side (arguments, networks, timing) is ``experiments/brax_ppo.py``, ours
``experiments/ours_ppo.py``.

Per (learner, network, N) the benchmark reports

* ``steps_per_s``: env steps per second of training, k · N · 24 / the median wall time of one
  steady-state compiled call of k PPO iterations (``--iterations`` k). Ours: ``jit(
  teacher.update)`` with ``iterations_per_update=k``, timed with ``block_until_ready`` over
  ``--repeats`` calls after the first. Brax: ``ppo.train`` with ``num_evals = repeats + 2``
  and ``run_evals=False``. That gives ``repeats + 1`` training epochs of k training steps
  (one step = one PPO iteration of N·24 env steps). Each epoch's wall time comes from the
  ``training/walltime`` that brax's ``progress_fn`` reports, and the first epoch is left
  out. No evaluation runs inside the timed part.
* ``compile_s``: the first-call overhead, measured the same way for both: wall time of the
  first call (trace, compile and run) minus the median steady-state call. For ours, the
  detail also gives AOT lower and XLA-compile times.
* ``setup_s``: everything before the first training call (env reset, network init; for brax
  also the evaluator's reset compile, which ``train()`` always does).

``--compile-workers K`` (K > 1): ours and brax with the MLP at the first size are compiled
and timed alone. Every other row of ours is then lowered and XLA-compiled at once in K
threads, and afterwards timed one by one with no compile in flight. Those rows' ``compile_s``
is contended, and ``compile_mode`` says so. Brax at the other sizes runs alone last, because
``ppo.train`` compiles inside.

Rows: ours with the MLP, MoE and ΔMoE actors (``--networks``) and brax with the MLP. The
report gives ``ratio_mlp`` = ours/brax steps/s at each N, and each MoE kind's steps/s
relative to our MLP. Results go to ``experiments/results/ppo_throughput.json`` (``--out``),
rewritten after every row.

    python -m experiments.bench_ppo --num-envs 4096 1024 --iterations 5 --repeats 3 \\
        --compile-workers 5
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from experiments.brax_ppo import (
    brax_network_kwargs,
    brax_ppo_kwargs,
    ensure_brax_jax_compat,
    time_brax,
)
from experiments.ours_ppo import (
    HIDDEN,
    OursJob,
    free_compiled,
    ours_teacher_config,
    time_ours,
)
from experiments.records import device_fields, env_vars, provenance, versions, write_record

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "ppo_throughput.json"
NETWORKS = ("mlp", "moe", "dmoe")


# --------------------------------------------------------------------------- env
def build_env() -> Any:
    """Our tracking env exactly as ``ghost-jax train teacher`` builds it by default."""
    from ghost_jax.teacher.loop import RunConfig
    from ghost_jax.teacher.loop import build_env as _build
    from ghost_jax.teacher.train import TeacherConfig

    return _build(RunConfig(teacher=TeacherConfig()))


def env_settings(env: Any) -> dict[str, Any]:
    """What the benchmarked env is."""
    return {
        "env": "ghost_jax.envs.tracking.TrackingEnv (G1 motion tracking, built-in clips)",
        "domain_randomization": bool(env.cfg.domain_randomization),
        "episode_steps": int(env.cfg.episode_steps),
        "num_clips": int(env.lib.num_clips),
        "substeps": int(env.substeps),
        "control_dt": float(env.cfg.control_dt),
        "action_size": int(env.action_size),
        "actor_obs": int(env.actor_spec.size),
        "critic_obs": int(env.critic_spec.size),
    }


# --------------------------------------------------------------------------- main
def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m experiments.bench_ppo",
        description="PPO training env steps/s of our teacher (MLP, MoE, ΔMoE) and of brax's "
                    "PPO (MLP) on our G1 tracking env, with first-call compile times.",
    )
    p.add_argument("--num-envs", type=int, nargs="+", default=[4096, 1024])
    p.add_argument("--networks", nargs="+", choices=NETWORKS, default=list(NETWORKS),
                   help="our actor kinds (brax runs the MLP only)")
    p.add_argument("--no-brax", action="store_true", help="skip brax's PPO")
    p.add_argument("--no-ours", action="store_true", help="skip our teacher")
    p.add_argument("--iterations", type=int, default=5,
                   help="PPO iterations per timed call (ours) / per epoch (brax)")
    p.add_argument("--repeats", type=int, default=3,
                   help="timed steady-state calls / epochs (median reported)")
    p.add_argument("--num-eval-envs", type=int, default=16,
                   help="brax evaluator batch (its reset is compiled, never run in timing)")
    p.add_argument("--compile-workers", type=int, default=1,
                   help="K > 1: after ours and brax (MLP) at the first size, compile every "
                        "other row of ours at once in K threads (their compile_s is then "
                        "contended, marked compile_mode)")
    p.add_argument("--time-budget", type=float, default=None,
                   help="seconds; start no new row after this (partial JSON is kept)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    for n in args.num_envs:
        if n % 4:
            p.error(f"--num-envs {n}: must divide into 4 minibatches")
    if args.iterations < 1 or args.repeats < 1:
        p.error("--iterations and --repeats must be >= 1")
    return args


def _ratios(rows: list[dict[str, Any]]) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    sps = {(r["impl"], r["network"], r["num_envs"]): r["steps_per_s"] for r in rows}
    ratio_mlp = {str(n): sps[("ours", "mlp", n)] / sps[("brax", "mlp", n)]
                 for (impl, net, n) in sps
                 if impl == "ours" and net == "mlp" and ("brax", "mlp", n) in sps}
    vs_mlp: dict[str, dict[str, float]] = {}
    for (impl, net, n), v in sps.items():
        if impl == "ours" and net != "mlp" and ("ours", "mlp", n) in sps:
            vs_mlp.setdefault(net, {})[str(n)] = v / sps[("ours", "mlp", n)]
    return ratio_mlp, vs_mlp


def _settings(args: argparse.Namespace, env: Any, brax_shim: bool) -> dict[str, Any]:
    """The record's ``settings``: what both learners ran with and how they differ."""
    teacher_cfg = ours_teacher_config(env, "mlp", args.num_envs[0], args.iterations)
    brax_kwargs = brax_ppo_kwargs(args.num_envs[0], args.iterations, args.repeats + 1, args.seed,
                                  args.num_eval_envs, int(env.cfg.episode_steps))
    return {
        "env": env_settings(env),
        "iterations_per_call": args.iterations,
        "timed_calls": args.repeats,
        "env_steps_per_iteration": "num_envs * 24",
        "timing": (
            "steps_per_s = iterations_per_call * num_envs * 24 / median wall of the "
            "steady-state calls. ours: jit(teacher.update, donate) with "
            "iterations_per_update = iterations_per_call, block_until_ready, calls after "
            "the first; brax: ppo.train epochs of iterations_per_call training steps, "
            "walls from progress_fn's training/walltime, first epoch left out, "
            "run_evals=False. compile_s = first call wall - median steady call (both); "
            "ours' compile_mode says whether its XLA compile ran alone or concurrently."
        ),
        "ours": {
            "teacher": {k: v for k, v in dataclasses.asdict(teacher_cfg).items()
                        if k not in ("network", "num_envs", "iterations_per_update")},
            "network": {"actor_hidden": list(HIDDEN), "critic_hidden": list(HIDDEN),
                        "activation": "elu", "moe_num_experts": teacher_cfg.network.num_experts,
                        "dmoe_condition_groups": "ghost_jax.teacher.train.dmoe_groups"},
        },
        "brax": {
            "ppo_train": {k: v for k, v in brax_kwargs.items()
                          if k not in ("num_envs", "batch_size", "num_timesteps")},
            "batch_size": "num_envs / 4",
            "num_timesteps": "(timed_calls + 1) * iterations_per_call * num_envs * 24",
            "make_ppo_networks": brax_network_kwargs(HIDDEN),
            "env_wrapping": (
                "wrap_env=False: experiments/brax_adapter.py make_brax_env = brax "
                "VmapWrapper(BraxTrackingEnv); our env auto-resets inside step, so brax's "
                "EpisodeWrapper/AutoResetWrapper are not used (the auto-reset wrapper "
                "would overwrite our fresh start states with a cached first state)"),
            "fixed_env_params": "default_params(num_clips, num_bins=20) (uniform starts)",
            "jax_device_put_replicated_shim": brax_shim,
        },
        "differences": [
            "ours updates the adaptive start sampler and the env params every iteration; "
            "brax trains on fixed default env params",
            "ours computes values and GAE once per iteration on the rollout and shuffles "
            "single transitions into minibatches; brax recomputes values and GAE inside "
            "every minibatch loss over whole 24-step trajectories (N/4 per minibatch)",
            "ours bootstraps time-outs with V(final_critic_obs) (one more critic pass per "
            "step in the rollout); brax's bootstrap_on_timeout adds gamma*V(s_t) at "
            "time-outs",
            "ours passes env and params as jit arguments; brax closes over the env (its "
            "arrays become constants of the compiled epoch) and runs under pmap over one "
            "device",
            "brax keeps next_observation of every step in its rollout batch",
        ],
    }


RowJob = tuple[str, str, int]  # (impl "ours" | "brax", network, num_envs)


def _jobs(args: argparse.Namespace) -> list[RowJob]:
    """Size by size in the given order; at each size the head-to-head (ours MLP, brax MLP)
    first, then ΔMoE, then MoE, so a --time-budget cut loses the least important rows."""
    jobs: list[RowJob] = []
    for n in args.num_envs:
        if not args.no_ours and "mlp" in args.networks:
            jobs.append(("ours", "mlp", n))
        if not args.no_brax:
            jobs.append(("brax", "mlp", n))
        jobs.extend(("ours", net, n) for net in ("dmoe", "moe")
                    if not args.no_ours and net in args.networks)
    return jobs


class _Rows:
    """Measures rows into ``report`` (rewritten after each) within the time budget."""

    def __init__(self, args: argparse.Namespace, env: Any, report: dict[str, Any],
                 t_start: float) -> None:
        self.args, self.env, self.report, self.t_start = args, env, report, t_start
        self.skipped: list[str] = []

    def over_budget(self) -> bool:
        budget = self.args.time_budget
        return budget is not None and time.perf_counter() - self.t_start > budget

    def record(self, row: dict[str, Any]) -> None:
        self.report["rows"].append(row)
        self.report["ratio_mlp"], self.report["ours_vs_ours_mlp"] = _ratios(self.report["rows"])
        print(f"[bench_ppo]   {row['impl']} {row['network']} num_envs={row['num_envs']}: "
              f"{row['steps_per_s']:,.0f} env steps/s, compile {row['compile_s']:.1f} s, "
              f"setup {row['setup_s']:.1f} s", flush=True)
        write_record(self.args.out, self.report)

    def run_alone(self, job: RowJob) -> None:
        """Compile and time one row with nothing else compiling (skipped past the budget)."""
        impl, net, n = job
        a = self.args
        if self.over_budget():
            self.skipped.append(f"{impl}-{net}@{n}")
            return
        print(f"[bench_ppo] {impl} {net} num_envs={n} ...", flush=True)
        if impl == "ours":
            self.record(time_ours(self.env, net, n, a.iterations, a.repeats, a.seed))
        else:
            self.record(time_brax(self.env, n, a.iterations, a.repeats, a.seed,
                                  a.num_eval_envs, HIDDEN))
            free_compiled()

    def run_concurrent(self, jobs: list[RowJob]) -> None:
        """The head-to-head pair at the first size alone (uncontended compile times); every
        other row of ours lowered, XLA-compiled at once in worker threads (compiles release
        the GIL) and timed one by one with no compile in flight; brax's other sizes (compiled
        inside ppo.train) alone last."""
        a = self.args
        first = [j for j in jobs if j[2] == a.num_envs[0] and j[1] == "mlp"]
        # MoE rows run last: their init hangs on the CPU backend (README), so a hang elsewhere
        # would cost the fewest rows.
        rest_ours = sorted((j for j in jobs if j not in first and j[0] == "ours"),
                           key=lambda j: j[1] == "moe")
        rest_brax = [j for j in jobs if j not in first and j[0] == "brax"]
        for job in first:
            self.run_alone(job)
        if rest_ours and not self.over_budget():
            ojobs = []
            for _, net, n in rest_ours:
                print(f"[bench_ppo] lower ours {net} num_envs={n} ...", flush=True)
                oj = OursJob(self.env, net, n, a.iterations, a.seed)
                oj.lower()
                ojobs.append(oj)
            mode = f"concurrent ({a.compile_workers} threads, {len(ojobs)} jobs)"
            print(f"[bench_ppo] compile {len(ojobs)} rows, {mode} ...", flush=True)
            t0 = time.perf_counter()
            with ThreadPoolExecutor(a.compile_workers) as pool:
                list(pool.map(lambda j: j.compile(mode), ojobs))
            self.report["concurrent_compile_wall_s"] = time.perf_counter() - t0
            for oj in ojobs:  # already compiled: the runs are short, no budget check
                print(f"[bench_ppo] run {oj.name} ...", flush=True)
                self.record(oj.run(a.repeats))
        else:
            self.skipped.extend(f"{i}-{net}@{n}" for i, net, n in rest_ours)
        for job in rest_brax:
            self.run_alone(job)


def run(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the benchmark, write the JSON report, return it."""
    args = parse_args(argv)
    argv_list = list(sys.argv[1:] if argv is None else argv)
    t_start = time.perf_counter()
    brax_shim = ensure_brax_jax_compat() if not args.no_brax else False
    env = build_env()
    report: dict[str, Any] = {
        **device_fields(),
        **provenance("experiments.bench_ppo", argv_list),
        "rows": [],
        "ratio_mlp": {},
        "ours_vs_ours_mlp": {},
        "settings": _settings(args, env, brax_shim),
        "versions": versions(("mujoco", "mujoco-mjx", "brax", "flax", "optax")),
        "complete": False,
    }
    if flags := env_vars():
        report["env_vars"] = flags
    rows = _Rows(args, env, report, t_start)
    jobs = _jobs(args)
    if args.compile_workers <= 1:
        for job in jobs:
            rows.run_alone(job)
    else:
        rows.run_concurrent(jobs)
    report["skipped_over_time_budget"] = rows.skipped
    report["complete"] = not rows.skipped
    report["total_wall_s"] = time.perf_counter() - t_start
    write_record(args.out, report)
    print(f"[bench_ppo] ratio ours/brax (MLP): {report['ratio_mlp']}", flush=True)
    print(f"[bench_ppo] wrote {args.out}", flush=True)
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """``ghost-jax bench ppo`` / ``python -m experiments.bench_ppo``: run, return exit code 0."""
    run(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
