"""Human motion -> robot clip: keypoint targets, IK (:mod:`ghost_jax.motion.ik`), a ground pass,
and the quality figures of the result.

1. The human joints named by a joint map (keypoint -> source joint) are taken to the world (z up,
   x forward, from the rest pose: :func:`~ghost_jax.motion.skeleton.world_axes`) and scaled by
   the robot's leg length over the human's (hip -> knee -> ankle in both rest poses).
2. Orientation targets (pelvis, feet) are the human joint's rotation from its rest pose applied
   to the robot body's rest orientation (both rest poses face +x).
3. Bounded LM IK per frame, warm-started, with a velocity regulariser.
4. Ground pass: a foot is in contact when its lowest point is within ``contact_height`` of the
   clip's lowest foot point and moves slower than ``contact_speed``; the root height is shifted so
   the lowest contacting foot point lies on the floor, the shift is interpolated between contact
   frames, and no frame leaves a foot point (or a point of the other floor-contact geoms: pelvis,
   torso, hands) under the floor.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping

import mujoco
import numpy as np

from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.ik import IKConfig, Keypoint, KeypointIK
from ghost_jax.motion.kinematics import finite_difference
from ghost_jax.motion.skeleton import HumanMotion, quat_to_matrix, rest_positions, world_axes
from ghost_jax.motion.validate import JOINT_LIMIT_TOL, checked_clip
from ghost_jax.robots.spec import FREE_JOINT_QPOS, RobotSpec

REQUIRED = ("pelvis", "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee",
            "right_ankle", "neck")
LEG = (("left_hip", "left_knee", "left_ankle"), ("right_hip", "right_knee", "right_ankle"))


@dataclasses.dataclass(frozen=True)
class RetargetConfig:
    """Retargeting settings (see the module docstring).

    Attributes:
      scale: human -> robot length factor; None = leg length ratio.
      contact_height: m above the clip's lowest foot point that still counts as contact.
      contact_speed: m/s, horizontal foot speed below which a low foot is in contact.
      ground: run the ground pass.
      ik: solver settings.
    """

    scale: float | None = None
    contact_height: float = 0.03
    contact_speed: float = 0.5
    ground: bool = True
    ik: IKConfig = dataclasses.field(default_factory=IKConfig)


def robot_keypoints(spec: RobotSpec) -> tuple[Keypoint, ...]:
    """The G1's keypoints. ``pelvis`` is the midpoint of the hips (where human skeletons put the
    root) and ``neck`` the midpoint of the shoulder joints, both read off the rest pose."""
    if spec.name != "g1":
        raise MotionFormatError(f"no keypoint map for robot '{spec.name}' (only g1)")
    model = spec.mj_model()
    rest = _rest_data(model)

    def local(body: str, a: str, b: str) -> tuple[float, float, float]:
        mid = 0.5 * (rest.body(a).xpos + rest.body(b).xpos)
        return tuple(rest.body(body).xmat.reshape(3, 3).T @ (mid - rest.body(body).xpos))

    pelvis = local("pelvis", "left_hip_roll_link", "right_hip_roll_link")
    neck = local("torso_link", "left_shoulder_pitch_link", "right_shoulder_pitch_link")
    kp = [Keypoint("pelvis", "pelvis", pelvis, 4.0, 1.0),
          Keypoint("chest", "torso_link", weight=1.0), Keypoint("neck", "torso_link", neck, 1.0)]
    for side in ("left", "right"):
        kp += [
            Keypoint(f"{side}_hip", f"{side}_hip_roll_link", weight=2.0),
            Keypoint(f"{side}_knee", f"{side}_knee_link", weight=2.0),
            Keypoint(f"{side}_ankle", f"{side}_ankle_roll_link", weight=4.0, rot_weight=0.5),
            Keypoint(f"{side}_toe", f"{side}_ankle_roll_link", (0.12, 0.0, -0.029), 1.0),
            Keypoint(f"{side}_shoulder", f"{side}_shoulder_roll_link", weight=1.0),
            Keypoint(f"{side}_elbow", f"{side}_elbow_link", weight=1.0),
            Keypoint(f"{side}_wrist", f"{side}_wrist_yaw_link", weight=2.0),
        ]
    return tuple(kp)


def _rest_data(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    data.qpos[3] = 1.0
    mujoco.mj_kinematics(model, data)
    return data


@dataclasses.dataclass(frozen=True)
class Targets:
    """Keypoint targets of one clip: K keypoints over T frames.

    Attributes:
      keypoints: (K,) the robot keypoints with a human joint.
      pos: (T, K, 3) world, m, scaled. quat: (T, K, 4) wxyz (rest-relative, see the module).
      human_pos: (T, N, 3) every human joint in the world, scaled (for drawing).
      parents: (N,) the skeleton's parent indices.
      scale: the human -> robot length factor used.
    """

    keypoints: tuple[Keypoint, ...]
    pos: np.ndarray
    quat: np.ndarray
    human_pos: np.ndarray
    parents: np.ndarray
    scale: float


def keypoint_targets(motion: HumanMotion, joint_map: Mapping[str, str],
                     keypoints: tuple[Keypoint, ...], model: mujoco.MjModel,
                     scale: float | None = None) -> Targets:
    """Targets of ``keypoints`` from ``motion`` through ``joint_map`` (keypoint -> joint name).

    Keypoints the map lacks are left out; a map without the :data:`REQUIRED` ones or naming a
    joint the skeleton lacks is a :class:`MotionFormatError`.
    """
    sk, src = motion.skeleton, motion.source
    missing = [k for k in REQUIRED if k not in joint_map]
    unknown = {k: j for k, j in joint_map.items() if j not in sk.names}
    if missing or unknown:
        raise MotionFormatError(
            f"{src}: joint map {'lacks ' + str(missing) if missing else ''}"
            f"{' names joints the skeleton lacks: ' + str(unknown) if unknown else ''} "
            f"(skeleton joints: {', '.join(sk.names)})")
    axes = world_axes(sk, joint_map["left_hip"], joint_map["right_hip"], joint_map["pelvis"],
                      joint_map["neck"], src)
    used = tuple(k for k in keypoints if k.name in joint_map)
    idx = np.array([sk.index(joint_map[k.name]) for k in used])
    rest = _rest_data(model)
    if scale is None:
        human_rest = rest_positions(sk)
        names = {k.name: k for k in used}

        def leg(points) -> float:
            return sum(float(np.linalg.norm(points(a) - points(b))) for side in LEG
                       for a, b in itertools.pairwise(side))

        human = leg(lambda k: human_rest[sk.index(joint_map[k])])
        robot = leg(lambda k: rest.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                           names[k].body)])
        scale = robot / human
    pos, rot = motion.global_pose()  # source axes
    world_pos = scale * pos @ axes.T
    world_rot = axes @ rot[:, idx] @ axes.T  # (T, K, 3, 3), identity at the rest pose
    body_rest = np.stack([rest.body(k.body).xmat.reshape(3, 3) for k in used])
    target_rot = world_rot @ body_rest
    quat = np.empty((*target_rot.shape[:2], 4))
    for t, k in np.ndindex(*target_rot.shape[:2]):
        mujoco.mju_mat2Quat(quat[t, k], target_rot[t, k].reshape(-1))
    return Targets(used, world_pos[:, idx], quat, world_pos, sk.parents, float(scale))


# ------------------------------------------------------------------------- ground and figures

@dataclasses.dataclass(frozen=True)
class GroundPoints:
    """Heights over the floor of the robot's floor-contact geoms, per frame.

    Attributes:
      feet: (T, 2) lowest sole point of the left and right foot, m.
      feet_xy: (T, 2, 2) horizontal position of the foot sites, m.
      body: (T,) lowest point of the other geoms paired with the floor (pelvis, torso, hands),
        m; +inf without such geoms.
    """

    feet: np.ndarray
    feet_xy: np.ndarray
    body: np.ndarray


def ground_points(spec: RobotSpec, model: mujoco.MjModel, qpos: np.ndarray) -> GroundPoints:
    """:class:`GroundPoints` of every frame of ``qpos`` (T, nq), exact for spheres, capsules and
    boxes (other geom types: their bounding sphere)."""
    data = mujoco.MjData(model)
    feet = spec.foot_geom_ids
    left = np.array([model.geom(int(g)).name.startswith("left") for g in feet])
    floor = spec.floor_geom_id
    paired = set(model.pair_geom1[model.pair_geom2 == floor]) | set(
        model.pair_geom2[model.pair_geom1 == floor])
    body = np.array(sorted(int(g) for g in paired - {int(g) for g in feet}), int)
    t = qpos.shape[0]
    out = GroundPoints(np.empty((t, 2)), np.empty((t, 2, 2)), np.full(t, np.inf))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        z = _lowest(model, data, feet)
        out.feet[i] = z[left].min(), z[~left].min()
        out.feet_xy[i] = data.site_xpos[spec.feet_site_ids, :2]
        if body.size:
            out.body[i] = _lowest(model, data, body).min()
    return out


def _lowest(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> np.ndarray:
    """(G,) lowest world z of each geom."""
    size = model.geom_size[geoms]
    up = np.abs(data.geom_xmat[geoms].reshape(-1, 3, 3)[:, 2, :])  # |z row|: each axis' height
    kind = model.geom_type[geoms]
    reach = model.geom_rbound[geoms].copy()
    sphere = kind == mujoco.mjtGeom.mjGEOM_SPHERE
    capsule = kind == mujoco.mjtGeom.mjGEOM_CAPSULE
    box = kind == mujoco.mjtGeom.mjGEOM_BOX
    reach[sphere] = size[sphere, 0]
    reach[capsule] = size[capsule, 0] + up[capsule, 2] * size[capsule, 1]
    reach[box] = (up[box] * size[box]).sum(axis=1)
    return data.geom_xpos[geoms, 2] - reach


def foot_contacts(low: np.ndarray, xy: np.ndarray, fps: float, cfg: RetargetConfig
                  ) -> np.ndarray:
    """(T, 2) bool: low and slow feet, see :class:`RetargetConfig`."""
    speed = np.linalg.norm(finite_difference(xy, 1.0 / fps), axis=-1)
    return (low - low.min() < cfg.contact_height) & (speed < cfg.contact_speed)


def ground_shift(low: np.ndarray, contact: np.ndarray, body: np.ndarray | None = None
                 ) -> np.ndarray:
    """(T,) root height shift: puts the lowest contacting foot point (``low`` (T, 2)) on the
    floor in contact frames, interpolates in between (held at the ends), then lifts any frame
    whose lowest foot point, or body point (``body`` (T,)), would be under the floor. Without
    contacts, one shift puts the clip's lowest foot point on the floor."""
    t = np.arange(low.shape[0])
    lowest = low.min(axis=1)
    any_contact = contact.any(axis=1)
    if any_contact.any():
        touching = np.where(contact, low, np.inf).min(axis=1)
        shift = np.interp(t, t[any_contact], -touching[any_contact])
    else:
        shift = np.full(t.shape, -lowest.min())
    if body is not None:
        lowest = np.minimum(lowest, body)
    return np.maximum(shift, -lowest)


