"""Motion file loaders: hand-made files for every format and error path, then the real data."""

from __future__ import annotations

import gzip
import json
import pickle
import types
import warnings
from pathlib import Path

import numpy as np
import pytest

from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.formats import (
    CANONICAL_FORMAT,
    G1_JOINT_NAMES,
    load_canonical,
    load_csv,
    load_motion,
    load_pickle,
    save_canonical,
)
from ghost_jax.motion.safe_pickle import safe_load
from ghost_jax.motion.validate import MotionWarning, joint_limit_report

# Menagerie G1 joint limits (rad), G1_JOINT_NAMES order.
G1_RANGE = np.array(
    [(-2.5307, 2.8798), (-0.5236, 2.9671), (-2.7576, 2.7576), (-0.087267, 2.8798),
     (-0.87267, 0.5236), (-0.2618, 0.2618), (-2.5307, 2.8798), (-2.9671, 0.5236),
     (-2.7576, 2.7576), (-0.087267, 2.8798), (-0.87267, 0.5236), (-0.2618, 0.2618),
     (-2.618, 2.618), (-0.52, 0.52), (-0.52, 0.52), (-3.0892, 2.6704), (-1.5882, 2.2515),
     (-2.618, 2.618), (-1.0472, 2.0944), (-1.97222, 1.97222), (-1.61443, 1.61443),
     (-1.61443, 1.61443), (-3.0892, 2.6704), (-2.2515, 1.5882), (-2.618, 2.618),
     (-1.0472, 2.0944), (-1.97222, 1.97222), (-1.61443, 1.61443), (-1.61443, 1.61443)]
)  # fmt: skip
WRISTS = np.array([19, 20, 21, 26, 27, 28])
DEFAULT = np.linspace(-0.3, 0.3, 29)  # distinct per joint, nonzero wrists: fills are visible


def fake_spec() -> types.SimpleNamespace:
    """The RobotSpec fields the loaders read, without compiling the MJCF."""
    return types.SimpleNamespace(
        name="g1-fake",
        joint_names=G1_JOINT_NAMES,
        joint_range=G1_RANGE.copy(),
        default_joint_pos=DEFAULT.copy(),
        wrist_joint_idx=WRISTS.copy(),
        num_joints=29,
        root_body="pelvis",
    )


SPEC = fake_spec()


