"""FLD motion-prediction table: FLD, PAE (N = 1), a non-periodic VAE and "hold" on held-out
G1 clips (``ghost_jax.conditioning.fld.predict`` defines the protocol and the baselines).

The 47 g1_moves clips (60 fps, resampled to 50 Hz by the library) are split by clip: every
fifth in sorted path order (offset 2) is held out. FLD and PAE train through the run-directory
path (``conditioning.fld.run.train_fld``) with the same network and steps; the VAE is
``motion_ae.MotionAE`` over the same H-frame windows and features.

    python -m experiments.fld_prediction --steps 2000 --runs runs/fld_prediction
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import glob
import sys
import time
from pathlib import Path

import jax
import numpy as np

from experiments.records import device_fields, provenance, versions, write_record
from ghost_jax.conditioning.fld.features import fld_features, window_starts
from ghost_jax.conditioning.fld.predict import (
    fit_latent_dynamics,
    fld_predict,
    joint_groups,
    prediction_errors,
    segments,
    vae_predict,
)
from ghost_jax.conditioning.fld.run import FLDRunConfig, fld_library, train_fld
from ghost_jax.conditioning.fld.train import FLDTrainConfig
from ghost_jax.conditioning.motion_ae import MotionAE, MotionAETrainConfig, train_motion_ae
from ghost_jax.robots import load_robot

DATA = "/work/shared/data/g1_moves/*/*.csv.gz"
REPORT = {"vel": [0.36, 0.47], "arm": [0.25, 0.72], "leg": [0.23, 0.39]}


def split(files: list[str]) -> tuple[list[str], list[str]]:
    test = [f for i, f in enumerate(files) if i % 5 == 2]
    return [f for f in files if f not in test], test


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--vae-steps", type=int, default=3000)
    ap.add_argument("--window", type=int, default=31)
    ap.add_argument("--horizon", type=int, default=50)
    ap.add_argument("--hidden", type=int, nargs="+", default=[16, 16])
    ap.add_argument("--horizon-samples", type=int, default=4)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--steps-per-update", type=int, default=25)
    ap.add_argument("--minutes", type=float, nargs=2, default=[18.0, 6.0],
                    help="wall-clock budgets of the FLD and PAE training calls")
    ap.add_argument("--stride", type=int, default=25, help="frames between test segments")
    ap.add_argument("--runs", type=Path, default=Path("runs/fld_prediction"))
    ap.add_argument("--out", type=Path, default=Path("experiments/results/fld_prediction.json"))
    args = ap.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    files = sorted(glob.glob(DATA))
    if not files:
        raise SystemExit(f"no motion files at {DATA}")
    train_files, test_files = split(files)
    spec = load_robot("g1")
    groups = joint_groups(spec.joint_names)
    rows: dict[str, dict] = {}
    timings: dict[str, float] = {}
    steps_done: dict[str, int] = {}
    models = {}
    for name, horizon, minutes in (("FLD", args.horizon, args.minutes[0]),
                                   ("PAE", 1, args.minutes[1])):
        cfg = FLDRunConfig(
            checkpoint_every=1, window=args.window, hidden=tuple(args.hidden),
            motions=tuple(train_files), motion_fps=60.0, train=FLDTrainConfig(
                horizon=horizon, steps=args.steps, batch_size=args.batch_size,
                steps_per_update=min(args.steps_per_update, args.steps),
                horizon_samples=min(args.horizon_samples, horizon)))
        t0 = time.time()
        run_dir = args.runs / name.lower()
        models[name] = train_fld(cfg, run_dir, resume=True, max_minutes=minutes)
        timings[name] = time.time() - t0
        with (run_dir / "metrics.csv").open() as f:
            steps_done[name] = int(float(list(csv.DictReader(f))[-1]["iteration"]))
    test_lib, _ = fld_library("g1", tuple(test_files), 60.0, 0)
    length = args.window + args.horizon
    seg = segments(np.asarray(fld_features(test_lib)), np.asarray(test_lib.clip_start),
                   np.asarray(test_lib.clip_length), length, args.stride)
    history, target = seg[:, : args.window], seg[:, args.window :]
    nj = spec.num_joints
    for name, (model, params) in models.items():
        pred = jax.jit(fld_predict, static_argnums=(0, 3))(model, params, history, args.horizon)
        rows[name] = prediction_errors(pred, target, nj, groups)
    # the VAE: same windows (every 2nd training window), same features
    train_lib, _ = fld_library("g1", tuple(train_files), 60.0, 0)
    feats = np.asarray(fld_features(train_lib))
    starts = window_starts(np.asarray(train_lib.clip_length), np.asarray(train_lib.clip_start),
                           args.window + 1)[::2]
    idx = starts[:, None] + np.arange(args.window)[None, :]
    ae = MotionAE(num_features=feats.shape[-1], window=args.window, latent_dim=3 * 8)
    t0 = time.time()
    vae_params, _ = train_motion_ae(jax.random.PRNGKey(0), ae, feats[idx],
                                    MotionAETrainConfig(steps=args.vae_steps))
    z = np.asarray(ae.encode_windows(vae_params, feats[idx]))
    z_next = np.asarray(ae.encode_windows(vae_params, feats[idx + 1]))
    dyn = fit_latent_dynamics(z, z_next)
    timings["VAE"] = time.time() - t0
    pred = vae_predict(ae, vae_params, dyn, history, args.horizon)
    rows["VAE"] = prediction_errors(pred, target, nj, groups)
    hold = np.repeat(history[:, -1:], args.horizon, axis=1)
    rows["hold"] = prediction_errors(hold, target, nj, groups)
    record = {
        **device_fields(), "device_name": "2-core dev CPU",
        **provenance("experiments.fld_prediction", argv), "versions": versions(["flax",
                                                                                "optax"]),
        "settings": {**vars(args), "runs": str(args.runs), "out": str(args.out),
                     "fld": dataclasses.asdict(models["FLD"][0])},
        "data": {"train_clips": [Path(f).name for f in train_files],
                 "test_clips": [Path(f).name for f in test_files],
                 "test_segments": int(seg.shape[0]), "warmup_frames": args.window,
                 "predicted_frames": args.horizon, "fps": test_lib.fps},
        "units": {"vel": "MSE of base linear velocity, (m/s)^2", "arm": "MSE, rad^2",
                  "leg": "MSE, rad^2"},
        "mse": rows, "train_seconds_this_call": timings, "gradient_steps": steps_done,
        "report_figures_other_data": REPORT,
    }
    write_record(args.out, record)
    print("model   vel     arm     leg")
    for name, r in rows.items():
        print(f"{name:6s} {r['vel']:.4f} {r['arm']:.4f} {r['leg']:.4f}")
    return record


if __name__ == "__main__":
    main()
