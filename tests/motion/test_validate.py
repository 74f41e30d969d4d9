"""Validation helpers (every check's message, quaternion repair, joint-limit report) and the
restricted unpickler (malicious pickles refused and never run)."""

from __future__ import annotations

import builtins
import os
import pickle
import subprocess
import types
import warnings
from pathlib import Path

import numpy as np
import pytest

from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.formats import load_pickle
from ghost_jax.motion.safe_pickle import safe_load, safe_loads
from ghost_jax.motion.validate import (
    MIN_FRAMES,
    QUAT_NORM_TOL,
    MotionWarning,
    check_finite,
    check_fps,
    check_joint_count,
    check_num_frames,
    check_timestamps,
    checked_clip,
    format_joint_limit_report,
    joint_limit_report,
    normalize_quats,
    resolve_fps,
    root_height_range,
    to_robot_order,
)

NAMES = ("a_joint", "b_joint", "c_joint", "d_joint")


def small_spec() -> types.SimpleNamespace:
    """4 joints, limits ±1 rad (the last one [0, 2]), defaults 0.1..0.4."""
    return types.SimpleNamespace(
        joint_names=NAMES,
        joint_range=np.array([[-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0], [0.0, 2.0]]),
        default_joint_pos=np.array([0.1, 0.2, 0.3, 0.4]),
        wrist_joint_idx=np.array([3]),
        num_joints=4,
    )


def clip_of(joint_pos: np.ndarray, z: np.ndarray | None = None) -> MotionClip:
    t = joint_pos.shape[0]
    root_pos = np.zeros((t, 3))
    root_pos[:, 2] = 0.75 if z is None else z
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (t, 1))
    return MotionClip("c", "mem", 30.0, root_pos, quat, joint_pos)


@pytest.mark.parametrize("good", [60, 29.97, np.float32(50), np.array([60.0]), np.int64(30)])
def test_check_fps_accepts_numbers(good):
    assert check_fps(good, "f") == pytest.approx(float(np.asarray(good).reshape(-1)[0]))


@pytest.mark.parametrize(
    ("bad", "why"),
    [(0, "> 0"), (-30, "> 0"), (np.nan, "> 0"), (np.inf, "> 0"), ("60", "one number"),
     ([60, 30], "one number"), (None, "one number"), (True, "one number")],
)  # fmt: skip
def test_check_fps_rejects(bad, why):
    with pytest.raises(MotionFormatError, match=f"clip.csv: fps must be {why}"):
        check_fps(bad, "clip.csv")


def test_resolve_fps_order():
    assert resolve_fps(30, None, "f") == 30.0
    assert resolve_fps(None, 25, "f") == 25.0
    assert resolve_fps(30.0, 30, "f") == 30.0  # agrees: no warning
    with pytest.warns(MotionWarning, match="using fps=60 instead of the file's 30"):
        assert resolve_fps(30, 60, "f") == 60.0
    with pytest.raises(MotionFormatError, match="f: no frame rate: pass --fps or add a sidecar"):
        resolve_fps(None, None, "f")
    # a default is the rate of files that carry none: it never overrides the file's
    assert resolve_fps(None, None, "f", default_fps=60) == 60.0
    assert resolve_fps(50, None, "f", default_fps=60) == 50.0
    assert resolve_fps(None, 25, "f", default_fps=60) == 25.0  # explicit beats the default
    with pytest.raises(MotionFormatError, match="fps must be"):
        resolve_fps(None, None, "f", default_fps=-1)


def test_check_finite_names_first_frame_and_column():
    a = np.zeros((10, 4))
    a[6, 1] = np.inf
    a[3, 2] = np.nan
    with pytest.raises(MotionFormatError) as err:
        check_finite("joint_pos", a, "x.npz", column_names=NAMES)
    assert "x.npz: frame 3: joint_pos column 2 (c_joint) is nan (2 frame(s)" in str(err.value)
    with pytest.raises(MotionFormatError, match=r"line 4: q column 2 is nan"):
        check_finite("q", a, "x.csv", label=lambda i: f"line {i + 1}")
    check_finite("ok", np.ones((3, 3, 3)), "x")


def test_frame_and_joint_counts():
    check_num_frames(MIN_FRAMES, "f")
    with pytest.raises(MotionFormatError, match="f: 1 frame\\(s\\), a clip needs at least 2"):
        check_num_frames(1, "f")
    with pytest.raises(MotionFormatError, match="f: has 23 joints, expected 29"):
        check_joint_count(np.zeros((5, 23)), 29, "f")
    with pytest.raises(MotionFormatError, match="must be \\(T, J\\)"):
        check_joint_count(np.zeros(5), 29, "f")