def quality(spec: RobotSpec, qpos: np.ndarray, keypoint_pos: np.ndarray, targets: Targets,
            ground: GroundPoints, contact: np.ndarray, fps: float) -> dict:
    """The figures of one retargeted clip.

    Joint speeds (finite differences) show jumps (an IK branch flip) the velocity term did
    not prevent. Foot skating is the foot sites' horizontal speed in contact frames;
    ``source_ankle_speed_in_contact_m_s`` is the scaled human ankles' in the same frames (what
    the source itself slides).

    Args:
      qpos: (T, nq) final clip. keypoint_pos: (T, K, 3) the IK solution's keypoints (before the
        ground shift), compared with ``targets.pos``. ground: :func:`ground_points` of the
        final clip. contact: (T, 2) contact mask.
    """
    err = np.linalg.norm(keypoint_pos - targets.pos, axis=-1)  # (T, K)
    q = qpos[:, FREE_JOINT_QPOS:]
    excess = np.maximum(spec.joint_range[:, 0] - q, q - spec.joint_range[:, 1])
    speed = np.linalg.norm(finite_difference(ground.feet_xy, 1.0 / fps), axis=-1)  # (T, 2)
    skate = speed[contact]
    joint_speed = np.abs(finite_difference(q, 1.0 / fps))  # (T, J) rad/s
    names = [k.name for k in targets.keypoints]
    ankles = [names.index(f"{side}_ankle") for side in ("left", "right")]
    source = np.linalg.norm(finite_difference(targets.pos[:, ankles, :2], 1.0 / fps), axis=-1)
    return {
        "frames": int(qpos.shape[0]),
        "fps": float(fps),
        "scale": targets.scale,
        "keypoint_err_mean_m": float(err.mean()),
        "keypoint_err_max_m": float(err.max()),
        "keypoint_err_mean_by_keypoint_m": {
            k.name: float(e) for k, e in zip(targets.keypoints, err.mean(axis=0), strict=True)},
        "joint_limit_violations": int((excess > JOINT_LIMIT_TOL).sum()),
        "joint_limit_max_excess_rad": float(max(excess.max(), 0.0)),
        "joint_speed_p99_rad_s": float(np.percentile(joint_speed, 99)),
        "joint_speed_max_rad_s": float(joint_speed.max()),
        "contact_fraction": float(contact.mean()),
        "foot_skating_mean_m_s": float(skate.mean()) if skate.size else 0.0,
        "foot_skating_max_m_s": float(skate.max()) if skate.size else 0.0,
        "source_ankle_speed_in_contact_m_s": float(source[contact].mean()) if skate.size
        else 0.0,
        "min_foot_height_m": float(ground.feet.min()),
        "min_body_height_m": float(ground.body.min()),
    }


