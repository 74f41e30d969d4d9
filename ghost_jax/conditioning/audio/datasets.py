"""Paired music-dance data: the synthetic pairs' manifest, and the AIST++ and FineDance layouts.

Layouts read (as the datasets' own descriptions give them; only what the tests write is tested):

* **synthetic** (``synth.py``): ``<dir>/manifest.json`` and the wav files it names.
* **AIST++** (aistplusplus_api): ``<root>/motions/<seq>.pkl``, one pickle per sequence with
  ``smpl_poses`` (N, 72), ``smpl_trans`` (N, 3) and ``smpl_scaling`` at 60 fps; optionally
  ``<root>/keypoints3d/<seq>.pkl`` with ``keypoints3d_optim`` or ``keypoints3d`` (N, 17, 3).
  A sequence name such as ``gBR_sBM_cAll_d04_mBR0_ch01`` embeds its music id (``mBR0``); the
  music is ``<root>/<music_dir>/<music id>.wav`` (``wav`` by default: AIST's music ships as
  mp3 and is commonly converted to wav under that name).
* **FineDance**: ``<root>/music_wav/<id>.wav`` and ``<root>/motion/<id>.npy`` with matching stems
  (``001``), the motion ``(T, C)``: root translation in the first 3 columns, SMPL-H pose after
  them, at 30 fps.

Pickles are read with the restricted unpickler (``motion.safe_pickle``): numpy arrays, dicts,
lists and numbers only. The motions are human (SMPL) motions: training the adapter on them needs
them retargeted to the robot first; their keypoints give motion beats directly.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ghost_jax.conditioning.audio.synth import MANIFEST, MANIFEST_VERSION
from ghost_jax.motion.clip import MotionFormatError
from ghost_jax.motion.safe_pickle import safe_load

AISTPP_FPS = 60.0
FINEDANCE_FPS = 30.0
AISTPP_MUSIC_ID = re.compile(r"(?:^|_)(m[A-Z]{2}\d)(?:_|$)")


class DatasetError(ValueError):
    """A paired-data folder does not have the expected layout; the message names the path."""


class DancePair(NamedTuple):
    """One music file and the motion danced to it.

    name: the sequence / clip name; music: the audio file; motion: the motion file;
    music_id: the music's id (AIST++ ``mBR0``, FineDance and synthetic: the stem / file);
    fps: the motion's frame rate (None: the file carries it or the loader's caller knows);
    kind: ``positive`` for real pairs, else the synthetic negative kind.
    """

    name: str
    music: Path
    motion: Path
    music_id: str
    fps: float | None
    kind: str = "positive"


def _require_dir(path: Path) -> Path:
    if not path.is_dir():
        raise DatasetError(f"{path}: no such folder")
    return path


def read_manifest(pairs_dir: str | Path) -> dict:
    """The synthetic pairs' ``manifest.json`` (``synth.synthesize_pairs``)."""
    path = _require_dir(Path(pairs_dir)) / MANIFEST
    if not path.is_file():
        raise DatasetError(f"{pairs_dir}: no {MANIFEST} (make one with `ghost-jax audio synth`)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise DatasetError(f"{path}: not valid JSON ({err})") from None
    if manifest.get("version") != MANIFEST_VERSION or "items" not in manifest:
        raise DatasetError(f"{path}: not a version {MANIFEST_VERSION} pairs manifest")
    return manifest


def synth_pairs(pairs_dir: str | Path, kinds: tuple[str, ...] = ("positive",)
                ) -> list[DancePair]:
    """The synthetic pairs of ``kinds`` in manifest order (``fps``: the motion files' rate)."""
    pairs_dir = Path(pairs_dir)
    manifest = read_manifest(pairs_dir)
    out = []
    for item in manifest["items"]:
        if item["kind"] not in kinds:
            continue
        music = pairs_dir / item["audio"]
        if not music.is_file():
            raise DatasetError(f"{music}: listed in {MANIFEST} but missing")
        out.append(DancePair(item["clip"], music, Path(item["motion"]), item["audio"],
                             manifest.get("motion_fps"), item["kind"]))
    return out


def aistpp_music_id(sequence: str) -> str:
    """The music id (``mBR0``) embedded in an AIST++ sequence name."""
    found = AISTPP_MUSIC_ID.search(sequence)
    if found is None:
        raise DatasetError(f"{sequence}: no AIST++ music id (m + 2 letters + digit) in the name")
    return found.group(1)


def aistpp_pairs(root: str | Path, music_dir: str = "wav") -> list[DancePair]:
    """Every ``motions/<seq>.pkl`` of an AIST++ root with its ``<music_dir>/<id>.wav``."""
    root = Path(root)
    motions = sorted(_require_dir(root / "motions").glob("*.pkl"))
    music = _require_dir(root / music_dir)
    if not motions:
        raise DatasetError(f"{root / 'motions'}: no .pkl motion files")
    out = []
    for m in motions:
        mid = aistpp_music_id(m.stem)
        wav = music / f"{mid}.wav"
        if not wav.is_file():
            raise DatasetError(f"{m}: its music {wav} is missing")
        out.append(DancePair(m.stem, wav, m, mid, AISTPP_FPS))
    return out


def _pickle_dict(path: Path) -> dict:
    try:
        data = safe_load(path)
    except MotionFormatError as err:
        raise DatasetError(str(err).splitlines()[0]) from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: expected a pickled dict, got {type(data).__name__}")
    return data


def load_aistpp_motion(path: str | Path) -> dict[str, np.ndarray]:
    """``smpl_poses`` (N, 72), ``smpl_trans`` (N, 3), ``smpl_scaling`` (1,) of an AIST++ pickle."""
    path = Path(path)
    data = _pickle_dict(path)
    missing = [k for k in ("smpl_poses", "smpl_trans") if k not in data]
    if missing:
        raise DatasetError(f"{path}: missing {', '.join(missing)}")
    poses = np.asarray(data["smpl_poses"], np.float64)
    trans = np.asarray(data["smpl_trans"], np.float64)
    if poses.ndim != 2 or poses.shape[1] != 72 or trans.shape != (len(poses), 3):
        raise DatasetError(f"{path}: smpl_poses {poses.shape} / smpl_trans {trans.shape}, "
                           "expected (N, 72) / (N, 3)")
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(trans))):
        raise DatasetError(f"{path}: non-finite SMPL values")
    scaling = np.asarray(data.get("smpl_scaling", [1.0]), np.float64).reshape(-1)
    return {"smpl_poses": poses, "smpl_trans": trans, "smpl_scaling": scaling}


