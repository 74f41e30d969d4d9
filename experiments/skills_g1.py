"""LaCoLoco on the G1: skills (ASE + GAN / DRAIL, ± CaT), then a reaching HLC on each.

For every variant this trains a skill run (``ghost-jax train skills``) and a reach HLC on it
(``ghost-jax train hlc --task reach``; the CaT variants use CaT in both, as LaCoLoco's
``*_CaT`` configs do), then writes one record with, per variant, figures read from the runs'
``metrics.csv`` (mean of the last ``--tail`` updates; all measured in MJX during training):

- ``reach_error_cm``: the HLC's palm-to-target distance when its episodes end
  (``episode/reach_error_cm``), and ``reach_level`` the curriculum level reached;
- ``foot_force_violations_per_min``: low-level steps with a foot over 1.5x body weight, per
  minute of simulated time, in the HLC rollouts (and in the skill rollouts);
- ``skill_diversity``: mean squared gap of the skill policy's actions under two latents on the
  same states (``skills/action_diversity``); ``encoder_alignment``: mean μ_qᵀz;
- ``disc_reward_smoothness``: mean |r_D(t+1) − r_D(t)| within episodes;
- ``mujoco_*`` (``--mujoco-episodes`` > 0): the exported HLC (``ghost-jax skills export``) on
  that many reach targets of the full box in CPU MuJoCo (``eval.skill_play.evaluate_reach``,
  from the default pose, one skill-env episode each): ``mujoco_reach_error_cm`` at the
  episode's end, ``mujoco_reach_success``, ``mujoco_foot_force_violations_per_min``, falls.

    python -m experiments.skills_g1 --out experiments/results/lacoloco.json \
        --motions '.data/g1_moves/*/*.csv.gz' --fps 60 --skill-minutes 60 --hlc-minutes 30

``--local`` is a smoke size for a CPU (4 envs, small networks, a few updates); its figures
say only that the pipeline runs.
"""

from __future__ import annotations

import argparse
import csv
import glob
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.records import device_fields, provenance, versions, write_record
from ghost_jax.cli.skills import TrainHlc, TrainSkills, hlc_run_config, skill_run_config
from ghost_jax.skills.hlc_run import train_hlc
from ghost_jax.skills.run import train_skills

VARIANTS = {"ase_gan": ("gan", False), "ase_drail": ("drail", False),
            "ase_gan_cat": ("gan", True), "ase_drail_cat": ("drail", True)}
LOCAL_SKILLS = dict(num_envs=4, rollout_steps=4, num_epochs=1, num_minibatches=1,
                    iterations_per_update=1, disc_batch=16, hidden=(32,), disc_hidden=(32, 32),
                    encoder_hidden=(32,), replay=256, steps=48, checkpoint_every=1,
                    episode_seconds=0.2)
LOCAL_HLC = dict(num_envs=4, rollout_steps=2, num_epochs=1, num_minibatches=1,
                 iterations_per_update=1, hidden=(32,), steps=16, checkpoint_every=1)


