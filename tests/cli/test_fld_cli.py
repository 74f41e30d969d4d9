"""``train fld`` and ``fld inspect``: a tiny run on two built-in clips, resume, refusal, plot."""

from __future__ import annotations

import csv
import json

import jax
import numpy as np
import pytest
import tyro

from ghost_jax.cli.fld import FLDInspect, TrainFLD, run_fld_inspect, run_train_fld
from ghost_jax.conditioning.fld.encoder import encoder_from_run
from ghost_jax.conditioning.fld.run import load_fld_run, load_theta

ARGS = ["--motions", "step_in_place", "squat", "--window", "9", "--channels", "2", "--hidden", "4",
        "--horizon", "3", "--horizon-samples", "2", "--batch-size", "4",
        "--steps-per-update", "2", "--checkpoint-every", "1"]


@pytest.fixture(scope="module")
def fld_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("fld") / "run"
    assert run_train_fld(tyro.cli(TrainFLD, args=["--out", str(run), "--steps", "4", *ARGS])) == 0
    return run


def test_run_dir_and_resume(fld_run):
    config = json.loads((fld_run / "config.json").read_text())
    assert config["kind"] == "fld" and config["model"]["window"] == 9
    assert config["model"]["num_features"] == 9 + 29
    with (fld_run / "metrics.csv").open() as f:
        assert [int(float(r["iteration"])) for r in csv.DictReader(f)] == [2, 4]
    theta = load_theta(fld_run)
    assert theta["theta"].shape[1] == 3 * 2 and np.all(np.isfinite(theta["theta"]))
    with pytest.raises(ValueError, match="--resume"):
        run_train_fld(tyro.cli(TrainFLD, args=["--out", str(fld_run), "--steps", "4", *ARGS]))
    run_train_fld(tyro.cli(TrainFLD, args=["--out", str(fld_run), "--steps", "6", "--resume",
                                           *ARGS]))
    with (fld_run / "metrics.csv").open() as f:
        assert [int(float(r["iteration"])) for r in csv.DictReader(f)] == [2, 4, 6]
    model, params, _ = load_fld_run(fld_run)
    enc, enc_params = encoder_from_run(fld_run)
    z = enc.encode(enc_params, np.zeros((12, model.num_features), np.float32))
    assert z.shape == (12, 5 * 2)
    assert enc.model == model
    for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(enc_params.fld), strict=True):
        np.testing.assert_array_equal(a, b)
    theta = load_theta(fld_run)  # rewritten by the resumed call
    np.testing.assert_allclose(enc_params.theta_mean, theta["mean"], rtol=1e-6)


def test_inspect_writes_a_plot(fld_run, tmp_path):
    out = tmp_path / "latents.png"
    assert run_fld_inspect(tyro.cli(FLDInspect, args=[str(fld_run), "--motion", "step_in_place",
                                                      "--out", str(out)])) == 0
    assert out.stat().st_size > 10_000
