"""``ghost-jax export RUN_DIR [OUT]``, ``ghost-jax play POLICY --motion CLIP`` and
``ghost-jax eval POLICY_OR_RUN --sim mujoco`` (sim-to-sim evaluation in CPU MuJoCo).

Each takes a teacher or a student: a teacher run exports to a policy file, a student run
(``config.json`` with ``"kind": "student"``) to a student file; both play and evaluate alike.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Annotated, Literal

import tyro


@dataclasses.dataclass(frozen=True)
class Export:
    """Export a teacher or student run's newest checkpoint as one self-describing .npz."""

    run_dir: Annotated[Path, tyro.conf.Positional]
    """A teacher or student run, or (with --half) a policy file to convert."""
    out: Annotated[Path | None, tyro.conf.Positional] = None
    """Output file (default: RUN_DIR/policy.npz, or RUN_DIR/student.npz for a student run)."""
    half: bool = False
    """Store the network weights as float16 (about half the size; they compute in float32)."""


@dataclasses.dataclass(frozen=True)
class Play:
    """Play an exported policy (or a run directory) on one clip in CPU MuJoCo."""

    policy: Annotated[Path, tyro.conf.Positional]
    """policy.npz / student.npz, a teacher or student run directory (exported on the fly), or
    a shipped policy's name (g1_teacher)."""
    motion: str = "stand"
    """A built-in clip name or a motion file."""
    motion_fps: float | None = None
    """Frame rate of a motion file that carries none (default: the run's, recorded at export)."""
    video: Path | None = None
    """Write an mp4 (or .gif) with the reference as a translucent ghost."""
    viewer: bool = False
    """Open MuJoCo's interactive passive viewer (needs a display)."""
    fps: float | None = None
    """Video frame rate (default: the control rate)."""
    steps: int | None = None
    """Control steps to play (default: the clip's length)."""
    fast_render: bool = False
    """No shadows or reflections (much faster with software OpenGL)."""
    ghost_offset: tuple[float, float, float] = (0.0, 1.0, 0.0)
    """Where the reference ghost stands relative to the reference, m (0 0 0: overlaid)."""
    width: int = 640
    height: int = 480


@dataclasses.dataclass(frozen=True)
class SimEval:
    """Evaluate an exported policy (or a run directory) on clips in CPU MuJoCo (sim-to-sim)."""

    policy_or_run: Annotated[Path, tyro.conf.Positional]
    motions: tuple[str, ...] = ()
    """Built-in clip names or motion files; empty: the run's motions / the built-in set."""
    motion_fps: float | None = None
    """Frame rate of motion files that carry none (default: the run's, recorded at export)."""
    sim: Literal["mujoco"] = "mujoco"
    json: bool = False
    """Print the result as JSON."""
    out: Path | None = None
    """Report folder (sim2sim.json + sim2sim.png, or sim2sim_<perturbation>_seed<k>.* when
    perturbed); default: next to the policy."""
    push_interval: float | None = None
    """Seconds between random root velocity kicks (off by default)."""
    friction_scale: float = 1.0
    mass_scale: float = 1.0
    obs_noise: float = 0.0
    """Observation noise as a multiple of the training noise."""
    action_latency: int = 0
    """Control steps of action delay."""
    seed: int = 0
    workers: int = 1
    """Processes that play clips side by side (same result; 0: one per CPU core)."""


def is_student_run(run_dir: Path) -> bool:
    """Whether ``run_dir/config.json`` says ``"kind": "student"``."""
    from ghost_jax.runs import read_run_config, run_kind

    return run_kind(read_run_config(run_dir)) == "student"


def export_run(run_dir: Path, out: Path | None = None):
    """Export a teacher run (policy file) or a student run (student file); the written file."""
    from ghost_jax.export import export_policy, export_student

    student = is_student_run(run_dir)
    out = out if out is not None else run_dir / ("student.npz" if student else "policy.npz")
    return (export_student if student else export_policy)(run_dir, out)


