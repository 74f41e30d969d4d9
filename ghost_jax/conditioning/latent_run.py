"""Latent runs: the motion autoencoder trained on a motion library, kept in a run directory.

A latent run directory holds

* ``config.json``: ``{"kind": "latent", "ae": MotionAE fields, "train": MotionAETrainConfig
  fields, "motions", "motion_fps", "fps", "window", "robot", "seed", "num_joints",
  "num_bodies", "clips"}``: enough to rebuild the model and to check that a student's env
  has the same feature layout (J joints, K tracked bodies, frame rate);
* ``params.msgpack``: ``MotionAEParams`` (network and ``FeatureStats``), flax serialization;
* ``metrics.csv``: ``step, loss, recon, kl`` of every gradient step;
* ``preview/``: ``<clip>_decoded.npz``, the "ghost" of one clip's latents (each latent decoded,
  the first frame of its window kept, the root integrated from the decoded velocities), and
  ``<clip>_reference.npz``, the clip as the library holds it, both canonical motion npz files
  that ``ghost-jax play --motion FILE`` and ``ghost-jax motion inspect`` read; ``preview.json``
  gives the mean decoded-vs-reference errors.

The library is built from ``motions`` by the teacher's loader (``motion.library.load_clips``,
the built-in set when empty) at the control rate, so latent frame i is library frame i.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from pathlib import Path

import jax
import numpy as np
from flax import serialization
from scipy.spatial.transform import Rotation

from ghost_jax.conditioning.motion_ae import (
    MotionAE,
    MotionAEParams,
    MotionAETrainConfig,
    encode_library,
    feature_slices,
    library_windows,
    motion_features,
    train_motion_ae,
)
from ghost_jax.motion.clip import MotionClip
from ghost_jax.motion.kinematics import rotation_to_wxyz
from ghost_jax.motion.library import DEFAULT_FPS, MotionLibrary, build_library, load_clips
from ghost_jax.robots import load_robot
from ghost_jax.robots.spec import RobotSpec
from ghost_jax.runs import Log, expect_kind, read_run_config, run_kind

KIND = "latent"
PARAMS_FILE = "params.msgpack"


@dataclasses.dataclass(frozen=True)
class LatentRunConfig:
    """What a latent run is made of (``config.json`` adds the derived fields).

    Attributes:
      latent_dim, window, hidden: the ``MotionAE`` (F comes from the robot).
      train: optimiser settings of ``train_motion_ae``.
      motions: motion files; empty: the built-in set.
      motion_fps: frame rate of files that carry none.
      preview: name of the clip to preview; None: the first one.
    """

    latent_dim: int = 64
    window: int = 8
    hidden: tuple[int, ...] = (256, 256)
    train: MotionAETrainConfig = dataclasses.field(default_factory=MotionAETrainConfig)
    motions: tuple[str, ...] = ()
    motion_fps: float | None = None
    robot: str = "g1"
    seed: int = 0
    preview: str | None = None


def library_of(robot: str, motions: tuple[str, ...], fps: float | None) -> MotionLibrary:
    """The motion library of ``motions`` (built-in set if empty) at the control rate."""
    spec = load_robot(robot)
    return build_library(load_clips(spec, motions, fps), spec, DEFAULT_FPS)


def latent_config_dict(cfg: LatentRunConfig, ae: MotionAE, lib: MotionLibrary) -> dict:
    """``config.json`` of a latent run (JSON types only)."""
    d = {"kind": KIND, "ae": dataclasses.asdict(ae), "train": dataclasses.asdict(cfg.train),
         "motions": list(cfg.motions), "motion_fps": cfg.motion_fps, "fps": lib.fps,
         "window": ae.window, "robot": cfg.robot, "seed": cfg.seed,
         "num_joints": int(lib.frames.joint_pos.shape[-1]),
         "num_bodies": len(lib.tracked_bodies), "clips": list(lib.clip_names)}
    return json.loads(json.dumps(d))


def _ae_from_dict(d: dict) -> MotionAE:
    return MotionAE(**{**d, "hidden": tuple(d["hidden"])})


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def train_latent(
    cfg: LatentRunConfig, run_dir: Path, log: Log = print
) -> tuple[MotionAE, MotionAEParams]:
    """Train the motion AE on ``cfg.motions`` into ``run_dir`` (see the module docstring)."""
    run_dir = Path(run_dir)
    if (run_dir / "config.json").exists():
        found = run_kind(read_run_config(run_dir))
        if found != KIND:
            raise ValueError(f"{run_dir}: holds a {found} run; choose another --out")
        if (run_dir / PARAMS_FILE).exists():  # students distilled with it read its params
            raise ValueError(f"{run_dir}: already holds a latent run; choose another --out")
    lib = library_of(cfg.robot, cfg.motions, cfg.motion_fps)
    features = motion_features(lib)  # (N, F)
    ae = MotionAE(num_features=int(features.shape[-1]), window=cfg.window,
                  latent_dim=cfg.latent_dim, hidden=cfg.hidden)
    preview = cfg.preview if cfg.preview is not None else lib.clip_names[0]
    if preview not in lib.clip_names:
        raise ValueError(f"preview clip {preview!r} is not one of {', '.join(lib.clip_names)}")
    windows = library_windows(lib, ae.window, features)  # (N, W, F)
    log(f"training the motion AE on {lib.num_clips} clips, {windows.shape[0]} windows "
        f"of {ae.window} frames x {ae.num_features} features")
    params, losses = train_motion_ae(jax.random.PRNGKey(cfg.seed), ae, windows, cfg.train)
    losses = {k: np.asarray(v) for k, v in losses.items()}
    if not all(np.all(np.isfinite(v)) for v in losses.values()):
        raise ValueError("motion AE loss became non-finite; nothing written "
                                 "(try a lower --learning-rate)")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(latent_config_dict(cfg, ae, lib), indent=1))
    _write_atomic(run_dir / PARAMS_FILE, serialization.to_bytes(params))
    with (run_dir / "metrics.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["step", *losses])
        writer.writerows([i + 1, *(float(v[i]) for v in losses.values())]
                         for i in range(cfg.train.steps))
    summary = write_preview(ae, params, lib, lib.clip_names.index(preview), run_dir / "preview",
                            load_robot(cfg.robot))
    log(f"loss {losses['loss'][-1]:.4f} (recon {losses['recon'][-1]:.4f}); preview of "
        f"{preview}: joint error {summary['joint_error']:.3f} rad, body error "
        f"{summary['body_error']:.3f} m ({run_dir / 'preview'})")
    return ae, params


def load_latent_run(run_dir: Path) -> tuple[MotionAE, MotionAEParams]:
    """The trained ``(ae, params)`` of a latent run directory."""
    config = expect_kind(run_dir, KIND)
    ae = _ae_from_dict(config["ae"])
    path = Path(run_dir) / PARAMS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no {PARAMS_FILE} (the latent run did not finish)")
    params = serialization.from_bytes(ae.init(jax.random.PRNGKey(0)), path.read_bytes())
    return ae, params


def check_latent_fits(config: dict, lib: MotionLibrary, where: str) -> None:
    """ValueError unless a latent run (``config``) encodes ``lib``'s feature layout."""
    joints, bodies = int(lib.frames.joint_pos.shape[-1]), len(lib.tracked_bodies)
    if (config["num_joints"], config["num_bodies"]) != (joints, bodies):
        raise ValueError(
            f"{where}: latent run built on {config['num_joints']} joints / "
            f"{config['num_bodies']} bodies, the motions have {joints} / {bodies}")
    if not np.isclose(config["fps"], lib.fps):
        raise ValueError(f"{where}: latent run at {config['fps']} fps, the motions at {lib.fps}")


