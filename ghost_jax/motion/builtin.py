"""The built-in motion set: short, physically easy G1 clips generated in code.

The main job and the tests need no external files: each clip is a smooth joint-space
trajectory around the default pose, and the root is placed by forward kinematics so that the
stance foot stays planted (fixed in x, y) and the lowest sole touches the floor (z = 0).
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from ghost_jax.motion.clip import MotionClip
from ghost_jax.robots.spec import RobotSpec

BUILTIN_FPS = 50.0
# joint name -> angle offset (rad) from the default pose, as a function of time t (s) of a clip.
Pose = dict[str, float]


def _bump(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Smooth 0 -> 1 -> 0 over [t0, t1] (raised cosine), 0 elsewhere."""
    x = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(2.0 * np.pi * x)


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Smooth 0 -> 1 over [t0, t1]."""
    x = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _stand(t: np.ndarray) -> dict[str, np.ndarray]:
    breathe = 0.03 * np.sin(2 * np.pi * 0.25 * t)
    return {"waist_pitch_joint": breathe}


def _raise_arms(t: np.ndarray) -> dict[str, np.ndarray]:
    up = _bump(t, 0.5, 4.5)
    return {
        "left_shoulder_pitch_joint": -1.6 * up,
        "right_shoulder_pitch_joint": -1.6 * up,
        "left_elbow_joint": -0.5 * up,
        "right_elbow_joint": -0.5 * up,
    }


def _wave_right(t: np.ndarray) -> dict[str, np.ndarray]:
    lift = _ramp(t, 0.3, 1.3) * (1.0 - _ramp(t, 4.2, 5.2))
    wave = np.sin(2 * np.pi * 1.0 * (t - 1.3)) * _ramp(t, 1.3, 1.8) * (1.0 - _ramp(t, 3.7, 4.2))
    return {
        "right_shoulder_roll_joint": -1.2 * lift,
        "right_shoulder_pitch_joint": -0.4 * lift,
        "right_elbow_joint": 0.4 * lift + 0.35 * wave,
        "right_shoulder_yaw_joint": 0.3 * wave,
    }


def _squat(t: np.ndarray) -> dict[str, np.ndarray]:
    down = _bump(t, 0.5, 3.5) + _bump(t, 3.5, 6.5)
    hip, knee = -0.45 * down, 0.9 * down
    out = {}
    for side in ("left", "right"):
        out[f"{side}_hip_pitch_joint"] = hip
        out[f"{side}_knee_joint"] = knee
        out[f"{side}_ankle_pitch_joint"] = -(hip + knee)  # keeps the sole flat
    out["waist_pitch_joint"] = 0.25 * down  # lean forward to keep the CoM over the feet
    out["left_shoulder_pitch_joint"] = -0.5 * down
    out["right_shoulder_pitch_joint"] = -0.5 * down
    return out


def _step_in_place(t: np.ndarray) -> dict[str, np.ndarray]:
    """Weight shift by hip/ankle roll, then lift the unloaded foot; 4 steps at 0.5 Hz."""
    period = 2.0
    phase = np.clip(t - 0.5, 0.0, None) % period
    active = (t > 0.5) & (t < 0.5 + 4 * period)
    shift = np.where(active, np.sin(2 * np.pi * phase / period), 0.0)  # >0: weight on left
    lift_left = np.where(active, _bump(phase, period * 0.55, period * 0.95), 0.0)
    lift_right = np.where(active, _bump(phase, period * 0.05, period * 0.45), 0.0)
    out: dict[str, np.ndarray] = {}
    roll = -0.07 * shift  # negative roll moves the pelvis toward +y (over the left foot)
    for side, lift in (("left", lift_left), ("right", lift_right)):
        hip, knee = -0.35 * lift, 0.7 * lift
        out[f"{side}_hip_pitch_joint"] = hip
        out[f"{side}_knee_joint"] = knee
        out[f"{side}_ankle_pitch_joint"] = -(hip + knee)
        out[f"{side}_hip_roll_joint"] = roll
        out[f"{side}_ankle_roll_joint"] = -roll
    out["_stance_left"] = np.clip(0.5 + 1.5 * shift, 0.0, 1.0)  # left foot's share of the stance
    return out


def _twist(t: np.ndarray) -> dict[str, np.ndarray]:
    turn = np.sin(2 * np.pi * 0.25 * (t - 0.5)) * _ramp(t, 0.5, 1.0) * (1.0 - _ramp(t, 4.5, 5.0))
    return {
        "waist_yaw_joint": 0.6 * turn,
        "left_shoulder_roll_joint": 0.2 * np.abs(turn),
        "right_shoulder_roll_joint": -0.2 * np.abs(turn),
    }


# name -> (duration s, generator, text label)
BUILTIN_CLIPS: dict[str, tuple[float, Callable[[np.ndarray], dict[str, np.ndarray]], str]] = {
    "stand": (3.0, _stand, "stand still and breathe"),
    "raise_arms": (5.0, _raise_arms, "raise both arms forward and lower them"),
    "wave_right": (5.5, _wave_right, "wave the right hand"),
    "squat": (7.0, _squat, "squat down and stand up twice"),
    "step_in_place": (9.0, _step_in_place, "step in place"),
    "twist": (5.5, _twist, "turn the upper body left and right"),
}


def make_builtin_clip(spec: RobotSpec, name: str, fps: float = BUILTIN_FPS) -> MotionClip:
    """Generate one built-in clip (see ``BUILTIN_CLIPS``) for ``spec``'s robot."""
    if name not in BUILTIN_CLIPS:
        raise KeyError(f"no built-in clip '{name}'; choose from {sorted(BUILTIN_CLIPS)}")
    duration, generator, text = BUILTIN_CLIPS[name]
    t = np.arange(round(duration * fps) + 1) / fps
    offsets = generator(t)
    stance_left = offsets.pop("_stance_left", np.full_like(t, 0.5))
    joint_pos = np.tile(spec.default_joint_pos, (len(t), 1))
    for joint, value in offsets.items():
        joint_pos[:, spec.joint_index([joint])[0]] += value
    lo, hi = spec.joint_range[:, 0], spec.joint_range[:, 1]
    joint_pos = np.clip(joint_pos, lo + 1e-3, hi - 1e-3)
    root_pos = _planted_root(spec, joint_pos, stance_left)
    root_quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    return MotionClip(
        name=name,
        source="builtin",
        fps=fps,
        root_pos=root_pos,
        root_quat=root_quat,
        joint_pos=joint_pos,
        text=text,
    )


