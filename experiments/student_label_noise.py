"""How much of a distilled student's action error is the teacher's own label noise.

DAgger labels every state with the teacher's action on the *noisy* actor observation the env
builds (uniform noise of the training half-widths on gravity, gyro, joints, joint velocities and
the reference anchor's position and orientation). The student reads the same noisy proprio
frames (the env's history stores them) but never the reference terms, so the part of the
label that the anchor-term noise moves is a floor no student can go below. This script plays
a teacher policy file on a clip in CPU MuJoCo (clean observations, the teacher acting), and at
every step draws ``--draws`` noise samples to measure, per action dimension, averaged:

* ``all_terms``: E‖a(o + ε) − a(o)‖² / A with ε on every noised term (the labels' spread);
* ``anchor_terms``: the same with ε on the anchor terms only, proprio noise fixed: the floor
  for a student that sees the proprio noise but not the reference;
* ``anchor_information``: E‖a(o with the anchor terms at their rollout mean) − a(o)‖² / A:
  how much the anchor terms' actual values (the tracking error the teacher corrects, which
  the student cannot see) move the labels;
* ``action_var``: the variance of the clean actions over the rollout (the scale an MSE is
  read against).

    python -m experiments.student_label_noise --policy g1_teacher \\
        --motion .data/g1_moves/dance/J_Dance20_DWG.csv.gz --fps 60
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from experiments.records import provenance

ANCHOR_TERMS = ("ref_anchor_pos", "ref_anchor_ori")


def noise_slices(pf) -> dict[str, tuple[slice, float]]:
    """Actor-obs slice and uniform half-width of every term the env noises."""
    from ghost_jax.envs.config import TaskParams

    slices = pf.obs_spec().slices()
    return {name: (slices[name], float(width)) for name, width in TaskParams().obs_noise.items()
            if name in slices}


def label_noise(pf, observations: np.ndarray, draws: int, seed: int = 0) -> dict[str, float]:
    """``all_terms``, ``anchor_terms``, ``anchor_information`` and ``action_var`` (module
    docstring) over
    ``observations`` (T, O) of a clean rollout."""
    rng = np.random.default_rng(seed)
    policy = pf.policy()
    terms = noise_slices(pf)
    clean = policy(observations)  # (T, A)

    def noised(names: tuple[str, ...]) -> np.ndarray:
        obs = np.repeat(observations[None], draws, axis=0)  # (D, T, O)
        for name in names:
            sl, width = terms[name]
            obs[..., sl] += width * rng.uniform(-1.0, 1.0, obs[..., sl].shape)
        return policy(obs.reshape(-1, obs.shape[-1])).reshape(draws, *clean.shape)

    anchor = tuple(n for n in terms if n in ANCHOR_TERMS)
    blind = observations.copy()
    for name in anchor:
        sl = terms[name][0]
        blind[:, sl] = observations[:, sl].mean(axis=0)
    out = {"all_terms": float(np.mean((noised(tuple(terms)) - clean) ** 2)),
           "anchor_terms": float(np.mean((noised(anchor) - clean) ** 2)),
           "anchor_information": float(np.mean((policy(blind) - clean) ** 2)),
           "action_var": float(np.mean(np.var(clean, axis=0)))}
    out["anchor_share_of_all"] = out["anchor_terms"] / max(out["all_terms"], 1e-12)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="g1_teacher", help="policy file or shipped name")
    ap.add_argument("--motion", required=True, help="clip file or built-in name")
    ap.add_argument("--fps", type=float, default=None, help="rate of a file that carries none")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--draws", type=int, default=32)
    ap.add_argument("--out", type=Path,
                    default=Path("experiments/results/student_label_noise.json"))
    args = ap.parse_args(argv)

    from ghost_jax.cli.export import resolve_policy
    from ghost_jax.eval import mujoco_sim
    from ghost_jax.motion.library import load_clips
    from ghost_jax.robots import load_robot

    pf = resolve_policy(Path(args.policy))
    clips = load_clips(load_robot(pf.robot), (args.motion,), args.fps)
    runner = mujoco_sim.MujocoRunner(pf, mujoco_sim.motion_library(clips, pf.robot))
    observations = [runner.reset(0)]
    for _ in range(args.steps - 1):
        step = runner.step()
        if step.terminated or step.truncated:
            break
        observations.append(runner.obs)
    figures = label_noise(pf, np.stack(observations).astype(np.float32), args.draws)
    rec = {"device": "2-core dev CPU (NumPy policy, CPU MuJoCo rollout)",
           **provenance("experiments.student_label_noise", argv or sys.argv[1:]),
           "policy": args.policy, "motion": args.motion, "steps": len(observations),
           "draws": args.draws, "noise": {n: w for n, (_, w) in noise_slices(pf).items()},
           "figures": figures}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rec, indent=1))
    print(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
