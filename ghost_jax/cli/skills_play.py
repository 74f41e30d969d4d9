"""``ghost-jax skills export|play|eval``: LaCoLoco skill and HLC policies in CPU MuJoCo."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Annotated, Literal

import tyro


@dataclasses.dataclass(frozen=True)
class SkillsExport:
    """Export a skill run or an hlc run (with its frozen skill policy) to one .npz."""

    run: Annotated[Path, tyro.conf.Positional]
    out: Path | None = None
    """Where to write (default: RUN/skills.npz or RUN/hlc.npz)."""


@dataclasses.dataclass(frozen=True)
class SkillsPlay:
    """Play a skill policy (a latent sweep) or an HLC (the reach task, target drawn) in CPU
    MuJoCo; prints the per-latent / per-target figures."""

    policy: Annotated[Path, tyro.conf.Positional]
    """skills.npz / hlc.npz, or a skills or hlc run directory (exported on the fly)."""
    mode: Literal["auto", "sweep", "reach"] = "auto"
    """auto: the reach task for an HLC, the sweep for a skill policy."""
    latents: int = 6
    """Latents of the sweep (uniform on the sphere)."""
    seconds: float | None = None
    """Seconds per latent (default 3) or per target (default: the skill env's episode)."""
    targets: int = 3
    """Reach targets."""
    level: float = 1.0
    """Curriculum level the targets are drawn at (0: the easy box, 1: the full box)."""
    seed: int = 0
    video: Path | None = None
    """Write an mp4 (or .gif)."""
    fps: float | None = None
    width: int = 640
    height: int = 480
    fast_render: bool = False
    json: bool = False
    """Print the result as JSON."""


@dataclasses.dataclass(frozen=True)
class SkillsEval:
    """Evaluate an HLC's reach task in CPU MuJoCo (reach error cm, foot-force violations/min)."""

    policy: Annotated[Path, tyro.conf.Positional]
    """hlc.npz or an hlc run directory."""
    episodes: int = 8
    seconds: float | None = None
    """Seconds per episode (default: the skill env's episode)."""
    level: float = 1.0
    seed: int = 0
    out: Path | None = None
    """Also write the result to this JSON file."""
    json: bool = False


def load_skill_policy(path: Path):
    """A ``SkillFile`` from a file or a run directory (exported in memory)."""
    from ghost_jax.export.skill_file import load_skill_file, skill_file_from_run

    path = Path(path)
    return skill_file_from_run(path) if path.is_dir() else load_skill_file(path)


def is_skill_policy(path: Path) -> bool:
    """Whether ``path`` is a skill / hlc file or run directory (for ``ghost-jax play``)."""
    from ghost_jax.export.skill_file import is_skill_file

    path = Path(path)
    if path.is_dir():
        from ghost_jax.runs import read_run_config, run_kind

        return (path / "config.json").is_file() and \
            run_kind(read_run_config(path)) in ("skills", "hlc")
    return path.is_file() and is_skill_file(path)


def run_skills_export(cmd: SkillsExport) -> int:
    from ghost_jax.export.skill_file import save_skill_file, skill_file_from_run

    sf = skill_file_from_run(cmd.run)
    out = cmd.out or Path(cmd.run) / f"{sf.kind}.npz"
    save_skill_file(sf, out)
    print(f"{sf.kind} policy (latent d={sf.latent_size}) -> {out}")
    return 0


def _check(**values: float) -> None:
    for name, v in values.items():
        if v is not None and not v > 0:
            raise ValueError(f"--{name} must be > 0, got {v}")


def run_skills_play(cmd: SkillsPlay) -> int:
    from ghost_jax.eval import skill_play as P
    from ghost_jax.eval.skill_sim import SkillRunner

    _check(latents=cmd.latents, targets=cmd.targets, seconds=cmd.seconds)
    sf = load_skill_policy(cmd.policy)
    mode = cmd.mode if cmd.mode != "auto" else ("reach" if sf.kind == "hlc" else "sweep")
    if mode == "reach" and sf.kind != "hlc":
        raise ValueError(f"{cmd.policy}: a skill policy has no HLC; --mode reach needs an hlc "
                         "run or file")
    runner = SkillRunner(sf, seed=cmd.seed)
    video = dict(fps=cmd.fps, width=cmd.width, height=cmd.height, fast=cmd.fast_render)
    if mode == "sweep":
        latents = P.sweep_latents(cmd.latents, sf.latent_size, cmd.seed)
        seconds = 3.0 if cmd.seconds is None else cmd.seconds
        if cmd.video:
            written, frames, result = P.record_sweep(runner, latents, cmd.video, seconds,
                                                     **video)
        else:
            result = P.play_sweep(runner, latents, seconds)
        lines = P.sweep_table(result)
    else:
        targets = P.reach_targets(runner, cmd.targets, cmd.level, cmd.seed)
        if cmd.video:
            written, frames, result = P.record_reach(runner, targets, cmd.video, cmd.seconds,
                                                     **video)
        else:
            result = P.play_reach(runner, targets, cmd.seconds)
        lines = [f"target {i}: {e['target']}  error {e['final_error_cm']:.1f} cm (closest "
                 f"{e['min_error_cm']:.1f})  {e['foot_force_violations_per_min']:.1f} viol/min"
                 f"  falls {e['falls']}" for i, e in enumerate(result["episodes"])]
    if cmd.json:
        print(json.dumps({"mode": mode, **result}))
    else:
        print("\n".join(lines))
    if cmd.video:
        print(f"video: {written} ({frames} frames)")
    return 0


def run_skills_eval(cmd: SkillsEval) -> int:
    from ghost_jax.eval.skill_play import evaluate_reach

    _check(episodes=cmd.episodes, seconds=cmd.seconds)
    result = evaluate_reach(load_skill_policy(cmd.policy), cmd.episodes, cmd.seconds,
                            cmd.level, cmd.seed)
    if cmd.out is not None:
        cmd.out.parent.mkdir(parents=True, exist_ok=True)
        cmd.out.write_text(json.dumps(result, indent=1))
    if cmd.json:
        print(json.dumps(result))
    else:
        print(f"reach error {result['reach_error_cm']:.1f} cm (closest "
              f"{result['min_error_cm']:.1f}), success {result['reach_success']:.2f}, "
              f"{result['foot_force_violations_per_min']:.1f} foot-force violations/min, "
              f"{result['falls']} falls in {result['episodes']} episodes (CPU MuJoCo)")
    return 0
