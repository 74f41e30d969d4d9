"""Retargeting quality on the 20 DeepMimic humanoid3d clips (``../shared/data/deepmimic``).

Each clip goes through ``ghost_jax.motion.retarget.retarget`` (defaults: leg-length scale,
bounded LM IK warm-started frame to frame, ground pass) and the record keeps, per clip: frames,
fps, seconds (load + IK + ground pass, one CPU thread), keypoint error (mean/max, m, against the
scaled human joints), joint-limit violations (count of frame-joint pairs beyond 1e-3 rad and the
largest excess), foot skating (horizontal foot-site speed in contact frames, m/s, beside the
scaled human ankles' speed in the same frames), the contact fraction, the lowest foot point over
the clip and the lowest point of the other floor-contact geoms (pelvis, torso, hands) (m, < 0 =
under the floor); then the mean over clips. ``--image`` renders one side-by-side frame (robot
and source skeleton) of ``--image-clip``.

    MUJOCO_GL=egl python -m experiments.retarget_quality \
        --image experiments/results/retarget_walk.png
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from experiments.records import provenance, versions, write_record

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "deepmimic"
FIGURES = ("seconds", "keypoint_err_mean_m", "keypoint_err_max_m", "joint_limit_violations",
           "joint_limit_max_excess_rad", "joint_speed_p99_rad_s", "joint_speed_max_rad_s",
           "foot_skating_mean_m_s", "foot_skating_max_m_s",
           "source_ankle_speed_in_contact_m_s", "contact_fraction", "min_foot_height_m",
           "min_body_height_m")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--out", type=Path,
                        default=Path("experiments/results/retarget_quality.json"))
    parser.add_argument("--clips-out", type=Path, default=None,
                        help="also write each retargeted clip here as a canonical npz")
    parser.add_argument("--image", type=Path, default=None)
    parser.add_argument("--image-clip", default="walk")
    parser.add_argument("--image-frame", type=int, default=10)
    parser.add_argument("--device", default="2-core dev CPU")
    args = parser.parse_args(argv)

    from ghost_jax.motion.formats import save_canonical
    from ghost_jax.motion.retarget import load_human, retarget
    from ghost_jax.robots import load_robot

    spec = load_robot("g1")
    paths = sorted(p for p in args.data.glob("humanoid3d_*.txt") if "character" not in p.name)
    if not paths:
        print(f"no DeepMimic clips under {args.data}", file=sys.stderr)
        return 1
    record = {"device": args.device, **provenance("experiments.retarget_quality",
                                                  sys.argv[1:] if argv is None else argv),
              "versions": versions(["mujoco", "numpy", "scipy"]),
              "data": [str(p.relative_to(args.data.parent.parent)) for p in paths],
              "settings": "RetargetConfig() defaults", "clips": []}
    image_result = None
    for path in paths:
        t0 = time.perf_counter()
        motion, joint_map = load_human(path)
        result = retarget(motion, joint_map, spec)
        seconds = time.perf_counter() - t0
        row = {"clip": motion.name, "seconds": round(seconds, 3), **result.metrics}
        record["clips"].append(row)
        if args.clips_out is not None:
            args.clips_out.mkdir(parents=True, exist_ok=True)
            save_canonical(result.clip, args.clips_out / f"{motion.name}.npz", spec)
        if motion.name == args.image_clip:
            image_result = result
        print(f"{motion.name:16s} {row['frames']:4d} fr {seconds:5.2f} s  kp "
              f"{row['keypoint_err_mean_m']:.3f}/{row['keypoint_err_max_m']:.3f} m  limits "
              f"{row['joint_limit_violations']}  skate {row['foot_skating_mean_m_s']:.3f} m/s  "
              f"min foot {row['min_foot_height_m']:.4f} m")
        record["mean"] = {k: float(np.mean([r[k] for r in record["clips"]])) for k in FIGURES}
        record["total_seconds"] = float(sum(r["seconds"] for r in record["clips"]))
        write_record(args.out, record)
    if args.image is not None and image_result is not None:
        _image(spec, image_result, args.image, args.image_frame)
        print(f"wrote {args.image}")
    print(f"wrote {args.out}: mean " + ", ".join(f"{k} {v:.4g}" for k, v in
                                                  record["mean"].items()))
    return 0


def _image(spec, result, path: Path, frame: int) -> None:
    from PIL import Image

    from ghost_jax.eval.retarget_view import side_by_side_frames

    qpos = result.clip.qpos()
    frame = min(frame, len(qpos) - 1)
    (img,) = side_by_side_frames(spec.mj_model(), qpos, result.targets.human_pos,
                                 result.targets.parents, [frame], width=400, height=300)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img).save(path, optimize=True)


if __name__ == "__main__":
    raise SystemExit(main())