@dataclasses.dataclass(frozen=True)
class RetargetResult:
    """What :func:`retarget` returns: the clip, its targets, the contact mask and the figures."""

    clip: MotionClip
    targets: Targets
    contact: np.ndarray
    metrics: dict


def retarget(motion: HumanMotion, joint_map: Mapping[str, str], spec: RobotSpec,
             cfg: RetargetConfig = RetargetConfig()) -> RetargetResult:
    """Retarget ``motion`` onto ``spec``'s robot (see the module docstring)."""
    model = spec.mj_model()
    targets = keypoint_targets(motion, joint_map, robot_keypoints(spec), model, cfg.scale)
    ik = KeypointIK(model, targets.keypoints, spec.joint_range, cfg.ik)
    q0 = spec.default_qpos.copy()
    pelvis = targets.keypoints[0]  # robot_keypoints puts the pelvis first
    q0[3:7] = targets.quat[0, 0]
    q0[:3] = targets.pos[0, 0] - quat_to_matrix(q0[3:7]) @ np.array(pelvis.offset)
    qpos = ik.solve(q0, targets.pos, targets.quat)
    keypoint_pos = np.stack([ik.points(q)[0] for q in qpos])
    ground = ground_points(spec, model, qpos)
    contact = foot_contacts(ground.feet, ground.feet_xy, motion.fps, cfg)
    if cfg.ground:
        qpos[:, 2] += ground_shift(ground.feet, contact, ground.body)
        ground = ground_points(spec, model, qpos)
    clip = checked_clip(name=motion.name, source=motion.source, fps=motion.fps,
                        root_pos=qpos[:, :3], root_quat=qpos[:, 3:7],
                        joint_pos=qpos[:, FREE_JOINT_QPOS:], num_joints=spec.num_joints,
                        joint_names=spec.joint_names)
    metrics = quality(spec, qpos, keypoint_pos, targets, ground, contact, motion.fps)
    return RetargetResult(clip, targets, contact, metrics)


