"""Skill frames from motion data (a hand-built spinning clip) and from the robot, expert
transition sampling, and the running normaliser against NumPy."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ghost_jax import math as gmath
from ghost_jax.envs.physics import RobotKinematics
from ghost_jax.motion.clip import MotionClip
from ghost_jax.motion.kinematics import rotation_to_wxyz
from ghost_jax.motion.library import build_library, frame_at
from ghost_jax.robots import load_robot
from ghost_jax.skills.features import (
    expert_transitions,
    init_norm,
    motion_skill_frame,
    normalize_features,
    robot_skill_frame,
    skill_frame_size,
    update_norm,
)

DT = 0.02


@pytest.fixture(scope="module")
def spin():
    """G1 turning about z at 1.5 rad/s, moving at 0.6 m/s along world x, knee opening 0.2/s."""
    spec = load_robot("g1")
    fps, seconds = 50.0, 1.0
    t = np.arange(int(seconds * fps) + 1) / fps
    quat = rotation_to_wxyz(Rotation.from_rotvec(np.outer(1.5 * t, [0, 0, 1])))
    pos = np.stack([0.6 * t, np.zeros_like(t), np.full_like(t, 0.75)], axis=1)
    joints = np.tile(spec.default_joint_pos, (len(t), 1))
    joints[:, 3] += 0.2 * t
    lib = build_library([MotionClip("spin", "test", fps, pos, quat, joints)], spec, fps)
    return spec, lib, jnp.asarray(spec.default_joint_pos, jnp.float32)


def test_expert_transitions__hand_values_of_the_spin(spin):
    spec, lib, q0 = spin
    j = spec.num_joints
    size = skill_frame_size(j)
    x = jax.jit(expert_transitions, static_argnums=(2, 3))(lib, jax.random.PRNGKey(0), 64,
                                                           DT, q0)
    assert x.shape == (64, 2 * size)
    s, s_next = np.asarray(x[:, :size]), np.asarray(x[:, size:])
    for frame in (s, s_next):
        np.testing.assert_allclose(frame[:, 0], 0.75, atol=1e-5)  # height
        np.testing.assert_allclose(frame[:, 1:4], np.tile([0, 0, -1.0], (64, 1)), atol=1e-5)
        np.testing.assert_allclose(np.linalg.norm(frame[:, 4:7], axis=-1), 0.6, atol=1e-4)
        np.testing.assert_allclose(frame[:, 6], 0.0, atol=1e-5)  # no vertical velocity
        np.testing.assert_allclose(frame[:, 7:10], np.tile([0, 0, 1.5], (64, 1)), atol=1e-4)
        others = np.delete(frame[:, 10:10 + j], 3, axis=1)
        np.testing.assert_allclose(others, 0.0, atol=1e-5)
        np.testing.assert_allclose(frame[:, 10 + j + 3], 0.2, atol=1e-4)  # knee velocity
    # world x velocity seen from a frame turned by yaw: (0.6 cos ψ, −0.6 sin ψ); Δψ = 1.5·Δ
    yaw, yaw_next = (np.arctan2(-f[:, 5], f[:, 4]) for f in (s, s_next))
    np.testing.assert_allclose(np.angle(np.exp(1j * (yaw_next - yaw))), 1.5 * DT, atol=1e-4)
    np.testing.assert_allclose(s_next[:, 10 + 3] - s[:, 10 + 3], 0.2 * DT, atol=1e-5)


def test_robot_and_motion_frames_agree(spin):
    _, lib, q0 = spin
    f = jax.jit(frame_at)(lib, jnp.asarray(0), jnp.asarray(0.37))
    robot = RobotKinematics(
        root_pos=f.root_pos, root_quat=f.root_quat, root_lin_vel=f.root_lin_vel,
        root_ang_vel_local=gmath.inv_rotate(f.root_ang_vel, f.root_quat),
        joint_pos=f.joint_pos, joint_vel=f.joint_vel, body_pos=f.body_pos,
        body_quat=f.body_quat, body_lin_vel=f.body_lin_vel, body_ang_vel=f.body_ang_vel)
    np.testing.assert_allclose(jax.jit(robot_skill_frame)(robot, q0),
                               jax.jit(motion_skill_frame)(f, q0), atol=1e-6)


def test_running_norm__matches_numpy_over_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, (n, 4)).astype(np.float32) for n in (5, 17, 40)]
    norm = init_norm(4)
    np.testing.assert_allclose(normalize_features(norm, jnp.asarray(batches[0])),
                               np.clip(batches[0] / np.sqrt(1 + 1e-5), -5, 5), rtol=1e-6)
    update = jax.jit(update_norm)
    for b in batches:
        norm = update(norm, jnp.asarray(b))
    stacked = np.concatenate(batches)
    np.testing.assert_allclose(norm.mean, stacked.mean(0), rtol=1e-5)
    np.testing.assert_allclose(norm.var, stacked.var(0), rtol=1e-4)
    assert float(norm.count) == 62
    z = normalize_features(norm, jnp.asarray(stacked))
    np.testing.assert_allclose(np.mean(np.asarray(z), 0), 0.0, atol=1e-5)