def resolve_policy(policy_or_run: Path):
    """A loaded ``PolicyFile`` (``StudentFile`` for a student) from a .npz, from a run
    directory (exported to a temp file), or from the name of a shipped policy
    (``ghost_jax.pretrained``)."""
    from ghost_jax import pretrained
    from ghost_jax.export import read_policy

    path = pretrained.resolve(policy_or_run)
    if path.is_dir():  # loaded whole, so the file goes with its folder; named by its run
        with tempfile.TemporaryDirectory(prefix="ghost_jax_export_") as tmp:
            pf = read_policy(export_run(path, Path(tmp) / "policy.npz").path)
        return dataclasses.replace(pf, path=path)
    return read_policy(path)


def _motions(pf, motions: tuple[str, ...]) -> tuple[str, ...]:
    """Explicit motions, else the run's (recorded at export), else () = built-in set."""
    if motions:
        return motions
    stored = tuple(m for m in pf.source.get("motions", ()) if m != "builtin")
    return stored


def _motion_fps(pf, fps: float | None) -> float | None:
    """An explicit frame rate, else the one the run read its motion files at (export)."""
    return fps if fps is not None else pf.source.get("motion_fps")


def run_export(cmd: Export) -> int:
    from ghost_jax.export import StudentFile
    from ghost_jax.export.half import half_policy_file

    if cmd.run_dir.is_file():  # a policy file: only a precision change makes sense
        if not cmd.half or cmd.out is None:
            print(f"{cmd.run_dir}: already a policy file; convert it with --half and an OUT "
                  "file", file=sys.stderr)
            return 2
        pf = half_policy_file(cmd.run_dir, cmd.out)
    else:
        pf = export_run(cmd.run_dir, cmd.out)
        if cmd.half:
            pf = half_policy_file(pf.path, pf.path)
    if isinstance(pf, StudentFile):  # width x depth describe the denoiser only
        size = (f" ({pf.arch.width}x{pf.arch.depth}, {pf.arch.ddim_steps}-step DDIM)"
                if pf.arch.kind == "diffusion" else "")
        what = (f"{pf.arch.kind} student{size}, latent {pf.latent_dim}, "
                f"proprio {pf.proprio_size}")
    else:
        what = f"{pf.network['kind']} actor, obs {pf.obs_size}"
    precision = ", float16 weights" if cmd.half else ""
    print(f"wrote {pf.path}: {what}, {pf.action_size} joints, iteration "
          f"{pf.source.get('iteration')}{precision}")
    return 0


def run_play(cmd: Play) -> int:
    from ghost_jax.cli import skills_play
    from ghost_jax.eval import mujoco_sim
    from ghost_jax.motion.library import load_clips
    from ghost_jax.robots import load_robot

    if skills_play.is_skill_policy(cmd.policy):  # a latent sweep, or an HLC's reach task
        return skills_play.run_skills_play(skills_play.SkillsPlay(
            cmd.policy, video=cmd.video, fps=cmd.fps, width=cmd.width, height=cmd.height,
            fast_render=cmd.fast_render))
    pf = resolve_policy(cmd.policy)
    clips = load_clips(load_robot(pf.robot), (cmd.motion,), _motion_fps(pf, cmd.motion_fps))
    runner = mujoco_sim.MujocoRunner(pf, mujoco_sim.motion_library(clips, pf.robot))
    from ghost_jax.eval.video import NoGLBackend, record, view

    rec = None
    try:
        if cmd.viewer:
            view(runner, 0, cmd.steps, ghost_offset=cmd.ghost_offset)
        if cmd.video is not None:
            path, frames, rec = record(runner, 0, cmd.video, cmd.steps, cmd.fps, cmd.width,
                                       cmd.height, cmd.ghost_offset, fast=cmd.fast_render)
            print(f"wrote {path} ({frames} frames)")
    except NoGLBackend as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if rec is None and cmd.viewer:
        return 0
    if rec is None:
        rec = runner.rollout(0, cmd.steps, stop_on_done=cmd.steps is None)
    steps = len(rec["done"])
    term = rec["termination"] > 0
    first = int(term.argmax()) + 1 if term.any() else None
    alive = slice(0, first or steps)  # errors up to the first termination, as the evaluation
    print(f"{clips[0].name}: {steps} steps, E_mpkpe {rec['error/mpkpe'][alive].mean():.3f} m, "
          f"E_mpjpe {rec['error/mpjpe'][alive].mean():.3f} rad"
          + (f" (to the termination), terminated at step {first} ({rec['cause']})" if first
             else ", no termination"))
    return 0


