"""FLD runs: the PAE / FLD trained on a motion library, kept in a run directory.

An FLD run directory holds

* ``config.json``: ``{"kind": "fld", "model": PAE fields, "train": FLDTrainConfig fields,
  "motions", "motion_fps", "robot", "seed", "fps", "num_joints", "clips", "wrapped"}``;
* ``checkpoints/``: orbax checkpoints of ``{"state": TrainState, "stats": FeatureStats}``, one
  per ``checkpoint_every`` updates (``--resume`` continues from the newest usable one);
* ``metrics.csv`` and ``tb/`` (``run_log.RunLog``): ``loss`` per update (the mean over its
  gradient steps), ``iteration`` (= gradient steps), ``env_steps`` (= sequences seen);
* ``theta.npz``: θ = (f, a, b) (M', 3C) of the training windows (every ``theta_stride``-th),
  with its ``min``, ``max``, ``mean``, ``std``: what the samplers and the FLD encoder use; and
  ``phase`` (M', C), each window's phase (cycles, at its middle frame), which ``fld sample``
  reads the channels' relative phases from (runs from before it have none).

Clips shorter than H + N - 1 frames at the control rate are wrapped (``motion.preprocess``,
5 copies) before the library is built, and named in ``wrapped``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from ghost_jax.conditioning.fld.features import (
    feature_weights,
    fld_features,
    window_starts,
)
from ghost_jax.conditioning.fld.model import PAE
from ghost_jax.conditioning.fld.train import (
    FLDData,
    FLDParams,
    FLDTrainConfig,
    init_state,
    make_train,
    training_data,
)
from ghost_jax.conditioning.motion_ae import FeatureStats, feature_stats
from ghost_jax.motion.library import DEFAULT_FPS, MotionLibrary, build_library, load_clips
from ghost_jax.motion.preprocess import wrap_clip
from ghost_jax.robots import load_robot
from ghost_jax.run_log import RunLog
from ghost_jax.runs import (
    Log,
    check_out_dir,
    expect_kind,
    params_finite,
    restore_newest_step,
    resume_config,
)

KIND = "fld"
THETA_FILE = "theta.npz"


@dataclasses.dataclass(frozen=True)
class FLDRunConfig:
    """What an FLD run is made of.

    Attributes:
      window, channels, hidden: the ``PAE`` (D from the robot, dt from the control rate).
      train: optimisation settings.
      motions: motion files; empty: the built-in set.
      motion_fps: frame rate of files that carry none.
      robot, seed: robot name and PRNG seed.
      checkpoint_every: updates between checkpoints.
      theta_stride: every k-th training window is encoded into ``theta.npz``.
    """

    window: int = 31
    channels: int = 8
    hidden: tuple[int, ...] = (32, 32)
    train: FLDTrainConfig = dataclasses.field(default_factory=FLDTrainConfig)
    motions: tuple[str, ...] = ()
    motion_fps: float | None = None
    robot: str = "g1"
    seed: int = 0
    checkpoint_every: int = 5
    theta_stride: int = 10


def fld_library(robot: str, motions: tuple[str, ...], fps: float | None, min_frames: int
                ) -> tuple[MotionLibrary, list[str]]:
    """The library of ``motions`` at the control rate, clips under ``min_frames`` wrapped;
    also the names of the wrapped clips."""
    spec = load_robot(robot)
    clips, wrapped = [], []
    for clip in load_clips(spec, motions, fps):
        if clip.duration * DEFAULT_FPS + 1 < min_frames:
            clip = wrap_clip(clip)
            wrapped.append(clip.name)
        clips.append(clip)
    return build_library(clips, spec, DEFAULT_FPS), wrapped


def model_of(cfg: FLDRunConfig, num_features: int, fps: float) -> PAE:
    return PAE(num_features=num_features, window=cfg.window, channels=cfg.channels,
               hidden=cfg.hidden, dt=1.0 / fps)


def _config_dict(cfg: FLDRunConfig, model: PAE, lib: MotionLibrary, wrapped: list[str]) -> dict:
    d = {"kind": KIND, "model": dataclasses.asdict(model), "train": dataclasses.asdict(cfg.train),
         "motions": list(cfg.motions), "motion_fps": cfg.motion_fps, "robot": cfg.robot,
         "seed": cfg.seed, "checkpoint_every": cfg.checkpoint_every,
         "theta_stride": cfg.theta_stride, "fps": lib.fps,
         "num_joints": int(lib.frames.joint_pos.shape[-1]), "clips": list(lib.clip_names),
         "wrapped": wrapped}
    return json.loads(json.dumps(d))


def _run_config_from(d: dict) -> FLDRunConfig:
    m = d["model"]
    return FLDRunConfig(window=m["window"], channels=m["channels"], hidden=tuple(m["hidden"]),
                        train=FLDTrainConfig(**d["train"]), motions=tuple(d["motions"]),
                        motion_fps=d["motion_fps"], robot=d["robot"], seed=d["seed"],
                        checkpoint_every=d["checkpoint_every"], theta_stride=d["theta_stride"])


def _tree(state, stats: FeatureStats) -> dict:
    return {"state": state, "stats": stats}


def train_fld(cfg: FLDRunConfig, run_dir: Path, resume: bool = False, log: Log = print,
              max_minutes: float | None = None) -> tuple[PAE, FLDParams]:
    """Train (or, with ``resume``, continue) an FLD run in ``run_dir`` (module docstring)."""
    run_dir = Path(run_dir)
    check_out_dir(run_dir, KIND, resume)
    if resume and (run_dir / "config.json").exists():
        saved = _run_config_from(expect_kind(run_dir, KIND))
        steps = cfg.train.steps  # --steps may extend a resumed run
        cfg = resume_config(dataclasses.replace(
            saved, train=dataclasses.replace(saved.train, steps=steps)), cfg,
            lambda c: json.loads(json.dumps(dataclasses.asdict(c))), log)
    t0 = time.time()
    length = cfg.window + cfg.train.horizon - 1
    lib, wrapped = fld_library(cfg.robot, cfg.motions, cfg.motion_fps, length)
    features = fld_features(lib)
    model = model_of(cfg, int(features.shape[-1]), lib.fps)
    starts = window_starts(np.asarray(lib.clip_length), np.asarray(lib.clip_start), length)
    stats = feature_stats(features, cfg.train.min_std)
    data = training_data(features, starts, stats)
    weights = feature_weights(int(lib.frames.joint_pos.shape[-1]))
    update = make_train(model, cfg.train, stats.std, weights)
    key = jax.random.PRNGKey(cfg.seed)
    state = init_state(model, cfg.train, jax.random.fold_in(key, 0))
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(_config_dict(cfg, model, lib, wrapped),
                                                    indent=1))
    ckpt_dir = (run_dir / "checkpoints").resolve()
    found = restore_newest_step(ckpt_dir, _tree(state, stats),
                                lambda t: bool(params_finite(t["state"].net)), log,
                                set_aside=True) if resume else None
    first = 0
    if found is not None:
        state = found[1]["state"]
        first = found[0] // cfg.train.steps_per_update
        log(f"resuming at gradient step {found[0]}")
    total = -(-cfg.train.steps // cfg.train.steps_per_update)
    log(f"training FLD (N = {cfg.train.horizon}) on {lib.num_clips} clips, {len(starts)} "
        f"sequences of {length} frames x {model.num_features} features")
    with ocp.CheckpointManager(ckpt_dir) as mgr, RunLog(
            run_dir, "fld", total, first, resume, checkpoint_every=cfg.checkpoint_every,
            max_minutes=max_minutes, t0=t0, log=log,
            resumed_iteration=None if found is None else found[0]) as run_log:
        for u in range(first, total):
            started = time.time()
            state, losses = update(state, data, jax.random.fold_in(key, u + 1))
            losses = np.asarray(losses)
            if not np.all(np.isfinite(losses)):
                raise ValueError(f"FLD loss became non-finite at update {u}; the newest "
                                 "checkpoint is the last good one (try a lower learning rate)")
            run_log.log_update({"loss": losses}, iteration=int(state.step),
                               steps_per_iteration=cfg.train.batch_size,
                               iterations=cfg.train.steps_per_update, started=started,
                               shown=(("loss", "loss", ".4f"),))
            if run_log.save_or_stop(mgr, u, int(state.step), _tree(state, stats)):
                break
        mgr.wait_until_finished()
    params = FLDParams(net=state.net, stats=stats)
    write_theta(model, params, data, run_dir / THETA_FILE, cfg.theta_stride)
    return model, params


def dataset_theta(model: PAE, params: FLDParams, windows: jax.Array, batch: int = 4096
                  ) -> np.ndarray:
    """(M, 4C) θ = (f, a, b) and the phase of standardised windows (M, H, D), in batches."""
    encode = jax.jit(lambda x: jnp.concatenate(model.parameters(params.net, x), axis=-1))
    return np.concatenate([np.asarray(encode(windows[i : i + batch]))
                           for i in range(0, windows.shape[0], batch)])


def write_theta(model: PAE, params: FLDParams, data: FLDData, path: Path, stride: int) -> None:
    first = np.asarray(data.starts)[::stride]
    windows = data.features[first[:, None] + np.arange(model.window)[None, :]]
    both = dataset_theta(model, params, windows)
    theta, phase = both[:, : 3 * model.channels], both[:, 3 * model.channels :]
    np.savez(path, theta=theta, min=theta.min(0), max=theta.max(0), mean=theta.mean(0),
             std=theta.std(0), phase=phase)


def load_fld_run(run_dir: Path) -> tuple[PAE, FLDParams, dict]:
    """``(model, params, config)`` of an FLD run's newest usable checkpoint."""
    config = expect_kind(run_dir, KIND)
    cfg = _run_config_from(config)
    model = PAE(**{**config["model"], "hidden": tuple(config["model"]["hidden"])})
    state = jax.eval_shape(lambda: init_state(model, cfg.train, jax.random.PRNGKey(0)))
    d = model.num_features
    stats = FeatureStats(mean=jax.ShapeDtypeStruct((d,), jnp.float32),
                         std=jax.ShapeDtypeStruct((d,), jnp.float32))
    found = restore_newest_step(Path(run_dir) / "checkpoints", _tree(state, stats),
                                lambda t: bool(params_finite(t["state"].net)))
    if found is None:
        raise FileNotFoundError(f"{run_dir}: no checkpoint (the FLD run did not save one)")
    tree = found[1]
    return model, FLDParams(net=tree["state"].net, stats=tree["stats"]), config


def load_theta(run_dir: Path) -> dict[str, np.ndarray]:
    """``theta.npz`` of an FLD run: ``theta`` (M, 3C), ``min``, ``max``, ``mean``, ``std``
    (3C,), and ``phase`` (M, C) where the run wrote it."""
    path = Path(run_dir) / THETA_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no {THETA_FILE} (the FLD run did not finish)")
    with np.load(path) as z:
        return {k: z[k] for k in z.files}
