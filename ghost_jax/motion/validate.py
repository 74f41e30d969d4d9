"""Checks every motion loader applies, plus reports (joint limits, root height) that never fail.

Errors raise :class:`MotionFormatError` naming the source, the frame (0-based index, or whatever
``frame_label`` a loader passes, e.g. the 1-based CSV line) and the field. Small quaternion norm
errors are repaired with a :class:`MotionWarning`. Joint-limit violations are only *reported*:
real retargeted data slightly exceeds the MJCF limits, and no loader drops or clips frames.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from ghost_jax.motion.clip import MotionClip, MotionFormatError

MIN_FRAMES = 2  # a clip needs at least two frames to define a velocity
QUAT_NORM_TOL = 1e-2  # |‖q‖ - 1| above this is an error, not a rounding issue
# GMT pickles store smoothed, non-unit root quaternions (norms 0.947-0.997 measured, smooth
# after renormalising); their loader accepts this much, with a warning.
LOOSE_QUAT_NORM_TOL = 0.1
QUAT_SILENT_TOL = 1e-4  # below this, renormalise silently (6-decimal CSVs, float32 files)
JOINT_LIMIT_TOL = 1e-3  # rad, slack before a joint counts as out of range
NO_FPS_HINT = 'pass --fps or add a sidecar (<stem>.json with {"fps": ...}, <stem>.fps or fps.txt)'

FrameLabel = Callable[[int], str]


class MotionWarning(UserWarning):
    """A motion file was usable but had to be repaired (e.g. quaternions renormalised)."""


class SpecLike(Protocol):
    """The RobotSpec fields the motion code uses (a real RobotSpec, or a test double)."""

    joint_names: Sequence[str]
    joint_range: np.ndarray  # (J, 2)
    default_joint_pos: np.ndarray  # (J,)
    wrist_joint_idx: np.ndarray  # (6,)


def frame_label(i: int) -> str:
    """Default label: 0-based frame index."""
    return f"frame {i}"


def check_fps(fps: Any, source: str) -> float:
    """``fps`` as a positive finite float; accepts python/numpy scalars and size-1 arrays."""
    arr = np.asarray(fps)
    real = np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    if arr.size != 1 or not real:
        raise MotionFormatError(f"{source}: fps must be one number, got {fps!r}")
    value = float(arr.reshape(-1)[0])
    if not (np.isfinite(value) and value > 0):
        raise MotionFormatError(f"{source}: fps must be > 0, got {value}")
    return value


def resolve_fps(file_fps: Any, fps: float | None, source: str, hint: str = NO_FPS_HINT,
                default_fps: float | None = None) -> float:
    """Explicit ``fps`` wins (warning if the file disagrees), else the file's, else
    ``default_fps`` (the rate of files that carry none), else an error."""
    if fps is None and file_fps is None and default_fps is not None:
        return check_fps(default_fps, source)
    if fps is not None:
        fps = check_fps(fps, source)
        file_value = None if file_fps is None else check_fps(file_fps, source)
        if file_value is not None and not np.isclose(file_value, fps, rtol=1e-9):
            warnings.warn(
                f"{source}: using fps={fps:g} instead of the file's {file_value:g}",
                MotionWarning,
                stacklevel=3,
            )
        return fps
    if file_fps is None:
        raise MotionFormatError(f"{source}: no frame rate: {hint}")
    return check_fps(file_fps, source)


def check_text(value: Any, source: str) -> str:
    """A clip's text: a string, or ``""`` when absent (``None``); anything else is an error."""
    if value is None:
        return ""
    if not isinstance(value, str):
        raise MotionFormatError(f"{source}: text must be a string, got {type(value).__name__}")
    return str(value)


def real_array(value: Any, field: str, source: str) -> np.ndarray:
    """``value`` as a float64 array; integer or float input only (no strings, objects)."""
    a = np.asarray(value)
    if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise MotionFormatError(f"{source}: {field} must be real numbers, got dtype {a.dtype}")
    return a.astype(np.float64)


