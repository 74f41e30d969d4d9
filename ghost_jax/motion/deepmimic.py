"""DeepMimic ``humanoid3d`` motions: a character file (the skeleton) and clips of frames.

Character (``humanoid3d_character.txt``): JSON ``{"Skeleton": {"Joints": [{"ID", "Name", "Type",
"Parent", "AttachX/Y/Z", "AttachThetaX/Y/Z", ...}]}}``; types ``none`` (the root), ``spherical``
(a quaternion), ``revolute`` (one angle about the joint's z axis) and ``fixed`` (nothing).
Clip: JSON ``{"Loop": "wrap"|"none", "Frames": [[duration, root xyz, root quat wxyz, then each
non-root, non-fixed joint in ID order]]}``. Metres, radians, y up.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ghost_jax.motion.clip import MotionFormatError
from ghost_jax.motion.skeleton import HumanMotion, Skeleton, resample_motion

CHARACTER_FILE = "humanoid3d_character.txt"
QUAT_NORM_RANGE = (0.2, 5.0)
JOINT_WIDTH = {"none": 7, "spherical": 4, "revolute": 1, "fixed": 0}


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except OSError as err:
        raise MotionFormatError(f"{path}: cannot read ({err})") from None
    except json.JSONDecodeError as err:
        raise MotionFormatError(f"{path}: line {err.lineno}: not valid JSON ({err.msg})") from None


def _field(entry: dict, key: str, where: str) -> Any:
    if key not in entry:
        raise MotionFormatError(f"{where}: no '{key}'")
    return entry[key]


def load_character(path: str | Path) -> tuple[Skeleton, tuple[str, ...]]:
    """Skeleton (metres, y up) and the type of each joint from a DeepMimic character file."""
    path = Path(path)
    data = _read_json(path)
    joints = data.get("Skeleton", {}).get("Joints") if isinstance(data, dict) else None
    if not isinstance(joints, list) or not joints:
        raise MotionFormatError(f"{path}: no Skeleton.Joints list (is this a character file?)")
    names, parents, offsets, types = [], [], [], []
    for i, j in enumerate(joints):
        where = f"{path}: Skeleton.Joints[{i}]"
        if not isinstance(j, dict):
            raise MotionFormatError(f"{where}: a joint must be an object")
        if _field(j, "ID", where) != i:
            raise MotionFormatError(f"{where}: ID {j['ID']} out of order (expected {i})")
        kind = _field(j, "Type", where)
        if kind not in JOINT_WIDTH or (kind == "none") != (i == 0):
            raise MotionFormatError(f"{where}: Type {kind!r} (joint 0 is 'none', the others "
                                    "spherical, revolute or fixed)")
        theta = [float(j.get(f"AttachTheta{a}", 0.0)) for a in "XYZ"]
        if any(theta):
            raise MotionFormatError(f"{where}: AttachTheta {theta} is not supported (only "
                                    "joints aligned with their parent)")
        names.append(str(_field(j, "Name", where)))
        parents.append(int(_field(j, "Parent", where)))
        offsets.append([float(_field(j, f"Attach{a}", where)) for a in "XYZ"])
        types.append(kind)
    try:
        skeleton = Skeleton(tuple(names), np.array(parents), np.array(offsets))
    except ValueError as err:
        raise MotionFormatError(f"{path}: {err}") from None
    return skeleton, tuple(types)


def _frames(path: Path, width: int) -> tuple[np.ndarray, str]:
    data = _read_json(path)
    if not isinstance(data, dict) or "Frames" not in data:
        raise MotionFormatError(f"{path}: no 'Frames' (a DeepMimic clip is "
                                '{"Loop": ..., "Frames": [[...], ...]})')
    frames = data["Frames"]
    if not isinstance(frames, list) or len(frames) < 2:
        raise MotionFormatError(f"{path}: Frames must be a list of at least 2 frames")
    for i, row in enumerate(frames):
        if not isinstance(row, list) or len(row) != width:
            got = len(row) if isinstance(row, list) else type(row).__name__
            raise MotionFormatError(f"{path}: Frames[{i}] has {got} values, the character "
                                    f"needs {width}")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row):
            raise MotionFormatError(f"{path}: Frames[{i}] holds a value that is not a number")
    table = np.array(frames, dtype=np.float64)
    bad = ~np.isfinite(table)
    if bad.any():
        i, c = np.argwhere(bad)[0]
        raise MotionFormatError(f"{path}: Frames[{i}][{c}] is {table[i, c]}")
    loop = data.get("Loop", "none")
    return table, str(loop)


def _quats(values: np.ndarray, path: Path, what: str) -> np.ndarray:
    """Unit quaternions. The published clips hold norms down to 0.64 (DeepMimic normalises on
    load), so only near-zero or huge norms (a zero quaternion, a shifted column) are refused."""
    norm = np.linalg.norm(values, axis=-1)
    far = (norm < QUAT_NORM_RANGE[0]) | (norm > QUAT_NORM_RANGE[1])
    if far.any():
        i = int(np.argmax(far))
        raise MotionFormatError(f"{path}: Frames[{i}]: {what} quaternion has norm {norm[i]:.4g}")
    return values / norm[..., None]


def load_deepmimic(path: str | Path, character: str | Path | None = None,
                   fps: float | None = None) -> HumanMotion:
    """A DeepMimic clip as a :class:`HumanMotion` on a uniform time grid.

    ``character`` defaults to :data:`CHARACTER_FILE` beside the clip. Frame ``i`` lasts
    ``Frames[i][0]`` s; the clip is resampled to ``fps`` (default ``1 / duration`` of the first
    frame) when the durations differ from that.
    """
    path = Path(path)
    character = Path(character) if character is not None else path.with_name(CHARACTER_FILE)
    if not character.is_file():
        raise MotionFormatError(f"{path}: no character file {character} (pass --character)")
    skeleton, types = load_character(character)
    width = 1 + sum(JOINT_WIDTH[k] for k in types)
    table, _loop = _frames(path, width)
    t, n = table.shape[0], skeleton.num_joints
    durations = table[:, 0]
    if (durations[:-1] <= 0).any():
        i = int(np.argmax(durations[:-1] <= 0))
        raise MotionFormatError(f"{path}: Frames[{i}][0]: frame duration {durations[i]} "
                                "must be > 0")
    local_pos = np.broadcast_to(skeleton.offsets, (t, n, 3)).copy()
    local_quat = np.zeros((t, n, 4))
    local_quat[..., 0] = 1.0
    col = 1
    for j, kind in enumerate(types):
        if kind == "none":
            local_pos[:, j] = table[:, col:col + 3]
            local_quat[:, j] = _quats(table[:, col + 3:col + 7], path, skeleton.names[j])
        elif kind == "spherical":
            local_quat[:, j] = _quats(table[:, col:col + 4], path, skeleton.names[j])
        elif kind == "revolute":
            half = 0.5 * table[:, col]
            local_quat[:, j] = np.stack([np.cos(half), 0 * half, 0 * half, np.sin(half)], -1)
        col += JOINT_WIDTH[kind]
    times = np.concatenate([[0.0], np.cumsum(durations[:-1])])
    rate = float(fps) if fps else 1.0 / durations[0]
    motion = HumanMotion(name=path.stem.removeprefix("humanoid3d_"), source=str(path),
                         skeleton=skeleton, fps=rate, local_pos=local_pos, local_quat=local_quat)
    if np.allclose(np.diff(times), 1.0 / rate, rtol=1e-4):
        return motion
    return resample_motion(motion, times, rate)


# The keypoints of the retargeting map (see ghost_jax.motion.retarget) on this skeleton.
DEEPMIMIC_JOINT_MAP = {
    "pelvis": "root", "chest": "chest", "neck": "neck",
    "left_hip": "left_hip", "left_knee": "left_knee", "left_ankle": "left_ankle",
    "right_hip": "right_hip", "right_knee": "right_knee", "right_ankle": "right_ankle",
    "left_shoulder": "left_shoulder", "left_elbow": "left_elbow", "left_wrist": "left_wrist",
    "right_shoulder": "right_shoulder", "right_elbow": "right_elbow",
    "right_wrist": "right_wrist",
}  # fmt: skip
