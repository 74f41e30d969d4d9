"""Motion file loaders: G1 joint-space CSV, GMT/ASAP pickles, and :func:`load_motion`, which
picks the loader for any supported file (the npz formats live in
:mod:`ghost_jax.motion.npz_formats` and are re-exported here).

Every loader returns one :class:`MotionClip` in the robot's actuator order (joints matched *by
name*, so a spec whose order differs from the published G1 order still gets the right columns),
root quaternion **wxyz**, float64, validated by :func:`ghost_jax.motion.validate.checked_clip`.
Every failure is a :class:`MotionFormatError` naming the file, the line/frame and the problem.

Frame rate: an explicit ``fps`` argument always wins (with a :class:`MotionWarning` when it
disagrees with an fps stored in the file). A CSV carries none, so without ``fps`` it is read
from a sidecar, first found of:

  1. ``<stem>.json`` beside the file: ``{"fps": 60}`` (an optional ``"text"`` becomes clip.text);
  2. ``<stem>.fps`` beside the file: one number;
  3. ``fps.txt`` in the same folder: one number, for every CSV in it.

``<stem>`` is the file name without ``.csv`` / ``.csv.gz``.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np

from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.names import G1_JOINT_NAMES, motion_stem, spec_names
from ghost_jax.motion.npz_formats import (
    CANONICAL_FORMAT,
    is_canonical,
    load_beyondmimic_npz,
    load_canonical,
    save_canonical,
)
from ghost_jax.motion.safe_pickle import safe_load
from ghost_jax.motion.validate import (
    LOOSE_QUAT_NORM_TOL,
    SpecLike,
    check_finite,
    check_fps,
    check_text,
    checked_clip,
    real_array,
    resolve_fps,
    to_robot_order,
)

CSV_NUM_COLUMNS = 36
CSV_COLUMN_NAMES: tuple[str, ...] = (
    *("root_x", "root_y", "root_z", "quat_x", "quat_y", "quat_z", "quat_w"),
    *G1_JOINT_NAMES,
)
CSV_LAYOUT = "root xyz, quat xyzw, 29 joints"

__all__ = [
    "CANONICAL_FORMAT",
    "CSV_COLUMN_NAMES",
    "G1_JOINT_NAMES",
    "SUFFIXES",
    "load_beyondmimic_npz",
    "load_canonical",
    "load_csv",
    "load_motion",
    "load_pickle",
    "motion_stem",
    "read_csv_table",
    "read_sidecar",
    "save_canonical",
]


def _xyzw_to_wxyz(quat: Any, field: str, source: str) -> np.ndarray:
    q = real_array(quat, field, source)
    if q.ndim != 2 or q.shape[1] != 4:
        raise MotionFormatError(f"{source}: {field} must be (T, 4) xyzw, got shape {q.shape}")
    return q[:, [3, 0, 1, 2]]


# ---------------------------------------------------------------------------------------- CSV


def _read_number(path: Path) -> float:
    text = path.read_text().strip()
    try:
        value = float(text)
    except ValueError:
        raise MotionFormatError(f"{path}: expected one frame rate, got {text[:40]!r}") from None
    return check_fps(value, str(path))


def read_sidecar(path: str | Path) -> tuple[float | None, str]:
    """(fps or None, text) from the sidecars of ``path`` (see the module docstring)."""
    path = Path(path)
    stem = motion_stem(path)
    text = ""
    meta_path = path.with_name(f"{stem}.json")
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise MotionFormatError(f"{meta_path}: not valid JSON ({err})") from None
        if not isinstance(meta, dict):
            raise MotionFormatError(f'{meta_path}: expected a JSON object like {{"fps": 60}}')
        text = check_text(meta.get("text"), str(meta_path))
        if "fps" in meta:
            return check_fps(meta["fps"], str(meta_path)), text
    for candidate in (path.with_name(f"{stem}.fps"), path.with_name("fps.txt")):
        if candidate.is_file():
            return _read_number(candidate), text
    return None, text


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
        if data[:2] == b"\x1f\x8b":  # gzip, whatever the suffix says
            data = gzip.decompress(data)
        return data.decode("utf-8")
    except (OSError, EOFError, UnicodeDecodeError) as err:
        raise MotionFormatError(f"{path}: cannot read ({type(err).__name__}: {err})") from None


def _parse_csv_lines(lines: list[str], source: str) -> np.ndarray:
    """Slow, exact parse: the first bad line is an error naming line (1-based) and column."""
    rows = np.empty((len(lines), CSV_NUM_COLUMNS))
    for i, line in enumerate(lines):
        cells = line.split(",")
        if not line.strip():
            raise MotionFormatError(f"{source}: line {i + 1}: empty line (rows are never skipped)")
        if len(cells) != CSV_NUM_COLUMNS:
            raise MotionFormatError(
                f"{source}: line {i + 1}: {len(cells)} columns, expected {CSV_NUM_COLUMNS} "
                f"({CSV_LAYOUT})"
            )
        for c, cell in enumerate(cells):
            try:
                rows[i, c] = float(cell)
            except ValueError:
                hint = " (the format has no header row)" if i == 0 else ""
                raise MotionFormatError(
                    f"{source}: line {i + 1}, column {c + 1} ({CSV_COLUMN_NAMES[c]}): "
                    f"{cell.strip()[:40]!r} is not a number{hint}"
                ) from None
    return rows


def read_csv_table(path: str | Path) -> np.ndarray:
    """(T, 36) float64 table of a G1 joint-space CSV (plain or gzip), every line kept."""
    path = Path(path)
    source = str(path)
    lines = _read_text(path).splitlines()
    while lines and not lines[-1].strip():  # trailing newlines only
        lines.pop()
    if not lines:
        raise MotionFormatError(f"{source}: empty file")
    try:  # fast path; on any doubt the exact parser below finds and names the bad line
        table = np.loadtxt(lines, delimiter=",", comments=None, dtype=np.float64, ndmin=2)
        if table.shape == (len(lines), CSV_NUM_COLUMNS):
            return table
    except ValueError:
        pass
    return _parse_csv_lines(lines, source)


def load_csv(path: str | Path, spec: SpecLike, fps: float | None = None,
             default_fps: float | None = None) -> MotionClip:
    """G1 joint-space CSV (``.csv`` / ``.csv.gz``): no header, 36 columns per line.

    Columns: root position xyz (m), root quaternion x, y, z, w, then the 29 G1 joint angles (rad)
    in :data:`G1_JOINT_NAMES` order. Frame rate from ``fps`` or a sidecar (module docstring).
    """
    path = Path(path)
    source = str(path)
    sidecar_fps, text = read_sidecar(path)
    fps = resolve_fps(sidecar_fps, fps, source, default_fps=default_fps)
    table = read_csv_table(path)

    def line(i: int) -> str:
        return f"line {i + 1}"

    check_finite("value", table, source, label=line, column_names=CSV_COLUMN_NAMES, first_column=1)
    return checked_clip(
        name=motion_stem(path),
        source=source,
        fps=fps,
        root_pos=table[:, :3],
        root_quat=table[:, [6, 3, 4, 5]],
        joint_pos=to_robot_order(table[:, 7:], G1_JOINT_NAMES, spec, source),
        num_joints=len(spec.joint_names),
        text=text,
        label=line,
        joint_names=spec_names(spec),
    )


# ------------------------------------------------------------------------------------- pickle


def load_pickle(path: str | Path, spec: SpecLike, fps: float | None = None,
             default_fps: float | None = None) -> MotionClip:
    """GMT/ASAP (23 DoF) or g1_moves (29 DoF) pickle, through the restricted unpickler.

    Layout: dict ``{fps, root_pos (N, 3), root_rot (N, 4) xyzw, dof_pos (N, 23 | 29), ...}``,
    or a joblib-style ``{clip_name: {that dict}}`` holding one clip. 23 DoF is the G1 order
    without the 6 wrist joints (``spec.wrist_joint_idx``); those take ``spec.default_joint_pos``.
    Root quaternions up to :data:`LOOSE_QUAT_NORM_TOL` off unit norm are renormalised with a
    warning (GMT's files are smoothed and off by up to 0.053).
    """
    path = Path(path)
    source = str(path)
    obj = safe_load(path)
    name = motion_stem(path)
    if isinstance(obj, dict) and "dof_pos" not in obj and len(obj) == 1:
        ((key, inner),) = obj.items()
        if isinstance(inner, dict):
            name, obj = str(key), inner
    if not isinstance(obj, dict):
        raise MotionFormatError(f"{source}: expected a dict of arrays, got {type(obj).__name__}")
    missing = [k for k in ("root_pos", "root_rot", "dof_pos") if k not in obj]
    if missing:
        raise MotionFormatError(
            f"{source}: missing keys {missing} (has {sorted(map(str, obj))[:12]})"
        )
    fps = resolve_fps(obj.get("fps"), fps, source, default_fps=default_fps)
    dof = real_array(obj["dof_pos"], "dof_pos", source)
    wrists = {spec_names(spec)[i] for i in np.asarray(spec.wrist_joint_idx).tolist()}
    no_wrist = [n for n in G1_JOINT_NAMES if n not in wrists]
    if dof.ndim == 2 and dof.shape[1] == len(G1_JOINT_NAMES):
        joint_pos = to_robot_order(dof, G1_JOINT_NAMES, spec, source)
    elif dof.ndim == 2 and dof.shape[1] == len(no_wrist):
        fill = np.asarray(spec.default_joint_pos, dtype=np.float64)
        joint_pos = to_robot_order(dof, no_wrist, spec, source, fill=fill)
    else:
        width = dof.shape[1] if dof.ndim == 2 else f"shape {dof.shape} of"
        raise MotionFormatError(
            f"{source}: dof_pos has {width} joints, expected {len(G1_JOINT_NAMES)} "
            f"(or {len(no_wrist)}: the G1 without its wrist joints)"
        )
    return checked_clip(
        name=name,
        source=source,
        fps=fps,
        root_pos=real_array(obj["root_pos"], "root_pos", source),
        root_quat=_xyzw_to_wxyz(obj["root_rot"], "root_rot", source),
        joint_pos=joint_pos,
        num_joints=len(spec.joint_names),
        text=check_text(obj.get("text"), source),
        joint_names=spec_names(spec),
        quat_tol=LOOSE_QUAT_NORM_TOL,
    )


# ----------------------------------------------------------------------------------- dispatch

SUFFIXES = (".csv", ".csv.gz", ".npz", ".pkl", ".pickle")


def load_motion(
    path: str | Path, spec: SpecLike | None = None, fps: float | None = None,
    default_fps: float | None = None,
) -> MotionClip:
    """Load one motion file, choosing the loader by suffix (and, for ``.npz``, content).

    ``.csv`` / ``.csv.gz`` -> :func:`load_csv`; ``.pkl`` / ``.pickle`` -> :func:`load_pickle`;
    ``.npz`` with a ``format`` key -> :func:`load_canonical`, else :func:`load_beyondmimic_npz`.
    ``spec`` defaults to ``load_robot("g1")``; ``fps`` overrides the file's frame rate,
    ``default_fps`` is the rate of a file that carries none (sidecars count as carrying one).
    """
    path = Path(path)
    if not path.exists():
        raise MotionFormatError(f"{path}: no such file")
    if not path.is_file():
        raise MotionFormatError(f"{path}: not a file")
    lower = path.name.lower()
    if not lower.endswith(SUFFIXES):
        raise MotionFormatError(
            f"{path}: unknown motion file type {path.suffix or '(no suffix)'!r}: "
            f"expected one of {', '.join(SUFFIXES)}"
        )
    if spec is None:
        from ghost_jax.robots import load_robot

        spec = load_robot("g1")
    if lower.endswith((".csv", ".csv.gz")):
        loader = load_csv
    elif lower.endswith((".pkl", ".pickle")):
        loader = load_pickle
    else:
        loader = load_canonical if is_canonical(path) else load_beyondmimic_npz
    return loader(path, spec, fps, default_fps=default_fps)
