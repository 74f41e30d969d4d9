"""Human skeleton motion: a joint tree, per-frame local transforms, vectorised forward kinematics.

A :class:`HumanMotion` is what the human-motion readers (:mod:`ghost_jax.motion.deepmimic`,
:mod:`ghost_jax.motion.bvh`) return and what retargeting consumes. It is kept in the source's own
coordinates and units; :func:`world_axes` finds the rotation that takes them to the project's
world (z up, x forward, y left), from the rest pose. Quaternions are **w, x, y, z**.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ghost_jax.motion.clip import MotionFormatError
from ghost_jax.motion.kinematics import rotation_to_wxyz, wxyz_to_rotation


@dataclasses.dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint tree, parents before children.

    Attributes:
      names: (N,) joint names.
      parents: (N,) int, index of each joint's parent, -1 for the root (joint 0 only).
      offsets: (N, 3) rest translation of each joint in its parent's frame (source units).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.names)
        if self.parents.shape != (n,) or self.offsets.shape != (n, 3):
            raise ValueError(f"skeleton: {n} names, parents {self.parents.shape}, "
                             f"offsets {self.offsets.shape}")
        if n == 0 or self.parents[0] != -1:
            raise ValueError("skeleton: joint 0 must be the root (parent -1)")
        for j in range(1, n):
            if not 0 <= self.parents[j] < j:
                raise ValueError(f"skeleton: joint {self.names[j]} has parent {self.parents[j]}"
                                 ", parents must come before children")

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)


@dataclasses.dataclass(frozen=True, eq=False)
class HumanMotion:
    """A skeleton motion in its source's coordinates.

    Attributes:
      name, source: clip name and file.
      skeleton: the joint tree.
      fps: frames per second.
      local_pos: (T, N, 3) translation of each joint in its parent's frame; row 0 of each frame is
        the root position in the source's world. Usually ``skeleton.offsets`` for the others.
      local_quat: (T, N, 4) wxyz rotation of each joint relative to its parent (root: global).
    """

    name: str
    source: str
    skeleton: Skeleton
    fps: float
    local_pos: np.ndarray
    local_quat: np.ndarray

    def __post_init__(self) -> None:
        t, n = self.local_pos.shape[0], self.skeleton.num_joints
        if self.local_pos.shape != (t, n, 3) or self.local_quat.shape != (t, n, 4):
            raise MotionFormatError(f"{self.source}: local_pos {self.local_pos.shape} and "
                                    f"local_quat {self.local_quat.shape} must be (T, {n}, 3/4)")
        for field, a in (("positions", self.local_pos), ("rotations", self.local_quat)):
            bad = ~np.isfinite(a)
            if bad.any():
                frame, joint = np.argwhere(bad)[0][:2]
                raise MotionFormatError(f"{self.source}: frame {frame}: {field} of joint "
                                        f"{self.skeleton.names[joint]} are not finite")

    @property
    def num_frames(self) -> int:
        return int(self.local_pos.shape[0])

    def global_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, N, 3) global positions and (T, N, 3, 3) global rotation matrices (source axes)."""
        return forward_kinematics(self.skeleton.parents, self.local_pos,
                                  quat_to_matrix(self.local_quat))


def quat_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) wxyz, normalised here -> (..., 3, 3) rotation matrices (vectorised)."""
    q = quat_wxyz / np.linalg.norm(quat_wxyz, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def forward_kinematics(parents: np.ndarray, local_pos: np.ndarray, local_rot: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Global joint poses of a tree, all frames at once (one pass over the joints).

    ``p_j = p_parent + R_parent t_j``, ``R_j = R_parent R_local_j``; the root's local transform is
    its global one.

    Args:
      parents: (N,) parent index, -1 for the root, parents before children.
      local_pos: (T, N, 3). local_rot: (T, N, 3, 3).
    Returns:
      positions (T, N, 3) and rotations (T, N, 3, 3).
    """
    pos = np.empty_like(local_pos)
    rot = np.empty_like(local_rot)
    for j, p in enumerate(parents):
        if p < 0:
            pos[:, j], rot[:, j] = local_pos[:, j], local_rot[:, j]
        else:
            pos[:, j] = pos[:, p] + np.einsum("tab,tb->ta", rot[:, p], local_pos[:, j])
            rot[:, j] = rot[:, p] @ local_rot[:, j]
    return pos, rot


