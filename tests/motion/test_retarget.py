"""Retargeting: IK on poses whose answer is known, joint limits, the ground pass, whole clips
(written here, and the real DeepMimic ones), the CLI and the skeleton drawing."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest
import tyro

from ghost_jax.cli.retarget import Retarget, run_retarget
from ghost_jax.eval.retarget_view import add_skeleton
from ghost_jax.motion.bvh import save_bvh
from ghost_jax.motion.clip import MotionFormatError
from ghost_jax.motion.deepmimic import DEEPMIMIC_JOINT_MAP, load_deepmimic
from ghost_jax.motion.formats import load_motion, save_canonical
from ghost_jax.motion.ik import IKConfig, Keypoint, KeypointIK
from ghost_jax.motion.retarget import (
    ground_points,
    ground_shift,
    load_human,
    retarget,
    robot_keypoints,
)
from ghost_jax.motion.skeleton import Skeleton
from ghost_jax.motion.validate import joint_limit_report
from ghost_jax.robots import load_robot
from ghost_jax.testing.human_motion import stepping_frames, write_character, write_clip

SPEC = load_robot("g1")
MODEL = SPEC.mj_model()
LEGS_WAIST = np.arange(15)  # both legs and the waist, robot order
CMU_NAMES = {"root": "Hips", "chest": "Spine", "neck": "Neck", "left_hip": "LeftUpLeg",
             "left_knee": "LeftLeg", "left_ankle": "LeftFoot", "left_shoulder": "LeftArm",
             "left_elbow": "LeftForeArm", "left_wrist": "LeftHand"}


def _known_pose(seed: int, spread: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = SPEC.default_qpos.copy()
    lo, hi = SPEC.joint_range.T
    q[7:] = np.clip(SPEC.default_joint_pos + rng.uniform(-spread, spread, 29), lo, hi)
    yaw = rng.uniform(-np.pi, np.pi)
    q[:3] = [0.3, -0.2, 0.74]
    q[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    return q


def _targets(ik: KeypointIK, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pos, rot = ik.points(qpos)
    quat = np.empty((len(rot), 4))
    for k, r in enumerate(rot):
        mujoco.mju_mat2Quat(quat[k], r.reshape(-1))
    return pos, quat


def _start(yaw_of: np.ndarray) -> np.ndarray:
    q0 = SPEC.default_qpos.copy()
    q0[:3] = yaw_of[:3] + np.array([0.05, 0.05, 0.0])
    q0[3:7] = yaw_of[3:7]
    return q0


def test_ik_recovers_a_known_configuration():
    # every body a position keypoint, leaf links and the trunk also an orientation one: unique
    names = SPEC.body_names
    kps = tuple(Keypoint(b, b, rot_weight=float(b.endswith(("yaw_link", "roll_link", "pelvis",
                                                             "torso_link")))) for b in names)
    ik = KeypointIK(MODEL, kps, SPEC.joint_range)
    for seed in range(3):
        truth = _known_pose(seed)
        pos, quat = _targets(ik, truth)
        q = ik.solve_frame(_start(truth), pos, quat, None, iters=200)
        np.testing.assert_allclose(ik.points(q)[0], pos, atol=1e-8)
        np.testing.assert_allclose(q[7:], truth[7:], atol=1e-6)
        np.testing.assert_allclose(q[:3], truth[:3], atol=1e-8)


def test_ik_with_the_human_keypoints():
    # the 15 human keypoints (+ toes) fix the legs and the waist; the wrists are not observed
    ik = KeypointIK(MODEL, robot_keypoints(SPEC), SPEC.joint_range)
    truth = _known_pose(7)
    pos, quat = _targets(ik, truth)
    q = ik.solve_frame(_start(truth), pos, quat, None, iters=200)
    assert np.abs(ik.points(q)[0] - pos).max() < 1e-7
    np.testing.assert_allclose(q[7:][LEGS_WAIST], truth[7:][LEGS_WAIST], atol=1e-5)
    # the restarts of the first frame never end worse than the plain start
    plain = ik.solve_frame(_start(truth), pos, quat, None, iters=40)
    best = ik.first_frame(_start(truth), pos, quat)
    assert ik.cost(best, pos, quat) <= ik.cost(plain, pos, quat) + 1e-12


def test_joint_limits_are_never_violated():
    ik = KeypointIK(MODEL, robot_keypoints(SPEC), SPEC.joint_range, IKConfig(iters=20))
    lo, hi = SPEC.joint_range.T
    frames = []
    for t in range(4):  # targets from poses up to 0.6 rad beyond the limits
        q = SPEC.default_qpos.copy()
        q[7:] = np.where(np.arange(29) % 2, hi + 0.15 * (t + 1), lo - 0.15 * (t + 1))
        frames.append(_targets(ik, q))
    pos = np.stack([f[0] for f in frames])
    quat = np.stack([f[1] for f in frames])
    qpos = ik.solve(SPEC.default_qpos, pos, quat)
    assert (qpos[:, 7:] >= lo).all() and (qpos[:, 7:] <= hi).all()
    assert np.isclose(qpos[:, 7:], lo).any() or np.isclose(qpos[:, 7:], hi).any()


def test_ground_shift_by_hand():
    low = np.array([[0.10, 0.30], [0.05, 0.20], [0.30, 0.30], [-0.02, 0.40], [0.50, 0.40]])
    contact = np.array([[1, 0], [0, 0], [0, 0], [1, 0], [0, 0]], bool)
    # contact frames 0, 3 put the contacting foot on the floor: -0.10, +0.02; frames 1, 2 are
    # interpolated (-0.06, -0.02), frame 4 holds +0.02; frame 1 would push its foot to -0.01:
    # lifted to -0.05
    np.testing.assert_allclose(ground_shift(low, contact), [-0.10, -0.05, -0.02, 0.02, 0.02])
    np.testing.assert_allclose(ground_shift(low, np.zeros_like(contact)), [0.02] * 5)
    # a hand 0.05 m under the floor in frame 2 (as the feet are placed) lifts it to +0.05
    body = np.array([1.0, 1.0, -0.05, 1.0, 1.0])
    np.testing.assert_allclose(ground_shift(low, contact, body), [-0.10, -0.05, 0.05, 0.02, 0.02])


def test_ground_points_against_corners_and_axis_samples():
    qpos = np.stack([_known_pose(s, spread=1.0) for s in range(3)])
    points = ground_points(SPEC, MODEL, qpos)
    data = mujoco.MjData(MODEL)
    floor = SPEC.floor_geom_id
    paired = {*MODEL.pair_geom1[MODEL.pair_geom2 == floor],
              *MODEL.pair_geom2[MODEL.pair_geom1 == floor]}
    body = [g for g in paired if g not in SPEC.foot_geom_ids]
    assert {MODEL.geom(int(g)).name for g in body} == {
        "pelvis_collision", "torso_collision", "left_hand_collision", "right_hand_collision"}
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(MODEL, data)
        lows = []
        for g in body:
            rot, centre = data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g]
            size = MODEL.geom_size[g]
            if MODEL.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:  # the 8 corners
                corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * size
                lows.append((centre + corners @ rot.T)[:, 2].min())
            else:  # capsule: the axis, finely sampled, less the radius
                axis = np.linspace(-size[1], size[1], 20001)[:, None] * rot[:, 2]
                lows.append((centre + axis)[:, 2].min() - size[0])
        assert points.body[t] == pytest.approx(min(lows), abs=1e-9)
        soles = data.geom_xpos[SPEC.foot_geom_ids, 2] - MODEL.geom_size[SPEC.foot_geom_ids, 0]
        assert points.feet[t].tolist() == [soles[:4].min(), soles[4:].min()]


@pytest.fixture()
def stepping(tmp_path):
    write_character(tmp_path / "humanoid3d_character.txt")
    return write_clip(tmp_path / "humanoid3d_step.txt", stepping_frames(10))


def test_retarget_a_written_clip(stepping, tmp_path):
    motion, joint_map = load_human(stepping)
    result = retarget(motion, joint_map, SPEC)
    m = result.metrics
    assert m["frames"] == 10 and m["joint_limit_violations"] == 0
    assert m["keypoint_err_mean_m"] < 0.06 and m["keypoint_err_max_m"] < 0.12
    assert abs(m["min_foot_height_m"]) < 1e-9  # a contact foot on the floor, none below
    assert m["contact_fraction"] > 0.3
    clip = result.clip
    assert not joint_limit_report(clip, SPEC)
    # stepping in place: the pelvis stays over the same spot, the knees bend in turn
    assert np.ptp(clip.root_pos[:, :2], axis=0).max() < 0.05
    knees = clip.joint_pos[:, list(SPEC.joint_names).index("left_knee_joint")]
    assert knees.max() - knees.min() > 0.4


def test_bvh_and_deepmimic_give_the_same_clip(stepping, tmp_path):
    dm = load_deepmimic(stepping)
    motion, joint_map = load_human(_cmu_bvh(stepping, tmp_path), bvh_scale=0.01)
    assert joint_map["left_hip"] == "LeftUpLeg"
    a = retarget(dm, DEEPMIMIC_JOINT_MAP, SPEC).clip
    b = retarget(motion, joint_map, SPEC).clip
    np.testing.assert_allclose(b.qpos(), a.qpos(), atol=1e-5)


def test_cli(stepping, tmp_path, capsys):
    out = tmp_path / "clip.npz"
    assert run_retarget(tyro.cli(Retarget, args=[str(stepping), "--out", str(out),
                                                 "--fps", "50"])) == 0
    assert "keypoint error" in capsys.readouterr().out
    clip = load_motion(out, SPEC)
    assert clip.fps == 50.0 and clip.num_frames == 16  # 9/30 s at 50 fps
    bad = tmp_path / "bad.txt"
    bad.write_text('{"Frames": [[1, 2]')
    assert run_retarget(tyro.cli(Retarget, args=[str(bad), "--out", str(out)])) == 2
    assert f"{bad}: line 1: not valid JSON" in capsys.readouterr().err


def _cmu_bvh(stepping, tmp_path, rename=None):
    dm = load_deepmimic(stepping)
    names = {**CMU_NAMES, **{k.replace("left", "right"): v.replace("Left", "Right")
                             for k, v in CMU_NAMES.items()}}
    names.update(rename or {})
    sk = dm.skeleton
    cmu = dataclasses.replace(dm, skeleton=Skeleton(tuple(names[n] for n in sk.names),
                                                    sk.parents, sk.offsets))
    return save_bvh(cmu, tmp_path / "step.bvh", order="ZXY", scale=0.01)


def test_cli_bvh_joint_maps(stepping, tmp_path, capsys):
    # LeftLeg renamed: no preset fits, the error names what is missing; a --joint-map fixes it
    path = _cmu_bvh(stepping, tmp_path, {"left_knee": "LeftShin"})
    out = tmp_path / "clip.npz"
    args = [str(path), "--out", str(out), "--bvh-scale", "0.01"]
    assert run_retarget(tyro.cli(Retarget, args=args)) == 2
    err = capsys.readouterr().err
    assert f"{path}: unknown skeleton" in err and "cmu lacks left_knee" in err
    joint_map = tmp_path / "map.json"  # the legs only, the shin by its new name
    joint_map.write_text(json.dumps({
        "pelvis": "Hips", "neck": "Neck", "left_hip": "LeftUpLeg", "left_knee": "LeftShin",
        "left_ankle": "LeftFoot", "right_hip": "RightUpLeg", "right_knee": "RightLeg",
        "right_ankle": "RightFoot"}))
    assert run_retarget(tyro.cli(Retarget, args=[*args, "--joint-map", str(joint_map),
                                                 "--json"])) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["joint_limit_violations"] == 0 and record["frames"] == 10
    assert set(record["keypoint_err_mean_by_keypoint_m"]) == {
        "pelvis", "neck", "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee",
        "right_ankle"}
    assert load_motion(out, SPEC).num_frames == 10


def test_cli_image_and_video(stepping, tmp_path, capsys):
    from ghost_jax.eval.video import NoGLBackend, gl_context

    try:
        gl_context(64, 64)[0].free()
    except NoGLBackend as err:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {err}")
    image, video = tmp_path / "frame.png", tmp_path / "side.gif"
    args = [str(stepping), "--out", str(tmp_path / "c.npz"), "--image", str(image),
            "--image-frame", "3", "--video", str(video)]
    assert run_retarget(tyro.cli(Retarget, args=args)) == 0
    from PIL import Image

    with Image.open(image) as img:
        pixels = np.asarray(img)
    assert pixels.shape == (360, 480, 3)
    skeleton = (pixels[..., 0] > 200) & (pixels[..., 1] > 100) & (pixels[..., 2] < 90)
    assert skeleton.sum() > 200  # the orange skeleton is in the picture
    with Image.open(video) as gif:
        assert gif.n_frames == 10


def test_unknown_skeleton_mapping(stepping):
    motion, joint_map = load_human(stepping)
    del joint_map["left_knee"]
    with pytest.raises(MotionFormatError, match=r"joint map lacks \['left_knee'\]"):
        retarget(motion, joint_map, SPEC)
    with pytest.raises(MotionFormatError, match="names joints the skeleton lacks"):
        retarget(motion, {**joint_map, "left_knee": "knee"}, SPEC)


def test_skeleton_geoms():
    scene = mujoco.MjvScene(MODEL, maxgeom=40)
    parents = np.array([-1, 0, 1, 0])
    pos = np.array([[0, 0, 1.0], [0, 0.1, 0.5], [0, 0.1, 0.0], [0, -0.1, 0.5]])
    assert add_skeleton(scene, pos, parents) == 7  # 4 joints + 3 bones
    bone = scene.geoms[2]  # joint 1's bone, from joint 0 to joint 1
    assert bone.type == mujoco.mjtGeom.mjGEOM_CAPSULE
    np.testing.assert_allclose(bone.pos, 0.5 * (pos[0] + pos[1]), atol=1e-6)


def test_real_clip(shared_data_dir, tmp_path):
    path = shared_data_dir / "deepmimic" / "humanoid3d_walk.txt"
    motion, joint_map = load_human(path)
    result = retarget(motion, joint_map, SPEC)
    m = result.metrics
    assert m["joint_limit_violations"] == 0 and m["min_foot_height_m"] > -1e-9
    assert m["min_body_height_m"] > -1e-9
    assert m["keypoint_err_mean_m"] < 0.06
    clip = load_motion(save_canonical(result.clip, tmp_path / "walk.npz", SPEC), SPEC)
    np.testing.assert_array_equal(clip.joint_pos, result.clip.joint_pos)
    assert clip.root_pos[-1, 0] - clip.root_pos[0, 0] > 0.5  # walks forward (+x)
