"""Student action latency: the DAgger student in NumPy and in jitted JAX, k = 1, 2, 4 DDIM steps.

The student is ``StudentConfig``'s (``--width`` / ``--depth`` default to its 256 × 4), on the
real G1 inputs: action A = ``env.action_size``, latent L = ``MotionAE``'s default latent_dim,
proprio P = ``StudentConfig.history`` × one proprio frame
(``ghost_jax.student.dagger.student_inputs``), the env built as ``ghost-jax train teacher``
builds it by default (``experiments.bench_ppo.build_env``). Its weights are the flax init plus
N(0, 0.02²) on every leaf (so the zero-initialised adaLN and output layers are not trivially 0
and the NumPy-vs-JAX check, ``max_abs_diff_vs_jax``, means something), and its proprio
statistics random (mean N(0, 0.1²), std U(0.5, 2)): both sides normalise the raw proprio. Rows:

* batch 1 on the CPU, ``impl="numpy"``: ``ghost_jax.export.numpy_student``, x_T drawn from a
  NumPy ``Generator`` inside the timed call;
* batch 1 on the CPU, ``impl="jax_jit"``: ``jax.jit(make_dagger(...).act)`` for one env on the
  CPU device, host NumPy latent/proprio in and a NumPy action out (transfers included), the
  step counter changing every call;
* batch ``--batch`` (4096) on the accelerator, when JAX has one (``--batch-device``): the same
  jitted ``act`` on device-resident inputs, ``block_until_ready``; ms per batch and per action.

Every time is the median wall time of ``--calls`` (``--batch-calls``) calls after ``--warmup``
calls; p10/p90/mean are kept. The MLP student gets the same rows with ``ddim_steps = null``.
CPU batch-1 latency is sensitive to other load (``loadavg`` is recorded) and to BLAS threads
(``OPENBLAS_NUM_THREADS`` is recorded when set). Results go to
``experiments/results/student_latency.json`` (``--out``), rewritten after every row.

    python -m experiments.bench_student            # or: ghost-jax bench student
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from experiments.records import env_vars, provenance, versions, write_record

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "student_latency.json"
ENV_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "XLA_FLAGS",
            "JAX_PLATFORMS")


def _cpuinfo(field: str) -> str | None:
    """The first ``field`` of /proc/cpuinfo, or None."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.split(":", 1)[0].strip() == field:
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (else ``platform.processor()``)."""
    return _cpuinfo("model name") or platform.processor() or "unknown CPU"


def cpu_simd() -> list[str]:
    """The wide-vector extensions the CPU reports (they set NumPy's and XLA's kernels)."""
    flags = set((_cpuinfo("flags") or "").split())
    return [f for f in ("avx2", "fma", "avx512f", "avx512_bf16", "amx_tile") if f in flags]


def time_calls(fn: Callable[[int], Any], calls: int, warmup: int) -> dict[str, float]:
    """Wall times of ``fn(i)`` for i = 0..warmup+calls−1, warm-up left out: stats in ms."""
    for i in range(warmup):
        fn(i)
    walls = []
    for i in range(warmup, warmup + calls):
        t0 = time.perf_counter()
        fn(i)
        walls.append(time.perf_counter() - t0)
    ms = np.asarray(walls) * 1e3
    return {"median_ms": float(np.median(ms)), "p10_ms": float(np.percentile(ms, 10)),
            "p90_ms": float(np.percentile(ms, 90)), "mean_ms": float(ms.mean()),
            "calls": calls, "warmup": warmup}


@dataclasses.dataclass(frozen=True)
class Setup:
    """The env's input sizes and the student config the rows share."""

    env: Any  # TrackingEnv
    action: int
    latent: int
    proprio: int
    cfg: Any  # StudentConfig


def g1_setup(width: int, depth: int) -> Setup:
    """The default run's G1 env, its student input sizes and ``StudentConfig(width=, depth=)``."""
    from experiments.bench_ppo import build_env
    from ghost_jax.conditioning.motion_ae import MotionAE
    from ghost_jax.envs.observations import proprio_sizes
    from ghost_jax.student.dagger import StudentConfig

    env = build_env()
    frame = sum(proprio_sizes(env.num_joints).values())
    latent = MotionAE.__dataclass_fields__["latent_dim"].default
    cfg = StudentConfig(width=width, depth=depth)
    return Setup(env=env, action=env.action_size, latent=int(latent),
                 proprio=cfg.history * frame, cfg=cfg)


