"""Latents of a motion library from any conditioning run: a motion-AE latent run or an FLD run.

Wherever a policy is conditioned on per-step motion latents (the student's ``--latent RUN``),
the run directory's ``config.json`` kind picks the encoder:

* ``latent`` (``ghost-jax train latent``): the window VAE, ``motion_ae.encode_library``,
  L = its latent size;
* ``fld`` (``ghost-jax train fld``): the FLD encoder, ``fld.library.library_latents``,
  L = 5C (sin/cos of the phase and the standardised θ), optionally streamed with the online
  fallback (``fallback_steps`` k > 0).

Both give (N_frames, L) in library order, and both check first that the run encodes the
library's feature layout (joints, tracked bodies for the AE, frame rate, robot).
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from ghost_jax.motion.library import MotionLibrary
from ghost_jax.runs import read_run_config, run_kind

COMMANDS = {"latent": "ghost-jax train latent", "fld": "ghost-jax train fld"}


class ConditioningRunError(ValueError):
    """A run directory that cannot condition a policy on this library."""


def conditioning_config(run_dir: Path) -> dict:
    """The config of a latent or FLD run, or a ConditioningRunError naming what it holds."""
    config = read_run_config(run_dir)
    kind = run_kind(config)
    if kind not in COMMANDS:
        raise ConditioningRunError(
            f"{run_dir}: a {kind} run, expected a latent run ({COMMANDS['latent']}) or an FLD "
            f"run ({COMMANDS['fld']})")
    return config


def latent_size(config: dict) -> int:
    """L, the width of the run's latents."""
    if run_kind(config) == "fld":
        return 5 * int(config["model"]["channels"])
    return int(config["ae"]["latent_dim"])


def check_run_fits(config: dict, lib: MotionLibrary, robot: str, where: str) -> None:
    """ConditioningRunError unless the run (``config``) encodes ``lib`` of ``robot``."""
    if config["robot"] != robot:
        raise ConditioningRunError(f"{where}: a run for robot {config['robot']!r}, the "
                                   f"motions are for {robot!r}")
    if run_kind(config) == "latent":
        from ghost_jax.conditioning.latent_run import check_latent_fits

        try:
            check_latent_fits(config, lib, where)
        except ValueError as err:
            raise ConditioningRunError(str(err)) from None
        return
    joints = int(lib.frames.joint_pos.shape[-1])
    if int(config["num_joints"]) != joints:
        raise ConditioningRunError(f"{where}: FLD run built on {config['num_joints']} joints, "
                                   f"the motions have {joints}")
    if not np.isclose(float(config["fps"]), float(lib.fps)):
        raise ConditioningRunError(f"{where}: FLD run at {config['fps']} fps, the motions at "
                                   f"{lib.fps}")


def library_latents(run_dir: Path, lib: MotionLibrary, fallback_steps: int = 0) -> jax.Array:
    """(N_frames, L) latents of ``lib`` from a latent or FLD run (module docstring).

    ``fallback_steps``: the FLD online fallback's k (0: none); a ConditioningRunError for a
    latent run, whose AE has no dynamics to check.
    """
    config = conditioning_config(run_dir)
    if run_kind(config) == "latent":
        if fallback_steps:
            raise ConditioningRunError(f"{run_dir}: the online fallback needs an FLD run, this "
                                       "is a motion-AE latent run")
        from ghost_jax.conditioning.latent_run import load_latent_run
        from ghost_jax.conditioning.motion_ae import encode_library

        ae, params = load_latent_run(Path(run_dir))
        return encode_library(ae, params, lib)
    from ghost_jax.conditioning.fld.encoder import encoder_from_run
    from ghost_jax.conditioning.fld.library import library_latents as fld_latents

    encoder, params = encoder_from_run(Path(run_dir))
    return fld_latents(encoder, params, lib, fallback_steps)
