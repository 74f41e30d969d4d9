"""MotionClip: one reference motion in the robot's joint space, as every loader returns it."""

from __future__ import annotations

import dataclasses

import numpy as np


class MotionFormatError(ValueError):
    """A motion file cannot be used. The message names the file, the line or frame, and why."""


@dataclasses.dataclass(frozen=True, eq=False)
class MotionClip:
    """A joint-space reference motion (offline, numpy, float64).

    Attributes:
      name: clip name (usually the file stem).
      source: where it came from (a path, or ``builtin``).
      fps: frames per second of the arrays below.
      root_pos: (T, 3) root (pelvis) position in the world, m.
      root_quat: (T, 4) root orientation, quaternion **w, x, y, z**, unit norm.
      joint_pos: (T, J) joint angles in the robot's actuator order, rad.
      text: a short natural-language label ("wave the right hand"), may be empty.
    """

    name: str
    source: str
    fps: float
    root_pos: np.ndarray
    root_quat: np.ndarray
    joint_pos: np.ndarray
    text: str = ""

    def __post_init__(self) -> None:
        t = self.root_pos.shape[0]
        if self.root_pos.shape != (t, 3):
            raise MotionFormatError(
                f"{self.source}: root_pos must be (T, 3), got {self.root_pos.shape}"
            )
        if self.root_quat.shape != (t, 4):
            raise MotionFormatError(
                f"{self.source}: root_quat must be ({t}, 4), got {self.root_quat.shape}"
            )
        if self.joint_pos.ndim != 2 or self.joint_pos.shape[0] != t:
            raise MotionFormatError(
                f"{self.source}: joint_pos must be ({t}, J), got {self.joint_pos.shape}"
            )
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise MotionFormatError(f"{self.source}: fps must be a positive number, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def qpos(self) -> np.ndarray:
        """(T, 7 + J) MuJoCo qpos: root position, root quaternion wxyz, joint angles."""
        return np.concatenate([self.root_pos, self.root_quat, self.joint_pos], axis=1)
