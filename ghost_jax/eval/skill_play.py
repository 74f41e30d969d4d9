"""Skill playback in CPU MuJoCo: a latent sweep, the HLC reach task, its evaluation, videos.

* ``play_sweep``: the skill policy under each latent of a sweep (held ``seconds`` each, the
  robot reset to its default pose between latents; ``sweep_latents`` draws them on the sphere).
* ``play_reach``: the HLC on reach targets (``reach_targets``: the HLC's own ``reach_target``
  from the default pose, at a curriculum level), a new latent every ``llc_steps`` control steps,
  ``seconds`` per target.
* ``evaluate_reach``: ``play_reach`` summarised as the MJX columns of ``experiments/skills_g1``:
  the palm-to-target distance when an episode ends (cm), the foot-force violations per minute
  of simulated time, falls.
* ``record_sweep`` / ``record_reach``: the same to a video (the target as a red sphere).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.eval.skill_sim import SkillRunner, SkillStep
from ghost_jax.export.skill_file import SkillFile, load_skill_file

TARGET_RGBA = (0.9, 0.15, 0.1, 0.8)
TARGET_RADIUS = 0.05  # m
OnStep = Callable[[SkillRunner, SkillStep], None]


def sweep_latents(num: int, size: int, seed: int = 0) -> np.ndarray:
    """(num, size) latents uniform on the unit sphere (a NumPy generator seeded by ``seed``)."""
    if num < 1 or size < 1:
        raise ValueError(f"need num >= 1 and size >= 1 latents, got {num}, {size}")
    n = np.random.default_rng(seed).standard_normal((num, size))
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _steps(runner: SkillRunner, seconds: float) -> int:
    if not seconds > 0:
        raise ValueError(f"seconds must be > 0, got {seconds}")
    return max(1, round(seconds / runner.sf.control_dt))


def _summary(records: dict[str, list], control_dt: float) -> dict[str, float]:
    minutes = len(records["violation"]) * control_dt / 60.0
    return {"steps": len(records["violation"]),
            "foot_force_violations_per_min": float(np.sum(records["violation"]) / minutes),
            "max_foot_force_bw": float(np.max(records["foot_force_bw"])),
            "falls": int(np.sum(records["terminated"]))}


def play_sweep(runner: SkillRunner, latents: np.ndarray, seconds: float = 3.0,
               on_step: OnStep | None = None) -> dict[str, Any]:
    """Each latent (K, d) for ``seconds`` from the default pose (an episode that terminates
    restarts from it under the same latent). Per latent: the distance the root travelled (m),
    its mean height, the step summary (violations per minute, falls)."""
    latents = np.atleast_2d(np.asarray(latents, np.float64))
    if latents.shape[-1] != runner.sf.latent_size:
        raise ValueError(f"latents of size {latents.shape[-1]}, the skill policy takes "
                         f"{runner.sf.latent_size}")
    steps, weight = _steps(runner, seconds), runner.force_limit / 1.5
    per_latent = []
    for z in latents:
        runner.reset()
        start = np.array(runner.data.qpos[:2])
        rec: dict[str, list] = {"violation": [], "foot_force_bw": [], "terminated": [],
                                "height": []}
        for _ in range(steps):
            r = runner.skill_step(z)
            rec["violation"].append(r.violation)
            rec["foot_force_bw"].append(float(np.max(r.foot_force)) / weight)
            rec["terminated"].append(r.terminated)
            rec["height"].append(float(runner.data.qpos[2]))
            if on_step is not None:
                on_step(runner, r)
            if r.terminated:
                runner.reset()
        per_latent.append({"z": [round(float(v), 4) for v in z],
                           "distance_m": float(np.linalg.norm(runner.data.qpos[:2] - start)),
                           "mean_height_m": float(np.mean(rec["height"])),
                           **_summary(rec, runner.sf.control_dt)})
    return {"latents": per_latent, "seconds": float(seconds)}


def reach_targets(runner: SkillRunner, num: int, level: float = 1.0, seed: int = 0
                  ) -> np.ndarray:
    """(num, 3) world targets from the default pose, as the HLC env draws them at
    curriculum ``level`` (``skills.hlc.reach_target``; 1: the full box)."""
    from ghost_jax.skills.hlc import reach_target

    runner.reset()
    q = runner.data.qpos
    keys = jax.random.split(jax.random.PRNGKey(seed), num)
    draw = jax.jit(jax.vmap(lambda k: reach_target(
        k, jnp.asarray(q[:3], jnp.float32), jnp.asarray(q[3:7], jnp.float32),
        jnp.float32(level), runner.hlc_cfg)))
    return np.asarray(draw(keys), np.float64)


def play_reach(runner: SkillRunner, targets: np.ndarray, seconds: float | None = None,
               on_step: OnStep | None = None) -> dict[str, Any]:
    """Each target (K, 3) from the default pose for ``seconds`` (default: the skill env's
    episode) or until the robot falls; the HLC picks z every ``llc_steps``. Per target: the
    palm distance at the end (cm), the closest it came (cm), and the step summary."""
    if runner.hlc is None:
        raise ValueError(f"{runner.sf.path or 'skill policy'}: a skill file has no HLC to "
                         "reach with (export an hlc run)")
    seconds = runner.cfg.episode_seconds if seconds is None else seconds
    steps, weight = _steps(runner, seconds), runner.force_limit / 1.5
    every = runner.hlc_cfg.llc_steps
    episodes = []
    for target in np.atleast_2d(np.asarray(targets, np.float64)):
        runner.reset()
        rec: dict[str, list] = {"violation": [], "foot_force_bw": [], "terminated": [],
                                "dist": []}
        for t in range(steps):
            if t % every == 0:
                z = runner.hlc_latent(target)
            r = runner.skill_step(z)
            rec["violation"].append(r.violation)
            rec["foot_force_bw"].append(float(np.max(r.foot_force)) / weight)
            rec["terminated"].append(r.terminated)
            rec["dist"].append(float(np.linalg.norm(r.hand_pos - target)))
            if on_step is not None:
                on_step(runner, r)
            if r.terminated:
                break
        episodes.append({"target": [round(float(v), 4) for v in target],
                         "final_error_cm": 100.0 * rec["dist"][-1],
                         "min_error_cm": 100.0 * float(np.min(rec["dist"])),
                         **_summary(rec, runner.sf.control_dt)})
    return {"episodes": episodes, "seconds": float(seconds)}


def evaluate_reach(skill_file: SkillFile | str | os.PathLike, episodes: int = 8,
                   seconds: float | None = None, level: float = 1.0, seed: int = 0,
                   on_step: OnStep | None = None) -> dict[str, Any]:
    """An HLC's reach task in CPU MuJoCo: ``episodes`` targets at curriculum ``level``.

    Returns ``reach_error_cm`` (mean palm distance when the episodes end, as MJX's
    ``episode/reach_error_cm``), ``reach_success`` (share ending within the curriculum
    tolerance and on its feet), ``min_error_cm`` (mean closest approach),
    ``foot_force_violations_per_min`` (over every simulated step), ``falls`` and the
    per-episode records.
    """
    sf = skill_file if isinstance(skill_file, SkillFile) else load_skill_file(skill_file)
    runner = SkillRunner(sf, seed=seed)
    played = play_reach(runner, reach_targets(runner, episodes, level, seed), seconds, on_step)
    eps = played["episodes"]
    tol_cm = 100.0 * runner.hlc_cfg.curriculum_tolerance
    steps = sum(e["steps"] for e in eps)
    violations = sum(e["foot_force_violations_per_min"] * e["steps"] for e in eps)
    return {"sim": "mujoco", "policy": str(sf.path) if sf.path else None,
            "episodes": len(eps), "level": float(level), "seconds": played["seconds"],
            "reach_error_cm": float(np.mean([e["final_error_cm"] for e in eps])),
            "min_error_cm": float(np.mean([e["min_error_cm"] for e in eps])),
            "reach_success": float(np.mean([e["final_error_cm"] < tol_cm and not e["falls"]
                                            for e in eps])),
            "foot_force_violations_per_min": float(violations / steps),
            "falls": int(sum(e["falls"] for e in eps)), "per_episode": eps}


def _record(runner: SkillRunner, play: Callable[[OnStep], dict], path: str | os.PathLike,
            fps: float | None, width: int, height: int, fast: bool,
            target: Callable[[], np.ndarray | None]) -> tuple[Path, int, dict]:
    from ghost_jax.eval.video import OffscreenRenderer, write_video

    dt = runner.sf.control_dt
    fps = min(float(fps) if fps else 1.0 / dt, 1.0 / dt)
    every = max(1, round(1.0 / (fps * dt)))
    renderer = OffscreenRenderer(runner.model, width, height, fast=fast)
    frames: list[np.ndarray] = []

    def grab(r: SkillRunner, _step: SkillStep) -> None:
        if r.steps % every == 0:
            t = target()
            markers = () if t is None else ((t, TARGET_RADIUS, TARGET_RGBA),)
            frames.append(renderer.render(r.data, markers=markers))

    try:
        result = play(grab)
    finally:
        renderer.close()
    return write_video(frames, path, 1.0 / (every * dt)), len(frames), result


def record_sweep(runner: SkillRunner, latents: np.ndarray, path: str | os.PathLike,
                 seconds: float = 3.0, fps: float | None = None, width: int = 640,
                 height: int = 480, fast: bool = False) -> tuple[Path, int, dict]:
    """``play_sweep`` to a video; returns (written path, frames, the sweep's records)."""
    return _record(runner, lambda grab: play_sweep(runner, latents, seconds, grab), path, fps,
                   width, height, fast, lambda: None)


def record_reach(runner: SkillRunner, targets: np.ndarray, path: str | os.PathLike,
                 seconds: float | None = None, fps: float | None = None, width: int = 640,
                 height: int = 480, fast: bool = False) -> tuple[Path, int, dict]:
    """``play_reach`` to a video with the current target drawn as a red sphere."""
    targets = np.atleast_2d(np.asarray(targets, np.float64))
    current = {"i": -1}

    def on_reset_tracking(grab: OnStep) -> OnStep:
        def step(r: SkillRunner, s: SkillStep) -> None:
            if r.steps == 1:
                current["i"] += 1
            grab(r, s)
        return step

    return _record(runner, lambda grab: play_reach(runner, targets, seconds,
                                                   on_reset_tracking(grab)),
                   path, fps, width, height, fast,
                   lambda: targets[min(max(current["i"], 0), len(targets) - 1)])


def sweep_table(result: dict[str, Any]) -> Sequence[str]:
    """Printable lines of a ``play_sweep`` result."""
    lines = [f"{'latent':>6} {'dist m':>7} {'height':>7} {'viol/min':>9} {'falls':>5}"]
    for i, r in enumerate(result["latents"]):
        lines.append(f"{i:>6} {r['distance_m']:>7.2f} {r['mean_height_m']:>7.2f} "
                     f"{r['foot_force_violations_per_min']:>9.1f} {r['falls']:>5}")
    return lines


__all__ = ["evaluate_reach", "play_reach", "play_sweep", "reach_targets", "record_reach",
           "record_sweep", "sweep_latents", "sweep_table"]
