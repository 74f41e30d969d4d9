"""MJX physics for the tracking task: the model, per-episode randomisation, substeps, sensing.

Randomisation is pure: a per-env ``DomainSample`` lives in the env state and ``randomized_model``
returns a model with those values swapped in (inside ``vmap`` that makes only the touched
fields batched). Sensing (``RobotKinematics``, ``contact_summary``) reads the same fields from
``mjx.Data`` and from ``mujoco.MjData``, so playback in CPU MuJoCo computes observations with
this very code.

Two MJX implementations run the same task (``TrackingConfig.physics_impl``): MJX-JAX and
MJX-Warp (``warp-lang``, NVIDIA GPUs). Everything the task reads is a field both fill per env:
poses, ``cdof`` and ``qvel`` (body velocities, ``body_velocities``), and the model's contact
sensors (``tracking_model`` adds one per contact pair), never the contact or constraint arrays,
which MJX-Warp keeps in one pool for the whole batch.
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
    floor_geom_id: int
    foot_floor_pairs: np.ndarray  # (P,) pair ids whose friction DR randomises
    torso_body_id: int
    body_rootid: np.ndarray  # (nbody,)
    # (K, nv) 1 where dof j moves tracked body k (the body's own dofs and its ancestors')
    tracked_dof_mask: np.ndarray
    # sensordata addresses of the pair contact sensors (see tracking_model)
    foot_found_adr: np.ndarray  # (2, P) per foot side, the count of active contacts per pair
    foot_force_adr: np.ndarray  # (2, P, S) normal force in each of S contact slots
    undesired_found_adr: np.ndarray  # (U,) the count of active contacts of each other pair
    qpos_adr: np.ndarray  # (J,)
    dof_adr: np.ndarray  # (J,)
    nominal_friction: float


# Contact sensors (mjSENS_CONTACT) that tracking_model adds, one per contact pair; data bits
# and the reduction as in MuJoCo's <contact data=... reduce=...>.
_CONTACT_FOUND, _CONTACT_FORCE = 1 << 0, 1 << 1
_REDUCE_MINDIST = 1  # active matching contacts first, so slots [0, found) are the active ones
FOOT_CONTACT_SLOTS = 4  # contacts read per foot-floor pair (a sphere touches a plane once)
_SENSOR_PREFIX = "tracking_contact_"


def _is_foot_floor(spec: RobotSpec, g1: int, g2: int) -> bool:
    feet = set(spec.foot_geom_ids.tolist())
    return bool({g1, g2} & feet) and spec.floor_geom_id in (g1, g2)


def tracking_model(spec: RobotSpec) -> mujoco.MjModel:
    """The robot's scene with one contact sensor per contact pair, for ``contact_summary``.

    Foot-floor pairs get ``data="found force"`` (the count of active contacts, then the
    contact-frame force of up to ``FOOT_CONTACT_SLOTS`` of them, deepest first); every other
    pair ``data="found"``. Sensors change nothing in the dynamics.
    """
    mj_spec = mujoco.MjSpec.from_file(str(spec.scene_path))
    model = mj_spec.compile()
    if np.any(model.geom_contype[:, None] & model.geom_conaffinity[None, :]):
        # such geoms collide outside the explicit pairs, which the sensors would not see
        raise ValueError(f"{spec.scene_path}: geoms with contype/conaffinity collide outside "
                         "<contact><pair>; tracking_model senses explicit pairs only")

    def name(geom: int) -> str:
        return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom)

    for p in range(model.npair):
        g1, g2 = int(model.pair_geom1[p]), int(model.pair_geom2[p])
        foot = _is_foot_floor(spec, g1, g2)
        mj_spec.add_sensor(
            name=f"{_SENSOR_PREFIX}{p}",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=name(g1),
            reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=name(g2),
            intprm=[_CONTACT_FOUND | _CONTACT_FORCE if foot else _CONTACT_FOUND,
                    _REDUCE_MINDIST, FOOT_CONTACT_SLOTS if foot else 1],
        )
    return mj_spec.compile()


def _contact_sensor_adr(spec: RobotSpec, model: mujoco.MjModel, first_foot_body: int
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(foot_found_adr (2, P), foot_force_adr (2, P, S), undesired_found_adr (U,))."""
    found: list[list[int]] = [[], []]
    force: list[list[list[int]]] = [[], []]
    undesired = []
    feet = set(spec.foot_geom_ids.tolist())
    for p in range(model.npair):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{_SENSOR_PREFIX}{p}")
        if sid < 0:
            raise ValueError(f"contact pair {p} has no sensor: build the model with "
                             "physics.tracking_model")
        adr = int(model.sensor_adr[sid])
        g1, g2 = int(model.pair_geom1[p]), int(model.pair_geom2[p])
        if not _is_foot_floor(spec, g1, g2):
            if not {g1, g2} & feet:
                undesired.append(adr)  # a pair with a foot geom off the floor counts as neither
            continue
        foot_geom = g1 if g1 != spec.floor_geom_id else g2
        side = 0 if model.geom_bodyid[foot_geom] == first_foot_body else 1
        found[side].append(adr)
        # S slots of (found, force (3) in the contact frame, normal first)
        force[side].append([adr + 4 * k + 1 for k in range(FOOT_CONTACT_SLOTS)])
    if len(found[0]) != len(found[1]):
        raise ValueError(f"feet have {len(found[0])} and {len(found[1])} floor pairs; the "
                         "contact summary expects the same count per foot")
    return (np.array(found, np.int32).reshape(2, -1),
            np.array(force, np.int32).reshape(2, -1, FOOT_CONTACT_SLOTS),
            np.array(undesired, np.int32))


