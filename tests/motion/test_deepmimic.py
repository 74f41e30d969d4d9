"""DeepMimic humanoid3d reader: hand-computed FK, resampling, every error path, the real clips."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ghost_jax.motion.clip import MotionFormatError
from ghost_jax.motion.deepmimic import load_character, load_deepmimic
from ghost_jax.testing.human_motion import (
    FRAME_WIDTH,
    HUMANOID3D,
    stepping_frames,
    write_character,
    write_clip,
)

NAMES = [j[0] for j in HUMANOID3D]


@pytest.fixture()
def folder(tmp_path):
    write_character(tmp_path / "humanoid3d_character.txt")
    return tmp_path


def _frame(root=(1.0, 0.9, 0.0), root_quat=(1.0, 0.0, 0.0, 0.0), right_knee=0.0):
    frame = stepping_frames(1)[0]
    frame[1:4], frame[4:8] = list(root), list(root_quat)
    frame[20] = right_knee  # duration 1 + root 7 + chest, neck, right hip 12 -> column 20
    return frame


def test_fk_of_a_known_pose(folder):
    # frame 0: right knee bent 90 degrees (about z: the shank swings backwards, to -x)
    # frame 1: the root turned 90 degrees about y (up), knee straight
    half = np.sqrt(0.5)
    frames = [_frame(right_knee=-np.pi / 2), _frame(root_quat=(half, 0.0, half, 0.0))]
    frames = [[*f[:16], 1, 0, 0, 0, *f[20:]] for f in frames]  # right hip straight
    motion = load_deepmimic(write_clip(folder / "k.txt", frames))
    pos, _ = motion.global_pose()
    hip, knee, ankle = (NAMES.index(n) for n in ("right_hip", "right_knee", "right_ankle"))
    np.testing.assert_allclose(pos[0, hip], [1.0, 0.9, 0.09], atol=1e-12)
    np.testing.assert_allclose(pos[0, knee], [1.0, 0.9 - 0.42, 0.09], atol=1e-12)
    np.testing.assert_allclose(pos[0, ankle], [1.0 - 0.41, 0.9 - 0.42, 0.09],
                               atol=1e-12)
    # Ry(90): z -> x, so the right hip (+z) lies along +x and the leg still hangs straight down
    np.testing.assert_allclose(pos[1, hip], [1.0 + 0.09, 0.9, 0.0], atol=1e-12)
    np.testing.assert_allclose(pos[1, ankle], [1.0 + 0.09, 0.9 - 0.83, 0.0], atol=1e-12)
    assert motion.fps == pytest.approx(30.0)
    assert motion.name == "k"


def test_character_layout(folder):
    skeleton, types = load_character(folder / "humanoid3d_character.txt")
    assert skeleton.names == tuple(NAMES)
    assert types.count("spherical") == 8 and types.count("revolute") == 4
    assert FRAME_WIDTH == 1 + 7 + 8 * 4 + 4


def test_uneven_durations_are_resampled(folder):
    frames = stepping_frames(4)
    frames[1][0] = 2.0 / 30.0  # frame 1 lasts two frames: frame 2 is at t = 3/30
    for i, f in enumerate(frames):
        f[1] = [0.0, 1.0, 3.0, 4.0][i]  # root x at t = 0, 1/30, 3/30, 4/30
    motion = load_deepmimic(write_clip(folder / "u.txt", frames))
    assert motion.num_frames == 5 and motion.fps == pytest.approx(30.0)
    np.testing.assert_allclose(motion.local_pos[:, 0, 0], [0.0, 1.0, 2.0, 3.0, 4.0], atol=1e-9)


@pytest.mark.parametrize(
    "text, message",
    [
        ('{"Loop": "wrap", "Frames": [[1, 2,\n]]}', "line 2: not valid JSON"),
        ('{"Loop": "wrap"}', "no 'Frames'"),
        (json.dumps({"Frames": [[0.1] * 44, [0.1] * 43]}), r"Frames\[1\] has 43 values"),
        (json.dumps({"Frames": [[0.1] * 44, [0.1] * 43 + ["x"]]}), "not a number"),
        ('{"Frames": [' + ",".join(["[" + ",".join(["1"] * 30 + ["NaN"] + ["1"] * 13) + "]"] * 2)
         + "]}", r"Frames\[0\]\[30\] is nan"),
        (json.dumps({"Frames": [[0.1] * 44]}), "at least 2 frames"),
    ],
)
def test_bad_clips(folder, text, message):
    path = folder / "bad.txt"
    path.write_text(text)
    with pytest.raises(MotionFormatError, match=message) as err:
        load_deepmimic(path)
    assert str(path) in str(err.value)


def test_bad_values(folder):
    frames = stepping_frames(3)
    frames[1][0] = 0.0
    with pytest.raises(MotionFormatError, match=r"Frames\[1\]\[0\]: frame duration 0"):
        load_deepmimic(write_clip(folder / "d.txt", frames))
    frames = stepping_frames(3)
    frames[2][4:8] = [0.0, 0.0, 0.0, 0.0]
    with pytest.raises(MotionFormatError, match=r"Frames\[2\]: root quaternion has norm 0"):
        load_deepmimic(write_clip(folder / "q.txt", frames))


def test_missing_or_bad_character(tmp_path):
    clip = write_clip(tmp_path / "c.txt", stepping_frames(3))
    with pytest.raises(MotionFormatError, match="no character file"):
        load_deepmimic(clip)
    bad = tmp_path / "char.txt"
    bad.write_text(json.dumps({"Skeleton": {"Joints": [{"ID": 0, "Name": "root",
                                                        "Type": "ball", "Parent": -1}]}}))
    with pytest.raises(MotionFormatError, match=r"Joints\[0\]: Type 'ball'"):
        load_deepmimic(clip, character=bad)


def test_real_clips(shared_data_dir):
    folder = shared_data_dir / "deepmimic"
    skeleton, _ = load_character(folder / "humanoid3d_character.txt")
    # the test character has humanoid3d's joints in its order (its offsets are its own)
    assert list(skeleton.names) == NAMES
    clips = sorted(p for p in folder.glob("humanoid3d_*.txt") if "character" not in p.name)
    assert len(clips) == 20
    for path in clips:
        motion = load_deepmimic(path)
        pos, _ = motion.global_pose()
        ankles = pos[:, [NAMES.index("left_ankle"), NAMES.index("right_ankle")], 1]
        assert motion.num_frames >= 25
        assert ankles.min() > -0.02, path.name  # y up, the floor at y = 0