def to_robot_order(
    joint_pos: Any,
    names: Sequence[str],
    spec: SpecLike,
    source: str,
    fill: np.ndarray | None = None,
) -> np.ndarray:
    """(T, len(names)) columns named ``names`` -> (T, J) in ``spec.joint_names`` order.

    Spec joints absent from ``names`` take ``fill[j]`` (J,) when given, else it is an error;
    names the spec lacks or duplicated names are always errors.
    """
    q = real_array(joint_pos, "joint_pos", source)
    names = [str(n) for n in names]
    check_joint_count(q, len(names), source)
    robot = [str(n) for n in spec.joint_names]
    dup = sorted({n for n in names if names.count(n) > 1})
    unknown = [n for n in names if n not in robot]
    missing = [n for n in robot if n not in names]
    if dup:
        raise MotionFormatError(f"{source}: duplicated joint names {dup}")
    if unknown:
        raise MotionFormatError(f"{source}: joints {unknown} are not joints of the robot")
    if missing and fill is None:
        raise MotionFormatError(f"{source}: joints {missing} are missing")
    if not missing and names == robot:
        return q
    out = np.empty((q.shape[0], len(robot)))
    for j, n in enumerate(robot):
        out[:, j] = q[:, names.index(n)] if n in names else fill[j]
    return out


def check_finite(
    field: str,
    array: np.ndarray,
    source: str,
    *,
    label: FrameLabel = frame_label,
    column_names: Sequence[str] | None = None,
    first_column: int = 0,
) -> None:
    """Raise on the first NaN/inf in ``array`` (T, ...): names the frame, field and column.

    Columns are numbered from ``first_column`` (1 for CSV files, as their lines are).
    """
    bad = ~np.isfinite(array)
    if not bad.any():
        return
    flat = bad.reshape(bad.shape[0], -1)
    frame = int(np.argmax(flat.any(axis=1)))
    col = int(np.argmax(flat[frame]))
    n_frames = int(flat.any(axis=1).sum())
    where = f"column {col + first_column}"
    if column_names is not None and col < len(column_names):
        where += f" ({column_names[col]})"
    raise MotionFormatError(
        f"{source}: {label(frame)}: {field} {where} is {array.reshape(flat.shape)[frame, col]} "
        f"({n_frames} frame(s) with NaN/inf)"
    )


def check_num_frames(num_frames: int, source: str) -> None:
    """At least :data:`MIN_FRAMES` frames."""
    if num_frames < MIN_FRAMES:
        raise MotionFormatError(
            f"{source}: {num_frames} frame(s), a clip needs at least {MIN_FRAMES}"
        )


def check_joint_count(joint_pos: np.ndarray, num_joints: int, source: str) -> None:
    """``joint_pos`` must be (T, num_joints)."""
    if joint_pos.ndim != 2:
        raise MotionFormatError(f"{source}: joint_pos must be (T, J), got shape {joint_pos.shape}")
    if joint_pos.shape[1] != num_joints:
        raise MotionFormatError(f"{source}: has {joint_pos.shape[1]} joints, expected {num_joints}")


def check_timestamps(t: np.ndarray, source: str, *, label: FrameLabel = frame_label) -> None:
    """Timestamps (T,) must be finite and strictly increasing."""
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    check_finite("time", t, source, label=label)
    steps = np.diff(t)
    if steps.size and not (steps > 0).all():
        i = int(np.argmax(steps <= 0)) + 1
        raise MotionFormatError(
            f"{source}: {label(i)}: time {t[i]} does not increase (previous {t[i - 1]})"
        )


def normalize_quats(
    quat: np.ndarray, source: str, *, label: FrameLabel = frame_label, tol: float = QUAT_NORM_TOL
) -> np.ndarray:
    """(T, 4) quaternions scaled to unit norm.

    Deviations below :data:`QUAT_SILENT_TOL` are rounding and fixed silently; up to ``tol`` they
    are fixed with a :class:`MotionWarning` (how many frames, max deviation); beyond ``tol``
    (including zero quaternions) they are an error naming the first such frame.
    """
    norm = np.linalg.norm(quat, axis=1)
    dev = np.abs(norm - 1.0)
    far = dev > tol
    if far.any():
        i = int(np.argmax(far))
        raise MotionFormatError(
            f"{source}: {label(i)}: root quaternion norm {norm[i]:.6g} is not 1 "
            f"({int(far.sum())} frame(s) off by more than {tol:g}); is the column order right?"
        )
    loud = dev > QUAT_SILENT_TOL
    if loud.any():
        warnings.warn(
            f"{source}: renormalised root quaternions of {int(loud.sum())} frame(s), "
            f"max norm deviation {dev.max():.3g}",
            MotionWarning,
            stacklevel=3,
        )
    # rows already unit to rounding are kept bit-exact (so a save/load round trip is lossless)
    return np.where(dev[:, None] > 4 * np.finfo(np.float64).eps, quat / norm[:, None], quat)


