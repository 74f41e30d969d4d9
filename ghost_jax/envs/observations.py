"""Actor and privileged critic observations of the tracking task, and their ObsSpecs.

The actor sees what a real G1 can have: gravity in the pelvis-IMU frame, the pelvis gyro, joint
positions (relative to q0) and velocities, the last action, and the reference's next frames
expressed in the robot's anchor frame. The critic adds privileged state: base velocity, body
poses and their errors against the reference, foot forces and the randomised physics.
Both the MJX env and CPU-MuJoCo playback call these functions.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from ghost_jax import math as gmath
from ghost_jax.envs.config import TrackingConfig
from ghost_jax.envs.obs_spec import ObsSpec, ObsTerm
from ghost_jax.envs.physics import DomainSample, RobotKinematics
from ghost_jax.envs.rewards import RelativeReference
from ghost_jax.motion.library import MotionFrame

PROPRIO_TERMS = ("gravity", "ang_vel", "joint_pos", "joint_vel", "last_action")


def proprio_sizes(num_joints: int) -> dict[str, int]:
    return {"gravity": 3, "ang_vel": 3, "joint_pos": num_joints, "joint_vel": num_joints,
            "last_action": num_joints}


def reference_sizes(cfg: TrackingConfig, num_joints: int) -> dict[str, int]:
    f = len(cfg.future_steps)
    sizes = {"ref_joint_pos": num_joints * f, "ref_joint_vel": num_joints * f}
    if cfg.actor_anchor_pos:
        sizes["ref_anchor_pos"] = 3 * f
    sizes["ref_anchor_ori"] = 6 * f
    return sizes


def actor_spec(cfg: TrackingConfig, num_joints: int) -> ObsSpec:
    proprio = proprio_sizes(num_joints)
    terms = [ObsTerm(n, s * cfg.history) for n, s in proprio.items()]
    terms += [ObsTerm(n, s) for n, s in reference_sizes(cfg, num_joints).items()]
    history_terms = PROPRIO_TERMS if cfg.history > 1 else ()
    return ObsSpec(tuple(terms), history=cfg.history, history_terms=history_terms)


def critic_spec(cfg: TrackingConfig, num_joints: int, num_tracked: int, nbody: int) -> ObsSpec:
    sizes = dict(proprio_sizes(num_joints))
    # The critic always sees the reference anchor position (it is privileged).
    sizes.update(reference_sizes(dataclasses.replace(cfg, actor_anchor_pos=True), num_joints))
    sizes.update(
        lin_vel=3,
        root_height=1,
        body_pos=3 * num_tracked,
        body_ori=6 * num_tracked,
        body_pos_error=3 * num_tracked,
        body_ori_error=6 * num_tracked,
        foot_force=2,
        domain=1 + nbody + 3 + 2 * num_joints,
    )
    return ObsSpec(tuple(ObsTerm(n, s) for n, s in sizes.items()))


def proprio_terms(
    robot: RobotKinematics, default_joint_pos: jax.Array, last_action: jax.Array
) -> dict[str, jax.Array]:
    """The current proprioceptive frame: name -> (size,)."""
    return {
        "gravity": gmath.gravity_in_frame(robot.root_quat),
        "ang_vel": robot.root_ang_vel_local,
        "joint_pos": robot.joint_pos - default_joint_pos,
        "joint_vel": robot.joint_vel,
        "last_action": last_action,
    }


def reference_terms(
    robot: RobotKinematics, future: MotionFrame, anchor: int, with_anchor_pos: bool
) -> dict[str, jax.Array]:
    """The reference's future frames (F leading axis in ``future``) in the robot anchor frame."""
    anchor_pos = robot.body_pos[anchor]
    anchor_quat = robot.body_quat[anchor]
    terms = {
        "ref_joint_pos": future.joint_pos.reshape(-1),
        "ref_joint_vel": future.joint_vel.reshape(-1),
    }
    if with_anchor_pos:
        rel = gmath.inv_rotate(future.body_pos[:, anchor] - anchor_pos, anchor_quat[None])
        terms["ref_anchor_pos"] = rel.reshape(-1)
    rel_quat = gmath.quat_mul(gmath.quat_conj(anchor_quat)[None], future.body_quat[:, anchor])
    terms["ref_anchor_ori"] = gmath.quat_to_tan_norm(rel_quat).reshape(-1)
    return terms


