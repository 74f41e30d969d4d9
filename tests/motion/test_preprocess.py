"""Wrap / repeat preprocessing: lengths, continuous seams, periodic clips kept."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.kinematics import rotation_to_wxyz, wxyz_to_rotation
from ghost_jax.motion.preprocess import (
    PreprocessConfig,
    loop_clip,
    preprocess_clip,
    repeat_clip,
    wrap_clip,
)

FPS = 50.0
J = 4


def _clip(t: int, periodic: bool, yaw_rate: float = 0.3, speed: float = 0.8) -> MotionClip:
    """A walk turning at ``yaw_rate`` rad/s; joints one sine period (periodic) or a sine plus a
    drift that ends far from where it starts (non-periodic)."""
    time = np.arange(t) / FPS
    period = t / FPS
    phase = 2 * np.pi * time / period
    joints = np.stack([0.5 * np.sin(phase + j) for j in range(J)], axis=1)
    if not periodic:
        joints = joints + np.linspace(0.0, 0.8, t)[:, None]
    yaw = yaw_rate * time
    vel = speed * np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(vel[:-1] / FPS, axis=0)])
    z = 0.78 + 0.02 * np.sin(phase)
    pitch = 0.05 * np.sin(phase)
    quat = rotation_to_wxyz(Rotation.from_euler("ZYX", np.stack([yaw, pitch, 0 * yaw], -1)))
    return MotionClip(name="walk", source="test", fps=FPS,
                      root_pos=np.concatenate([xy, z[:, None]], 1), root_quat=quat,
                      joint_pos=joints)


def _steps(x: np.ndarray) -> np.ndarray:
    return np.abs(np.diff(x, axis=0))


def test_wrap_length_and_seam_continuity():
    clip = _clip(60, periodic=False)
    k = 10
    out = wrap_clip(clip, repeats=5, blend_frames=k)
    assert out.num_frames == 5 * 60
    typical = _steps(clip.joint_pos).max(0)  # (J,)
    raw_jump = np.abs(clip.joint_pos[0] - clip.joint_pos[-1])
    assert np.all(raw_jump > 5 * typical)  # the unblended seam would jump
    delta = np.abs(clip.joint_pos[0] - clip.joint_pos[-1]
                   - 0.5 * (clip.joint_pos[1] - clip.joint_pos[0]
                            + clip.joint_pos[-1] - clip.joint_pos[-2]))
    bound = typical + 0.75 * delta / k + 1e-9  # smoothstep slope 1.5 on δ/2 over k frames
    steps = _steps(out.joint_pos)
    assert np.all(steps <= bound)
    for seam in (60, 120, 180, 240):
        assert np.all(steps[seam - 1] <= typical + 1e-9)  # the step across the seam itself
    # away from the seams, the copies are the clip
    np.testing.assert_allclose(out.joint_pos[60 + k : 120 - k], clip.joint_pos[k:-k])
    # k = 0: no blend, the seam jumps
    hard = loop_clip(clip, 5, blend_frames=0)
    np.testing.assert_allclose(np.abs(hard.joint_pos[60] - hard.joint_pos[59]), raw_jump)


def test_wrap_continues_root_position_and_heading():
    clip = _clip(60, periodic=False)
    out = wrap_clip(clip, repeats=5)
    step = np.linalg.norm(np.diff(out.root_pos[:, :2], axis=0), axis=1)
    np.testing.assert_allclose(step, 0.8 / FPS, rtol=1e-5)  # constant speed, seams too
    yaw = np.unwrap(wxyz_to_rotation(out.root_quat).as_euler("ZYX")[:, 0])
    np.testing.assert_allclose(np.diff(yaw), 0.3 / FPS, atol=1e-9)  # keeps turning
    z = clip.root_pos[:, 2]
    delta = abs(z[0] - z[-1] - 0.5 * (z[1] - z[0] + z[-1] - z[-2]))
    assert np.all(_steps(out.root_pos[:, 2]) <= _steps(z).max() + 0.75 * delta / 10 + 1e-12)


def test_repeat_of_periodic_clip_keeps_its_shape():
    clip = _clip(25, periodic=True)
    out = repeat_clip(clip, repeats=3)
    assert out.num_frames == 75
    long = _clip(75, periodic=True)  # the same motion, three periods at once
    phase3 = np.tile(clip.joint_pos, (3, 1))
    # δ of a smooth periodic clip is its third difference / 2: a few % of one frame's step
    step = _steps(clip.joint_pos).max()
    assert np.abs(out.joint_pos - phase3).max() < 0.02 * step
    assert np.abs(out.root_pos[:, 2] - np.tile(clip.root_pos[:, 2], 3)).max() < 0.02 * _steps(
        clip.root_pos[:, 2]).max()
    rot_err = (wxyz_to_rotation(out.root_quat) * wxyz_to_rotation(
        _turning(long.root_quat)).inv()).magnitude()
    assert rot_err.max() < 0.02 * 0.05 * 2 * np.pi / 25
    # the seam step is the mean of the first and last step: off by a fraction ω·dt of a step
    np.testing.assert_allclose(out.root_pos[:, :2], long.root_pos[:, :2], atol=2e-4)


def _turning(quat: np.ndarray) -> np.ndarray:
    """Orientations of the 75-frame walk with the 25-frame clip's pitch pattern (the long clip's
    pitch has a 75-frame period): yaw of ``quat`` and pitch of the short clip, tiled."""
    ypr = wxyz_to_rotation(quat).as_euler("ZYX")
    pitch = np.tile(0.05 * np.sin(2 * np.pi * np.arange(25) / 25), 3)
    return rotation_to_wxyz(Rotation.from_euler("ZYX", np.stack([ypr[:, 0], pitch, 0 * pitch],
                                                                -1)))


def test_preprocess_rules():
    cfg = PreprocessConfig()
    assert preprocess_clip(_clip(40, True), periodic=True, cfg=cfg).num_frames == 40  # kept
    assert preprocess_clip(_clip(20, True), periodic=True, cfg=cfg).num_frames == 60
    assert preprocess_clip(_clip(40, False), periodic=False, cfg=cfg).num_frames == 200


def test_bad_settings_raise():
    clip = _clip(20, True)
    with pytest.raises(MotionFormatError, match="at least 5"):
        wrap_clip(clip, repeats=4)
    with pytest.raises(MotionFormatError, match="at least 3"):
        repeat_clip(clip, repeats=2)
    with pytest.raises(MotionFormatError, match="at least 3"):
        loop_clip(MotionClip(name="x", source="s", fps=FPS,
                                            root_pos=np.zeros((2, 3)),
                                            root_quat=np.tile([1.0, 0, 0, 0], (2, 1)),
                                            joint_pos=np.zeros((2, J))), 3)