def tail_mean(run: Path, key: str, tail: int) -> float | None:
    """Mean of ``key`` over the last ``tail`` rows of ``run/metrics.csv`` that measured it
    (None: none did). ``episode/*`` figures count only in rows where some episode ended (the
    loops log 0 for them otherwise)."""
    with (run / "metrics.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get(key) not in (None, "")]
    if key.startswith("episode/"):
        rows = [r for r in rows if float(r.get("episode/count") or 0) > 0]
    values = [float(r[key]) for r in rows[-tail:]]
    values = [v for v in values if np.isfinite(v)]
    return float(np.mean(values)) if values else None


def variant_figures(skill_run: Path, hlc_run: Path, control_dt: float, tail: int) -> dict:
    per_min = 60.0 / control_dt
    hlc_violation = tail_mean(hlc_run, "env/foot_force/violation", tail)
    return {
        "reach_error_cm": tail_mean(hlc_run, "episode/reach_error_cm", tail),
        "reach_level": tail_mean(hlc_run, "env/reach/level", tail),
        "foot_force_violations_per_min": (None if hlc_violation is None
                                          else hlc_violation * per_min),
        "skill_foot_force_violations_per_min": tail_mean(
            skill_run, "foot_force/violations_per_min", tail),
        "skill_diversity": tail_mean(skill_run, "skills/action_diversity", tail),
        "encoder_alignment": tail_mean(skill_run, "enc/encoder_alignment", tail),
        "disc_reward_smoothness": tail_mean(skill_run, "reward/disc_smoothness", tail),
        "skill_env_steps": tail_mean(skill_run, "env_steps", 1),
        "hlc_env_steps": tail_mean(hlc_run, "env_steps", 1),
    }


def mujoco_figures(hlc_run: Path, episodes: int, level: float = 1.0, seed: int = 0) -> dict:
    """The HLC run's reach task in CPU MuJoCo (``eval.skill_play.evaluate_reach``): the
    ``mujoco_*`` columns of a variant."""
    from ghost_jax.eval.skill_play import evaluate_reach
    from ghost_jax.export.skill_file import export_skills

    sf = export_skills(hlc_run, hlc_run / "hlc.npz")
    out = evaluate_reach(sf, episodes, level=level, seed=seed)
    return {"mujoco_reach_error_cm": out["reach_error_cm"],
            "mujoco_reach_min_error_cm": out["min_error_cm"],
            "mujoco_reach_success": out["reach_success"],
            "mujoco_foot_force_violations_per_min": out["foot_force_violations_per_min"],
            "mujoco_falls": out["falls"], "mujoco_episodes": out["episodes"],
            "mujoco_episode_seconds": out["seconds"], "mujoco_level": level}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--runs", type=Path, default=Path("runs/lacoloco"))
    parser.add_argument("--motions", nargs="*", default=[], help="files or globs; none: built-in")
    parser.add_argument("--fps", type=float, default=None)
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--skill-minutes", type=float, default=60.0)
    parser.add_argument("--hlc-minutes", type=float, default=30.0)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--tail", type=int, default=5, help="updates averaged per figure")
    parser.add_argument("--local", action="store_true", help="CPU smoke size")
    parser.add_argument("--mujoco-episodes", type=int, default=16,
                        help="reach targets of the CPU MuJoCo evaluation per variant (0: none)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the runs under --runs (fresh where there are none)")
    parser.add_argument("--stages", nargs="+", default=["skills", "hlc"],
                        choices=["skills", "hlc"],
                        help="train these (a later call can train the HLCs on finished skills)")
    args = parser.parse_args(argv)
    motions = tuple(m for pattern in args.motions for m in (sorted(glob.glob(pattern))
                                                             or [pattern]))
    record: dict[str, Any] = {
        "name": "lacoloco", **provenance("experiments.skills_g1", argv), **device_fields(),
        "versions": versions(["mujoco-mjx", "flax", "optax"]),
        "motions": len(motions) or "built-in", "local": args.local, "variants": {},
    }
    for name in args.variants:
        disc, cat = VARIANTS[name]
        sizes = (LOCAL_SKILLS if args.local else
                 dict(num_envs=args.num_envs, steps=10**12))
        skills = TrainSkills(out=args.runs / name / "skills", motions=motions, fps=args.fps,
                             discriminator=disc, cat=cat, resume=args.resume,
                             minutes=None if args.local else args.skill_minutes, **sizes)
        t0 = time.time()
        skill_cfg = skill_run_config(skills)
        if "skills" in args.stages:
            train_skills(skill_cfg, skills.out, resume=skills.resume)
        t_skills = time.time() - t0
        hlc_sizes = LOCAL_HLC if args.local else dict(num_envs=args.num_envs, steps=10**12)
        hlc = TrainHlc(out=args.runs / name / "hlc_reach", skills=skills.out, task="reach",
                       cat=cat, resume=args.resume,
                       minutes=None if args.local else args.hlc_minutes, **hlc_sizes)
        t0 = time.time()
        if "hlc" not in args.stages:
            continue
        train_hlc(hlc_run_config(hlc), hlc.out, resume=hlc.resume)
        figures = variant_figures(skills.out, hlc.out, skill_cfg.env.control_dt, args.tail)
        if args.mujoco_episodes > 0:
            figures.update(mujoco_figures(hlc.out, args.mujoco_episodes))
        record["variants"][name] = {"discriminator": disc, "cat": cat, **figures,
                                    "skill_wall_s": round(t_skills, 1),
                                    "hlc_wall_s": round(time.time() - t0, 1)}
        write_record(args.out, record)  # after every variant: a cut run keeps what it measured
        print(name, figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
