"""RobotSpec: every per-joint and per-body fact a task needs, resolved by name from the MJCF.

The MJCF (``robots/<name>/``) is the single source of kinematics, inertia, joint ranges, armature
and PD gains; ``robot.toml`` beside it names the task-level parts (anchor, tracked bodies, end
effectors, sites). ``load_robot`` compiles the model once and resolves all names to ids, so no
other module carries a magic index.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import tomllib
from pathlib import Path

import mujoco
import numpy as np

from ghost_jax.paths import robots_dir

FREE_JOINT_QPOS = 7  # root position (3) + root quaternion wxyz (4)
FREE_JOINT_DOF = 6


class RobotSpecError(ValueError):
    """The robot files disagree with each other (a name in robot.toml missing from the MJCF...)."""


@dataclasses.dataclass(frozen=True, eq=False)
class RobotSpec:
    """Static description of one robot. Arrays are float64 numpy, J = number of actuated joints.

    Attributes:
      name: robot name (the folder under ``robots/``).
      scene_path: the MJCF that MJX simulates (floor, robot, contact pairs).
      model_hash: sha256 over the robot's MJCF files, stored in exported policies.
      joint_names: (J,) actuated hinge joints in MuJoCo actuator order.
      actuator_names: (J,) actuator names, same order.
      qpos_adr: (J,) int, address of each joint in ``qpos``.
      dof_adr: (J,) int, address of each joint in ``qvel``.
      joint_range: (J, 2) lower/upper joint limits, rad.
      default_joint_pos: (J,) q0, the default pose (keyframe ``default_keyframe``), rad.
      kp, kd: (J,) PD gains of the position actuators, N·m/rad and N·m·s/rad.
      torque_limit: (J,) actuator force range, N·m (symmetric).
      armature: (J,) reflected rotor inertia, kg·m².
      action_scale: (J,) s in ``q* = q0 + s·a``, rad per unit action.
      body_names: (B,) all bodies but the world, in MuJoCo (depth-first) order.
      tracked_bodies / tracked_body_ids: (K,) bodies the tracking rewards use.
      anchor_body / anchor_body_id: the body whose pose anchors relative body errors.
      root_body / root_body_id: the floating base.
      end_effectors / end_effector_ids: (E,) bodies with a height-error termination.
      feet_site_ids, palm_site_ids: (2,) site ids; imu_pelvis_site_id, imu_torso_site_id.
      floor_geom_id: the floor geom; foot_geom_ids: robot geoms allowed to touch the floor.
      wrist_joint_idx: (6,) indices into ``joint_names`` of the joints 23-DoF layouts lack.
      keyframes: name -> full qpos (nq,) of every keyframe in the model.
      total_mass: kg.
    """

    name: str
    scene_path: Path
    model_hash: str
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    joint_range: np.ndarray
    default_joint_pos: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    torque_limit: np.ndarray
    armature: np.ndarray
    action_scale: np.ndarray
    body_names: tuple[str, ...]
    tracked_bodies: tuple[str, ...]
    tracked_body_ids: np.ndarray
    anchor_body: str
    anchor_body_id: int
    root_body: str
    root_body_id: int
    end_effectors: tuple[str, ...]
    end_effector_ids: np.ndarray
    feet_site_ids: np.ndarray
    palm_site_ids: np.ndarray
    imu_pelvis_site_id: int
    imu_torso_site_id: int
    floor_geom_id: int
    foot_geom_ids: np.ndarray
    wrist_joint_idx: np.ndarray
    keyframes: dict[str, np.ndarray]
    total_mass: float
    gain_natural_frequency_hz: float
    gain_damping_ratio: float

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def default_qpos(self) -> np.ndarray:
        """(nq,) full qpos of the default keyframe (root pose included)."""
        return self.keyframes[self._default_keyframe]

    _default_keyframe: str = "home"

    def mj_model(self) -> mujoco.MjModel:
        """A fresh compiled MjModel of the scene (callers may edit it)."""
        return mujoco.MjModel.from_xml_path(str(self.scene_path))

    def body_ids(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        """(len(names),) int body ids, by name."""
        return np.array([self.body_names.index(n) + 1 for n in names], dtype=np.int32)

    def joint_index(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        """Indices into ``joint_names`` (the 29-vector order), by joint name."""
        missing = [n for n in names if n not in self.joint_names]
        if missing:
            raise RobotSpecError(f"{self.name}: unknown joints {missing}")
        return np.array([self.joint_names.index(n) for n in names], dtype=np.int32)


def _model_hash(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(folder.glob("*.xml")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _id(model: mujoco.MjModel, objtype: mujoco.mjtObj, name: str, what: str, robot: str) -> int:
    idx = mujoco.mj_name2id(model, objtype, name)
    if idx < 0:
        raise RobotSpecError(f"{robot}: robot.toml names {what} '{name}', which the MJCF lacks")
    return int(idx)


@functools.cache
def load_robot(name: str = "g1", root: Path | None = None) -> RobotSpec:
    """Compile ``<root>/<name>/`` and resolve every name in its robot.toml. Cached per name.

    ``root`` defaults to the project's ``robots/`` folder; pass another to bring your own robot.
    """
    folder = (root if root is not None else robots_dir()) / name
    meta_path = folder / "robot.toml"
    if not meta_path.is_file():
        raise RobotSpecError(f"no robot '{name}': {meta_path} does not exist")
    meta = tomllib.loads(meta_path.read_text())
    scene_path = folder / meta["scene"]
    model = mujoco.MjModel.from_xml_path(str(scene_path))

    body = functools.partial(_id, model, mujoco.mjtObj.mjOBJ_BODY, what="body", robot=name)
    site = functools.partial(_id, model, mujoco.mjtObj.mjOBJ_SITE, what="site", robot=name)

    joint_ids = model.actuator_trnid[:, 0]
    joint_names = tuple(model.joint(int(j)).name for j in joint_ids)
    actuator_names = tuple(model.actuator(i).name for i in range(model.nu))
    if any(model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE for j in joint_ids):
        raise RobotSpecError(f"{name}: every actuator must drive a hinge joint")

    kp = model.actuator_gainprm[:, 0].copy()
    kd = -model.actuator_biasprm[:, 2].copy()
    # Position actuators may carry their own damping (kv) or leave it to joint damping.
    kd = np.where(kd > 0, kd, model.dof_damping[model.jnt_dofadr[joint_ids]])
    torque_limit = model.jnt_actfrcrange[joint_ids, 1].copy()
    torque_limit = np.where(torque_limit > 0, torque_limit, model.actuator_forcerange[:, 1])

    keyframes = {model.key(i).name: model.key_qpos[i].copy() for i in range(model.nkey)}
    default_key = meta["default_keyframe"]
    if default_key not in keyframes:
        raise RobotSpecError(f"{name}: default keyframe '{default_key}' not in the MJCF")
    qpos_adr = model.jnt_qposadr[joint_ids].astype(np.int32)
    _check_layout(model, joint_ids, name)

    foot_prefixes = tuple(meta["foot_geom_prefixes"])
    foot_geoms = [
        g
        for g in range(model.ngeom)
        if model.geom(g).name.startswith(foot_prefixes)
        and (model.geom_contype[g] or model.geom_conaffinity[g] or _in_pair(model, g))
    ]
    body_names = tuple(model.body(i).name for i in range(1, model.nbody))
    spec = RobotSpec(
        name=name,
        scene_path=scene_path,
        model_hash=_model_hash(folder),
        joint_names=joint_names,
        actuator_names=actuator_names,
        qpos_adr=qpos_adr,
        dof_adr=model.jnt_dofadr[joint_ids].astype(np.int32),
        joint_range=model.jnt_range[joint_ids].copy(),
        default_joint_pos=keyframes[default_key][qpos_adr].copy(),
        kp=kp,
        kd=kd,
        torque_limit=torque_limit,
        armature=model.dof_armature[model.jnt_dofadr[joint_ids]].copy(),
        action_scale=meta["action_scale_factor"] * torque_limit / kp,
        body_names=body_names,
        tracked_bodies=tuple(meta["tracked_bodies"]),
        tracked_body_ids=np.array([body(n) for n in meta["tracked_bodies"]], dtype=np.int32),
        anchor_body=meta["anchor_body"],
        anchor_body_id=body(meta["anchor_body"]),
        root_body=meta["root_body"],
        root_body_id=body(meta["root_body"]),
        end_effectors=tuple(meta["end_effectors"]),
        end_effector_ids=np.array([body(n) for n in meta["end_effectors"]], dtype=np.int32),
        feet_site_ids=np.array([site(n) for n in meta["feet_sites"]], dtype=np.int32),
        palm_site_ids=np.array([site(n) for n in meta["palm_sites"]], dtype=np.int32),
        imu_pelvis_site_id=site(meta["imu_pelvis_site"]),
        imu_torso_site_id=site(meta["imu_torso_site"]),
        floor_geom_id=_id(model, mujoco.mjtObj.mjOBJ_GEOM, meta["floor_geom"], "geom", name),
        foot_geom_ids=np.array(foot_geoms, dtype=np.int32),
        wrist_joint_idx=np.array(
            [joint_names.index(j) for j in meta["wrist_joints"]], dtype=np.int32
        ),
        keyframes=keyframes,
        total_mass=float(model.body_mass.sum()),
        gain_natural_frequency_hz=float(meta["gain_natural_frequency_hz"]),
        gain_damping_ratio=float(meta["gain_damping_ratio"]),
        _default_keyframe=default_key,
    )
    return spec


def _check_layout(model: mujoco.MjModel, joint_ids: np.ndarray, name: str) -> None:
    """A floating base first, then the actuated hinges in actuator order: clips, FK and the env
    write joint angles straight into ``qpos[7:]`` / ``qvel[6:]`` in actuator order."""
    free = model.njnt > 0 and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    if not free or model.jnt_qposadr[0] != 0:
        raise RobotSpecError(f"{name}: the first joint must be the floating base (a free joint)")
    n = len(joint_ids)
    if model.nq != FREE_JOINT_QPOS + n:
        raise RobotSpecError(
            f"{name}: {model.nq - FREE_JOINT_QPOS} joint coordinates besides the base but {n} "
            "actuators: every hinge needs exactly one actuator"
        )
    for i, j in enumerate(joint_ids):
        if model.jnt_qposadr[j] != FREE_JOINT_QPOS + i:
            raise RobotSpecError(
                f"{name}: actuator {i} ({model.actuator(i).name}) drives "
                f"{model.joint(int(j)).name}, joint {int(j)} of the MJCF: list the actuators in "
                "the joints' MJCF order (clips and the env write qpos[7:] in actuator order)"
            )


def _in_pair(model: mujoco.MjModel, geom: int) -> bool:
    return bool(np.any(model.pair_geom1 == geom) or np.any(model.pair_geom2 == geom))


def armature_gains(armature: np.ndarray, natural_frequency_hz: float, damping_ratio: float):
    """BeyondMimic's PD gains from reflected inertia: kp = I·ω², kd = 2ζ·I·ω (ω = 2πf).

    Args:
      armature: (J,) kg·m².
    Returns:
      (kp, kd), each (J,).
    """
    omega = 2.0 * math.pi * natural_frequency_hz
    return armature * omega**2, 2.0 * damping_ratio * armature * omega