def test_timestamps_must_increase():
    check_timestamps(np.arange(5) / 30.0, "f")
    with pytest.raises(MotionFormatError, match=r"frame 3: time 0\.1 does not increase"):
        check_timestamps(np.array([0.0, 0.1, 0.2, 0.1, 0.4]), "f")
    with pytest.raises(MotionFormatError, match="frame 1: time"):
        check_timestamps(np.array([0.0, 0.0, 0.2]), "f")
    with pytest.raises(MotionFormatError, match="time column 0 is nan"):
        check_timestamps(np.array([0.0, np.nan]), "f")


def unit_quats(t: int) -> np.ndarray:
    q = np.random.default_rng(1).normal(size=(t, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_quats_rounding_fixed_silently():
    q = unit_quats(50) * (1 + 1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = normalize_quats(q, "f")
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-14)
    exact = unit_quats(5)
    assert np.array_equal(normalize_quats(exact, "f"), exact)  # unit rows kept bit-exact


def test_quats_close_warn_with_count_and_deviation():
    q = unit_quats(50)
    q[10:13] *= 1.005
    with pytest.warns(MotionWarning, match=r"of 3 frame\(s\), max norm deviation 0.005"):
        out = normalize_quats(q, "f")
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-14)


@pytest.mark.parametrize("scale", [1 + 2 * QUAT_NORM_TOL, 0.5, 0.0])
def test_quats_far_are_errors(scale):
    q = unit_quats(20)
    q[7] *= scale
    with pytest.raises(MotionFormatError, match="f: frame 7: root quaternion norm"):
        normalize_quats(q, "f")


def test_quats_looser_tolerance_warns_instead():
    q = unit_quats(20) * 0.95  # GMT-like smoothed quaternions
    with pytest.raises(MotionFormatError):
        normalize_quats(q, "f")
    with pytest.warns(MotionWarning, match="20 frame"):
        normalize_quats(q, "f", tol=0.1)


def test_checked_clip_builds_float64_and_checks_shapes():
    t = 6
    kw = dict(name="n", source="s", fps=30, num_joints=4)
    clip = checked_clip(
        root_pos=np.zeros((t, 3), np.float32),
        root_quat=np.tile([1, 0, 0, 0], (t, 1)),  # int input is fine
        joint_pos=np.zeros((t, 4), np.float32),
        **kw,
    )
    assert clip.joint_pos.dtype == clip.root_quat.dtype == np.float64 and clip.fps == 30.0
    good = dict(root_pos=np.zeros((t, 3)), root_quat=np.tile([1.0, 0, 0, 0], (t, 1)))
    with pytest.raises(MotionFormatError, match="s: has 3 joints, expected 4"):
        checked_clip(**good, joint_pos=np.zeros((t, 3)), **kw)
    with pytest.raises(MotionFormatError, match="disagree on the frame count"):
        checked_clip(**good, joint_pos=np.zeros((t + 1, 4)), **kw)
    with pytest.raises(MotionFormatError, match="root_quat must be \\(T, 4\\)"):
        checked_clip(
            root_pos=good["root_pos"], root_quat=np.zeros((t, 3)), joint_pos=np.zeros((t, 4)), **kw
        )
    with pytest.raises(MotionFormatError, match="joint_pos must be real numbers"):
        checked_clip(**good, joint_pos=np.full((t, 4), "x"), **kw)


def test_to_robot_order():
    spec = small_spec()
    q = np.arange(8.0).reshape(2, 4)
    np.testing.assert_array_equal(to_robot_order(q, NAMES, spec, "f"), q)
    perm = [2, 0, 3, 1]
    np.testing.assert_array_equal(
        to_robot_order(q[:, perm], [NAMES[i] for i in perm], spec, "f"), q
    )
    filled = to_robot_order(q[:, :3], NAMES[:3], spec, "f", fill=spec.default_joint_pos)
    np.testing.assert_array_equal(filled[:, 3], [0.4, 0.4])
    with pytest.raises(MotionFormatError, match=r"joints \['d_joint'\] are missing"):
        to_robot_order(q[:, :3], NAMES[:3], spec, "f")
    with pytest.raises(MotionFormatError, match=r"joints \['zz'\] are not joints of the robot"):
        to_robot_order(q, [*NAMES[:3], "zz"], spec, "f")
    with pytest.raises(MotionFormatError, match=r"duplicated joint names \['a_joint'\]"):
        to_robot_order(q, ["a_joint", *NAMES[:3]], spec, "f")


def test_joint_limit_report_counts_but_never_clips():
    spec = small_spec()
    q = np.zeros((10, 4))
    q[2:5, 1] = 1.2  # b over its upper limit by 0.2 in 3 frames
    q[7, 3] = -0.0005  # d under its lower limit, but within tol
    q[8, 3] = -0.05  # d under by 0.05 in 1 frame
    clip = clip_of(q.copy())
    report = joint_limit_report(clip, spec)
    assert [r["joint"] for r in report] == ["b_joint", "d_joint"]
    b, d = report
    assert b["frames_violating"] == 3 and b["first_frame"] == 2
    assert b["max_violation_rad"] == pytest.approx(0.2)
    assert d["frames_violating"] == 1 and d["first_frame"] == 8
    assert d["max_violation_rad"] == pytest.approx(0.05)
    assert len(joint_limit_report(clip, spec, tol=0.1)) == 1
    np.testing.assert_array_equal(clip.joint_pos, q)  # untouched
    assert joint_limit_report(clip_of(np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))), spec) == []
    text = format_joint_limit_report(report, clip.num_frames)
    assert "b_joint: 3/10 frames, max 0.2000 rad" in text


