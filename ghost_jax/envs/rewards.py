"""Tracking rewards (BeyondMimic/DeepMimic style) and terminations, pure functions of robot
and reference.

Every tracking term is ``weight * exp(-err / sigma**2)`` with ``err`` a mean squared error, so
each lies in ``[0, weight]``; penalties are ``weight * cost`` with negative weights. "Relative"
body targets are the reference bodies carried to the robot anchor's x, y and heading, keeping
the reference heights, so body-shape errors do not double-count anchor drift.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from ghost_jax import math as gmath
from ghost_jax.envs.config import RewardParams, TerminationParams
from ghost_jax.envs.physics import PhysicsIds, RobotKinematics
from ghost_jax.motion.library import MotionFrame

TRACKING_TERMS = (
    "anchor_pos", "anchor_ori", "body_pos", "body_ori", "body_lin_vel", "body_ang_vel",
    "joint_pos",
)
PENALTY_TERMS = ("action_rate", "joint_limit", "undesired_contacts")


@struct.dataclass
class RelativeReference:
    """Reference tracked bodies moved to the robot anchor: body_pos (K, 3), body_quat (K, 4)."""

    body_pos: jax.Array
    body_quat: jax.Array


def relative_reference(
    robot: RobotKinematics, ref: MotionFrame, anchor: int
) -> RelativeReference:
    """Carry the reference bodies to the robot anchor's x, y and yaw (reference z kept)."""
    ref_anchor_pos = ref.body_pos[anchor]
    ref_anchor_quat = ref.body_quat[anchor]
    robot_anchor_pos = robot.body_pos[anchor]
    delta_yaw = gmath.yaw_quat(
        gmath.quat_mul(robot.body_quat[anchor], gmath.quat_conj(ref_anchor_quat))
    )
    origin = jnp.concatenate([robot_anchor_pos[:2], ref_anchor_pos[2:]])
    pos = origin + gmath.rotate(ref.body_pos - ref_anchor_pos, delta_yaw[None])
    quat = gmath.quat_mul(delta_yaw[None], ref.body_quat)
    return RelativeReference(body_pos=pos, body_quat=quat)


@struct.dataclass
class TrackingErrors:
    """Mean squared tracking errors of one step (each a scalar)."""

    anchor_pos: jax.Array  # m²
    anchor_ori: jax.Array  # rad²
    body_pos: jax.Array  # m², relative targets
    body_ori: jax.Array  # rad², relative targets
    body_lin_vel: jax.Array  # (m/s)²
    body_ang_vel: jax.Array  # (rad/s)²
    joint_pos: jax.Array  # rad²


def tracking_errors(
    robot: RobotKinematics, ref: MotionFrame, rel: RelativeReference, anchor: int
) -> TrackingErrors:
    def mean_sq(x: jax.Array) -> jax.Array:
        return jnp.mean(jnp.sum(jnp.square(x), axis=-1))

    return TrackingErrors(
        anchor_pos=jnp.sum(jnp.square(ref.body_pos[anchor] - robot.body_pos[anchor])),
        anchor_ori=jnp.square(
            gmath.quat_error_angle(robot.body_quat[anchor], ref.body_quat[anchor])
        ),
        body_pos=mean_sq(rel.body_pos - robot.body_pos),
        body_ori=jnp.mean(jnp.square(gmath.quat_error_angle(robot.body_quat, rel.body_quat))),
        body_lin_vel=mean_sq(ref.body_lin_vel - robot.body_lin_vel),
        body_ang_vel=mean_sq(ref.body_ang_vel - robot.body_ang_vel),
        joint_pos=jnp.mean(jnp.square(ref.joint_pos - robot.joint_pos)),
    )


def tracking_reward_terms(err: TrackingErrors, p: RewardParams) -> dict[str, jax.Array]:
    """name -> weighted reward of each tracking term, each in [0, weight]."""

    def kernel(e: jax.Array, sigma: float, weight: float) -> jax.Array:
        return weight * jnp.exp(-e / (sigma * sigma))

    return {
        "anchor_pos": kernel(err.anchor_pos, p.anchor_pos_sigma, p.anchor_pos_weight),
        "anchor_ori": kernel(err.anchor_ori, p.anchor_ori_sigma, p.anchor_ori_weight),
        "body_pos": kernel(err.body_pos, p.body_pos_sigma, p.body_pos_weight),
        "body_ori": kernel(err.body_ori, p.body_ori_sigma, p.body_ori_weight),
        "body_lin_vel": kernel(err.body_lin_vel, p.body_lin_vel_sigma, p.body_lin_vel_weight),
        "body_ang_vel": kernel(err.body_ang_vel, p.body_ang_vel_sigma, p.body_ang_vel_weight),
        "joint_pos": kernel(err.joint_pos, p.joint_pos_sigma, p.joint_pos_weight),
    }


def action_rate_cost(action: jax.Array, last_action: jax.Array) -> jax.Array:
    """Squared change of the action since the previous step: Σ_j (a_j - a'_j)²."""
    return jnp.sum(jnp.square(action - last_action))


def joint_limit_cost(
    joint_pos: jax.Array, joint_range: jax.Array, soft_fraction: float
) -> jax.Array:
    """Σ_j distance (rad) beyond soft limits: the range shrunk about its middle by the fraction."""
    mid = 0.5 * (joint_range[:, 0] + joint_range[:, 1])
    half = 0.5 * (joint_range[:, 1] - joint_range[:, 0]) * soft_fraction
    over = jnp.maximum(joint_pos - (mid + half), 0.0) + jnp.maximum((mid - half) - joint_pos, 0.0)
    return jnp.sum(over)


def penalty_terms(
    action: jax.Array,
    last_action: jax.Array,
    joint_pos: jax.Array,
    joint_range: jax.Array,
    undesired_contacts: jax.Array,
    p: RewardParams,
) -> dict[str, jax.Array]:
    """name -> weighted penalty (each <= 0 with the default negative weights)."""
    return {
        "action_rate": p.action_rate_weight * action_rate_cost(action, last_action),
        "joint_limit": p.joint_limit_weight
        * joint_limit_cost(joint_pos, joint_range, p.joint_limit_soft_fraction),
        "undesired_contacts": p.undesired_contact_weight * undesired_contacts,
    }


def termination_causes(robot: RobotKinematics, ref: MotionFrame, ids: PhysicsIds,
                       term: TerminationParams) -> jax.Array:
    """(4,) bool: anchor height, anchor orientation, end-effector height, mean body-position
    error (world frame), in ``TrackingEnv.step``'s ``TERMINATION_METRICS`` order."""
    anchor, ee = ids.anchor_index, ids.end_effector_index
    g_robot = gmath.gravity_in_frame(robot.body_quat[anchor])[2]
    g_ref = gmath.gravity_in_frame(ref.body_quat[anchor])[2]
    return jnp.stack([
        jnp.abs(ref.body_pos[anchor, 2] - robot.body_pos[anchor, 2]) > term.anchor_height,
        jnp.abs(g_ref - g_robot) > term.anchor_gravity_z,
        jnp.any(jnp.abs(ref.body_pos[ee, 2] - robot.body_pos[ee, 2]) > term.end_effector_height),
        jnp.mean(jnp.linalg.norm(ref.body_pos - robot.body_pos, axis=-1)) > term.body_pos_error,
    ])