def physics_ids(spec: RobotSpec, model: mujoco.MjModel) -> PhysicsIds:
    tracked = list(spec.tracked_bodies)
    missing = [b for b in spec.end_effectors if b not in tracked]
    if missing or spec.anchor_body not in tracked:
        raise ValueError(f"anchor and end effectors must be tracked bodies; missing {missing}")
    pairs = [p for p in range(model.npair)
             if _is_foot_floor(spec, int(model.pair_geom1[p]), int(model.pair_geom2[p]))]
    nominal = float(model.pair_friction[pairs[0], 0]) if pairs else 1.0
    first_foot_body = int(model.site_bodyid[spec.feet_site_ids[0]])
    foot_found, foot_force, undesired = _contact_sensor_adr(spec, model, first_foot_body)
    return PhysicsIds(
        tracked_body_ids=spec.tracked_body_ids,
        anchor_index=tracked.index(spec.anchor_body),
        end_effector_index=np.array([tracked.index(b) for b in spec.end_effectors]),
        floor_geom_id=spec.floor_geom_id,
        foot_floor_pairs=np.array(pairs, dtype=np.int32),
        torso_body_id=spec.anchor_body_id,
        body_rootid=model.body_rootid.copy(),
        tracked_dof_mask=_dof_mask(model, spec.tracked_body_ids),
        foot_found_adr=foot_found,
        foot_force_adr=foot_force,
        undesired_found_adr=undesired,
        qpos_adr=spec.qpos_adr,
        dof_adr=spec.dof_adr,
        nominal_friction=nominal,
    )


def _dof_mask(model: mujoco.MjModel, bodies: np.ndarray) -> np.ndarray:
    """(len(bodies), nv) float32: 1 where a dof belongs to the body or one of its ancestors."""
    mask = np.zeros((len(bodies), model.nv), np.float32)
    for k, b in enumerate(bodies):
        b = int(b)
        while b > 0:
            start, num = model.body_dofadr[b], model.body_dofnum[b]
            mask[k, start:start + num] = 1.0
            b = int(model.body_parentid[b])
    return mask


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