def features_to_clip(
    features: np.ndarray, num_joints: int, num_bodies: int, fps: float, name: str
) -> MotionClip:
    """A joint-space clip from per-frame features ``(T, F)`` (layout ``feature_slices``).

    Joint angles and root height are read directly; roll and pitch come from the gravity
    direction in the root frame; yaw (from the world-z angular velocity and the roll rate) and
    the horizontal root position are integrated (trapezoidal) from the heading-frame
    velocities, starting at the origin facing +x.
    """
    s = feature_slices(num_joints, num_bodies)
    f = np.asarray(features, np.float64)
    g = f[:, s["gravity"]] / np.linalg.norm(f[:, s["gravity"]], axis=-1, keepdims=True)
    # g = R^T (0, 0, -1) with R = Rz(yaw) Ry(pitch) Rx(roll): (sin p, -sin r cos p, -cos r cos p)
    pitch = np.arcsin(np.clip(g[:, 0], -1.0, 1.0))
    roll = np.arctan2(-g[:, 1], -g[:, 2])
    dt = 1.0 / fps
    # ZYX Euler rates: the world-z angular velocity is dyaw/dt - droll/dt * sin(pitch).
    roll_rate = np.gradient(np.unwrap(roll), dt) if len(f) > 1 else np.zeros(len(f))
    yaw_rate = f[:, s["root_ang_vel"]][:, 2] + roll_rate * np.sin(pitch)
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (yaw_rate[1:] + yaw_rate[:-1]) * dt)])
    vel_h = f[:, s["root_lin_vel"]]
    cos, sin = np.cos(yaw), np.sin(yaw)
    vel_xy = np.stack([cos * vel_h[:, 0] - sin * vel_h[:, 1],
                       sin * vel_h[:, 0] + cos * vel_h[:, 1]], axis=-1)
    xy = np.concatenate([np.zeros((1, 2)),
                         np.cumsum(0.5 * (vel_xy[1:] + vel_xy[:-1]) * dt, axis=0)])
    quat = rotation_to_wxyz(Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], -1)))
    return MotionClip(name=name, source=f"latent preview of {name}", fps=fps,
                      root_pos=np.concatenate([xy, f[:, s["root_height"]]], axis=-1),
                      root_quat=quat, joint_pos=f[:, s["joint_pos"]])


