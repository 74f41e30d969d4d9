"""BVH reader and writer: a round trip on a written file, FK of a hand-written pose, channel
orders, joint maps of common skeletons, and every error path."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ghost_jax.motion.bvh import bvh_joint_map, load_bvh, save_bvh
from ghost_jax.motion.clip import MotionFormatError
from ghost_jax.motion.retarget import REQUIRED
from ghost_jax.motion.skeleton import HumanMotion, Skeleton

HAND = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chain
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
100 200 300 0 0 0 90 0 0
0 0 0 0 0 90 90 90 0
"""


def test_fk_of_a_hand_written_pose(tmp_path):
    path = tmp_path / "hand.bvh"
    path.write_text(HAND)
    motion = load_bvh(path, scale=0.01)
    assert motion.skeleton.names == ("Hips", "Chain", "Chain_end")
    assert motion.fps == pytest.approx(25.0)
    pos, _ = motion.global_pose()
    # frame 0: Chain turned 90 degrees about z: its +y bone points to -x
    np.testing.assert_allclose(pos[0], [[1, 2, 3], [1, 2.1, 3], [0.9, 2.1, 3]], atol=1e-12)
    # frame 1: root Yrotation 90 (y bone unchanged); Chain Z90 then X90 (intrinsic): the bone
    # (0, 0.1, 0) -> Rx90 -> (0, 0, 0.1) -> Rz90 -> (0, 0, 0.1) -> root Ry90 -> (0.1, 0, 0)
    np.testing.assert_allclose(pos[1], [[0, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], atol=1e-12)


def _motion(rng, frames: int = 6) -> HumanMotion:
    names = ("Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftFoot_end", "RightUpLeg",
             "RightLeg", "RightFoot", "Spine", "Neck", "Neck_end")
    parents = np.array([-1, 0, 1, 2, 3, 0, 5, 6, 0, 8, 9])
    offsets = rng.normal(size=(len(names), 3))
    offsets[0] = 0.0
    skeleton = Skeleton(names, parents, offsets)
    quat = Rotation.random(frames * len(names), random_state=1).as_quat()[:, [3, 0, 1, 2]]
    quat = quat.reshape(frames, len(names), 4)
    quat[:, [4, 10]] = [1, 0, 0, 0]  # end sites carry no rotation
    local_pos = np.broadcast_to(offsets, (frames, len(names), 3)).copy()
    local_pos[:, 0] = rng.normal(size=(frames, 3))
    return HumanMotion("m", "m", skeleton, 50.0, local_pos, quat)


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "YZX", "ZYX"])
def test_round_trip(tmp_path, order):
    motion = _motion(np.random.default_rng(0))
    path = save_bvh(motion, tmp_path / "m.bvh", order=order, scale=0.01)
    assert f"CHANNELS 3 {' '.join(a + 'rotation' for a in order)}" in path.read_text()
    back = load_bvh(path, scale=0.01)
    assert back.skeleton.names == motion.skeleton.names
    np.testing.assert_array_equal(back.skeleton.parents, motion.skeleton.parents)
    np.testing.assert_allclose(back.skeleton.offsets, motion.skeleton.offsets, atol=1e-9)
    assert back.fps == pytest.approx(50.0)
    pos, rot = motion.global_pose()
    pos_b, rot_b = back.global_pose()
    np.testing.assert_allclose(pos_b, pos, atol=1e-7)
    np.testing.assert_allclose(rot_b, rot, atol=1e-7)


def test_joint_maps_of_common_skeletons():
    motion = _motion(np.random.default_rng(0))
    found = bvh_joint_map(motion.skeleton, required=("pelvis", "left_hip", "neck"))
    assert found["pelvis"] == "Hips" and found["left_ankle"] == "LeftFoot"
    assert found["neck"] == "Neck" and "left_wrist" not in found
    mixamo = Skeleton(tuple(f"mixamorig:{n}" for n in motion.skeleton.names),
                      motion.skeleton.parents, motion.skeleton.offsets)
    assert bvh_joint_map(mixamo, "cmu")["right_knee"] == "mixamorig:RightLeg"
    with pytest.raises(MotionFormatError, match="unknown skeleton: no joint map fits"):
        bvh_joint_map(motion.skeleton, source="m.bvh", required=(*REQUIRED, "left_wrist"))
    with pytest.raises(MotionFormatError, match="unknown skeleton map 'nope'"):
        bvh_joint_map(motion.skeleton, "nope")


@pytest.mark.parametrize(
    "edit, message",
    [
        (("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation"),
         "line 10: Chain: unknown channel 'End'"),
        (("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 2 Zrotation Xrotation"),
         "Chain: 2 rotation channels"),
        (("0 0 0 0 0 90 90 90 0", "0 0 0 0 0 90 90 90"), "line 20: 8 values, the hierarchy has 9"),
        (("0 0 0 0 0 90 90 90 0", "0 0 0 0 0 nan 90 90 0"), "line 20: NaN or inf"),
        (("0 0 0 0 0 90 90 90 0", "0 0 0 0 0 x 90 90 0"), "line 20: a value is not a number"),
        (("Frames: 2", "Frames: 3"), "Frames: 3 but 2 frame lines"),
        (("Frame Time: 0.04", "Frame Time: 0"), "line 18: Frame Time 0.0 must be > 0"),
        (("OFFSET 0 10 0\n    CHANNELS", "OFFSET 0 ten 0\n    CHANNELS"),
         "line 8: OFFSET Y of Chain must be a number"),
        (("MOTION", ""), "expected 'MOTION', found 'Frames:'"),
        (("HIERARCHY", "HIERARCY"), "line 1: expected 'HIERARCHY'"),
    ],
)
def test_bad_files(tmp_path, edit, message):
    path = tmp_path / "bad.bvh"
    path.write_text(HAND.replace(*edit))
    with pytest.raises(MotionFormatError, match=message) as err:
        load_bvh(path)
    assert str(path) in str(err.value)