def rest_positions(skeleton: Skeleton) -> np.ndarray:
    """(N, 3) joint positions with every rotation identity and the root at the origin."""
    local = skeleton.offsets.copy()[None]
    local[0, 0] = 0.0
    pos, _ = forward_kinematics(skeleton.parents, local, np.broadcast_to(
        np.eye(3), (1, skeleton.num_joints, 3, 3)).copy())
    return pos[0]


def world_axes(skeleton: Skeleton, left: str, right: str, up_from: str, up_to: str,
               source: str) -> np.ndarray:
    """(3, 3) rotation taking source coordinates to the world (x forward, y left, z up).

    From the rest pose: up is the source axis nearest to ``up_from -> up_to`` (pelvis -> neck),
    left is ``right -> left`` (the hips) made orthogonal to it, forward = left x up.
    """
    rest = rest_positions(skeleton)
    idx = {n: skeleton.index(n) for n in (left, right, up_from, up_to)}
    up_dir = rest[idx[up_to]] - rest[idx[up_from]]
    if np.linalg.norm(up_dir) < 1e-9:
        raise MotionFormatError(f"{source}: {up_from} and {up_to} coincide in the rest pose: "
                                "cannot tell which way is up")
    axis = int(np.argmax(np.abs(up_dir)))
    up = np.zeros(3)
    up[axis] = np.sign(up_dir[axis])
    lateral = rest[idx[left]] - rest[idx[right]]
    lateral = lateral - lateral.dot(up) * up
    if np.linalg.norm(lateral) < 1e-9:
        raise MotionFormatError(f"{source}: {left} and {right} are not apart sideways in the "
                                "rest pose: cannot tell left from right")
    lateral /= np.linalg.norm(lateral)
    forward = np.cross(lateral, up)
    return np.stack([forward, lateral, up])  # rows: world axes in source coordinates


def resample_motion(motion: HumanMotion, times: np.ndarray, fps: float) -> HumanMotion:
    """``motion`` at the given frame times (T,) s (frame i of the input at ``times[i]``) on a
    uniform ``fps`` grid up to its last frame: linear positions, slerp rotations."""
    times = np.asarray(times, np.float64)
    n_out = int(np.floor((times[-1] - times[0]) * fps + 1e-9)) + 1
    t_out = times[0] + np.arange(n_out) / fps
    idx = np.clip(np.searchsorted(times, t_out, side="right") - 1, 0, len(times) - 2)
    w = ((t_out - times[idx]) / (times[idx + 1] - times[idx]))[:, None, None]
    local_pos = (1 - w) * motion.local_pos[idx] + w * motion.local_pos[idx + 1]
    quat = np.empty((n_out, motion.skeleton.num_joints, 4))
    for j in range(motion.skeleton.num_joints):
        rots = wxyz_to_rotation(motion.local_quat[:, j])
        quat[:, j] = rotation_to_wxyz(Slerp(times, rots)(t_out))
    return dataclasses.replace(motion, fps=float(fps), local_pos=local_pos, local_quat=quat)


def euler_to_quat(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """(..., 3) intrinsic Euler angles in degrees about the axes ``order`` (e.g. ``"ZXY"``,
    BVH's channel order) -> (..., 4) wxyz."""
    rot = Rotation.from_euler(order.upper(), angles_deg.reshape(-1, 3), degrees=True)
    return rot.as_quat()[:, [3, 0, 1, 2]].reshape(*angles_deg.shape[:-1], 4)


def quat_to_euler(quat_wxyz: np.ndarray, order: str) -> np.ndarray:
    """Inverse of :func:`euler_to_quat`: (..., 4) wxyz -> (..., 3) degrees."""
    rot = wxyz_to_rotation(quat_wxyz.reshape(-1, 4))
    return rot.as_euler(order.upper(), degrees=True).reshape(*quat_wxyz.shape[:-1], 3)