def motion(t: int = 20) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(root_pos (T,3), root_quat wxyz (T,4), joint_pos (T,29)), smooth and inside the limits."""
    s = np.linspace(0.0, 1.0, t)
    root_pos = np.stack([0.3 * s, 0.1 * np.sin(3 * s), 0.78 + 0.02 * s], axis=1)
    yaw = 0.8 * s
    root_quat = np.stack([np.cos(yaw / 2), 0 * s, 0 * s, np.sin(yaw / 2)], axis=1)
    mid = G1_RANGE.mean(axis=1)
    joint_pos = mid + 0.1 * np.sin(np.outer(s, np.arange(1, 30)))
    return root_pos, root_quat, joint_pos


def csv_table(t: int = 20) -> np.ndarray:
    """(T, 36) CSV rows: root xyz, quat xyzw, 29 joints."""
    pos, quat, q = motion(t)
    return np.concatenate([pos, quat[:, [1, 2, 3, 0]], q], axis=1)


def write_csv(path: Path, rows: list[list[str]] | np.ndarray) -> Path:
    text = "\n".join(",".join(f"{v:.9f}" if not isinstance(v, str) else v for v in r) for r in rows)
    data = (text + "\n").encode()
    path.write_bytes(gzip.compress(data) if path.name.endswith(".gz") else data)
    return path


def rows_of(table: np.ndarray) -> list[list]:
    return [list(r) for r in table]


# ---------------------------------------------------------------------------------------- CSV


def test_csv_loads_converts_quat_and_keeps_every_row(tmp_path):
    table = csv_table(25)
    path = write_csv(tmp_path / "wave.csv", table)
    (tmp_path / "wave.json").write_text(json.dumps({"fps": 50, "text": "wave the hand"}))
    clip = load_motion(path, SPEC)
    pos, quat, q = motion(25)
    assert isinstance(clip, MotionClip) and clip.name == "wave" and clip.text == "wave the hand"
    assert clip.fps == 50.0 and clip.num_frames == 25
    assert clip.joint_pos.dtype == np.float64 and clip.joint_pos.shape == (25, 29)
    np.testing.assert_allclose(clip.root_pos, pos, atol=1e-8)
    np.testing.assert_allclose(clip.root_quat, quat, atol=1e-8)  # xyzw -> wxyz
    np.testing.assert_allclose(clip.joint_pos, q, atol=1e-8)


def test_csv_gz_with_fps_argument(tmp_path):
    path = write_csv(tmp_path / "clip.csv.gz", csv_table(10))
    clip = load_motion(path, SPEC, fps=60)
    assert clip.name == "clip" and clip.fps == 60.0 and clip.num_frames == 10


@pytest.mark.parametrize("sidecar", ["clip.fps", "fps.txt", "clip.json"])
def test_csv_fps_sidecars(tmp_path, sidecar):
    path = write_csv(tmp_path / "clip.csv.gz", csv_table(5))
    (tmp_path / sidecar).write_text('{"fps": 30}' if sidecar.endswith(".json") else "30\n")
    assert load_csv(path, SPEC).fps == 30.0
    with pytest.warns(MotionWarning, match=r"instead of the file's 30"):
        assert load_csv(path, SPEC, fps=60).fps == 60.0


def test_csv_sidecar_text(tmp_path):
    path = write_csv(tmp_path / "clip.csv.gz", csv_table(5))
    (tmp_path / "clip.json").write_text('{"fps": 30, "text": null}')
    assert load_csv(path, SPEC).text == ""  # not "None"
    (tmp_path / "clip.json").write_text('{"fps": 30, "text": "a person waves"}')
    assert load_csv(path, SPEC).text == "a person waves"
    (tmp_path / "clip.json").write_text('{"fps": 30, "text": ["wave"]}')
    with pytest.raises(MotionFormatError, match=r"clip.json: text must be a string, got list"):
        load_csv(path, SPEC)


def test_csv_without_fps_is_an_error(tmp_path):
    path = write_csv(tmp_path / "clip.csv", csv_table(5))
    with pytest.raises(MotionFormatError, match=r"clip.csv: no frame rate: pass --fps or add a"):
        load_motion(path, SPEC)


def test_csv_wrong_column_count_names_line(tmp_path):
    rows = rows_of(csv_table(20))
    rows[11] = rows[11][:35]
    path = write_csv(tmp_path / "short.csv", rows)
    with pytest.raises(MotionFormatError) as err:
        load_csv(path, SPEC, fps=30)
    msg = str(err.value)
    assert str(path) in msg
    assert "line 12: 35 columns, expected 36 (root xyz, quat xyzw, 29 joints)" in msg


def test_csv_non_numeric_cell_names_line_and_column(tmp_path):
    rows = rows_of(csv_table(8))
    rows[2][9] = "abc"
    path = write_csv(tmp_path / "bad.csv", rows)
    with pytest.raises(MotionFormatError, match=r"line 3, column 10 \(left_hip_yaw_joint\): 'abc'"):
        load_csv(path, SPEC, fps=30)
    header = write_csv(tmp_path / "header.csv", [["x"] * 36, *rows_of(csv_table(4))])
    with pytest.raises(MotionFormatError, match=r"line 1.*no header row"):
        load_csv(header, SPEC, fps=30)


def test_csv_nan_names_line_and_column(tmp_path):
    table = csv_table(10)
    table[4, 5] = np.nan
    path = write_csv(tmp_path / "nan.csv", rows_of(table))
    with pytest.raises(
        MotionFormatError, match=r"nan.csv: line 5: value column 6 \(quat_z\) is nan"
    ):
        load_csv(path, SPEC, fps=30)


def test_csv_blank_line_inside_is_an_error_trailing_is_not(tmp_path):
    good = tmp_path / "ok.csv"
    write_csv(good, csv_table(6))
    good.write_text(good.read_text() + "\n\n")
    assert load_csv(good, SPEC, fps=30).num_frames == 6
    lines = good.read_text().splitlines()
    bad = tmp_path / "gap.csv"
    bad.write_text("\n".join([*lines[:3], "", *lines[3:]]))
    with pytest.raises(MotionFormatError, match=r"line 4: empty line"):
        load_csv(bad, SPEC, fps=30)
    (tmp_path / "empty.csv").write_text("\n")
    with pytest.raises(MotionFormatError, match=r"empty file"):
        load_csv(tmp_path / "empty.csv", SPEC, fps=30)


def test_csv_close_quats_warn_and_renormalise(tmp_path):
    table = csv_table(10)
    table[:, 3:7] *= 1.004
    path = write_csv(tmp_path / "q.csv", table)
    with pytest.warns(MotionWarning, match=r"renormalised root quaternions of 10 frame\(s\)"):
        clip = load_csv(path, SPEC, fps=30)
    np.testing.assert_allclose(np.linalg.norm(clip.root_quat, axis=1), 1.0, atol=1e-12)


def test_csv_far_quats_are_an_error(tmp_path):
    table = csv_table(10)
    table[6, 3:7] *= 1.2
    path = write_csv(tmp_path / "q.csv", table)
    with pytest.raises(MotionFormatError, match=r"line 7: root quaternion norm 1.2"):
        load_csv(path, SPEC, fps=30)


def test_csv_single_frame_is_too_short(tmp_path):
    path = write_csv(tmp_path / "one.csv", csv_table(1))
    with pytest.raises(MotionFormatError, match=r"1 frame"):
        load_csv(path, SPEC, fps=30)


# ------------------------------------------------------------------------------------- pickle


def gmt_dict(t: int = 12, dofs: int = 23) -> dict:
    pos, quat, q = motion(t)
    keep = [j for j in range(29) if j not in WRISTS] if dofs == 23 else list(range(29))
    return {
        "fps": 30,
        "root_pos": pos.astype(np.float32),
        "root_rot": quat[:, [1, 2, 3, 0]].astype(np.float32),
        "dof_pos": q[:, keep].astype(np.float32),
        "local_body_pos": np.zeros((t, 38, 3), np.float32),
        "link_body_list": ["pelvis", "torso_link"],
    }


def test_pickle_23_dof_fills_wrists_with_defaults(tmp_path):
    path = tmp_path / "walk.pkl"
    path.write_bytes(pickle.dumps(gmt_dict(12, 23)))
    clip = load_motion(path, SPEC)
    _, quat, q = motion(12)
    assert clip.fps == 30.0 and clip.joint_pos.shape == (12, 29)
    np.testing.assert_array_equal(clip.joint_pos[:, WRISTS], np.tile(DEFAULT[WRISTS], (12, 1)))
    others = [j for j in range(29) if j not in WRISTS]
    np.testing.assert_allclose(clip.joint_pos[:, others], q[:, others], atol=1e-6)
    np.testing.assert_allclose(clip.root_quat, quat, atol=1e-6)


def test_pickle_29_dof_and_joblib_style_wrapper(tmp_path):
    path = tmp_path / "moves.pickle"
    path.write_bytes(pickle.dumps({"dance_01": gmt_dict(9, 29)}, protocol=2))
    clip = load_motion(path, SPEC)
    assert clip.name == "dance_01"
    np.testing.assert_allclose(clip.joint_pos, motion(9)[2], atol=1e-6)


def test_pickle_layout_errors(tmp_path):
    bad = gmt_dict(5, 23)
    bad["dof_pos"] = bad["dof_pos"][:, :20]
    (tmp_path / "a.pkl").write_bytes(pickle.dumps(bad))
    with pytest.raises(MotionFormatError, match=r"has 20 joints, expected 29 \(or 23"):
        load_pickle(tmp_path / "a.pkl", SPEC)
    no_rot = gmt_dict(5)
    del no_rot["root_rot"]
    (tmp_path / "b.pkl").write_bytes(pickle.dumps(no_rot))
    with pytest.raises(MotionFormatError, match=r"missing keys \['root_rot'\]"):
        load_pickle(tmp_path / "b.pkl", SPEC)
    no_fps = gmt_dict(5)
    del no_fps["fps"]
    (tmp_path / "c.pkl").write_bytes(pickle.dumps(no_fps))
    with pytest.raises(MotionFormatError, match=r"no frame rate"):
        load_pickle(tmp_path / "c.pkl", SPEC)
    assert load_pickle(tmp_path / "c.pkl", SPEC, fps=25).fps == 25.0
    (tmp_path / "d.pkl").write_bytes(pickle.dumps([1, 2, 3]))
    with pytest.raises(MotionFormatError, match=r"expected a dict"):
        load_pickle(tmp_path / "d.pkl", SPEC)


# ---------------------------------------------------------------------------------------- npz


def beyondmimic(path: Path, t: int = 15, **override) -> Path:
    pos, quat, q = motion(t)
    body_pos = np.concatenate([pos[:, None], pos[:, None] + 0.1], axis=1)
    body_quat = np.concatenate([quat[:, None], quat[:, None]], axis=1)
    arrays = dict(
        fps=np.array([50.0]), joint_pos=q.astype(np.float32), joint_vel=np.zeros_like(q),
        body_pos_w=body_pos.astype(np.float32), body_quat_w=body_quat.astype(np.float32),
    )  # fmt: skip
    arrays.update(override)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


def test_beyondmimic_npz(tmp_path):
    clip = load_motion(beyondmimic(tmp_path / "bm.npz"), SPEC)
    pos, quat, q = motion(15)
    assert clip.fps == 50.0 and clip.name == "bm"
    np.testing.assert_allclose(clip.root_pos, pos, atol=1e-6)
    np.testing.assert_allclose(clip.root_quat, quat, atol=1e-6)
    np.testing.assert_allclose(clip.joint_pos, q, atol=1e-6)
    # an explicit rate wins over the file's (an fps array of shape (1,), as BeyondMimic writes)
    with pytest.warns(MotionWarning, match=r"using fps=60 instead of the file's 50"):
        assert load_motion(tmp_path / "bm.npz", SPEC, fps=60).fps == 60.0
    # a default rate (the CLIs' --fps: "files that carry none") leaves the file's alone
    assert load_motion(tmp_path / "bm.npz", SPEC, default_fps=60).fps == 50.0
    assert load_motion(beyondmimic(tmp_path / "n.npz", fps=None), SPEC, default_fps=60).fps == 60


def test_load_clips_fps_is_the_rate_of_files_that_carry_none(tmp_path, recwarn):
    """``load_clips``' fps (every CLI's --fps and a run's recorded rate at playback) applies to
    files without a rate only: a 50 fps file stays at 50, with no override warning."""
    from ghost_jax.motion.library import load_clips

    with_rate = beyondmimic(tmp_path / "bm.npz")
    without = beyondmimic(tmp_path / "n.npz", fps=None)
    clips = load_clips(SPEC, (str(with_rate), str(without)), 60.0)
    assert [c.fps for c in clips] == [50.0, 60.0]
    assert not [w for w in recwarn if issubclass(w.category, MotionWarning)]


def test_beyondmimic_npz_errors(tmp_path):
    with pytest.raises(MotionFormatError, match=r"no 'body_quat_w': cannot get the root orient"):
        load_motion(beyondmimic(tmp_path / "a.npz", body_quat_w=None), SPEC)
    with pytest.raises(MotionFormatError, match=r"b.npz: has 23 joints, expected 29"):
        load_motion(beyondmimic(tmp_path / "b.npz", joint_pos=np.zeros((15, 23))), SPEC)
    with pytest.raises(MotionFormatError, match=r"no frame rate"):
        load_motion(beyondmimic(tmp_path / "c.npz", fps=None), SPEC)
    time = np.arange(15) / 50.0
    time[7] = time[6]
    with pytest.raises(MotionFormatError, match=r"frame 7: time .* does not increase"):
        load_motion(beyondmimic(tmp_path / "d.npz", time=time), SPEC)
    nan = motion(15)[2]
    nan[3, 2] = np.inf
    with pytest.raises(MotionFormatError, match=r"frame 3: joint_pos column 2 \(left_hip_yaw"):
        load_motion(beyondmimic(tmp_path / "e.npz", joint_pos=nan), SPEC)
    with pytest.raises(MotionFormatError, match=r"fps must be > 0"):
        load_motion(beyondmimic(tmp_path / "f.npz", fps=np.array([0.0])), SPEC)


# ---------------------------------------------------------------------------------- canonical


def a_clip(t: int = 12) -> MotionClip:
    pos, quat, q = motion(t)
    return MotionClip("wave", "test", 50.0, pos, quat, q, text="wave the right hand")


def test_canonical_round_trip(tmp_path):
    clip = a_clip()
    path = save_canonical(clip, tmp_path / "out.npz", SPEC)
    back = load_motion(path, SPEC)
    assert (back.name, back.text, back.fps) == (clip.name, clip.text, clip.fps)
    for field in ("root_pos", "root_quat", "joint_pos"):
        np.testing.assert_array_equal(getattr(back, field), getattr(clip, field))
    with np.load(path, allow_pickle=False) as data:
        assert str(data["format"]) == CANONICAL_FORMAT
    assert not list(tmp_path.glob(".*tmp"))
    with pytest.raises(MotionFormatError, match=r"end in \.npz"):
        save_canonical(clip, tmp_path / "out.motion", SPEC)


def test_canonical_permuted_and_missing_joints(tmp_path):
    clip = a_clip()
    path = save_canonical(clip, tmp_path / "c.npz", SPEC)
    perm = np.random.default_rng(0).permutation(29)
    with np.load(path, allow_pickle=False) as data:
        arrays = dict(data)
    arrays["joint_names"] = arrays["joint_names"][perm]
    arrays["joint_pos"] = arrays["joint_pos"][:, perm]
    np.savez(tmp_path / "perm.npz", **arrays)
    np.testing.assert_array_equal(
        load_canonical(tmp_path / "perm.npz", SPEC).joint_pos, clip.joint_pos
    )
    arrays["joint_names"] = arrays["joint_names"][:28]
    arrays["joint_pos"] = arrays["joint_pos"][:, :28]
    np.savez(tmp_path / "miss.npz", **arrays)
    missing = G1_JOINT_NAMES[perm[28]]
    with pytest.raises(MotionFormatError, match=f"joints \\['{missing}'\\] are missing"):
        load_motion(tmp_path / "miss.npz", SPEC)
    arrays["format"] = np.array("ghost_jax.motion/9")
    np.savez(tmp_path / "v9.npz", **arrays)
    with pytest.raises(MotionFormatError, match=r"format 'ghost_jax.motion/9' is not supported"):
        load_motion(tmp_path / "v9.npz", SPEC)


# ----------------------------------------------------------------------------------- dispatch


def test_dispatch_errors(tmp_path):
    with pytest.raises(MotionFormatError, match=r"nope.csv: no such file"):
        load_motion(tmp_path / "nope.csv", SPEC)
    (tmp_path / "clip.bvh").write_text("HIERARCHY")
    with pytest.raises(MotionFormatError, match=r"unknown motion file type '.bvh'"):
        load_motion(tmp_path / "clip.bvh", SPEC)
    with pytest.raises(MotionFormatError, match=r"not a file"):
        load_motion(tmp_path, SPEC)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(MotionFormatError, match=r"junk.npz: not a readable npz"):
        load_motion(tmp_path / "junk.npz", SPEC)


def test_real_robot_joint_order_matches_published_g1():
    try:
        from ghost_jax.robots import load_robot

        spec = load_robot("g1")
    except Exception as err:  # the MJCF may not compile yet on a fresh branch
        pytest.skip(f"robots/g1 does not load: {err}")
    assert tuple(spec.joint_names) == G1_JOINT_NAMES
    assert [spec.joint_names[i] for i in spec.wrist_joint_idx] == [
        G1_JOINT_NAMES[i] for i in WRISTS
    ]
    np.testing.assert_allclose(spec.joint_range, G1_RANGE, atol=1e-5)  # the fake's limits


def test_load_motion_defaults_to_the_g1_spec(tmp_path):
    try:
        from ghost_jax.robots import load_robot

        spec = load_robot("g1")
    except Exception as err:
        pytest.skip(f"robots/g1 does not load: {err}")
    path = tmp_path / "gmt.pkl"
    path.write_bytes(pickle.dumps(gmt_dict(6, 23)))
    clip = load_motion(path)
    wrists = np.tile(spec.default_joint_pos[WRISTS], (6, 1))
    np.testing.assert_array_equal(clip.joint_pos[:, WRISTS], wrists)


# ---------------------------------------------------------------------------------- real data


def test_g1_moves_csvs(shared_data_dir):
    files = sorted(shared_data_dir.glob("g1_moves/*/*.csv.gz"))
    assert len(files) == 47
    with warnings.catch_warnings():
        warnings.simplefilter("error", MotionWarning)  # 6-decimal quats: renormalised silently
        clips = [load_motion(f, SPEC, fps=60) for f in files]
    for clip in clips:
        assert clip.fps == 60.0 and clip.num_frames > 100 and clip.joint_pos.shape[1] == 29
        np.testing.assert_allclose(np.linalg.norm(clip.root_quat, axis=1), 1.0, atol=1e-12)
        # the retargeter clamps to the G1 limits: at most rounding (8e-6 rad) beyond them
        assert joint_limit_report(clip, SPEC) == []


def test_gmt_pickles(shared_data_dir):
    files = sorted(shared_data_dir.glob("gmt/*.pkl"))
    assert len(files) == 8
    for f in files:
        with warnings.catch_warnings():
            # 7 of 8 files carry smoothed root quats (norm 0.947-0.997): renormalised, warned
            warnings.simplefilter("ignore", MotionWarning)
            clip = load_motion(f, SPEC)
        raw = safe_load(f)
        assert clip.fps == float(raw["fps"])  # ~30 (29.89-33.25), squat.pkl ~60
        assert clip.joint_pos.shape == (raw["dof_pos"].shape[0], 29)
        np.testing.assert_array_equal(
            clip.joint_pos[:, WRISTS], np.broadcast_to(DEFAULT[WRISTS], (clip.num_frames, 6))
        )
        np.testing.assert_allclose(np.linalg.norm(clip.root_quat, axis=1), 1.0, atol=1e-12)
        assert joint_limit_report(clip, SPEC) == []


@pytest.mark.parametrize("name", ["B_HandsUp", "M_ShortMove16"])
def test_fk_reference_npz_matches_csv(shared_data_dir, name):
    npz = load_motion(shared_data_dir / "g1_moves" / "fk_reference" / f"{name}.npz", SPEC)
    (csv_path,) = shared_data_dir.glob(f"g1_moves/*/{name}.csv.gz")
    csv = load_motion(csv_path, SPEC, fps=60)
    # DATASET_CARD: the npz has N = frames - 1 (velocities by finite differences): it is the
    # CSV without its last frame, so frame i aligns with CSV frame i for i < N.
    n = npz.num_frames
    assert npz.fps == 60.0 and n == csv.num_frames - 1
    np.testing.assert_allclose(npz.joint_pos, csv.joint_pos[:n], atol=1e-4)
    np.testing.assert_allclose(npz.root_pos, csv.root_pos[:n], atol=1e-4)
    dots = np.abs(np.sum(npz.root_quat * csv.root_quat[:n], axis=1))  # q and -q: same rotation
    np.testing.assert_allclose(dots, 1.0, atol=1e-4)