def decode_clip(
    ae: MotionAE, params: MotionAEParams, lib: MotionLibrary, clip: int
) -> tuple[np.ndarray, np.ndarray]:
    """Decoded and reference features, each ``(T, F)``, of one clip of ``lib``.

    Step t's latent is decoded to its window (W, F) and the window's first frame is kept.
    """
    start, length = int(lib.clip_start[clip]), int(lib.clip_length[clip])
    latents = encode_library(ae, params, lib)[start : start + length]  # (T, L)
    decoded = ae.preview(params, latents)[:, 0]  # (T, W, F) -> (T, F)
    return np.asarray(decoded), np.asarray(motion_features(lib)[start : start + length])


def write_preview(
    ae: MotionAE, params: MotionAEParams, lib: MotionLibrary, clip: int, out: Path,
    spec: RobotSpec,
) -> dict:
    """Write ``<clip>_decoded.npz``, ``<clip>_reference.npz`` and ``preview.json`` in ``out``.

    Returns the ``preview.json`` record: clip, frames, files and the mean decoded-vs-reference
    joint error (rad) and root-relative body position error (m).
    """
    from ghost_jax.motion.formats import save_canonical

    out.mkdir(parents=True, exist_ok=True)
    name = lib.clip_names[clip]
    decoded, reference = decode_clip(ae, params, lib, clip)
    joints, bodies = int(lib.frames.joint_pos.shape[-1]), len(lib.tracked_bodies)
    s = feature_slices(joints, bodies)
    files = {}
    for tag, feats in (("decoded", decoded), ("reference", reference)):
        clip_out = features_to_clip(feats, joints, bodies, lib.fps, f"{name}_{tag}")
        files[tag] = str(save_canonical(clip_out, out / f"{name}_{tag}.npz", spec))
    body_err = (decoded[:, s["body_pos"]] - reference[:, s["body_pos"]]).reshape(-1, bodies, 3)
    summary = {"clip": name, "frames": int(decoded.shape[0]), "files": files,
               "joint_error": float(np.mean(np.abs(decoded[:, s["joint_pos"]]
                                                   - reference[:, s["joint_pos"]]))),
               "body_error": float(np.mean(np.linalg.norm(body_err, axis=-1)))}
    (out / "preview.json").write_text(json.dumps(summary, indent=1))
    return summary