def load_aistpp_keypoints(root: str | Path, sequence: str) -> np.ndarray:
    """(N, 17, 3) 3D keypoints of an AIST++ sequence (``keypoints3d_optim`` if present)."""
    path = Path(root) / "keypoints3d" / f"{sequence}.pkl"
    if not path.is_file():
        raise DatasetError(f"{path}: no such keypoints file")
    data = _pickle_dict(path)
    key = next((k for k in ("keypoints3d_optim", "keypoints3d") if k in data), None)
    if key is None:
        raise DatasetError(f"{path}: neither keypoints3d_optim nor keypoints3d")
    kp = np.asarray(data[key], np.float64)
    if kp.ndim != 3 or kp.shape[-1] != 3:
        raise DatasetError(f"{path}: {key} is {kp.shape}, expected (N, K, 3)")
    return kp


def finedance_pairs(root: str | Path) -> list[DancePair]:
    """Every ``motion/<id>.npy`` of a FineDance root with its ``music_wav/<id>.wav``."""
    root = Path(root)
    motions = sorted(_require_dir(root / "motion").glob("*.npy"))
    music = _require_dir(root / "music_wav")
    if not motions:
        raise DatasetError(f"{root / 'motion'}: no .npy motion files")
    out = []
    for m in motions:
        wav = music / f"{m.stem}.wav"
        if not wav.is_file():
            raise DatasetError(f"{m}: its music {wav} is missing")
        out.append(DancePair(m.stem, wav, m, m.stem, FINEDANCE_FPS))
    return out


def load_finedance_motion(path: str | Path) -> dict[str, np.ndarray]:
    """``trans`` (T, 3) and ``poses`` (T, C - 3) of a FineDance motion ``(T, C)`` npy."""
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as err:
        raise DatasetError(f"{path}: not a readable .npy array ({err})") from None
    if data.ndim != 2 or data.shape[1] <= 3:
        raise DatasetError(f"{path}: motion is {data.shape}, expected (T, C > 3)")
    if not np.all(np.isfinite(data)):
        raise DatasetError(f"{path}: non-finite motion values")
    return {"trans": data[:, :3].astype(np.float64), "poses": data[:, 3:].astype(np.float64)}
