"""Offline (numpy) motion processing: resampling, finite-difference velocities, forward kinematics.

Everything here runs once when a motion library is built, never under jit. Rotations use scipy
(which stores quaternions x, y, z, w); the project's arrays are always **w, x, y, z**.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ghost_jax.motion.clip import MotionClip
from ghost_jax.robots.spec import FREE_JOINT_QPOS, RobotSpec


def wxyz_to_rotation(quat_wxyz: np.ndarray) -> Rotation:
    """scipy Rotation from (..., 4) wxyz quaternions."""
    return Rotation.from_quat(np.asarray(quat_wxyz)[..., [1, 2, 3, 0]])


def rotation_to_wxyz(rot: Rotation) -> np.ndarray:
    """(..., 4) wxyz quaternions with w >= 0 (one sign per rotation).

    Consecutive frames of a turn through 180° may then change sign; every consumer is sign-free
    (``math.slerp`` takes the short path, rewards and observations use rotation matrices, yaw,
    or the angle from ``|w|``)."""
    q = rot.as_quat()[..., [3, 0, 1, 2]]
    return np.where(q[..., :1] < 0, -q, q)


def resample(clip: MotionClip, fps: float) -> MotionClip:
    """Resample a clip to ``fps``: linear for positions and joint angles, slerp for the root.

    The new time grid is ``0, 1/fps, ...`` up to the clip's last frame (inclusive when it lands
    on it), so no frame beyond the recorded motion is invented.
    """
    if np.isclose(clip.fps, fps):
        return clip
    t_src = np.arange(clip.num_frames) / clip.fps
    n_out = int(np.floor(clip.duration * fps + 1e-9)) + 1
    t_out = np.arange(n_out) / fps
    root_pos = _lerp_rows(t_src, clip.root_pos, t_out)
    joint_pos = _lerp_rows(t_src, clip.joint_pos, t_out)
    root_quat = rotation_to_wxyz(Slerp(t_src, wxyz_to_rotation(clip.root_quat))(t_out))
    return dataclasses.replace(
        clip, fps=float(fps), root_pos=root_pos, root_quat=root_quat, joint_pos=joint_pos
    )


def _lerp_rows(t_src: np.ndarray, values: np.ndarray, t_out: np.ndarray) -> np.ndarray:
    """Linear interpolation of each column of (T, D) ``values`` at times ``t_out``."""
    idx = np.clip(np.searchsorted(t_src, t_out, side="right") - 1, 0, len(t_src) - 2)
    w = ((t_out - t_src[idx]) / (t_src[idx + 1] - t_src[idx]))[:, None]
    return (1.0 - w) * values[idx] + w * values[idx + 1]


def finite_difference(x: np.ndarray, dt: float) -> np.ndarray:
    """(T, ...) time derivative: central differences inside, one-sided at both ends."""
    return np.gradient(x, dt, axis=0)


def jerk_norm(x: np.ndarray, fps: float) -> np.ndarray:
    """(T − 3, ...) ‖Δ³x‖·fps³ of samples x (T, ..., D) at ``fps``, the norm over the last
    axis: entry i spans frames i .. i + 3 (joint angles (T, J): rad/s³; positions (T, K, 3):
    m/s³ per body)."""
    x = np.asarray(x, np.float64)
    return np.linalg.norm(np.diff(x, n=3, axis=0), axis=-1) * fps**3


def angular_velocity(quat_wxyz: np.ndarray, dt: float) -> np.ndarray:
    """World-frame angular velocity (T, ..., 3) of a (T, ..., 4) wxyz quaternion sequence.

    Uses the rotation vector of ``q_{t+1} q_t^{-1}`` over one frame (central differences inside:
    half of the two-frame rotation), which is exact for constant-rate rotation.
    """
    rot = wxyz_to_rotation(quat_wxyz)
    t = quat_wxyz.shape[0]
    if t < 2:
        return np.zeros((*quat_wxyz.shape[:-1], 3))
    fwd = (rot[1:] * rot[:-1].inv()).as_rotvec() / dt  # (T-1, ..., 3) between t and t+1
    omega = np.empty((*quat_wxyz.shape[:-1], 3))
    omega[0] = fwd[0]
    omega[-1] = fwd[-1]
    if t > 2:
        omega[1:-1] = (rot[2:] * rot[:-2].inv()).as_rotvec() / (2.0 * dt)
    return omega


@dataclasses.dataclass(frozen=True)
class ClipKinematics:
    """Per-frame kinematics of one clip (T frames, B = all bodies but the world).

    Attributes:
      joint_vel: (T, J) rad/s.
      root_lin_vel: (T, 3) world frame, m/s.
      root_ang_vel: (T, 3) world frame, rad/s.
      body_pos: (T, B, 3) world, m.   body_quat: (T, B, 4) wxyz.
      body_lin_vel: (T, B, 3) world, m/s.   body_ang_vel: (T, B, 3) world, rad/s.
    """

    joint_vel: np.ndarray
    root_lin_vel: np.ndarray
    root_ang_vel: np.ndarray
    body_pos: np.ndarray
    body_quat: np.ndarray
    body_lin_vel: np.ndarray
    body_ang_vel: np.ndarray


def forward_kinematics(
    spec: RobotSpec, qpos: np.ndarray, model: mujoco.MjModel | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Body poses of every frame with MuJoCo's own kinematics.

    Args:
      qpos: (T, nq) full qpos rows.
    Returns:
      body_pos (T, B, 3) and body_quat (T, B, 4, wxyz) of all bodies but the world.
    """
    model = model if model is not None else spec.mj_model()
    data = mujoco.MjData(model)
    t = qpos.shape[0]
    pos = np.empty((t, model.nbody - 1, 3))
    quat = np.empty((t, model.nbody - 1, 4))
    for i in range(t):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        pos[i] = data.xpos[1:]
        quat[i] = data.xquat[1:]
    return pos, quat


def clip_kinematics(
    spec: RobotSpec, clip: MotionClip, model: mujoco.MjModel | None = None
) -> ClipKinematics:
    """Velocities by finite differences and body kinematics by FK for one clip."""
    dt = 1.0 / clip.fps
    qpos = clip.qpos()
    if qpos.shape[1] != FREE_JOINT_QPOS + spec.num_joints:
        raise ValueError(f"{clip.source}: {qpos.shape[1]} qpos columns, robot has "
                         f"{FREE_JOINT_QPOS + spec.num_joints}")
    body_pos, body_quat = forward_kinematics(spec, qpos, model)
    return ClipKinematics(
        joint_vel=finite_difference(clip.joint_pos, dt),
        root_lin_vel=finite_difference(clip.root_pos, dt),
        root_ang_vel=angular_velocity(clip.root_quat, dt),
        body_pos=body_pos,
        body_quat=body_quat,
        body_lin_vel=finite_difference(body_pos, dt),
        body_ang_vel=angular_velocity(body_quat, dt),
    )