def student_variables(setup: Setup, kind: str, seed: int) -> dict:
    """Flax init of the ``kind`` student plus N(0, 0.02²) on every leaf."""
    from ghost_jax.student.denoiser import DiffusionStudent
    from ghost_jax.student.mlp_student import MLPStudent

    lat, pro = jnp.zeros((1, setup.latent)), jnp.zeros((1, setup.proprio))
    k_init, k_noise = jax.random.split(jax.random.PRNGKey(seed))
    if kind == "mlp":
        variables = MLPStudent(setup.action, hidden=setup.cfg.mlp_hidden).init(k_init, lat, pro)
    else:
        net = DiffusionStudent(setup.action, width=setup.cfg.width, depth=setup.cfg.depth)
        variables = net.init(k_init, jnp.zeros((1, setup.action)), jnp.zeros((1,), jnp.int32),
                             lat, pro)
    leaves, tree = jax.tree.flatten(variables)
    keys = jax.random.split(k_noise, len(leaves))
    return jax.tree.unflatten(tree, [x + 0.02 * jax.random.normal(k, x.shape)
                                     for x, k in zip(leaves, keys, strict=True)])


def proprio_norm(setup: Setup, seed: int):
    """Random proprio running statistics (P,): mean N(0, 0.1²), std U(0.5, 2)."""
    from ghost_jax.student.dagger import init_proprio_norm

    rng = np.random.default_rng(seed)
    return init_proprio_norm(setup.proprio).replace(
        mean=jnp.asarray(0.1 * rng.standard_normal(setup.proprio), jnp.float32),
        std=jnp.asarray(rng.uniform(0.5, 2.0, setup.proprio), jnp.float32))


