"""Text -> first action latency: tokenise, encode (MiniLM), generate the first latent window
(guided DDIM, ``text2motion.pipeline.FirstWindow``), and the student's first action on the
first generated latent (``NumpyStudent.act``), batch 1 on the CPU.

``FirstWindow`` compiles at load (its ``compile_s`` is recorded as ``pipeline_load_s``) every
program a prompt of up to 32 tokens takes, so the first prompt after load runs compiled code;
that first call is timed on its own (``first_call_after_load_ms``) and is not in the rows.

Rows (median wall of the timed calls after ``--warmup`` untimed ones; p10/p90/mean kept):

* ``tokenize``: ``encoder.tokenizer([prompt])``;
* ``encode``: the jitted MiniLM forward + pooling on those ids (host NumPy in and out);
* ``generate``: ``FirstWindow.from_embedding``: the prompt's first window of ``window`` latents
  from noise (a fresh key each call), ``sample_steps`` DDIM steps, each one denoiser call on
  the doubled batch (conditional and null text: classifier-free guidance), destandardised;
* ``first_action``: the student's action on latent 0 of that window and a proprio vector;
* ``text_to_first_action``: tokenise, then MiniLM and the sampler as one compiled program
  (``FirstWindow.window``, the embedding cache bypassed), then the first action;
* ``text_to_first_action_cached``: the same for a prompt whose embedding is cached (the
  generator-only program);
* ``reference_generate_two_pass``: the sampler as it was before (two denoiser calls per step,
  the run's ``sample_steps``), timed in the same process for comparison.

The student is the ``--student`` file when given; otherwise a randomly initialised student of
``StudentConfig``'s default architecture on the generator's latent size (its weights do not
change its latency; the record says which). Writes ``experiments/results/text_latency.json``.

    python -m experiments.bench_text --t2m-run runs/t2m --sample-steps 4
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from experiments.bench_student import Setup, proprio_norm, student_variables, time_calls
from experiments.records import write_record

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "text_latency.json"


def random_student(latent_dim: int, num_joints: int, seed: int = 0) -> tuple[Any, dict]:
    """A ``NumpyStudent`` of the default ``StudentConfig`` (diffusion) with random weights
    (``bench_student.student_variables``) and its description."""
    from ghost_jax.envs.observations import proprio_sizes
    from ghost_jax.export.numpy_student import StudentArch, build_student, student_params
    from ghost_jax.student.dagger import StudentConfig

    cfg = StudentConfig()
    setup = Setup(env=None, action=num_joints, latent=latent_dim,
                  proprio=cfg.history * sum(proprio_sizes(num_joints).values()), cfg=cfg)
    variables = student_variables(setup, cfg.kind, seed)
    student = build_student(StudentArch.from_config(cfg, setup.action),
                            student_params(variables, proprio_norm(setup, seed)))
    info = {"source": "random init (no trained student file given): latency only",
            "kind": cfg.kind, "width": cfg.width, "depth": cfg.depth,
            "ddim_steps": cfg.ddim_steps, "proprio": setup.proprio, "action": setup.action}
    return student, info


def file_student(path: Path) -> tuple[Any, dict]:
    from ghost_jax.export.student_file import load_student_file

    sf = load_student_file(path)
    return sf.student, {"source": str(path), "latent_dim": sf.latent_dim,
                        "proprio": sf.proprio_size}


def two_pass_generate(run: Any, steps: int, guidance: float) -> Any:
    """The sampler before ``FirstWindow`` (the reference row): the conditional and the null
    pass as two denoiser calls per DDIM step, ``steps`` steps, jitted on its own."""
    from ghost_jax.conditioning.text2motion.model import MotionDenoiser
    from ghost_jax.student.sampler import ddim_sample
    from ghost_jax.student.schedule import cosine_schedule

    cfg = run.cfg.model
    model, sched = MotionDenoiser(cfg), cosine_schedule(cfg.diffusion_steps)
    shape = (1, cfg.window, cfg.latent_dim)

    def sample(net: Any, stats: Any, text: Any, key: Any) -> Any:
        zeros, mask = jnp.zeros(shape), jnp.zeros(shape[:2])

        def model_fn(x_t: Any, t: Any, _: Any) -> Any:
            cond = model.apply(net, x_t, t[:, 0], zeros, mask, text, jnp.zeros((1,), bool))
            null = model.apply(net, x_t, t[:, 0], zeros, mask, text, jnp.ones((1,), bool))
            return null + guidance * (cond - null)

        return stats.destandardize(ddim_sample(model_fn, sched, key, None, shape, steps)[0])

    return jax.jit(sample)


def bench_pipeline(enc: Any, run_dir: Path, prompt: str, calls: int, warmup: int,
                   student_path: Path | None = None, guidance: float = 2.5,
                   seed: int = 0, sample_steps: int | None = None) -> dict[str, Any]:
    """The record's ``pipeline`` part: rows, compile times, the generator and the student."""
    from ghost_jax.conditioning.text2motion.pipeline import FirstWindow
    from ghost_jax.conditioning.text2motion.run import load_text2motion_run

    run = load_text2motion_run(run_dir)
    cfg = run.cfg.model
    if student_path is not None:
        student, student_info = file_student(student_path)
    else:
        student, student_info = random_student(cfg.latent_dim,
                                               int(run.latent_config["num_joints"]), seed)
    t0 = time.perf_counter()
    fw = FirstWindow(enc, run, guidance, sample_steps)  # compiles every program it runs
    load_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    proprio = rng.standard_normal((1, student_info["proprio"]), dtype=np.float32)
    action = int(student.arch.action_dim)
    key = jax.random.PRNGKey(seed)

    def first_action(latents: np.ndarray, i: int) -> np.ndarray:
        noise = np.random.default_rng(i).standard_normal((1, action), dtype=np.float32)
        return student.act(latents[:1], proprio, noise)

    def chain(i: int, use_cache: bool = False) -> np.ndarray:
        return first_action(fw.window(prompt, jax.random.fold_in(key, i), use_cache), i)

    t0 = time.perf_counter()
    chain(0)  # the first prompt after load: compiled at load, so no trace here
    first_call_ms = (time.perf_counter() - t0) * 1e3
    batch = enc.tokenizer([prompt])
    text = np.asarray(enc.forward(batch.ids, batch.mask), np.float32)[0]
    latents = fw.from_embedding(text, key)
    reference = two_pass_generate(run, cfg.sample_steps, guidance)
    np.asarray(reference(run.net, run.stats, text[None], key))  # compile outside the timing
    rows = {"tokenize": lambda i: enc.tokenizer([prompt]),
            "encode": lambda i: np.asarray(enc.forward(batch.ids, batch.mask)),
            "generate": lambda i: fw.from_embedding(text, jax.random.fold_in(key, i)),
            "first_action": lambda i: first_action(latents, i),
            "text_to_first_action": chain,
            "text_to_first_action_cached": lambda i: chain(i, use_cache=True),
            "reference_generate_two_pass": lambda i: np.asarray(
                reference(run.net, run.stats, text[None], jax.random.fold_in(key, i)))}
    out = []
    for name, fn in rows.items():
        n = calls if name in ("tokenize", "encode", "first_action") else max(calls // 2, 5)
        out.append({"stage": name, "batch": 1, **time_calls(fn, n, min(warmup, n))})
        print(f"[bench_text] {name:>28}: {out[-1]['median_ms']:.2f} ms "
              f"(p10 {out[-1]['p10_ms']:.2f}, p90 {out[-1]['p90_ms']:.2f})", flush=True)
    split = {r["stage"]: r["median_ms"] for r in out}
    return {
        "rows": out, "pipeline_load_s": load_s, "first_call_after_load_ms": first_call_ms,
        "sum_of_stage_medians_ms": sum(split[s] for s in ("tokenize", "encode", "generate",
                                                           "first_action")),
        "goal_ms": 50.0,
        "generator": {"run": str(run_dir), "step": run.step, **fw.info},
        "reference": {"row": "reference_generate_two_pass", "sample_steps": cfg.sample_steps,
                      "denoiser_calls_per_step": 2, "what": "the sampler this record's "
                      "predecessor timed (two denoiser calls per step, the run's step count)"},
        "student": student_info,
    }


def write_pipeline(report: dict[str, Any], pipeline: dict[str, Any], out: Path) -> None:
    """The encoder record's provenance with the pipeline rows, written to ``out``."""
    keep = ("device", "cpu", "cpu_count", "cpu_simd", "platform", "date", "commit", "command",
            "versions", "env_vars", "loadavg_start", "model", "prompt", "load_s")
    record = {k: report[k] for k in keep if k in report}
    record = {**record, "device": "2-core dev CPU" if os.cpu_count() == 2 else record["device"],
              "timing": "median wall of timed calls after warm-up, batch 1, host NumPy in and "
                        "out", **pipeline, "loadavg_end": list(os.getloadavg())}
    write_record(out, record)
