"""A student's conditioning from an FLD run: ``student_env`` picks the FLD encoder by the run's
kind (``conditioning.run_latents``), with and without the online fallback, and refuses runs
that cannot condition it.

The teacher run is conftest's ``tiny_teacher_run`` config written as a run directory's
``config.json`` (``student_env`` reads no teacher checkpoint); the FLD run is a 2-step run on
the same two short clips.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ghost_jax.conditioning.fld.encoder import encoder_from_run
from ghost_jax.conditioning.fld.library import library_latents as fld_latents
from ghost_jax.conditioning.fld.run import FLDRunConfig, train_fld
from ghost_jax.conditioning.fld.train import FLDTrainConfig
from ghost_jax.conditioning.run_latents import (
    ConditioningRunError,
    check_run_fits,
    conditioning_config,
    latent_size,
    library_latents,
)
from ghost_jax.student import loop
from ghost_jax.student.dagger import StudentConfig
from ghost_jax.teacher import loop as teacher_loop


@pytest.fixture(scope="module")
def runs(tmp_path_factory, tiny_teacher_run):
    root = tmp_path_factory.mktemp("fld_student")
    (root / "teacher").mkdir()
    (root / "teacher" / "config.json").write_text(
        json.dumps(teacher_loop.run_config_to_dict(tiny_teacher_run)))
    train = FLDTrainConfig(horizon=2, horizon_samples=1, batch_size=4, steps=2,
                           steps_per_update=2)
    train_fld(FLDRunConfig(window=7, channels=2, hidden=(4,), train=train,
                           motions=tiny_teacher_run.motions), root / "fld", log=lambda _: None)
    cfg = loop.StudentRunConfig(student=StudentConfig(num_envs=2),
                                teacher_run=str(root / "teacher"), latent_run=str(root / "fld"))
    return root, cfg, tiny_teacher_run


def test_student_env_takes_fld_latents(runs):
    root, cfg, teacher_cfg = runs
    notes = []
    env, latents = loop.student_env(cfg, teacher_cfg, log=notes.append)
    config = conditioning_config(root / "fld")
    assert latent_size(config) == 10 and latents.shape == (env.lib.num_frames, 10)
    enc, params = encoder_from_run(root / "fld")
    np.testing.assert_allclose(latents, fld_latents(enc, params, env.lib), atol=1e-6)
    assert not notes  # the FLD run was trained on these clips
    # With the online fallback: the streamed latents (a threshold no window meets keeps the
    # first θ of each clip, its phase advancing).
    _, held = loop.student_env(dataclasses.replace(cfg, fld_fallback=2), teacher_cfg)
    np.testing.assert_allclose(held, library_latents(root / "fld", env.lib, 2), atol=1e-6)
    theta = np.asarray(fld_latents(enc, params, env.lib, 2, threshold=0.0))[:, 4:]
    for s, n in zip(np.asarray(env.lib.clip_start), np.asarray(env.lib.clip_length), strict=True):
        np.testing.assert_allclose(theta[s : s + n], np.broadcast_to(theta[s], (n, 6)), atol=1e-6)


def test_runs_that_cannot_condition(runs, tmp_path):
    root, cfg, teacher_cfg = runs
    with pytest.raises(ConditioningRunError, match="a teacher run, expected a latent run"):
        conditioning_config(root / "teacher")
    env, _ = loop.student_env(cfg, teacher_cfg)
    config = conditioning_config(root / "fld")
    with pytest.raises(ConditioningRunError, match="FLD run built on 23 joints"):
        check_run_fits({**config, "num_joints": 23}, env.lib, "g1", "there")
    with pytest.raises(ConditioningRunError, match="at 30 fps"):
        check_run_fits({**config, "fps": 30}, env.lib, "g1", "there")
    with pytest.raises(ConditioningRunError, match="robot 'h1'"):
        check_run_fits({**config, "robot": "h1"}, env.lib, "g1", "there")
    latent = tmp_path / "latent"
    latent.mkdir()
    (latent / "config.json").write_text(json.dumps({"kind": "latent"}))
    with pytest.raises(ConditioningRunError, match="fallback needs an FLD run"):
        library_latents(latent, env.lib, fallback_steps=2)
    with pytest.raises(ValueError, match="fld_fallback = -1"):
        loop.check_config(dataclasses.replace(cfg, fld_fallback=-1))