def make_physics(mj_model: mujoco.MjModel, impl: str = "jax", num_envs: int | None = None,
                 contact_slack: float = 1.5) -> tuple[mjx.Model, mjx.Data]:
    """(MJX model, one env's initial data) on MJX-JAX or MJX-Warp.

    MJX-Warp keeps the contacts of all ``num_envs`` envs in one pool (``naconmax``) and
    ``njmax`` constraint rows per env: both are ``contact_slack`` times the MJX-JAX data's
    static sizes (its contact slots and rows), so every contact MJX-JAX could see fits. Warp
    prints a line when Newton stops at its iteration budget, which a 4-iteration solver does
    by design (MJX-JAX does so silently): that warning is switched off, those about contact
    or row overflow stay.
    """
    jax_model = mjx.put_model(mj_model, impl="jax")
    jax_data = mjx.make_data(jax_model)
    if impl == "jax":
        return jax_model, jax_data
    if impl != "warp":
        raise ValueError(f"unknown MJX implementation {impl!r}")
    if num_envs is None or num_envs < 1:
        # a pool sized for fewer envs than are vmapped drops contacts with only a warning
        raise ValueError("MJX-Warp sizes one contact pool for the whole batch: pass num_envs, "
                         "the number of envs every vmap over this model covers (all axes)")
    try:
        import warp  # noqa: F401
        from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType
    except ImportError as err:
        raise ImportError("physics_impl='warp' needs warp-lang: pip install "
                          "'ghost-jax[warp]' (warp-lang==1.18.0, mujoco-mjx's pin)") from err
    ncon = int(jax_data._impl.contact.dist.shape[0])
    nefc = int(jax_data._impl.efc_J.shape[0])
    model = mjx.put_model(mj_model, impl="warp")
    opt = model.opt._impl
    quiet = int(opt.warn_overflow) & ~int(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS)
    model = model.replace(opt=model.opt.replace(_impl=opt.replace(warn_overflow=quiet)))
    data = mjx.make_data(mj_model, impl="warp",
                         naconmax=max(1, int(contact_slack * ncon * num_envs)),
                         njmax=max(1, int(contact_slack * nefc)))
    return model, data


def physics_step(model: mjx.Model, data: mjx.Data, ctrl: jax.Array, substeps: int) -> mjx.Data:
    """Hold ``ctrl`` for ``substeps`` MJX steps."""
    data = data.replace(ctrl=ctrl)

    def body(d: mjx.Data, _: None) -> tuple[mjx.Data, None]:
        return mjx.step(model, d), None

    data, _ = jax.lax.scan(body, data, None, length=substeps)
    return data


def refresh_kinematics(model: mjx.Model, data: mjx.Data) -> mjx.Data:
    """Body poses and ``cdof`` at the current qpos (mjx.step leaves them one step old); body
    velocities follow from ``cdof`` and qvel (``body_velocities``), in both MJX backends."""
    data = mjx.kinematics(model, data)
    return mjx.com_pos(model, data)


def body_velocities(ids: PhysicsIds, cdof: jax.Array, qvel: jax.Array) -> jax.Array:
    """(K, 6) spatial velocity (angular, linear) of each tracked body, in MuJoCo's ``cvel``
    convention (about the subtree CoM of the body's root, world axes).

    ``cvel`` of a body is the sum of ``cdof_j · qvel_j`` over its own and its ancestors' dofs,
    which is what MuJoCo's ``mj_comVel`` accumulates down the tree; cdof (nv, 6)."""
    return jnp.asarray(ids.tracked_dof_mask) @ (jnp.asarray(cdof) * jnp.asarray(qvel)[:, None])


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
    """Read ``RobotKinematics`` from MJX or CPU MuJoCo data (after kinematics and com_pos).

    MuJoCo's ``cvel`` is (angular, linear) about the subtree CoM of each body's root; the
    linear velocity of a body's origin is ``v + ω × (xpos - subtree_com[root])``.
    """
    b = ids.tracked_body_ids
    qpos, qvel = jnp.asarray(data.qpos), jnp.asarray(data.qvel)
    cvel = body_velocities(ids, data.cdof, qvel)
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


def contact_summary(ids: PhysicsIds, data: mjx.Data | mujoco.MjData
                    ) -> tuple[jax.Array, jax.Array]:
    """Per-foot normal force (2,) N, and the number of undesired contacts ().

    Read from the pair contact sensors of ``tracking_model`` (filled by the last physics
    substep): a foot's force is the sum of the normal forces of its floor pairs' active
    contacts (slots past a pair's ``found`` count are not contacts); an undesired contact is an
    active contact of a pair that involves no foot geom. Feet are told apart by the body of
    each foot site.
    """
    sensors = jnp.asarray(data.sensordata)
    found = sensors[ids.foot_found_adr]  # (2, P)
    normal = sensors[ids.foot_force_adr]  # (2, P, S)
    slot = jnp.arange(ids.foot_force_adr.shape[-1])
    active = slot[None, None, :] < found[..., None]
    foot_force = jnp.sum(jnp.where(active, normal, 0.0), axis=(1, 2))
    undesired = jnp.sum(sensors[ids.undesired_found_adr]).astype(jnp.float32)
    return foot_force, undesired
