"""Motion from sampled FLD θ: features -> clip round trip on a real clip, decoding parity,
nearest-phase choice, sampler errors, and ``fld sample`` writing clips that load."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tyro

from ghost_jax.cli.fld import FLDSample, TrainFLD, run_fld_sample, run_train_fld
from ghost_jax.conditioning.fld.features import fld_feature_slices, fld_features
from ghost_jax.conditioning.fld.model import PAE, advance
from ghost_jax.conditioning.fld.sample_motion import (
    decode_features,
    features_to_motion,
    make_sampler,
    nearest_phase,
    split_theta,
)
from ghost_jax.conditioning.fld.samplers import SamplerError
from ghost_jax.conditioning.fld.train import FLDParams
from ghost_jax.conditioning.motion_ae import FeatureStats
from ghost_jax.motion.library import build_library, load_clips
from ghost_jax.motion.retarget import ground_points
from ghost_jax.robots import load_robot


@pytest.fixture(scope="module")
def spec():
    return load_robot("g1")


def test_features_to_motion_round_trip(spec):
    lib = build_library(load_clips(spec, ("step_in_place",)), spec)
    x = np.asarray(fld_features(lib))
    clip = features_to_motion(x, spec, lib.fps, "again", "test")
    back = np.asarray(fld_features(build_library([clip], spec)))
    s = fld_feature_slices(spec.num_joints)
    inside = np.clip(x[:, s["joint_pos"]], spec.joint_range[:, 0], spec.joint_range[:, 1])
    np.testing.assert_allclose(clip.joint_pos, inside, atol=1e-9)
    np.testing.assert_allclose(back[:, s["gravity"]], x[:, s["gravity"]], atol=1e-6)
    # Velocities are integrated to a pose, then differentiated again by the library.
    for group in ("root_lin_vel", "root_ang_vel"):
        err = np.abs(back[1:-1, s[group]] - x[1:-1, s[group]])
        assert err.mean() < 0.02, (group, err.mean())
    feet = ground_points(spec, spec.mj_model(), clip.qpos()).feet
    assert feet.min() > -1e-6 and feet.min(axis=1).max() < 0.05  # on, never under, the floor
    with pytest.raises(ValueError, match="finite"):
        features_to_motion(np.full((3, 38), np.nan), spec, 50.0, "bad", "test")


def test_decode_features_is_each_steps_middle_frame():
    model = PAE(num_features=5, window=5, channels=2, hidden=(4,), dt=0.02)
    net = model.init(jax.random.PRNGKey(0))
    stats = FeatureStats(mean=jnp.arange(5.0), std=jnp.full(5, 2.0))
    params = FLDParams(net, stats)
    theta = jnp.asarray([[1.0, 2.0, 0.5, 0.3, 0.1, -0.2], [0.5, 0.0, 1.0, 1.0, 0.0, 0.0]])
    phase = jnp.asarray([[0.1, -0.3], [0.0, 0.25]])
    got = np.asarray(decode_features(model, params, theta, phase, 4))
    assert got.shape == (2, 4, 5)
    @jax.jit
    def window_at(th, ph, i):  # step i's decoded window (H, D), standardised
        p = advance(split_theta(th, ph), jnp.reshape(i, (1,)), model.dt)
        return model.decode(net, jax.tree.map(lambda v: v[0], p))

    for n in range(2):
        for i in (0, 3):
            window = window_at(theta[n], phase[n], i)
            np.testing.assert_allclose(got[n, i], window[2] * 2.0 + jnp.arange(5.0), atol=1e-5)


def test_nearest_phase_and_samplers():
    data = {"theta": np.array([[0.0, 0.0, 0.0], [10.0, 1.0, 0.0]]),
            "std": np.array([10.0, 1.0, 1.0]), "phase": np.array([[0.1], [0.4]])}
    # standardised: nearest window 1, then 0 (unstandardised it would be 0, then 1)
    draws = np.array([[2.0, 0.9, 0.0], [9.0, 0.0, 0.0]])
    np.testing.assert_array_equal(nearest_phase(draws, data), [[0.4], [0.1]])
    no_phase = {k: v for k, v in data.items() if k != "phase"}
    np.testing.assert_array_equal(nearest_phase(draws, no_phase), np.zeros((2, 1)))
    rng = np.random.default_rng(0)
    theta = rng.normal(size=(40, 3))
    assert make_sampler("uniform", theta, rng, widen=2).expansions == 2
    assert make_sampler("gmm", theta, rng, components=2).sample(rng, 5).shape == (5, 3)
    with pytest.raises(SamplerError, match="ALP-GMM"):
        make_sampler("alp-gmm", theta, rng)
    with pytest.raises(SamplerError, match="cannot be widened"):
        make_sampler("offline", theta, rng, widen=1)
    with pytest.raises(SamplerError, match="at most"):
        make_sampler("uniform", theta, rng, widen=6)


def test_fld_sample_writes_clips_that_load(tmp_path, spec, capsys):
    run = tmp_path / "fld"
    assert run_train_fld(tyro.cli(TrainFLD, args=[
        "--out", str(run), "--motions", "step_in_place", "--window", "9", "--channels", "2",
        "--hidden", "4", "--horizon", "2", "--horizon-samples", "1", "--batch-size", "4",
        "--steps", "2", "--steps-per-update", "2"])) == 0
    out = tmp_path / "samples"
    assert run_fld_sample(tyro.cli(FLDSample, args=[
        str(run), "--out", str(out), "--num", "2", "--seconds", "0.5", "--components", "2"])) == 0
    assert "2 clips of 0.5 s" in capsys.readouterr().out
    manifest = json.loads((out / "samples.json").read_text())
    files = [str(out / r["file"]) for r in manifest["clips"]]
    assert len(files) == 2 and len(manifest["clips"][0]["theta"]) == 6
    lib = build_library(load_clips(spec, tuple(files)), spec)
    assert lib.num_clips == 2 and lib.clip_names == ("fld_gmm_000", "fld_gmm_001")
    assert np.asarray(lib.clip_length).tolist() == [25, 25]
    with pytest.raises(ValueError, match="num >= 1"):
        run_fld_sample(tyro.cli(FLDSample, args=[str(run), "--out", str(out), "--num", "0"]))