def test_root_height_range():
    z = np.array([0.7, 0.75, 0.6, 0.8])
    assert root_height_range(clip_of(np.zeros((4, 4)), z)) == (0.6, 0.8)


# ------------------------------------------------------------------- restricted unpickler


class _Payload:
    def __init__(self, func, args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _payloads(marker: Path) -> dict[str, bytes]:
    return {
        "os.system": pickle.dumps(_Payload(os.system, (f"touch {marker}",))),
        "builtins.eval": pickle.dumps(_Payload(builtins.eval, (f"open({str(marker)!r}, 'w')",))),
        "subprocess.call": pickle.dumps({"x": _Payload(subprocess.call, (["touch", marker],))}),
        "builtins.getattr": pickle.dumps(_Payload(getattr, ("", "join"))),
    }  # fmt: skip


@pytest.mark.parametrize(
    "kind", ["os.system", "builtins.eval", "subprocess.call", "builtins.getattr"]
)
def test_malicious_pickle_is_refused_and_does_not_run(tmp_path, kind):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pkl"
    path.write_bytes(_payloads(marker)[kind])
    with pytest.raises(MotionFormatError) as err:
        load_pickle(path, small_spec())
    msg = str(err.value)
    assert str(path) in msg and "refusing to unpickle" in msg
    assert "only numpy arrays and plain containers are allowed" in msg
    assert not marker.exists()


def test_malicious_payload_is_real(tmp_path):
    """Control: the same eval payload through plain pickle does run (so the test above bites)."""
    marker = tmp_path / "pwned"
    pickle.loads(_payloads(marker)["builtins.eval"])
    assert marker.exists()


@pytest.mark.parametrize("protocol", range(6))
def test_safe_pickle_rebuilds_numpy_in_every_protocol(protocol):
    obj = {
        "a": np.arange(6, dtype=np.float32).reshape(2, 3),
        "s": np.float64(2.5),
        "i": np.int64(3),
        "names": np.array(["pelvis", "torso"]),
        "fortran": np.asfortranarray(np.arange(12.0).reshape(3, 4)),
        "empty": np.zeros((0, 29)),
        "nested": [1, 2.0, "x", (None, True), {"k": b"bytes"}, {1, 2}, 1 + 2j, bytearray(b"ab")],
    }
    back = safe_loads(pickle.dumps(obj, protocol=protocol))
    np.testing.assert_array_equal(back["a"], obj["a"])
    np.testing.assert_array_equal(back["fortran"], obj["fortran"])
    assert back["empty"].shape == (0, 29)
    assert back["a"].dtype == np.float32 and back["s"] == 2.5 and back["i"] == 3
    assert list(back["names"]) == ["pelvis", "torso"] and back["nested"] == obj["nested"]


@pytest.mark.parametrize(
    "payload",
    [
        b"c__builtin__\nbytearray\n(I400000000\ntR.",  # a 33-byte pickle asking for 400 MB
        b"c__builtin__\nbytes\n(I400000000\ntR.",
        b"cnumpy\nndarray\n((I100000\nI29\nttR.",  # ndarray called directly with a shape
        b"cnumpy.core.multiarray\n_reconstruct\n(cnumpy\nndarray\n(I100000\nI29\ntS'f'\ntR.",
    ],
    ids=["bytearray_length", "bytes_length", "ndarray_call", "reconstruct_shape"],
)
def test_safe_pickle_refuses_allocation_bombs(payload):
    """A few bytes may not allocate megabytes (the plain unpickler does: see the control)."""
    big = pickle.loads(payload)
    assert (big.nbytes if isinstance(big, np.ndarray) else len(big)) > 100 * len(payload)
    with pytest.raises(MotionFormatError, match=r"bomb.pkl: refusing to unpickle"):
        safe_loads(payload, source="bomb.pkl")


def test_safe_pickle_reports_corrupt_file(tmp_path):
    path = tmp_path / "cut.pkl"
    path.write_bytes(pickle.dumps({"dof_pos": np.zeros((40, 23))})[:50])
    with pytest.raises(MotionFormatError, match=r"cut.pkl: not a readable pickle"):
        safe_load(path)
