"""Latent runs: a tiny motion AE run directory, reloading it, its preview, bad run dirs."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ghost_jax.cli.main import main
from ghost_jax.conditioning import MotionAETrainConfig, encode_library, motion_features
from ghost_jax.conditioning.latent_run import (
    LatentRunConfig,
    features_to_clip,
    library_of,
    load_latent_run,
    train_latent,
)
from ghost_jax.motion.clip import MotionClip
from ghost_jax.motion.formats import load_motion
from ghost_jax.motion.kinematics import rotation_to_wxyz
from ghost_jax.motion.library import DEFAULT_FPS, build_library
from ghost_jax.robots import load_robot

STEPS = 6


@pytest.fixture(scope="module")
def latent_run(tmp_path_factory):
    """A latent run on the built-in motions, and what ``train_latent`` returned."""
    run = tmp_path_factory.mktemp("latent") / "run"
    cfg = LatentRunConfig(latent_dim=8, window=4, hidden=(32,), preview="raise_arms",
                          train=MotionAETrainConfig(steps=STEPS, batch_size=32))
    ae, params = train_latent(cfg, run, log=lambda *_: None)
    return run, ae, params


def test_run_dir_reloads_to_the_same_latents(latent_run):
    run, ae, params = latent_run
    config = json.loads((run / "config.json").read_text())
    assert config["kind"] == "latent"
    assert (config["num_joints"], config["num_bodies"], config["fps"]) == (29, 14, 50.0)
    assert config["ae"]["latent_dim"] == 8 and config["window"] == 4
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(r["step"]) for r in rows] == list(range(1, STEPS + 1))
    assert all(np.isfinite(float(r["loss"])) for r in rows)

    ae2, params2 = load_latent_run(run)
    assert ae2 == ae
    np.testing.assert_array_equal(np.asarray(params2.stats.std), np.asarray(params.stats.std))
    lib = library_of("g1", (), None)
    np.testing.assert_array_equal(np.asarray(encode_library(ae2, params2, lib)),
                                  np.asarray(encode_library(ae, params, lib)))


def test_preview_is_a_playable_motion(latent_run):
    run = latent_run[0]
    summary = json.loads((run / "preview" / "preview.json").read_text())
    assert summary["clip"] == "raise_arms" and np.isfinite(summary["joint_error"])
    decoded = load_motion(run / "preview" / "raise_arms_decoded.npz")
    reference = load_motion(run / "preview" / "raise_arms_reference.npz")
    assert decoded.joint_pos.shape == reference.joint_pos.shape == (summary["frames"], 29)


def test_features_to_clip_inverts_the_features():
    """The reference's own features give its motion back (root relative to its start)."""
    lib = library_of("g1", (), None)
    features = np.asarray(motion_features(lib))
    clip = 1  # raise_arms
    start, length = int(lib.clip_start[clip]), int(lib.clip_length[clip])
    out = features_to_clip(features[start : start + length], 29, 14, lib.fps, "x")
    frames = lib.clip_frames(clip)
    np.testing.assert_allclose(out.joint_pos, np.asarray(frames.joint_pos), atol=1e-6)
    np.testing.assert_allclose(out.root_pos[:, 2], np.asarray(frames.root_pos[:, 2]), atol=1e-6)
    xy = np.asarray(frames.root_pos[:, :2] - frames.root_pos[:1, :2])
    np.testing.assert_allclose(out.root_pos[:, :2], xy, atol=1e-3)
    dots = np.abs(np.sum(out.root_quat * np.asarray(frames.root_quat), axis=-1))
    assert np.all(dots > 1 - 1e-4)


def test_features_to_clip_heading_of_a_tilted_turn():
    """A root that turns while pitched and rolling: the heading comes back within 1e-3 rad (the
    world-z rate alone, without the roll-rate term of ZYX Euler rates, drifts 0.11 rad here)."""
    spec = load_robot("g1")
    fps = 60.0
    t = np.arange(0.0, 3.0, 1.0 / fps)
    euler = np.stack([0.8 * t, 0.3 + 0.1 * np.sin(t), 0.25 * np.sin(2 * t)], axis=-1)  # ZYX
    quat = rotation_to_wxyz(Rotation.from_euler("ZYX", euler))
    root = np.stack([0.3 * t, 0.1 * t, np.full_like(t, 0.75)], axis=-1)
    joints = np.tile(spec.default_joint_pos, (len(t), 1))
    lib = build_library([MotionClip("tilted_turn", "test", fps, root, quat, joints)], spec,
                        DEFAULT_FPS)
    out = features_to_clip(np.asarray(motion_features(lib)), spec.num_joints,
                           len(lib.tracked_bodies), lib.fps, "x")
    dots = np.abs(np.sum(out.root_quat * np.asarray(lib.clip_frames(0).root_quat), axis=-1))
    assert np.max(2 * np.arccos(np.clip(dots, 0.0, 1.0))) < 1e-3


def test_bad_run_dirs(tmp_path, latent_run):
    with pytest.raises(FileNotFoundError, match="no such run directory"):
        load_latent_run(tmp_path / "missing")
    (tmp_path / "config.json").write_text(json.dumps({"kind": "student"}))
    with pytest.raises(ValueError, match="a student run, expected a latent run"):
        load_latent_run(tmp_path)
    with pytest.raises(ValueError, match="holds a student run"):
        train_latent(LatentRunConfig(), tmp_path)
    with pytest.raises(ValueError, match="preview clip"):
        train_latent(LatentRunConfig(preview="nope"), tmp_path / "x")


def test_cli_train_latent(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["train", "latent", "--out", str(out), "--steps", "3", "--latent-dim", "4",
                 "--hidden", "16", "--batch-size", "16", "--window", "4"]) == 0
    assert load_latent_run(out)[0].latent_dim == 4
    capsys.readouterr()
    # a second training into it would change the latents its students were distilled with
    before = (out / "params.msgpack").read_bytes()
    assert main(["train", "latent", "--out", str(out), "--steps", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("already holds a latent run; choose another --out")
    assert (out / "params.msgpack").read_bytes() == before
    assert main(["train", "latent", "--out", str(tmp_path / "x"), "--preview", "nope"]) == 2
    assert capsys.readouterr().err.startswith("error: preview clip 'nope'")
