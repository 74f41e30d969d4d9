"""``ghost-jax train latent``, ``ghost-jax train student`` and ``ghost-jax student eval``."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Annotated

import tyro

from ghost_jax.student.dagger import StudentConfig


@dataclasses.dataclass(frozen=True)
class TrainLatent:
    """Train the motion autoencoder (window VAE) whose latents condition the student."""

    out: Path
    """Run directory (config.json, params.msgpack, metrics.csv, preview/)."""
    motions: tuple[str, ...] = ()
    """Motion files (CSV, npz, pkl); empty: the built-in set."""
    fps: float | None = None
    """Frame rate of motion files that carry none."""
    latent_dim: int = 64
    window: int = 8
    """Frames per encoded window (at the 50 Hz control rate)."""
    hidden: tuple[int, ...] = (256, 256)
    steps: int = 2000
    """Gradient steps."""
    batch_size: int = 256
    learning_rate: float = 1e-3
    beta: float = 1e-3
    """KL weight."""
    seed: int = 0
    preview: str | None = None
    """Clip whose decoded latents are written to preview/ (default: the first)."""


@dataclasses.dataclass(frozen=True)
class TrainStudent:
    """Distil a teacher run into a latent-conditioned student with DAgger (diffusion or MLP);
    the latents are a motion AE's or FLD's."""

    teacher: Path
    """Teacher run directory (its env and motions are used)."""
    latent: Path
    """Conditioning run directory: a latent run (``ghost-jax train latent``) or an FLD run
    (``ghost-jax train fld``); its kind picks the encoder."""
    out: Path
    """Student run directory (config, checkpoints, metrics.csv, TensorBoard)."""
    student: Annotated[StudentConfig, tyro.conf.arg(name="")] = StudentConfig()
    """The student and its DAgger settings (flags without prefix: --kind, --num-envs, ...)."""
    motions: tuple[str, ...] = ()
    """Motion files to train on; empty: the teacher run's motions."""
    fps: float | None = None
    steps: int = 50_000_000
    """Total environment steps (rounded up to whole updates)."""
    seed: int = 0
    checkpoint_every: int = 5
    minutes: float | None = None
    """Wall-clock budget of this call; checkpoints and stops (continue with --resume)."""
    resume: bool = False
    evaluate: bool = True
    """Evaluate every clip in MJX after training (writes eval.json)."""
    noise_sweep: bool = False
    """After training, evaluate at latent noise 0, 0.1, ..., 0.5 (writes noise_sweep.json)."""
    fld_fallback: int = 0
    """FLD runs: k of the online fallback (keep the previous θ where a window's k-step dynamics
    error is above 1.0); 0: none."""


@dataclasses.dataclass(frozen=True)
class EvalStudent:
    """Evaluate a student run's newest checkpoint on its clips (or --motions) in MJX."""

    run_dir: Annotated[Path, tyro.conf.Positional]
    motions: tuple[str, ...] = ()
    fps: float | None = None
    noise: float = 0.0
    """Std of Gaussian noise on the latents."""
    noise_sweep: bool = False
    """Also evaluate at every --sigmas value (writes noise_sweep.json)."""
    sigmas: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
    json: bool = False


def _stderr(message: str) -> None:
    print(message, file=sys.stderr)  # stdout stays clean for --json


def run_train_latent(cmd: TrainLatent) -> int:
    from ghost_jax.conditioning.latent_run import LatentRunConfig, train_latent
    from ghost_jax.conditioning.motion_ae import MotionAETrainConfig

    if min(cmd.steps, cmd.batch_size, cmd.latent_dim, cmd.window) < 1:
        raise ValueError("--steps, --batch-size, --latent-dim and --window must be >= 1")
    cfg = LatentRunConfig(
        latent_dim=cmd.latent_dim, window=cmd.window, hidden=cmd.hidden,
        train=MotionAETrainConfig(steps=cmd.steps, batch_size=cmd.batch_size,
                                  learning_rate=cmd.learning_rate, beta=cmd.beta),
        motions=cmd.motions, motion_fps=cmd.fps, seed=cmd.seed, preview=cmd.preview)
    train_latent(cfg, cmd.out)
    print(f"run directory: {cmd.out} (config.json, params.msgpack, metrics.csv, preview/)")
    return 0


def run_train_student(cmd: TrainStudent) -> int:
    from ghost_jax.student import loop

    cfg = loop.StudentRunConfig(
        student=cmd.student, teacher_run=str(cmd.teacher), latent_run=str(cmd.latent),
        motions=cmd.motions, motion_fps=cmd.fps, seed=cmd.seed, total_steps=cmd.steps,
        checkpoint_every=cmd.checkpoint_every, max_minutes=cmd.minutes,
        fld_fallback=cmd.fld_fallback)
    loop.train_student(cfg, cmd.out, resume=cmd.resume)
    print(f"run directory: {cmd.out} (config.json, checkpoints/, metrics.csv, tb/)")
    if cmd.evaluate or cmd.noise_sweep:
        return run_eval_student(EvalStudent(cmd.out, noise_sweep=cmd.noise_sweep))
    return 0


def run_eval_student(cmd: EvalStudent) -> int:
    from ghost_jax.eval.report import result_lines
    from ghost_jax.runs import eval_file_name, read_run_config, run_kind, write_eval
    from ghost_jax.student import evaluate, loop

    kind = run_kind(read_run_config(cmd.run_dir))
    if kind == "teacher":
        raise ValueError(f"{cmd.run_dir}: a teacher run: evaluate it with ghost-jax eval")
    run = loop.load_student_run(cmd.run_dir, cmd.motions, cmd.fps, log=_stderr)
    result = evaluate.evaluate_student(run.env, run.dagger, run.params, run.proprio_norm,
                                       run.latents, cmd.noise)
    name = eval_file_name(cmd.motions, cmd.noise)
    result = write_eval(cmd.run_dir, result, run.iteration,
                        run.iteration * run.cfg.steps_per_iteration, name, noise=cmd.noise)
    sweep = None
    if cmd.noise_sweep:
        sweep = evaluate.noise_sweep(run.env, run.dagger, run.params, run.proprio_norm,
                                     run.latents, cmd.sigmas)
        sweep.update(run=str(cmd.run_dir), iteration=run.iteration)
        (cmd.run_dir / "noise_sweep.json").write_text(json.dumps(sweep, indent=1))
    if cmd.json:
        print(json.dumps({"eval": result, "noise_sweep": sweep} if sweep else result, indent=1))
        return 0
    print("\n".join(result_lines(result, where=f"{name} in {cmd.run_dir}")))
    if sweep:
        for r in sweep["results"]:
            o = r["overall"]
            print(f"latent noise {r['sigma']:.2f}: success {o['success']:.3f}  "
                  f"E_mpjpe {o['e_mpjpe']:.3f} rad  E_mpkpe {o['e_mpkpe']:.3f} m")
        print(f"noise_sweep.json in {cmd.run_dir}")
    return 0
