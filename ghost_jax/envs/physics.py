"""MJX physics for the tracking task: the model, per-episode randomisation, substeps, sensing.

Randomisation is pure: a per-env ``DomainSample`` lives in the env state and ``randomized_model``
returns a model with those values swapped in (inside ``vmap`` that makes only the touched
fields batched). Sensing (``RobotKinematics``) reads the same fields from ``mjx.Data`` and from
``mujoco.MjData``, so playback in CPU MuJoCo computes observations with this very code.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

# mujoco.mjx prints "Failed to import warp" to stdout when the optional Warp backend is absent;
# keep stdout clean for JSON output (we use the JAX backend).
with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx

from ghost_jax.envs.config import RandomizationParams
from ghost_jax.robots.spec import RobotSpec


@struct.dataclass
class DomainSample:
    """Per-episode physics randomisation of one env (identity values when DR is off).

    friction (), mass_scale (B,), torso_com_offset (3,), kp_scale (J,), kd_scale (J,).
    """

    friction: jax.Array
    mass_scale: jax.Array
    torso_com_offset: jax.Array
    kp_scale: jax.Array
    kd_scale: jax.Array

    def as_vector(self) -> jax.Array:
        """(1 + B + 3 + 2J,) flat form, for the privileged observation."""
        return jnp.concatenate(
            [self.friction[None], self.mass_scale, self.torso_com_offset, self.kp_scale,
             self.kd_scale]
        )


@dataclasses.dataclass(frozen=True, eq=False)
class PhysicsIds:
    """Static index arrays resolved once from the model (numpy, never traced).

    Compared by identity (it holds arrays), so it can sit in a pytree's static metadata.
    """

    tracked_body_ids: np.ndarray  # (K,)
    anchor_index: int  # index of the anchor body inside the tracked list
    end_effector_index: np.ndarray  # (E,) indices inside the tracked list
    foot_geom_ids: np.ndarray  # (F,) all foot geoms
    left_foot_geom_ids: np.ndarray  # first foot (feet_sites[0]'s side)
    right_foot_geom_ids: np.ndarray
    floor_geom_id: int
    foot_floor_pairs: np.ndarray  # (P,) pair ids whose friction DR randomises
    torso_body_id: int
    body_rootid: np.ndarray  # (nbody,)
    qpos_adr: np.ndarray  # (J,)
    dof_adr: np.ndarray  # (J,)
    nominal_friction: float


def physics_ids(spec: RobotSpec, model: mujoco.MjModel) -> PhysicsIds:
    tracked = list(spec.tracked_bodies)
    missing = [b for b in spec.end_effectors if b not in tracked]
    if missing or spec.anchor_body not in tracked:
        raise ValueError(f"anchor and end effectors must be tracked bodies; missing {missing}")
    foot = set(spec.foot_geom_ids.tolist())
    pairs = [
        p
        for p in range(model.npair)
        if {int(model.pair_geom1[p]), int(model.pair_geom2[p])} & foot
        and spec.floor_geom_id in (model.pair_geom1[p], model.pair_geom2[p])
    ]
    nominal = float(model.pair_friction[pairs[0], 0]) if pairs else 1.0
    first_foot_body = int(model.site_bodyid[spec.feet_site_ids[0]])
    on_first = np.array([model.geom_bodyid[g] == first_foot_body for g in spec.foot_geom_ids])
    return PhysicsIds(
        tracked_body_ids=spec.tracked_body_ids,
        anchor_index=tracked.index(spec.anchor_body),
        end_effector_index=np.array([tracked.index(b) for b in spec.end_effectors]),
        foot_geom_ids=spec.foot_geom_ids,
        left_foot_geom_ids=spec.foot_geom_ids[on_first],
        right_foot_geom_ids=spec.foot_geom_ids[~on_first],
        floor_geom_id=spec.floor_geom_id,
        foot_floor_pairs=np.array(pairs, dtype=np.int32),
        torso_body_id=spec.anchor_body_id,
        body_rootid=model.body_rootid.copy(),
        qpos_adr=spec.qpos_adr,
        dof_adr=spec.dof_adr,
        nominal_friction=nominal,
    )


def identity_domain(model: mjx.Model, num_joints: int, nominal_friction: float) -> DomainSample:
    return DomainSample(
        friction=jnp.float32(nominal_friction),
        mass_scale=jnp.ones((model.nbody,)),
        torso_com_offset=jnp.zeros((3,)),
        kp_scale=jnp.ones((num_joints,)),
        kd_scale=jnp.ones((num_joints,)),
    )


def sample_domain(
    key: jax.Array, model: mjx.Model, num_joints: int, p: RandomizationParams
) -> DomainSample:
    """Draw one env's physics parameters from the uniform ranges in ``p``."""
    k_fric, k_mass, k_com, k_kp, k_kd = jax.random.split(key, 5)

    def uniform(k: jax.Array, lohi: tuple, shape: tuple = ()) -> jax.Array:
        return jax.random.uniform(k, shape, minval=lohi[0], maxval=lohi[1])

    com = jnp.asarray(p.torso_com_offset)
    return DomainSample(
        friction=uniform(k_fric, p.friction),
        mass_scale=uniform(k_mass, p.mass_scale, (model.nbody,)),
        torso_com_offset=jax.random.uniform(k_com, (3,), minval=-com, maxval=com),
        kp_scale=uniform(k_kp, p.kp_scale, (num_joints,)),
        kd_scale=uniform(k_kd, p.kd_scale, (num_joints,)),
    )


