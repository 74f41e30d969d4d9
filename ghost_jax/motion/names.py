"""Joint-name facts shared by the motion loaders: the published G1 order and clip names."""

from __future__ import annotations

from pathlib import Path

from ghost_jax.motion.validate import SpecLike

# The published G1 (29 DoF) joint order of g1_moves, LAFAN1-G1, BeyondMimic and GMT files.
G1_JOINT_NAMES: tuple[str, ...] = (
    "left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint",
    "left_knee_joint", "left_ankle_pitch_joint", "left_ankle_roll_joint",
    "right_hip_pitch_joint", "right_hip_roll_joint", "right_hip_yaw_joint",
    "right_knee_joint", "right_ankle_pitch_joint", "right_ankle_roll_joint",
    "waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint",
    "left_shoulder_pitch_joint", "left_shoulder_roll_joint", "left_shoulder_yaw_joint",
    "left_elbow_joint", "left_wrist_roll_joint", "left_wrist_pitch_joint", "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint", "right_shoulder_roll_joint", "right_shoulder_yaw_joint",
    "right_elbow_joint", "right_wrist_roll_joint", "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
)  # fmt: skip


def motion_stem(path: Path) -> str:
    """A motion file's name without its format suffix: the clip's name (``J_Walk.csv.gz`` ->
    ``J_Walk``)."""
    name = path.name
    for suffix in (".csv.gz", ".csv", ".npz", ".pickle", ".pkl", ".gz"):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def spec_names(spec: SpecLike) -> list[str]:
    """The spec's joint names as plain strings, in actuator order."""
    return [str(n) for n in spec.joint_names]
