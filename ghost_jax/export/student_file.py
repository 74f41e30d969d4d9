"""The exported student: a teacher ``PolicyFile`` with a ``kind: "student"`` section.

A student file is written by ``save_policy_file`` and then extended, so it is a complete,
valid teacher policy file (``load_policy_file`` reads it as the teacher the student was
distilled from: same robot facts, joint order, gains, timing, env config and observation
spec) plus

* in ``meta``: ``"kind": "student"`` and a ``"student"`` section: ``arch``
  (``StudentArch`` fields), ``encoder`` (``MotionAE`` fields and the frame rate its latents
  are made at), ``proprio`` (the history layout: the student's H frames newest first, each
  frame the ``terms`` ``[name, size]`` in order, P = Σ size) and ``latent_dim``;
* ``student/...``: the student network and its proprio running statistics
  ``student/proprio_norm/mean``, ``.../std`` (H·P,) (``numpy_student.student_params``; a file
  without them, from before proprio normalisation, is played with the identity, as trained);
* ``encoder/net/...``, ``encoder/stats/mean``, ``encoder/stats/std``: the whole MotionAE
  (encoder, decoder and its (F,) feature standardisation); or, for a student conditioned on
  FLD (``encoder.kind == "fld"``: ``PAE`` fields, ``latent_dim`` 5C, ``fps`` and the online
  fallback's ``fallback_steps`` / ``fallback_threshold``), the FLD network, its (D,) feature
  standardisation and ``encoder/theta/mean``, ``encoder/theta/std`` (3C,)
  (``numpy_fld.NumpyFLD``).

A controller for it: keep the newest H proprio frames (H may exceed the teacher's history:
``StudentFile.tracking_config()`` is the teacher's env config with a buffer that long), encode
the clip's per-frame windows to latents (N, L) once (``library_latents``), then each control
step act on ``(latent at the reference's current frame, raw proprio history (H·P,),
x_T ~ N(0, I) (A,))`` with ``StudentFile.student()``, which normalises the history itself; the
action is used exactly as the teacher's. A content + style student (``arch.style_dim`` S > 0)
also takes the style latent (S,) of the step (the audio adapter's, or in training the motion
latent) and the style strength α. Loading and inference need only NumPy.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ghost_jax.export.numpy_fld import NumpyFLD
from ghost_jax.export.numpy_policy import ACTIVATIONS, mlp, unflatten
from ghost_jax.export.numpy_student import NumpyStudent, StudentArch, build_student, student_params
from ghost_jax.export.policy_file import (
    PolicyFile,
    PolicyFileError,
    flatten_params,
    load_policy_file,
    policy_file_contents,
    policy_file_from_run,
    write_policy_npz,
)

KIND = "student"
ENCODER = "encoder"
SECTION_KEYS = ("arch", "encoder", "proprio", "latent_dim")
ENCODER_KEYS = ("num_features", "window", "latent_dim", "hidden", "activation", "fps")
FLD_KEYS = ("num_features", "window", "channels", "hidden", "dt", "latent_dim", "fps",
            "fallback_steps", "fallback_threshold")


@dataclasses.dataclass(frozen=True, eq=False, kw_only=True)
class StudentFile(PolicyFile):
    """A ``PolicyFile`` (the teacher's actor and every robot/env fact) plus the student.

    Attributes (besides ``PolicyFile``'s; L latent, F motion features, W window):
      arch: the student's ``StudentArch``.
      student_params: flat ``"student/..."`` network parameters and proprio statistics.
      encoder: ``MotionAE`` fields (``num_features`` F, ``window`` W, ``latent_dim`` L,
        ``hidden``, ``activation``, ``name``) and ``fps``, the frame rate of its windows.
      encoder_params: flat MotionAE parameters, ``"net/encoder/params/hidden_0/kernel"``, ...,
        ``"stats/mean"`` and ``"stats/std"`` (F,).
      proprio: ``{"history": H, "terms": [[name, size], ...]}``: the student's H frames and
        one frame's layout.
    """

    arch: StudentArch
    student_params: dict[str, np.ndarray]
    encoder: dict[str, Any]
    encoder_params: dict[str, np.ndarray]
    proprio: dict[str, Any]

    @property
    def latent_dim(self) -> int:
        return int(self.encoder["latent_dim"])

    @property
    def proprio_history(self) -> int:
        """H, the proprio frames the student reads (newest first)."""
        return int(self.proprio["history"])

    @property
    def proprio_size(self) -> int:
        """H·P, the flat proprio history the student reads."""
        return self.proprio_history * sum(int(s) for _, s in self.proprio["terms"])

    def tracking_config(self):
        """The env the student acted in: the teacher's ``TrackingConfig`` (same actor
        observation) with a proprio buffer of at least H frames (imports JAX)."""
        return super().tracking_config().with_buffer(self.proprio_history)

    def student(self) -> NumpyStudent:
        """The NumPy student: ``act(latent (B, L), raw proprio (B, H·P), noise (B, A)[, style
        (B, S), alpha])`` -> (B, A), normalising the proprio with the stored statistics."""
        return build_student(self.arch, self.student_params)

    @property
    def encoder_kind(self) -> str:
        """``"motion_ae"`` or ``"fld"``."""
        return str(self.encoder.get("kind", "motion_ae"))

    def fld(self) -> NumpyFLD:
        """The NumPy FLD encoder of an FLD-conditioned student."""
        return NumpyFLD(self.encoder, self.encoder_params)

    def encode_windows(self, windows: np.ndarray) -> np.ndarray:
        """Raw feature windows (..., W, F) -> latents (..., L): the AE's posterior mean, or the
        FLD latent of each window (no fallback: that needs the frames after it)."""
        if self.encoder_kind == "fld":
            return self.fld().latent(*self.fld().parameters(windows))
        enc, p = self.encoder, unflatten(self.encoder_params, "net/encoder")["params"]
        x = (np.asarray(windows, np.float32) - self.encoder_params["stats/mean"]) \
            / self.encoder_params["stats/std"]
        flat = x.reshape(*x.shape[:-2], int(enc["window"]) * int(enc["num_features"]))
        out = mlp(p, flat, len(enc["hidden"]), ACTIVATIONS[enc["activation"]], False)
        return out[..., : self.latent_dim]


def policy_kind(pf: PolicyFile) -> str:
    """``"student"`` or ``"teacher"``."""
    return KIND if isinstance(pf, StudentFile) else "teacher"


def encoder_section(encoder: Any, params: Any, fps: float, fallback_steps: int = 0
                    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``(meta, flat params)`` of a ``MotionAE`` or an ``FLDEncoder`` and its params."""
    if getattr(encoder, "name", None) == "fld":
        from ghost_jax.conditioning.fld.encoder import FALLBACK_THRESHOLD

        meta = {"kind": "fld", **dataclasses.asdict(encoder.model),
                "hidden": list(encoder.model.hidden), "latent_dim": encoder.latent_dim,
                "fps": float(fps), "fallback_steps": int(fallback_steps),
                "fallback_threshold": FALLBACK_THRESHOLD}
        return meta, flatten_params({
            "net": params.fld.net, "stats": {"mean": params.fld.stats.mean,
                                             "std": params.fld.stats.std},
            "theta": {"mean": params.theta_mean, "std": params.theta_std}})
    if fallback_steps:
        raise ValueError("the online fallback needs an FLD encoder, not a motion AE")
    meta = {**dataclasses.asdict(encoder), "hidden": list(encoder.hidden), "fps": float(fps)}
    return meta, flatten_params({"net": params.net, "stats": {
        "mean": params.stats.mean, "std": params.stats.std}})


def build_student_file(teacher: PolicyFile, arch: StudentArch, variables: Any, ae: Any,
                       ae_params: Any, fps: float, source: dict[str, Any] | None = None, *,
                       history: int, proprio_norm: Any = None,
                       fallback_steps: int = 0) -> StudentFile:
    """A ``StudentFile`` from the teacher's ``PolicyFile`` and the JAX student and MotionAE.

    Args:
      teacher: the teacher policy file (robot, env config, one proprio frame's layout).
      arch: the student's architecture; variables: its flax variables ``{"params": ...}``.
      ae, ae_params: the ``MotionAE`` and its ``MotionAEParams`` (net and feature stats), or
        an ``FLDEncoder`` and its ``FLDEncoderParams``.
      fps: frame rate of the library the AE encodes (the control rate).
      source: the student's provenance (the teacher's is kept under ``"teacher"``).
      history: H, the proprio frames the student reads (``StudentConfig.history``).
      proprio_norm: the student's proprio running statistics (``mean``, ``std`` (H·P,));
        None: the identity (none written).
      fallback_steps: the FLD online fallback's k the student's latents were made with.
    """
    from ghost_jax.envs.observations import PROPRIO_TERMS, proprio_sizes

    if history < 1:
        raise ValueError(f"proprio history {history}: expected >= 1 frame")
    sizes = proprio_sizes(teacher.action_size)
    encoder, flat_ae = encoder_section(ae, ae_params, fps, fallback_steps)
    base = {f.name: getattr(teacher, f.name) for f in dataclasses.fields(PolicyFile)}
    base["source"] = {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **(source or {}),
                      "teacher": teacher.source}
    return StudentFile(**base, arch=arch, student_params=student_params(variables, proprio_norm),
                       encoder=encoder, encoder_params=flat_ae,
                       proprio={"history": int(history),
                                "terms": [[n, int(sizes[n])] for n in PROPRIO_TERMS]})


def save_student_file(sf: StudentFile, path: str | os.PathLike) -> Path:
    """Write ``sf``: the teacher file ``save_policy_file`` writes, extended (atomically)."""
    extra = {f"{ENCODER}/{k}": np.asarray(v, np.float32) for k, v in sf.encoder_params.items()}
    extra.update({k: np.asarray(v, np.float32) for k, v in sf.student_params.items()})
    meta, arrays = policy_file_contents(sf)
    meta["kind"] = KIND
    meta[KIND] = {"arch": dataclasses.asdict(sf.arch), "encoder": sf.encoder,
                  "proprio": sf.proprio, "latent_dim": sf.latent_dim}
    meta["arrays"].update({k: list(v.shape) for k, v in extra.items()})
    return write_policy_npz(path, meta, {**arrays, **extra})


def read_policy(path: str | os.PathLike) -> PolicyFile:
    """A policy file of either kind: a ``StudentFile`` when it has a student section.

    Raises:
      PolicyFileError: as ``load_policy_file``, or a student section that is incomplete or
        whose parameters do not form the student it describes.
    """
    pf = load_policy_file(path)  # every generic check: readable, meta, shapes, the teacher
    path = Path(path)

    def fail(problem: str) -> PolicyFileError:
        return PolicyFileError(f"{path}: {problem}")

    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"][()]))
        if meta.get("kind", "teacher") != KIND:
            return pf
        arrays = {k: z[k] for k in meta["arrays"] if k.split("/")[0] in (KIND, ENCODER)}
    section = meta.get(KIND)
    if not isinstance(section, dict) or any(k not in section for k in SECTION_KEYS):
        raise fail(f"student section lacks {[k for k in SECTION_KEYS if k not in (section or {})]}")
    keys = FLD_KEYS if section["encoder"].get("kind") == "fld" else ENCODER_KEYS
    missing = [k for k in keys if k not in section["encoder"]]
    if missing:
        raise fail(f"student encoder metadata lacks {missing}")
    lead = f"{ENCODER}/"
    try:
        sf = StudentFile(
            **{f.name: getattr(pf, f.name) for f in dataclasses.fields(PolicyFile)},
            arch=StudentArch(**section["arch"]),
            student_params={k: v for k, v in arrays.items() if k.startswith("student/")},
            encoder=section["encoder"], proprio=section["proprio"],
            encoder_params={k[len(lead):]: v for k, v in arrays.items() if k.startswith(lead)})
        _check_student(sf)
    except (KeyError, ValueError, TypeError, IndexError) as err:
        raise fail(f"the stored student does not form the stored network: {err!r}") from err
    return sf


def _check_student(sf: StudentFile) -> None:
    """ValueError unless the student and encoder run on inputs of the declared sizes."""
    a, lat = sf.action_size, sf.latent_dim
    if sf.arch.action_dim != a:
        raise ValueError(f"student acts on {sf.arch.action_dim} joints, the robot has {a}")
    student = sf.student()
    if student.proprio_mean is not None and student.proprio_mean.shape != (sf.proprio_size,):
        raise ValueError(f"proprio statistics of shape {student.proprio_mean.shape}, the history "
                         f"has {sf.proprio_size} features")
    style = np.zeros((1, sf.arch.style_dim)) if sf.arch.style_dim else None
    act = student.act(np.zeros((1, lat)), np.zeros((1, sf.proprio_size)), np.zeros((1, a)),
                      style)
    enc = sf.encoder
    z = sf.encode_windows(np.zeros((1, int(enc["window"]), int(enc["num_features"]))))
    if act.shape != (1, a) or z.shape != (1, lat):
        raise ValueError(f"student outputs {act.shape}, encoder {z.shape}")


def load_student_file(path: str | os.PathLike) -> StudentFile:
    """Read and validate a student file.

    Raises:
      PolicyFileError: as ``read_policy``, or the file is a teacher policy file.
    """
    pf = read_policy(path)
    if not isinstance(pf, StudentFile):
        raise PolicyFileError(f"{path}: a teacher policy file, not a student file (export a "
                              "student run: ghost-jax export STUDENT_RUN)")
    return pf


def library_latents(sf: StudentFile, lib: Any) -> np.ndarray:
    """(N, L) latents of every frame of a ``MotionLibrary``, in library order (imports JAX).

    Row ``lib.clip_start[c] + t`` is control step t of clip c, as the student saw in training.
    """
    from ghost_jax.conditioning.motion_ae import library_windows

    enc = sf.encoder
    if not np.isclose(float(lib.fps), float(enc["fps"])):
        raise ValueError(f"the student's encoder runs at {enc['fps']} fps, the motions at "
                         f"{lib.fps}")
    if sf.encoder_kind == "fld":
        from ghost_jax.conditioning.fld.features import fld_features

        features = np.asarray(fld_features(lib))
        if features.shape[-1] != int(enc["num_features"]):
            raise ValueError(f"the motions give {features.shape[-1]} FLD features per frame, "
                             f"the encoder was trained on {enc['num_features']}")
        return sf.fld().library_latents(features, np.asarray(lib.clip_start),
                                        np.asarray(lib.clip_length))
    windows = np.asarray(library_windows(lib, int(enc["window"])))
    if windows.shape[-1] != int(enc["num_features"]):
        raise ValueError(f"the motions give {windows.shape[-1]} features per frame, the "
                         f"encoder was trained on {enc['num_features']}")
    return sf.encode_windows(windows)


def export_student(run_dir: str | os.PathLike, out_path: str | os.PathLike) -> StudentFile:
    """Export a student run's newest checkpoint (and its teacher and its MotionAE or FLD
    encoder) to one file."""
    from ghost_jax.conditioning.fld.encoder import encoder_from_run
    from ghost_jax.conditioning.latent_run import load_latent_run
    from ghost_jax.runs import read_run_config, run_kind
    from ghost_jax.student.loop import check_teacher_iteration, load_student_run

    run_dir = Path(run_dir)
    run = load_student_run(run_dir, log=lambda _: None)
    latent_run = Path(run.cfg.latent_run)
    fld = run_kind(read_run_config(latent_run)) == "fld"
    ae, ae_params = (encoder_from_run if fld else load_latent_run)(latent_run)
    out_path = Path(out_path)
    teacher = policy_file_from_run(run.cfg.teacher_run)
    check_teacher_iteration(run.cfg, int(teacher.source["iteration"]),
                            log=lambda m: warnings.warn(m, stacklevel=2))
    styled = getattr(run.cfg.student, "style_source", "none") != "none"
    arch = StudentArch.from_config(run.cfg.student, run.env.action_size,
                                   style_dim=int(run.latents.shape[-1]) if styled else 0)
    source = {"run_dir": str(run_dir.resolve()), "iteration": run.iteration,
              "env_steps": run.iteration * run.cfg.steps_per_iteration,
              "teacher_run": run.cfg.teacher_run, "latent_run": run.cfg.latent_run,
              "motions": list(run.cfg.motions) or teacher.source.get("motions", []),
              "motion_fps": (run.cfg.motion_fps if run.cfg.motions
                             else teacher.source.get("motion_fps"))}
    sf = build_student_file(teacher, arch, run.params, ae, ae_params, float(run.env.lib.fps),
                            source, history=run.cfg.student.history,
                            proprio_norm=run.proprio_norm, fallback_steps=run.cfg.fld_fallback)
    save_student_file(sf, out_path)
    return dataclasses.replace(sf, path=out_path)


__all__ = ["KIND", "StudentFile", "build_student_file", "export_student", "library_latents",
           "load_student_file", "policy_kind", "read_policy", "save_student_file"]