__all__ = [
    "REQUIRED",
    "GroundPoints",
    "RetargetConfig",
    "RetargetResult",
    "Targets",
    "foot_contacts",
    "ground_points",
    "ground_shift",
    "keypoint_targets",
    "quality",
    "retarget",
    "robot_keypoints",
]


# ------------------------------------------------------------------------- human input

def load_human(path, character=None, bvh_scale: float = 1.0, fps: float | None = None,
               skeleton_map: str | None = None, joint_map: Mapping[str, str] | None = None
               ) -> tuple[HumanMotion, dict[str, str]]:
    """A human motion file and its keypoint -> joint map, by suffix: ``.bvh`` (map: ``joint_map``,
    else the ``skeleton_map`` preset or the first preset that fits), else a DeepMimic clip
    (``character`` beside it by default)."""
    from pathlib import Path

    from ghost_jax.motion.bvh import bvh_joint_map, load_bvh
    from ghost_jax.motion.deepmimic import DEEPMIMIC_JOINT_MAP, load_deepmimic

    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(f"{path}: no such file")
    if path.suffix.lower() == ".bvh":
        motion = load_bvh(path, scale=bvh_scale, fps=fps)
        found = joint_map or bvh_joint_map(motion.skeleton, skeleton_map, str(path), REQUIRED)
    else:
        motion = load_deepmimic(path, character, fps=fps)
        found = joint_map or DEEPMIMIC_JOINT_MAP
    return motion, dict(found)
