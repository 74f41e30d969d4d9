"""Motion files in npz: BeyondMimic exports and the project's canonical format.

Both are read with ``allow_pickle=False``; every failure is a :class:`MotionFormatError` naming
the file and the key. Joints are matched by name into the robot's actuator order, as in
:mod:`ghost_jax.motion.formats` (whose :func:`~ghost_jax.motion.formats.load_motion` picks the
loader).
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.names import G1_JOINT_NAMES, motion_stem, spec_names
from ghost_jax.motion.validate import (
    FrameLabel,
    SpecLike,
    check_joint_count,
    check_timestamps,
    checked_clip,
    frame_label,
    real_array,
    resolve_fps,
    to_robot_order,
)

CANONICAL_FORMAT = "ghost_jax.motion/1"


class _Npz:
    """``np.load(allow_pickle=False)`` whose failures are MotionFormatErrors naming file and key."""

    def __init__(self, path: Path) -> None:
        self.source = str(path)
        try:
            self._data = np.load(path, allow_pickle=False)
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
            raise MotionFormatError(f"{path}: not a readable npz ({err})") from None
        if not isinstance(self._data, np.lib.npyio.NpzFile):
            raise MotionFormatError(f"{path}: a single .npy array, expected an npz archive")
        self.keys = set(self._data.files)

    def __enter__(self) -> _Npz:
        return self

    def __exit__(self, *exc: object) -> None:
        self._data.close()

    def get(self, key: str, default: Any = None) -> Any:
        if key not in self.keys:
            return default
        try:
            return self._data[key]
        except (ValueError, OSError, zipfile.BadZipFile) as err:
            raise MotionFormatError(f"{self.source}: cannot read '{key}' ({err})") from None

    def require(self, key: str, why: str = "") -> np.ndarray:
        if key not in self.keys:
            raise MotionFormatError(
                f"{self.source}: no '{key}'{why} (keys: {', '.join(sorted(self.keys))})"
            )
        return self.get(key)

    def string(self, key: str, default: str = "") -> str:
        value = self.get(key)
        return default if value is None or np.size(value) == 0 else str(value.reshape(-1)[0])


def _check_time(data: _Npz, label: FrameLabel = frame_label) -> None:
    for key in ("time", "t"):
        if key in data.keys:
            check_timestamps(data.get(key), data.source, label=label)


def load_beyondmimic_npz(path: str | Path, spec: SpecLike, fps: float | None = None,
                         default_fps: float | None = None) -> MotionClip:
    """BeyondMimic-style npz: ``joint_pos`` (T, 29), ``body_pos_w`` (T, B, 3),
    ``body_quat_w`` (T, B, 4) wxyz, ``fps``; optional ``time``/``t`` (T,), ``joint_names`` (29,),
    ``body_names`` (B,). The root is body 0 (or ``spec.root_body`` when body names are stored);
    without ``joint_names`` the joints are taken to be in :data:`G1_JOINT_NAMES` order (MuJoCo's,
    as g1_moves' fk_reference files store them). An export in Isaac Lab's interleaved joint
    order must carry ``joint_names``: nothing in the file tells the two orders apart.
    """
    path = Path(path)
    with _Npz(path) as data:
        source = data.source
        joint_pos = data.require("joint_pos")
        body_pos = real_array(data.require("body_pos_w"), "body_pos_w", source)
        body_quat = real_array(
            data.require("body_quat_w", ": cannot get the root orientation"), "body_quat_w", source
        )
        for field, a, width in (("body_pos_w", body_pos, 3), ("body_quat_w", body_quat, 4)):
            if a.ndim != 3 or a.shape[2] != width or a.shape[1] < 1:
                raise MotionFormatError(
                    f"{source}: {field} must be (T, B, {width}), got shape {a.shape}"
                )
        root = 0
        body_names = data.get("body_names")
        if body_names is not None:
            names = [str(n) for n in np.asarray(body_names).reshape(-1)]
            root_name = getattr(spec, "root_body", "pelvis")
            if root_name not in names:
                raise MotionFormatError(f"{source}: body_names lack the root body '{root_name}'")
            root = names.index(root_name)
        fps = resolve_fps(data.get("fps"), fps, source, default_fps=default_fps)
        _check_time(data)
        names = data.get("joint_names")
        names = G1_JOINT_NAMES if names is None else [str(n) for n in names.reshape(-1)]
        return checked_clip(
            name=data.string("name", motion_stem(path)),
            source=source,
            fps=fps,
            root_pos=body_pos[:, root],
            root_quat=body_quat[:, root],
            joint_pos=to_robot_order(joint_pos, names, spec, source),
            num_joints=len(spec.joint_names),
            text=data.string("text"),
            joint_names=spec_names(spec),
        )


def load_canonical(path: str | Path, spec: SpecLike, fps: float | None = None,
                   default_fps: float | None = None) -> MotionClip:
    """The project's npz (``format`` = :data:`CANONICAL_FORMAT`), as :func:`save_canonical`
    writes it. Joints are matched by ``joint_names``: a permutation is reordered, a missing or
    unknown joint is an error."""
    path = Path(path)
    with _Npz(path) as data:
        source = data.source
        fmt = data.string("format")
        if fmt != CANONICAL_FORMAT:
            raise MotionFormatError(
                f"{source}: format {fmt!r} is not supported (this version reads "
                f"{CANONICAL_FORMAT!r})"
            )
        names = data.require("joint_names")
        if names.dtype.kind not in "US":
            raise MotionFormatError(f"{source}: joint_names must be strings, got {names.dtype}")
        _check_time(data)
        return checked_clip(
            name=data.string("name", motion_stem(path)),
            source=source,
            fps=resolve_fps(data.require("fps"), fps, source, default_fps=default_fps),
            root_pos=data.require("root_pos"),
            root_quat=data.require("root_quat"),
            joint_pos=to_robot_order(data.require("joint_pos"), names.reshape(-1), spec, source),
            num_joints=len(spec.joint_names),
            text=data.string("text"),
            joint_names=spec_names(spec),
        )


def save_canonical(clip: MotionClip, path: str | Path, spec: SpecLike) -> Path:
    """Write ``clip`` as a canonical npz (float64, wxyz, ``spec.joint_names`` order).

    The file is written beside its target and renamed into place, so a reader never sees half
    of one. ``path`` must end in ``.npz``. Returns the path.
    """
    path = Path(path)
    if path.suffix.lower() != ".npz":
        raise MotionFormatError(f"{path}: canonical motion files end in .npz")
    check_joint_count(clip.joint_pos, len(spec.joint_names), clip.source)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with tmp.open("wb") as f:
            np.savez_compressed(
                f,
                format=np.array(CANONICAL_FORMAT),
                fps=np.array(float(clip.fps)),
                root_pos=np.asarray(clip.root_pos, dtype=np.float64),
                root_quat=np.asarray(clip.root_quat, dtype=np.float64),
                joint_pos=np.asarray(clip.joint_pos, dtype=np.float64),
                joint_names=np.array(spec_names(spec)),
                name=np.array(clip.name),
                text=np.array(clip.text),
            )
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def is_canonical(path: Path) -> bool:
    with _Npz(path) as data:
        return "format" in data.keys
