"""Human motion files for tests: a character in DeepMimic's humanoid3d layout and clips written
on the spot.

The joints, types, parents and frame layout are humanoid3d's (y up, metres), so the readers run
on a fresh clone without ``../shared``; the offsets are round numbers of a human's proportions
chosen here, not the published character's.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

# (name, type, parent, attach xyz) in humanoid3d's ID order; offsets chosen here.
HUMANOID3D = (
    ("root", "none", -1, (0.0, 0.0, 0.0)),
    ("chest", "spherical", 0, (0.0, 0.24, 0.0)),
    ("neck", "spherical", 1, (0.0, 0.22, 0.0)),
    ("right_hip", "spherical", 0, (0.0, 0.0, 0.09)),
    ("right_knee", "revolute", 3, (0.0, -0.42, 0.0)),
    ("right_ankle", "spherical", 4, (0.0, -0.41, 0.0)),
    ("right_shoulder", "spherical", 1, (-0.02, 0.24, 0.18)),
    ("right_elbow", "revolute", 6, (0.0, -0.27, 0.0)),
    ("right_wrist", "fixed", 7, (0.0, -0.26, 0.0)),
    ("left_hip", "spherical", 0, (0.0, 0.0, -0.09)),
    ("left_knee", "revolute", 9, (0.0, -0.42, 0.0)),
    ("left_ankle", "spherical", 10, (0.0, -0.41, 0.0)),
    ("left_shoulder", "spherical", 1, (-0.02, 0.24, -0.18)),
    ("left_elbow", "revolute", 12, (0.0, -0.27, 0.0)),
    ("left_wrist", "fixed", 13, (0.0, -0.26, 0.0)),
)  # fmt: skip
FRAME_WIDTH = 44  # duration, root pos 3, root quat 4, 8 spherical x 4, 4 revolute x 1


def write_character(path: Path) -> Path:
    """Write a character file in humanoid3d's layout (the fields the reader uses)."""
    joints = [{"ID": i, "Name": n, "Type": t, "Parent": p, "AttachX": a[0], "AttachY": a[1],
               "AttachZ": a[2], "AttachThetaX": 0.0, "AttachThetaY": 0.0, "AttachThetaZ": 0.0}
              for i, (n, t, p, a) in enumerate(HUMANOID3D)]
    path.write_text(json.dumps({"Skeleton": {"Joints": joints}}, indent=1))
    return path


def stepping_frames(num_frames: int = 12, dt: float = 1.0 / 30.0) -> list[list[float]]:
    """A clip stepping in place: knees and hips flex in antiphase, the root stays 0.84 m up.

    Each frame follows the humanoid3d layout (:data:`FRAME_WIDTH` numbers)."""
    ident = [1.0, 0.0, 0.0, 0.0]
    frames = []
    for i in range(num_frames):
        phase = 2 * np.pi * i / num_frames
        bend = 0.4 * np.maximum(np.sin(phase), 0.0), 0.4 * np.maximum(-np.sin(phase), 0.0)
        hips = [[np.cos(b / 2), 0.0, 0.0, np.sin(b / 2)] for b in bend]  # flex about z
        frame = [dt, 0.0, 0.84, 0.0, *ident, *ident, *ident]  # duration, root, chest, neck
        frame += [*hips[0], -2 * bend[0], *ident, *ident, -0.3]  # right leg, right arm
        frame += [*hips[1], -2 * bend[1], *ident, *ident, -0.3]  # left leg, left arm
        frames.append([float(v) for v in frame])
    return frames


def write_clip(path: Path, frames: list[list[float]], loop: str = "wrap") -> Path:
    """Write a DeepMimic clip file."""
    path.write_text(json.dumps({"Loop": loop, "Frames": frames}, indent=1))
    return path