def _planted_root(spec: RobotSpec, joint_pos: np.ndarray, stance_left: np.ndarray) -> np.ndarray:
    """(T, 3) root positions keeping the weighted stance foot fixed in x, y and soles at z >= 0.

    With the root at the origin (identity orientation), FK gives each foot-sole site's offset;
    the root is then moved by minus the stance-weighted offset (x, y) and by minus the lowest
    sole height (z), so the supporting foot neither slides nor leaves the floor.
    """
    model = spec.mj_model()
    data = mujoco.MjData(model)
    feet = np.empty((len(joint_pos), 2, 3))
    for i, q in enumerate(joint_pos):
        data.qpos[:] = 0.0
        data.qpos[3] = 1.0
        data.qpos[spec.qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        feet[i] = data.site_xpos[spec.feet_site_ids]
    w = stance_left[:, None]
    drift = feet[:, :, :2] - feet[:1, :, :2]  # (T, 2, 2) each foot's motion relative to the root
    root = np.empty((len(joint_pos), 3))
    root[:, :2] = -(w * drift[:, 0] + (1.0 - w) * drift[:, 1])
    root[:, 2] = -feet[:, :, 2].min(axis=1)
    return root


def builtin_clips(spec: RobotSpec, fps: float = BUILTIN_FPS) -> list[MotionClip]:
    """Every built-in clip, in ``BUILTIN_CLIPS`` order."""
    return [make_builtin_clip(spec, name, fps) for name in BUILTIN_CLIPS]
