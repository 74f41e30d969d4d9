"""Motion features of the text-motion evaluator: FK keypoints in the heading frame, per frame.

The evaluator sees a motion only through the robot's forward kinematics (never through any
generator's latents), so a real clip and a generated clip decoded to joint space are measured by
the same ruler. Per frame t of a clip resampled to the evaluator's frame rate, with the root's
yaw ψ_t and ``R_t = Rz(-ψ_t)`` (world → heading frame: root facing +x, z up):

  local_pos_k = R_t (p_k - [x_root, y_root, 0])   (K, 3) key bodies, root-relative in x, y,
                                                  height above the floor in z (m)
  local_vel_k = R_t v_k                           (K, 3) world velocities seen in the heading
                                                  frame (m/s)
  root_vel    = R_t v_root                        (3,)
  yaw_rate    = dψ/dt                             (1,) rad/s (unwrapped)
  root_height = z_root                            (1,)

concatenated to ``F = 6 K + 5`` features. Velocities are finite differences (central inside,
one-sided at the ends) over the whole clip, before windows are cut. The features do not change
under a rotation about z or a horizontal translation of the whole motion.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.kinematics import (
    finite_difference,
    forward_kinematics,
    resample,
    wxyz_to_rotation,
)
from ghost_jax.robots.spec import FREE_JOINT_QPOS, RobotSpec


@dataclasses.dataclass(frozen=True)
class ClipBodies:
    """FK of one clip at the evaluator's frame rate (T frames, K key bodies).

    Attributes:
      fps: frame rate of every array.
      root_pos: (T, 3) world, m.   yaw: (T,) root heading, rad, unwrapped.
      body_pos: (T, K, 3) key-body positions, world, m.
      feet_pos: (T, 2, 3) left and right sole sites (``spec.feet_site_ids``), world, m.
    """

    fps: float
    root_pos: np.ndarray
    yaw: np.ndarray
    body_pos: np.ndarray
    feet_pos: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])


def heading_yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    """(T,) unwrapped yaw of (T, 4) wxyz root quaternions: the angle of the rotated x axis
    projected on the floor (well defined unless the root points straight up or down)."""
    x_axis = wxyz_to_rotation(quat_wxyz).apply(np.array([1.0, 0.0, 0.0]))
    return np.unwrap(np.arctan2(x_axis[:, 1], x_axis[:, 0]))


def _site_positions(model: mujoco.MjModel, body_pos: np.ndarray, body_quat: np.ndarray,
                    site_ids: np.ndarray) -> np.ndarray:
    """(T, S, 3) world positions of sites from the (T, B, ...) FK body poses (world excluded)."""
    bodies = model.site_bodyid[site_ids] - 1
    rot = wxyz_to_rotation(body_quat[:, bodies].reshape(-1, 4))
    offset = np.tile(model.site_pos[site_ids], (body_pos.shape[0], 1))
    return body_pos[:, bodies] + rot.apply(offset).reshape(body_pos.shape[0], len(site_ids), 3)


def clip_bodies(spec: RobotSpec, clip: MotionClip, fps: float,
                model: mujoco.MjModel | None = None) -> ClipBodies:
    """Resample ``clip`` to ``fps`` and run FK for the key bodies (``spec.tracked_bodies``) and
    the feet sites."""
    if clip.joint_pos.shape[1] != spec.num_joints:
        raise MotionFormatError(f"{clip.source}: {clip.joint_pos.shape[1]} joints, robot "
                                f"'{spec.name}' has {spec.num_joints}")
    for name, arr in (("root_pos", clip.root_pos), ("root_quat", clip.root_quat),
                      ("joint_pos", clip.joint_pos)):
        if not np.all(np.isfinite(arr)):
            raise MotionFormatError(f"{clip.source}: {name} holds NaN or inf")
    model = model if model is not None else spec.mj_model()
    clip_r = resample(clip, fps)
    qpos = clip_r.qpos()
    assert qpos.shape[1] == FREE_JOINT_QPOS + spec.num_joints
    body_pos, body_quat = forward_kinematics(spec, qpos, model)
    return ClipBodies(
        fps=float(fps),
        root_pos=clip_r.root_pos,
        yaw=heading_yaw(clip_r.root_quat),
        body_pos=body_pos[:, spec.tracked_body_ids - 1],
        feet_pos=_site_positions(model, body_pos, body_quat, spec.feet_site_ids),
    )


def frame_features(bodies: ClipBodies) -> np.ndarray:
    """(T, 6 K + 5) float32 per-frame features of the module docstring."""
    dt = 1.0 / bodies.fps
    cos, sin = np.cos(bodies.yaw), np.sin(bodies.yaw)
    # R_t = Rz(-ψ_t): rows (cos, sin, 0), (-sin, cos, 0), (0, 0, 1).
    rot = np.zeros((bodies.num_frames, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1] = cos, sin
    rot[:, 1, 0], rot[:, 1, 1] = -sin, cos
    rot[:, 2, 2] = 1.0
    offset = bodies.root_pos * np.array([1.0, 1.0, 0.0])
    local_pos = np.einsum("tij,tkj->tki", rot, bodies.body_pos - offset[:, None])
    local_vel = np.einsum("tij,tkj->tki", rot, finite_difference(bodies.body_pos, dt))
    root_vel = np.einsum("tij,tj->ti", rot, finite_difference(bodies.root_pos, dt))
    yaw_rate = finite_difference(bodies.yaw, dt) if bodies.num_frames > 1 else np.zeros(1)
    t = bodies.num_frames
    return np.concatenate([local_pos.reshape(t, -1), local_vel.reshape(t, -1), root_vel,
                           yaw_rate[:, None], bodies.root_pos[:, 2:3]], axis=1).astype(np.float32)


def num_features(spec: RobotSpec) -> int:
    """F = 6 K + 5 for ``spec``'s K key bodies."""
    return 6 * len(spec.tracked_bodies) + 5


def window_starts(num_frames: int, window: int, lo: int, hi: int, stride: int) -> np.ndarray:
    """Start frames of the windows of ``window`` frames inside frames ``[lo, hi]`` (inclusive)
    of a clip of ``num_frames``, every ``stride`` frames.

    When the range is shorter than a window, the one window centred on the range, shifted to lie
    inside the clip; none when the clip itself is shorter than a window.
    """
    if num_frames < window:
        return np.zeros(0, np.int64)
    lo, hi = max(lo, 0), min(hi, num_frames - 1)
    if hi - lo + 1 >= window:
        return np.arange(lo, hi - window + 2, stride, dtype=np.int64)
    start = (lo + hi + 1) // 2 - window // 2
    return np.array([min(max(start, 0), num_frames - window)], np.int64)


def center_window(features: np.ndarray, window: int, source: str) -> np.ndarray:
    """The (window, F) middle window of a (T, F) feature sequence (a generated clip's)."""
    t = features.shape[0]
    if t < window:
        raise MotionFormatError(f"{source}: {t} frames at the evaluator's frame rate, a window "
                                f"needs {window}")
    start = (t - window) // 2
    return features[start:start + window]