def robot_privileged_terms(
    robot: RobotKinematics, anchor: int, foot_force: jax.Array, body_weight: float,
    domain: DomainSample,
) -> dict[str, jax.Array]:
    """Critic-only terms of the robot alone (no reference): name -> (size,). Body poses are in
    the anchor frame; ``foot_force`` (2,) N is given in body weights."""
    anchor_pos = robot.body_pos[anchor]
    anchor_quat = robot.body_quat[anchor][None]
    inv_anchor = gmath.quat_conj(anchor_quat)
    body_pos = gmath.inv_rotate(robot.body_pos - anchor_pos, anchor_quat)
    body_ori = gmath.quat_to_tan_norm(gmath.quat_mul(inv_anchor, robot.body_quat))
    return {
        "lin_vel": gmath.inv_rotate(robot.root_lin_vel, robot.root_quat),
        "root_height": robot.root_pos[2:3],
        "body_pos": body_pos.reshape(-1),
        "body_ori": body_ori.reshape(-1),
        "foot_force": foot_force / body_weight,
        "domain": domain.as_vector(),
    }


def privileged_terms(
    robot: RobotKinematics,
    rel: RelativeReference,
    anchor: int,
    foot_force: jax.Array,
    body_weight: float,
    domain: DomainSample,
) -> dict[str, jax.Array]:
    """Critic-only terms: ``robot_privileged_terms`` and the body errors against the
    reference ``rel``: name -> (size,)."""
    anchor_quat = robot.body_quat[anchor][None]
    pos_err = gmath.inv_rotate(rel.body_pos - robot.body_pos, anchor_quat)
    ori_err = gmath.quat_to_tan_norm(
        gmath.quat_mul(gmath.quat_conj(robot.body_quat), rel.body_quat)
    )
    return {
        **robot_privileged_terms(robot, anchor, foot_force, body_weight, domain),
        "body_pos_error": pos_err.reshape(-1),
        "body_ori_error": ori_err.reshape(-1),
    }


def add_noise(
    key: jax.Array, terms: dict[str, jax.Array], noise: dict[str, float]
) -> dict[str, jax.Array]:
    """Uniform noise of half-width ``noise[name]`` on each named term (others untouched)."""
    names = [n for n in terms if n in noise]
    keys = jax.random.split(key, max(len(names), 1))
    out = dict(terms)
    for k, name in zip(keys, names, strict=False):
        x = terms[name]
        out[name] = x + noise[name] * jax.random.uniform(k, x.shape, minval=-1.0, maxval=1.0)
    return out


def push_history(history: jax.Array, frame: jax.Array) -> jax.Array:
    """(H, P) buffer with ``frame`` (P,) as the newest row (row 0) and the oldest dropped."""
    return jnp.concatenate([frame[None], history[:-1]], axis=0)


def history_terms(history: jax.Array, num_joints: int) -> dict[str, jax.Array]:
    """Split an (H, P) proprio buffer into per-term stacks: name -> (H * size,), newest first."""
    out, start = {}, 0
    for name, size in proprio_sizes(num_joints).items():
        out[name] = history[:, start : start + size].reshape(-1)
        start += size
    return out


def flatten_proprio(terms: dict[str, jax.Array]) -> jax.Array:
    """(P,) one proprio frame in PROPRIO_TERMS order (for the history buffer)."""
    return jnp.concatenate([terms[n] for n in PROPRIO_TERMS])