def checked_clip(
    *,
    name: str,
    source: str,
    fps: Any,
    root_pos: np.ndarray,
    root_quat: np.ndarray,
    joint_pos: np.ndarray,
    num_joints: int,
    text: str = "",
    label: FrameLabel = frame_label,
    joint_names: Sequence[str] | None = None,
    quat_tol: float = QUAT_NORM_TOL,
) -> MotionClip:
    """Validate raw arrays and build a float64 :class:`MotionClip`; every loader ends here.

    Args:
      root_pos: (T, 3) m. root_quat: (T, 4) **wxyz**. joint_pos: (T, J) rad, robot order.
      num_joints: J the robot expects. label: frame index -> text for messages.
      joint_names: (J,) for naming the column of a NaN joint.
      quat_tol: largest |‖q‖ - 1| repaired (with a warning) rather than refused.
    """
    fps = check_fps(fps, source)
    arrays = {}
    for field, value, width in (
        ("root_pos", root_pos, 3),
        ("root_quat", root_quat, 4),
        ("joint_pos", joint_pos, None),
    ):
        a = np.asarray(value)
        if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
            raise MotionFormatError(f"{source}: {field} must be real numbers, got {a.dtype}")
        a = a.astype(np.float64)
        if a.ndim != 2 or (width is not None and a.shape[1] != width):
            raise MotionFormatError(
                f"{source}: {field} must be (T, {width or 'J'}), got shape {a.shape}"
            )
        arrays[field] = a
    check_joint_count(arrays["joint_pos"], num_joints, source)
    lengths = {k: v.shape[0] for k, v in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise MotionFormatError(f"{source}: fields disagree on the frame count: {lengths}")
    check_num_frames(lengths["root_pos"], source)
    check_finite("root_pos", arrays["root_pos"], source, label=label, column_names="xyz")
    check_finite("root_quat", arrays["root_quat"], source, label=label, column_names="wxyz")
    check_finite("joint_pos", arrays["joint_pos"], source, label=label, column_names=joint_names)
    quat = normalize_quats(arrays["root_quat"], source, label=label, tol=quat_tol)
    return MotionClip(
        name=name,
        source=source,
        fps=fps,
        root_pos=arrays["root_pos"],
        root_quat=quat,
        joint_pos=arrays["joint_pos"],
        text=text,
    )


def joint_limit_report(
    clip: MotionClip, spec: SpecLike, tol: float = JOINT_LIMIT_TOL
) -> list[dict[str, Any]]:
    """Joints that leave ``spec.joint_range`` by more than ``tol`` rad in any frame.

    Returns:
      one dict per violating joint, in robot order: ``joint`` (name), ``frames_violating`` (int),
      ``max_violation_rad`` (float, beyond the limit), ``first_frame`` (0-based int).
    """
    q = clip.joint_pos  # (T, J)
    rng = np.asarray(spec.joint_range, dtype=np.float64)  # (J, 2)
    check_joint_count(q, rng.shape[0], clip.source)
    excess = np.maximum(rng[:, 0] - q, q - rng[:, 1])  # (T, J), > 0 outside the range
    bad = excess > tol
    report = []
    for j in np.flatnonzero(bad.any(axis=0)):
        report.append(
            {
                "joint": spec.joint_names[j],
                "frames_violating": int(bad[:, j].sum()),
                "max_violation_rad": float(excess[:, j].max()),
                "first_frame": int(np.argmax(bad[:, j])),
            }
        )
    return report


def format_joint_limit_report(report: list[dict[str, Any]], num_frames: int) -> str:
    """Human-readable lines of a :func:`joint_limit_report` (empty string when clean)."""
    return "\n".join(
        f"{r['joint']}: {r['frames_violating']}/{num_frames} frames, "
        f"max {r['max_violation_rad']:.4f} rad beyond the limit, first at frame {r['first_frame']}"
        for r in report
    )


def root_height_range(clip: MotionClip) -> tuple[float, float]:
    """(min, max) root z over the clip, m."""
    z = clip.root_pos[:, 2]
    return float(z.min()), float(z.max())
