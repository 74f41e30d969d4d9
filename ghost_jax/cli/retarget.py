"""``ghost-jax motion retarget SRC --out clip.npz``: human motion (DeepMimic, BVH) -> G1 clip."""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Annotated

import tyro

from ghost_jax.motion.clip import MotionFormatError


@dataclasses.dataclass(frozen=True)
class Retarget:
    """Retarget a human motion (DeepMimic humanoid3d clip or BVH) onto the robot by keypoint IK
    and write a canonical npz; prints the quality figures (keypoint error, joint limits, foot
    skating, ground penetration)."""

    src: Annotated[Path, tyro.conf.Positional]
    out: Path
    """The canonical .npz to write."""
    character: Path | None = None
    """DeepMimic character file (default: humanoid3d_character.txt beside SRC)."""
    bvh_scale: float = 1.0
    """BVH length unit in metres (0.01 for centimetres)."""
    skeleton: str | None = None
    """BVH joint-map preset (cmu, biped, poser); default: the first that fits."""
    joint_map: Path | None = None
    """JSON file {keypoint: source joint} overriding the preset (keys: pelvis, chest, neck,
    left_hip, left_knee, left_ankle, left_toe, left_shoulder, left_elbow, left_wrist, right_...)."""
    src_fps: float | None = None
    """Frame rate to read SRC at (default: the file's)."""
    fps: float | None = None
    """Frame rate of the written clip (default: the source's)."""
    scale: float | None = None
    """Human -> robot length factor (default: the leg length ratio)."""
    no_ground: bool = False
    """Skip the ground pass (root height from the IK alone)."""
    video: Path | None = None
    """Also write a side-by-side video (robot and source skeleton) here (.mp4 or .gif)."""
    image: Path | None = None
    """Also write a side-by-side PNG of frame ``--image-frame``."""
    image_frame: int = 0
    json: bool = False
    """Print the figures as JSON."""
    robot: str = "g1"


def _joint_map(path: Path | None) -> dict[str, str] | None:
    if path is None:
        return None
    try:
        value = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise MotionFormatError(f"{path}: cannot read the joint map ({err})") from None
    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
        raise MotionFormatError(f"{path}: a joint map is a JSON object {{keypoint: joint name}}")
    return value


def run_retarget(cmd: Retarget) -> int:
    from ghost_jax.motion.formats import save_canonical
    from ghost_jax.motion.kinematics import resample
    from ghost_jax.motion.retarget import RetargetConfig, load_human, retarget
    from ghost_jax.robots import load_robot

    spec = load_robot(cmd.robot)
    try:
        motion, joint_map = load_human(cmd.src, cmd.character, cmd.bvh_scale, cmd.src_fps,
                                       cmd.skeleton, _joint_map(cmd.joint_map))
        t0 = time.perf_counter()
        result = retarget(motion, joint_map, spec,
                          RetargetConfig(scale=cmd.scale, ground=not cmd.no_ground))
        seconds = time.perf_counter() - t0
        clip = result.clip if cmd.fps is None else resample(result.clip, cmd.fps)
        path = save_canonical(clip, cmd.out, spec)
    except MotionFormatError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    metrics = {"source": str(cmd.src), "out": str(path), "seconds": round(seconds, 3),
               **result.metrics}
    if cmd.video is not None or cmd.image is not None:
        metrics.update(_render(cmd, spec, result))
    if cmd.json:
        print(json.dumps(metrics, indent=1))
        return 0
    m = metrics
    print(f"wrote {path}: {clip.num_frames} frames at {clip.fps:g} fps ({seconds:.2f} s)")
    print(f"keypoint error {m['keypoint_err_mean_m']:.4f} m mean, {m['keypoint_err_max_m']:.4f}"
          f" m max (scale {m['scale']:.3f}); joint-limit violations "
          f"{m['joint_limit_violations']} (max {m['joint_limit_max_excess_rad']:.4f} rad); "
          f"foot skating {m['foot_skating_mean_m_s']:.3f} m/s in contact "
          f"({100 * m['contact_fraction']:.0f}% of foot-frames); "
          f"min foot height {m['min_foot_height_m']:.4f} m, other floor-contact geoms "
          f"{m['min_body_height_m']:.4f} m")
    for key in ("video", "image"):
        if key in m:
            print(f"wrote {m[key]}")
    return 0


def _render(cmd: Retarget, spec, result) -> dict:
    from ghost_jax.eval.retarget_view import side_by_side_frames
    from ghost_jax.eval.video import write_video

    model = spec.mj_model()
    qpos = result.clip.qpos()
    pos, parents = result.targets.human_pos, result.targets.parents
    out = {}
    if cmd.image is not None:
        from PIL import Image

        frame = min(max(cmd.image_frame, 0), len(qpos) - 1)
        (img,) = side_by_side_frames(model, qpos, pos, parents, [frame])
        cmd.image.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(img).save(cmd.image)
        out["image"] = str(cmd.image)
    if cmd.video is not None:
        frames = side_by_side_frames(model, qpos, pos, parents, range(len(qpos)))
        out["video"] = str(write_video(frames, cmd.video, result.clip.fps))
    return out