def random_inputs(setup: Setup, batch: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(latent (batch, L), proprio (batch, P)) float32 standard normals."""
    rng = np.random.default_rng(seed)
    return (rng.standard_normal((batch, setup.latent), dtype=np.float32),
            rng.standard_normal((batch, setup.proprio), dtype=np.float32))


def bench_student(setup: Setup, kind: str, ddim_steps: int | None, variables: dict,
                  args: argparse.Namespace, batch_device: jax.Device | None
                  ) -> list[dict[str, Any]]:
    """The rows of one student (see the module docstring); batch rows on ``batch_device``."""
    from ghost_jax.export.numpy_student import StudentArch, build_student, student_params
    from ghost_jax.student.dagger import make_dagger

    cfg = dataclasses.replace(setup.cfg, kind=kind, ddim_steps=ddim_steps or setup.cfg.ddim_steps)
    act = make_dagger(cfg, setup.env, teacher_policy=None).act  # act never calls the teacher
    norm = proprio_norm(setup, args.seed)
    student = build_student(StudentArch.from_config(cfg, setup.action),
                            student_params(variables, norm))
    base = {"student": kind, "ddim_steps": ddim_steps, "width": cfg.width, "depth": cfg.depth}
    rows = []

    def row(batch: int, platform_: str, impl: str, device: str, stats: dict, **extra) -> None:
        rows.append({**base, "batch": batch, "platform": platform_, "impl": impl,
                     "device": device, "ms_per_action": stats["median_ms"] / batch,
                     "ms_per_batch": stats["median_ms"], **stats, **extra})
        print(f"[bench_student] {kind:9s} k={ddim_steps} batch={batch:5d} {platform_}/{impl:7s}"
              f" {stats['median_ms']:.4f} ms/batch, {stats['median_ms'] / batch:.6f} "
              f"ms/action", flush=True)

    def compiled(device: jax.Device, batch: int, seed: int) -> tuple[Callable, tuple, float]:
        with jax.default_device(device):
            lat, pro = random_inputs(setup, batch, seed)
            params = jax.device_put(variables, device)
            norm_d = jax.device_put(norm, device)
            seeds = jax.device_put(jax.random.split(jax.random.PRNGKey(seed), batch), device)
            if batch > 1:
                lat, pro = jax.device_put(lat, device), jax.device_put(pro, device)
            t0 = time.perf_counter()
            fn = jax.jit(act).lower(params, norm_d, lat, pro, seeds, np.int32(0)).compile()
            return fn, (params, norm_d, lat, pro, seeds), time.perf_counter() - t0

    # batch 1, CPU: NumPy, then jitted JAX (host arrays in, NumPy action out)
    cpu = jax.devices("cpu")[0]
    rng = np.random.default_rng(args.seed)
    lat1, pro1 = random_inputs(setup, 1, args.seed)
    stats = time_calls(lambda i: student.act(
        lat1, pro1, rng.standard_normal((1, setup.action), dtype=np.float32)), args.calls,
        args.warmup)
    fn, (params, norm_d, _, _, seeds), compile_s = compiled(cpu, 1, args.seed)
    want = np.asarray(fn(params, norm_d, lat1, pro1, seeds, np.int32(3)))
    noise = np.asarray(jax.random.normal(jax.random.fold_in(seeds[0], 3), (setup.action,)))
    diff = float(np.abs(student.act(lat1, pro1, noise[None]) - want).max())
    row(1, "cpu", "numpy", cpu_model(), stats, max_abs_diff_vs_jax=diff)
    stats = time_calls(lambda i: np.asarray(fn(params, norm_d, lat1, pro1, seeds, np.int32(i))),
                       args.jax_calls, args.warmup)
    row(1, "cpu", "jax_jit", cpu_model(), stats, compile_s=compile_s)
    if batch_device is not None:  # batch N on the accelerator, inputs resident there
        fn, (params, norm_d, lat, pro, seeds), compile_s = compiled(batch_device, args.batch,
                                                                     args.seed)
        stats = time_calls(lambda i: jax.block_until_ready(fn(params, norm_d, lat, pro, seeds,
                                                              np.int32(i))),
                           args.batch_calls, args.batch_warmup)
        kind_ = cpu_model() if batch_device.platform == "cpu" else batch_device.device_kind
        row(args.batch, batch_device.platform, "jax_jit", kind_, stats, compile_s=compile_s)
    return rows


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    from ghost_jax.student.dagger import StudentConfig

    p = argparse.ArgumentParser(prog="python -m experiments.bench_student",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--ddim-steps", type=int, nargs="+", default=[1, 2, 4])
    p.add_argument("--width", type=int, default=StudentConfig.width)
    p.add_argument("--depth", type=int, default=StudentConfig.depth)
    p.add_argument("--no-mlp", action="store_true", help="skip the MLP student")
    p.add_argument("--calls", type=int, default=3000, help="timed NumPy batch-1 calls")
    p.add_argument("--jax-calls", type=int, default=1000, help="timed JAX batch-1 calls")
    p.add_argument("--warmup", type=int, default=200, help="untimed batch-1 calls first")
    p.add_argument("--batch", type=int, default=4096, help="accelerator batch size")
    p.add_argument("--batch-device", choices=("auto", "cpu", "none"), default="auto",
                   help="where the batch rows run: auto = the accelerator when there is one "
                        "(else none), cpu = the CPU (e.g. to check that path)")
    p.add_argument("--batch-calls", type=int, default=100)
    p.add_argument("--batch-warmup", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the benchmark, write the JSON record, return it."""
    args = parse_args(argv)
    argv_list = list(sys.argv[1:] if argv is None else argv)
    t_start = time.perf_counter()
    accel = next((d for d in jax.devices() if d.platform != "cpu"), None)
    batch_device = {"auto": accel, "cpu": jax.devices("cpu")[0], "none": None}[args.batch_device]
    setup = g1_setup(args.width, args.depth)
    report: dict[str, Any] = {
        "device": accel.device_kind if accel is not None else cpu_model(),
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_simd": cpu_simd(),
        "accelerator": accel.device_kind if accel is not None else None,
        **provenance("experiments.bench_student", argv_list),
        "student": {"width": setup.cfg.width, "depth": setup.cfg.depth,
                    "diffusion_steps": setup.cfg.diffusion_steps,
                    "mlp_hidden": list(setup.cfg.mlp_hidden),
                    "latent_mlp": "64 -> 128 -> 64 (LatentMLP defaults)"},
        "inputs": {"action": setup.action, "latent": setup.latent, "proprio": setup.proprio},
        "timing": "median wall of timed calls after warm-up; batch 1: one env on the CPU, "
                  "NumPy (noise drawn inside) or jit(make_dagger(...).act) with host arrays in "
                  "and a NumPy action out; batch N: jitted act on device-resident inputs, "
                  "block_until_ready",
        "versions": versions(("numpy", "flax")),
        "env_vars": env_vars(ENV_VARS),
        "loadavg_start": list(os.getloadavg()),
        "rows": [],
    }

    students = [("diffusion", k) for k in args.ddim_steps]
    students += [] if args.no_mlp else [("mlp", None)]
    variables: dict[str, dict] = {}
    for kind, k in students:
        if kind not in variables:
            variables[kind] = student_variables(setup, kind, args.seed)
        report["rows"].extend(bench_student(setup, kind, k, variables[kind], args,
                                            batch_device))
        write_record(args.out, report)
    report["loadavg_end"] = list(os.getloadavg())
    report["total_wall_s"] = time.perf_counter() - t_start
    write_record(args.out, report)
    print(f"[bench_student] wrote {args.out}", flush=True)
    return report


if __name__ == "__main__":
    main()
