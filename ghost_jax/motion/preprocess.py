"""Looping clips for FLD training: wrap non-periodic clips, repeat short periodic ones.

The FLD report trains on windows of H + N - 1 frames (100 at 50 Hz), longer than many clips,
and its latent dynamics assume quasi-periodic motion. It therefore

* wraps a **non-periodic** clip: its end is joined to its start and the result repeated at
  least 5 times (``wrap_clip``);
* repeats a **short periodic** clip (under 30 frames) at least 3 times (``repeat_clip``).

Both are ``loop_clip``, which concatenates ``repeats`` copies and makes every seam continuous:

* **Heading and ground position are continued**, not blended: each copy is turned about the
  vertical by the yaw that makes its first heading follow the previous copy's last heading,
  and moved so its first root position is the previous copy's last one plus one step of the
  clip's own displacement (the mean of its first and last frame-to-frame root step, in the
  heading frame). A walk keeps walking forward instead of jumping back to its start.
* **Everything else is cross-faded** over ``blend_frames`` (k) frames on each side of a seam:
  root height, root pitch and roll (ZYX Euler angles) and joint angles. The seam's mismatch
  δ = x_start - x_end - v (v: the expected step, the mean of the first and last step) is split:
  the k frames before the seam get +δ/2·s and the k after it -δ/2·s, with s a smoothstep from
  0 (k frames away) to 1 (at the seam). The step across the seam is then v, and within the
  blend each step changes by at most 1.5·|δ|/(2k).

δ is half the third difference across the seam, (x_{-2} - 3x_{-1} + 3x_0 - x_1)/2: for a
smooth periodic clip (last frame one step before its first) it is O(h³) in the phase step h, so
its copies keep their shape (within a few % of one frame's step at 25 frames per period) apart
from the yaw and position continuation.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.kinematics import rotation_to_wxyz, wxyz_to_rotation

WRAP_REPEATS = 5
SHORT_REPEATS = 3
SHORT_FRAMES = 30
BLEND_FRAMES = 10


@dataclasses.dataclass(frozen=True)
class PreprocessConfig:
    """How ``preprocess_clip`` loops a clip.

    Attributes:
      wrap_repeats: copies of a non-periodic clip (the report: at least 5).
      short_repeats: copies of a short periodic clip (the report: at least 3).
      short_frames: a periodic clip with fewer frames than this is repeated.
      blend_frames: k, frames on each side of a seam that are cross-faded.
    """

    wrap_repeats: int = WRAP_REPEATS
    short_repeats: int = SHORT_REPEATS
    short_frames: int = SHORT_FRAMES
    blend_frames: int = BLEND_FRAMES


def _channels(clip: MotionClip) -> dict[str, np.ndarray]:
    """xy (T, 2), yaw (T,) unwrapped, blended (T, 3 + J): height, pitch, roll, joints."""
    ypr = wxyz_to_rotation(clip.root_quat).as_euler("ZYX")  # (T, 3) yaw, pitch, roll
    tilt = np.unwrap(ypr[:, 1:], axis=0)
    blended = np.concatenate([clip.root_pos[:, 2:3], tilt, clip.joint_pos], axis=1)
    return {"xy": clip.root_pos[:, :2].copy(), "yaw": np.unwrap(ypr[:, 0]), "blended": blended}


def _rot2(angle: float | np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _mean_step(x: np.ndarray) -> np.ndarray:
    """The expected step across a seam: mean of the first and the last frame-to-frame step."""
    return 0.5 * ((x[1] - x[0]) + (x[-1] - x[-2]))


def _smoothstep(k: int) -> np.ndarray:
    """(k,) weights rising from near 0 (k frames from the seam) to 1 (at the seam)."""
    u = np.arange(1, k + 1) / k
    return u * u * (3.0 - 2.0 * u)


def loop_clip(clip: MotionClip, repeats: int, blend_frames: int = BLEND_FRAMES) -> MotionClip:
    """``repeats`` copies of ``clip`` joined end to start with continuous seams.

    Args:
      clip: T >= 3 frames.
      repeats: copies (>= 1; 1 returns the clip).
      blend_frames: k, cross-faded frames on each side of a seam (clamped to T // 2).

    Returns:
      A clip of ``repeats * T`` frames at the same fps (see the module docstring).
    """
    if repeats < 1:
        raise MotionFormatError(f"{clip.source}: repeats must be >= 1, got {repeats}")
    if blend_frames < 0:
        raise MotionFormatError(f"{clip.source}: blend_frames must be >= 0, got {blend_frames}")
    t = clip.num_frames
    if t < 3:
        raise MotionFormatError(f"{clip.source}: {t} frame(s); looping needs at least 3")
    if repeats == 1:
        return clip
    ch = _channels(clip)
    yaw, xy = ch["yaw"], ch["xy"]
    dyaw = _mean_step(yaw)
    # the expected ground step in the heading frame (mean of the first and last step)
    step_local = 0.5 * (_rot2(-yaw[0]) @ (xy[1] - xy[0]) + _rot2(-yaw[-1]) @ (xy[-1] - xy[-2]))
    yaws, xys = [yaw], [xy]
    for _ in range(1, repeats):
        prev_yaw, prev_xy = yaws[-1], xys[-1]
        turn = prev_yaw[-1] + dyaw - yaw[0]
        start = prev_xy[-1] + _rot2(prev_yaw[-1] + dyaw) @ step_local
        yaws.append(yaw + turn)
        xys.append(start + (xy - xy[0]) @ _rot2(turn).T)
    blended = np.tile(ch["blended"], (repeats, 1))
    k = min(blend_frames, t // 2)
    if k > 0:
        base = ch["blended"]
        half = 0.5 * (base[0] - base[-1] - _mean_step(base))  # δ/2, the same at every seam
        s = _smoothstep(k)[:, None]
        for seam in range(t, repeats * t, t):
            blended[seam - k : seam] += half * s
            blended[seam : seam + k] -= half * s[::-1]
    yaw_all = np.concatenate(yaws)
    quat = rotation_to_wxyz(Rotation.from_euler(
        "ZYX", np.stack([yaw_all, blended[:, 1], blended[:, 2]], axis=-1)))
    root_pos = np.concatenate([np.concatenate(xys), blended[:, :1]], axis=1)
    return dataclasses.replace(clip, root_pos=root_pos, root_quat=quat, joint_pos=blended[:, 3:])


def wrap_clip(clip: MotionClip, repeats: int = WRAP_REPEATS,
              blend_frames: int = BLEND_FRAMES) -> MotionClip:
    """A non-periodic clip with its end joined to its start, ``repeats`` (>= 5) times."""
    if repeats < WRAP_REPEATS:
        raise MotionFormatError(
            f"{clip.source}: a wrapped clip is repeated at least {WRAP_REPEATS} times, "
            f"got {repeats}")
    return loop_clip(clip, repeats, blend_frames)


def repeat_clip(clip: MotionClip, repeats: int = SHORT_REPEATS,
                blend_frames: int = BLEND_FRAMES) -> MotionClip:
    """A short periodic clip repeated ``repeats`` (>= 3) times."""
    if repeats < SHORT_REPEATS:
        raise MotionFormatError(
            f"{clip.source}: a short periodic clip is repeated at least {SHORT_REPEATS} "
            f"times, got {repeats}")
    return loop_clip(clip, repeats, blend_frames)


def preprocess_clip(clip: MotionClip, periodic: bool,
                    cfg: PreprocessConfig | None = None) -> MotionClip:
    """The report's rule: wrap a non-periodic clip; repeat a periodic one only when short.

    A periodic clip of at least ``cfg.short_frames`` frames is returned as it is.
    """
    cfg = PreprocessConfig() if cfg is None else cfg
    if not periodic:
        return wrap_clip(clip, cfg.wrap_repeats, cfg.blend_frames)
    if clip.num_frames < cfg.short_frames:
        return repeat_clip(clip, cfg.short_repeats, cfg.blend_frames)
    return clip
