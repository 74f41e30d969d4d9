"""Motion library: resampling, velocities, FK (against the publisher's), jittable sampling."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ghost_jax.motion.builtin import BUILTIN_CLIPS, builtin_clips, make_builtin_clip
from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.kinematics import (
    angular_velocity,
    clip_kinematics,
    resample,
    rotation_to_wxyz,
    wxyz_to_rotation,
)
from ghost_jax.motion.library import build_library, frame_at, sample, unique_names
from ghost_jax.robots import load_robot


@pytest.fixture(scope="module")
def spec():
    return load_robot("g1")


@pytest.fixture(scope="module")
def lib(spec):
    return build_library(builtin_clips(spec), spec)


def _spin_clip(spec, fps=60.0, seconds=1.0, rate=1.5) -> MotionClip:
    """Root turning about z at ``rate`` rad/s and moving at 0.6 m/s along x."""
    t = np.arange(int(seconds * fps) + 1) / fps
    quat = rotation_to_wxyz(Rotation.from_rotvec(np.outer(rate * t, [0, 0, 1])))
    pos = np.stack([0.6 * t, np.zeros_like(t), np.full_like(t, 0.75)], axis=1)
    joints = np.tile(spec.default_joint_pos, (len(t), 1))
    joints[:, 3] += 0.2 * t  # left knee opens linearly
    return MotionClip("spin", "test", fps, pos, quat, joints)


def test_resample_is_linear_and_slerps(spec):
    clip = _spin_clip(spec)
    out = resample(clip, 50.0)
    assert out.fps == 50.0 and out.num_frames == 51
    t = np.arange(51) / 50.0
    np.testing.assert_allclose(out.root_pos[:, 0], 0.6 * t, atol=1e-12)
    np.testing.assert_allclose(out.joint_pos[:, 3] - spec.default_joint_pos[3], 0.2 * t,
                               atol=1e-12)
    yaw = wxyz_to_rotation(out.root_quat).as_rotvec()[:, 2]
    np.testing.assert_allclose(yaw, 1.5 * t, atol=1e-9)


def test_angular_velocity_of_constant_spin(spec):
    clip = _spin_clip(spec)
    omega = angular_velocity(clip.root_quat, 1.0 / clip.fps)
    np.testing.assert_allclose(omega, np.tile([0, 0, 1.5], (clip.num_frames, 1)), atol=1e-9)
    kin = clip_kinematics(spec, clip)
    np.testing.assert_allclose(kin.root_lin_vel[:, 0], 0.6, atol=1e-9)
    np.testing.assert_allclose(kin.joint_vel[:, 3], 0.2, atol=1e-9)


def test_library_layout(lib):
    assert lib.num_clips == len(BUILTIN_CLIPS)
    assert int(lib.clip_length.sum()) == lib.num_frames
    np.testing.assert_array_equal(np.asarray(lib.clip_start[1:]),
                                  np.cumsum(np.asarray(lib.clip_length))[:-1])
    assert lib.frames.body_pos.shape == (lib.num_frames, len(lib.tracked_bodies), 3)


def test_frame_at_interpolates_between_frames(lib):
    clip, i = 3, 40
    start = int(lib.clip_start[clip])
    f = jax.jit(frame_at)(lib, jnp.int32(clip), jnp.float32((i + 0.25) / lib.fps))
    a, b = lib.frames.joint_pos[start + i], lib.frames.joint_pos[start + i + 1]
    np.testing.assert_allclose(f.joint_pos, 0.75 * a + 0.25 * b, atol=1e-5)
    np.testing.assert_allclose(jnp.linalg.norm(f.body_quat, axis=-1), 1.0, atol=1e-5)
    # Past the end the last frame holds.
    last = jax.jit(frame_at)(lib, jnp.int32(clip), jnp.float32(1e3))
    end = start + int(lib.clip_length[clip]) - 1
    np.testing.assert_allclose(last.root_pos, lib.frames.root_pos[end])



def test_past_the_end_the_last_pose_is_at_rest(spec):
    """A clip that ends moving (a steady spin): its last frame keeps its velocities, the pose
    held past the end has none."""
    spin = build_library([_spin_clip(spec)], spec)
    duration = spin.clip_duration(jnp.int32(0))
    at_end = jax.jit(frame_at)(spin, jnp.int32(0), duration)
    np.testing.assert_allclose(at_end.root_ang_vel[2], 1.5, rtol=1e-3)
    held = jax.jit(frame_at)(spin, jnp.int32(0), duration + 0.1)
    np.testing.assert_allclose(held.root_quat, at_end.root_quat, atol=1e-6)
    for name in ("root_lin_vel", "root_ang_vel", "joint_vel", "body_lin_vel", "body_ang_vel"):
        np.testing.assert_array_equal(getattr(held, name), 0.0)


def test_sample_stays_inside_clips(lib):
    keys = jax.random.split(jax.random.PRNGKey(0), 512)
    clips, times = jax.jit(jax.vmap(sample, in_axes=(None, 0)))(lib, keys)
    assert set(np.unique(np.asarray(clips))) == set(range(lib.num_clips))
    assert bool(jnp.all((times >= 0) & (times <= lib.clip_duration(clips))))


def test_wrong_joint_count_is_refused(spec):
    clip = make_builtin_clip(spec, "stand")
    bad = MotionClip("bad", "bad.csv", clip.fps, clip.root_pos, clip.root_quat,
                     clip.joint_pos[:, :23])
    with pytest.raises(MotionFormatError, match="23 joints"):
        build_library([bad], spec)


@pytest.mark.parametrize("name", sorted(BUILTIN_CLIPS))
def test_builtin_clips_are_feasible(spec, name):
    clip = make_builtin_clip(spec, name)
    lo, hi = spec.joint_range[:, 0], spec.joint_range[:, 1]
    assert np.all(clip.joint_pos >= lo) and np.all(clip.joint_pos <= hi)
    assert clip.text
    kin = clip_kinematics(spec, clip)
    feet = [spec.body_names.index(b) for b in ("left_ankle_roll_link", "right_ankle_roll_link")]
    # Feet never sink (ankle origins; the roll tilts them by well under 0.1 mm) and one foot
    # is always (nearly) on the floor.
    sole = kin.body_pos[:, feet, 2] - kin.body_pos[0, feet, 2]
    assert sole.min() > -1e-4 and np.all(sole.min(axis=1) < 5e-3)
    # The foot that carries the weight does not slide more than 1 cm.
    planted = np.argmin(sole, axis=1)
    xy = kin.body_pos[np.arange(len(planted)), np.asarray(feet)[planted], :2]
    first = kin.body_pos[0, feet, :2]
    assert np.max(np.linalg.norm(xy - first[planted], axis=1)) < 0.01


def test_fk_matches_publisher(spec, shared_data_dir):
    """Our FK against g1_moves' own (fk_reference npz) on the same joint trajectories."""
    from ghost_jax.motion.formats import load_motion

    for name, folder in (("B_HandsUp", "bonus"), ("M_ShortMove16", "karate")):
        ref = np.load(shared_data_dir / "g1_moves" / "fk_reference" / f"{name}.npz")
        clip = load_motion(shared_data_dir / "g1_moves" / folder / f"{name}.csv.gz", spec, fps=60)
        kin = clip_kinematics(spec, clip)
        n = ref["body_pos_w"].shape[0]  # the npz holds one frame fewer than the CSV
        assert ref["body_pos_w"].shape[1] == len(spec.body_names)
        np.testing.assert_allclose(kin.body_pos[:n], ref["body_pos_w"], atol=1e-3)
        dot = np.abs(np.sum(kin.body_quat[:n] * ref["body_quat_w"], axis=-1))
        np.testing.assert_allclose(dot, 1.0, atol=1e-5)
        # Velocities: both are finite differences; compare inside the clip, robustly.
        inner = slice(1, n - 1)
        dv = np.linalg.norm(kin.body_lin_vel[inner] - ref["body_lin_vel_w"][inner], axis=-1)
        assert np.median(dv) < 2e-3
        dq = np.abs(kin.joint_vel[inner] - ref["joint_vel"][inner])
        assert np.median(dq) < 1e-3


def test_repeated_clip_names_are_made_unique(spec):
    """A clip listed twice keeps two rows in per-clip results, keyed by name."""
    clips = [make_builtin_clip(spec, n) for n in ("stand", "squat", "stand", "stand")]
    lib = build_library(clips, spec)
    assert lib.clip_names == ("stand", "squat", "stand#2", "stand#3")
    assert unique_names(("a", "a#2", "a")) == ("a", "a#2", "a#3")