def run_sim_eval(cmd: SimEval) -> int:
    from ghost_jax.eval import mujoco_sim
    from ghost_jax.eval.report import report_name, result_lines, write_report
    from ghost_jax.motion.library import load_clips
    from ghost_jax.robots import load_robot

    pf = resolve_policy(cmd.policy_or_run)
    perturb = mujoco_sim.Perturbation(
        push_interval=cmd.push_interval, friction_scale=cmd.friction_scale,
        mass_scale=cmd.mass_scale, obs_noise=cmd.obs_noise, action_latency=cmd.action_latency,
        seed=cmd.seed)
    clips = load_clips(load_robot(pf.robot), _motions(pf, cmd.motions),
                       _motion_fps(pf, cmd.motion_fps))
    workers = cmd.workers if cmd.workers > 0 else (os.cpu_count() or 1)
    result = mujoco_sim.evaluate_mujoco(pf, clips, perturb, workers=workers)
    src = Path(cmd.policy_or_run)
    mjx = _mjx_overall(src, pf, result)
    if mjx is not None:
        result["mjx_overall"] = mjx
    out = cmd.out if cmd.out is not None else (src if src.is_dir() else src.parent)
    files = write_report(result, out, report_name(perturb))
    if cmd.json:
        print(json.dumps({k: v for k, v in result.items() if k != "series"}, indent=1))
        return 0
    print("\n".join(result_lines(result, "overall (MuJoCo)",
                                  f"{files['json']}, {files['png']}")))
    if mjx is not None:
        print(f"overall (MJX, eval.json): success {mjx['success']:.3f}  "
              f"E_mpjpe {mjx['e_mpjpe']:.3f} rad  E_mpkpe {mjx['e_mpkpe']:.3f} m")
    return 0


def _mjx_overall(src: Path, pf, result: dict) -> dict | None:
    """The MJX ``eval.json`` overall of the policy's run (``src`` if a run directory, else
    the run it was exported from, else the policy's folder), when it covers the same clips at
    the same iteration."""
    runs = [src] if src.is_dir() else [Path(pf.source.get("run_dir", src.parent)), src.parent]
    path = next((r / "eval.json" for r in runs if (r / "eval.json").is_file()), None)
    if path is None or result["perturbed"]:
        return None
    try:
        mjx = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    same = (set(mjx.get("clips", {})) == set(result["clips"])
            and mjx.get("iteration") == pf.source.get("iteration", mjx.get("iteration")))
    return mjx.get("overall") if same else None


def wants_mujoco(argv: list[str]) -> bool:
    """``eval`` arguments that ask for ``--sim mujoco`` (or ``--sim=mujoco``)."""
    for i, a in enumerate(argv):
        if a == "--sim" and i + 1 < len(argv):
            return argv[i + 1] == "mujoco"
        if a.startswith("--sim="):
            return a.split("=", 1)[1] == "mujoco"
    return False


def run_eval_argv(argv: list[str]) -> int:
    """``ghost-jax eval ... --sim mujoco``: parse ``SimEval`` and run it."""
    return run_sim_eval(tyro.cli(SimEval, args=argv, prog="ghost-jax eval"))


def run(cmd: Export | Play | SimEval) -> int:
    if isinstance(cmd, Export):
        return run_export(cmd)
    if isinstance(cmd, Play):
        return run_play(cmd)
    return run_sim_eval(cmd)