def randomized_model(model: mjx.Model, ids: PhysicsIds, dr: DomainSample) -> mjx.Model:
    """``model`` with one env's randomised friction, masses, torso CoM and PD gains."""
    pair_friction = model.pair_friction.at[ids.foot_floor_pairs, 0:2].set(dr.friction)
    gain = model.actuator_gainprm.at[:, 0].multiply(dr.kp_scale)
    bias = model.actuator_biasprm.at[:, 1].multiply(dr.kp_scale)
    bias = bias.at[:, 2].multiply(dr.kd_scale)
    return model.replace(
        pair_friction=pair_friction,
        body_mass=model.body_mass * dr.mass_scale,
        body_inertia=model.body_inertia * dr.mass_scale[:, None],
        body_ipos=model.body_ipos.at[ids.torso_body_id].add(dr.torso_com_offset),
        actuator_gainprm=gain,
        actuator_biasprm=bias,
    )


def physics_step(model: mjx.Model, data: mjx.Data, ctrl: jax.Array, substeps: int) -> mjx.Data:
    """Hold ``ctrl`` for ``substeps`` MJX steps."""
    data = data.replace(ctrl=ctrl)

    def body(d: mjx.Data, _: None) -> tuple[mjx.Data, None]:
        return mjx.step(model, d), None

    data, _ = jax.lax.scan(body, data, None, length=substeps)
    return data


def refresh_kinematics(model: mjx.Model, data: mjx.Data) -> mjx.Data:
    """Body poses and velocities at the current qpos/qvel (mjx.step leaves them one step old)."""
    data = mjx.kinematics(model, data)
    data = mjx.com_pos(model, data)
    return mjx.com_vel(model, data)


@struct.dataclass
class RobotKinematics:
    """What the task reads of the robot. K tracked bodies, J joints, world frame unless noted.

    root_pos (3,), root_quat (4,), root_lin_vel (3,) world, root_ang_vel_local (3,) in the root
    frame (what a pelvis gyro measures), joint_pos (J,), joint_vel (J,), body_pos (K, 3),
    body_quat (K, 4), body_lin_vel (K, 3), body_ang_vel (K, 3).
    """

    root_pos: jax.Array
    root_quat: jax.Array
    root_lin_vel: jax.Array
    root_ang_vel_local: jax.Array
    joint_pos: jax.Array
    joint_vel: jax.Array
    body_pos: jax.Array
    body_quat: jax.Array
    body_lin_vel: jax.Array
    body_ang_vel: jax.Array


def robot_kinematics(ids: PhysicsIds, data: mjx.Data | mujoco.MjData) -> RobotKinematics:
    """Read ``RobotKinematics`` from MJX or CPU MuJoCo data (after kinematics and com_vel).

    MuJoCo's ``cvel`` is (angular, linear) about the subtree CoM of each body's root; the
    linear velocity of a body's origin is ``v + ω × (xpos - subtree_com[root])``.
    """
    b = ids.tracked_body_ids
    qpos, qvel = jnp.asarray(data.qpos), jnp.asarray(data.qvel)
    cvel = jnp.asarray(data.cvel)[b]
    com = jnp.asarray(data.subtree_com)[ids.body_rootid[b]]
    xpos = jnp.asarray(data.xpos)[b]
    ang = cvel[:, :3]
    lin = cvel[:, 3:] + jnp.cross(ang, xpos - com)
    return RobotKinematics(
        root_pos=qpos[:3],
        root_quat=qpos[3:7],
        root_lin_vel=qvel[:3],
        root_ang_vel_local=qvel[3:6],
        joint_pos=qpos[ids.qpos_adr],
        joint_vel=qvel[ids.dof_adr],
        body_pos=xpos,
        body_quat=jnp.asarray(data.xquat)[b],
        body_lin_vel=lin,
        body_ang_vel=ang,
    )


def contact_summary(ids: PhysicsIds, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
    """Per-foot normal force (2,) N, and the number of undesired contacts ().

    Feet are told apart by the body of each foot site; an undesired contact is any active
    contact (dist < 0) that involves no foot geom. With pyramidal cones the normal force of a
    contact is the sum of its 2(dim-1) facet forces (dim 1: the single row).
    """
    contact = data._impl.contact
    efc_force = data._impl.efc_force
    active = contact.dist < 0
    rows = jnp.where(contact.dim > 1, 2 * (contact.dim - 1), 1)
    offsets = jnp.arange(4)
    addr = contact.efc_address[:, None] + offsets[None]
    valid = (offsets[None] < rows[:, None]) & (contact.efc_address[:, None] >= 0)
    forces = jnp.where(valid, efc_force[jnp.clip(addr, 0, efc_force.shape[0] - 1)], 0.0)
    normal = forces.sum(axis=1)  # (ncon,)
    feet, left, right = ids.foot_geom_ids, ids.left_foot_geom_ids, ids.right_foot_geom_ids

    def involves(geoms: np.ndarray) -> jax.Array:
        return jnp.isin(contact.geom1, geoms) | jnp.isin(contact.geom2, geoms)

    foot_force = jnp.stack(
        [jnp.sum(jnp.where(involves(left), normal, 0.0)),
         jnp.sum(jnp.where(involves(right), normal, 0.0))]
    )
    undesired = jnp.sum(active & ~involves(feet)).astype(jnp.float32)
    return foot_force, undesired
