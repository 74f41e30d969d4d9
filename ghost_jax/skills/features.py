"""The skill frame s the discriminator and encoder see, from the robot or from motion data.

LaCoLoco's per-frame features (2 frames (s_t, s_{t+1}) make one transition x):

    s = [root height (1), gravity in the root frame (3), root linear velocity in the root
         frame (3), root angular velocity in the root frame (3), joint_pos − q0 (J),
         joint_vel (J)]                                            S = 10 + 2J

The same function reads the simulated robot (``RobotKinematics``) and the reference
(``MotionFrame``), so expert and agent transitions share one definition. ``expert_transitions``
samples (s_t, s_{t+Δ}) pairs from a motion library; ``RunningNorm`` and ``normalize_features``
normalise them (the discriminator and encoder inputs are normalised in ASE; statistics are
updated from agent and expert batches alike).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from ghost_jax import math as gmath
from ghost_jax.envs.physics import RobotKinematics
from ghost_jax.motion.library import MotionFrame, MotionLibrary, frame_at, sample


def skill_frame_size(num_joints: int) -> int:
    """S = 10 + 2J."""
    return 10 + 2 * num_joints


def skill_frame(root_pos: jax.Array, root_quat: jax.Array, root_lin_vel: jax.Array,
                root_ang_vel_local: jax.Array, joint_pos: jax.Array, joint_vel: jax.Array,
                default_joint_pos: jax.Array) -> jax.Array:
    """s (..., S) from world-frame root position (..., 3), wxyz quaternion (..., 4), world
    linear velocity (..., 3), root-frame angular velocity (..., 3) and joints (..., J)."""
    return jnp.concatenate([
        root_pos[..., 2:3],
        gmath.gravity_in_frame(root_quat),
        gmath.inv_rotate(root_lin_vel, root_quat),
        root_ang_vel_local,
        joint_pos - default_joint_pos,
        joint_vel,
    ], axis=-1)


def robot_skill_frame(robot: RobotKinematics, default_joint_pos: jax.Array) -> jax.Array:
    """s (S,) of the simulated robot."""
    return skill_frame(robot.root_pos, robot.root_quat, robot.root_lin_vel,
                       robot.root_ang_vel_local, robot.joint_pos, robot.joint_vel,
                       default_joint_pos)


def motion_skill_frame(frame: MotionFrame, default_joint_pos: jax.Array) -> jax.Array:
    """s (..., S) of a reference frame (its root angular velocity is world frame)."""
    ang_local = gmath.inv_rotate(frame.root_ang_vel, frame.root_quat)
    return skill_frame(frame.root_pos, frame.root_quat, frame.root_lin_vel, ang_local,
                       frame.joint_pos, frame.joint_vel, default_joint_pos)


def expert_transitions(lib: MotionLibrary, key: jax.Array, num: int, control_dt: float,
                       default_joint_pos: jax.Array) -> jax.Array:
    """``num`` expert transitions x = (s_t, s_{t+Δ}) (num, 2S), Δ = ``control_dt``.

    Clips are drawn uniformly and t uniformly in [0, duration − Δ] (both frames inside the
    clip, so no held-at-rest frame past the end enters the expert data).
    """
    clip, t = jax.vmap(lambda k: sample(lib, k))(jax.random.split(key, num))
    t = jnp.minimum(t, jnp.maximum(lib.clip_duration(clip) - control_dt, 0.0))
    now = motion_skill_frame(frame_at(lib, clip, t), default_joint_pos)
    nxt = motion_skill_frame(frame_at(lib, clip, t + control_dt), default_joint_pos)
    return jnp.concatenate([now, nxt], axis=-1)


@struct.dataclass
class RunningNorm:
    """Running mean / variance of features (Chan et al.'s parallel update)."""

    mean: jax.Array  # (X,)
    var: jax.Array  # (X,) population variance
    count: jax.Array  # () float32 samples seen


def init_norm(width: int) -> RunningNorm:
    """No samples yet: mean 0, variance 1 (so ``normalize_features`` is the identity)."""
    return RunningNorm(jnp.zeros((width,)), jnp.ones((width,)), jnp.zeros(()))


def update_norm(norm: RunningNorm, x: jax.Array) -> RunningNorm:
    """Fold a batch x (B, X) into the statistics."""
    n = jnp.asarray(x.shape[0], jnp.float32)
    batch_mean = jnp.mean(x, axis=0)
    batch_var = jnp.var(x, axis=0)
    total = norm.count + n
    delta = batch_mean - norm.mean
    mean = norm.mean + delta * n / total
    m2 = norm.var * norm.count + batch_var * n + delta**2 * norm.count * n / total
    return RunningNorm(mean, m2 / total, total)


def normalize_features(norm: RunningNorm, x: jax.Array, clip: float = 5.0, eps: float = 1e-5
                       ) -> jax.Array:
    """``clip((x − mean)/√(var + eps), ±clip)`` for x (..., X)."""
    return jnp.clip((x - norm.mean) / jnp.sqrt(norm.var + eps), -clip, clip)
