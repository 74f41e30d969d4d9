"""Text2motion runs: the generator trained on a latent run and captions, kept in a run directory.

A text2motion run directory holds

* ``config.json``: ``{"kind": "text2motion", "model": Text2MotionConfig fields, "train":
  T2MTrainConfig fields, "latent_run" (absolute), "captions" (absolute), "motions",
  "motion_fps", "seed", "total_steps", ..., "text_encoder": {"name", "dim"}, "data": the
  caption table's report}``;
* ``checkpoints/`` (orbax): weights, their EMA, optimiser state, latent stats, key and step;
* ``metrics.csv`` (and ``tb/``): per update ``loss`` (training batch), ``held_out`` (the EMA
  weights on the eval captions; NaN when there are none), ``grad_norm``, ``iteration`` (the
  step), ``env_steps`` (windows seen), wall-clock columns.

The latents are the latent run's: its motion library (``motions``, default the latent run's
own clips) encoded by its autoencoder, standardised with per-dimension stats stored in the
checkpoint. Generation decodes sampled latents with the same autoencoder (``generate``).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from ghost_jax.conditioning.latent_run import (
    check_latent_fits,
    features_to_clip,
    library_of,
    load_latent_run,
)
from ghost_jax.conditioning.motion_ae import (
    FeatureStats,
    MotionAE,
    MotionAEParams,
    encode_library,
    feature_slices,
    feature_stats,
)
from ghost_jax.conditioning.text2motion.data import SegmentLike, TextEmbedder, build_table
from ghost_jax.conditioning.text2motion.model import Text2MotionConfig
from ghost_jax.conditioning.text2motion.sample import _SAMPLE_WINDOW, generate_latents, switch_jerk
from ghost_jax.conditioning.text2motion.train import Data, T2MState, T2MTrainConfig, make_train
from ghost_jax.motion.captions import load_captions
from ghost_jax.motion.clip import MotionClip
from ghost_jax.motion.splits import train_test_clips
from ghost_jax.run_log import RunLog
from ghost_jax.runs import (
    Log,
    NonFiniteParams,
    check_out_dir,
    check_positive,
    expect_kind,
    params_finite,
    restore_newest,
    resume_config,
)
from ghost_jax.student.schedule import cosine_schedule

KIND = "text2motion"


@dataclasses.dataclass(frozen=True)
class Text2MotionRunConfig:
    """What a text2motion run is made of (``config.json``).

    Attributes:
      latent_run, captions: the latent run directory and the captions file.
      model, train: the generator and its optimiser (latent_dim and text_dim are set from the
        latent run and the text encoder).
      motions, motion_fps: the library the captions index; empty: the latent run's.
      total_steps: gradient steps (rounded up to whole updates).
      checkpoint_every: updates between checkpoints; keep: checkpoints kept.
      max_minutes: wall-clock budget of this call (checkpoint, then stop).
      test_fold, num_folds, split_seed: hold out fold ``test_fold`` of the captioned clips
        (``motion.splits.train_test_clips``, the evaluator's split) from training; None:
        train on every clip.
    """

    latent_run: str
    captions: str
    model: Text2MotionConfig = dataclasses.field(default_factory=Text2MotionConfig)
    train: T2MTrainConfig = dataclasses.field(default_factory=T2MTrainConfig)
    motions: tuple[str, ...] = ()
    motion_fps: float | None = None
    seed: int = 0
    total_steps: int = 20_000
    checkpoint_every: int = 10
    keep: int = 3
    max_minutes: float | None = None
    test_fold: int | None = None
    num_folds: int = 5
    split_seed: int = 0

    def num_updates(self) -> int:
        return max(1, -(-self.total_steps // self.train.steps_per_update))


@dataclasses.dataclass(frozen=True, eq=False)
class Text2MotionRun:
    """A trained generator, loaded for sampling (``load_text2motion_run``)."""

    cfg: Text2MotionRunConfig
    net: Any  # the EMA weights
    stats: FeatureStats
    step: int
    ae: MotionAE
    ae_params: MotionAEParams
    latent_config: dict
    text_dim: int


def config_to_dict(cfg: Text2MotionRunConfig, extra: dict | None = None) -> dict:
    return json.loads(json.dumps({"kind": KIND, **dataclasses.asdict(cfg), **(extra or {})}))


def config_from_dict(d: dict) -> Text2MotionRunConfig:
    fields = {f.name for f in dataclasses.fields(Text2MotionRunConfig)}
    rest = {k: v for k, v in d.items() if k in fields and k not in ("model", "train")}
    return Text2MotionRunConfig(model=Text2MotionConfig(**d["model"]),
                                train=T2MTrainConfig(**d["train"]),
                                **{**rest, "motions": tuple(rest.get("motions", ()))})


def check_config(cfg: Text2MotionRunConfig) -> None:
    """ValueError for settings that cannot build, train or sample."""
    cfg.model.check()
    t = cfg.train
    check_positive(steps=cfg.total_steps, checkpoint_every=cfg.checkpoint_every, keep=cfg.keep,
                   batch_size=t.batch_size, learning_rate=t.learning_rate,
                   steps_per_update=t.steps_per_update, eval_batch=t.eval_batch)
    check_positive(allow_zero=True, minutes=cfg.max_minutes)
    for name, p in (("cond_drop", t.cond_drop), ("prefix_prob", t.prefix_prob),
                    ("ema_decay", t.ema_decay)):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} = {p}: must be in [0, 1]")


def _latents(cfg: Text2MotionRunConfig) -> tuple[Any, MotionAE, MotionAEParams, dict]:
    """(library, ae, ae params, latent config) of the run's latent run and motions."""
    latent_cfg = expect_kind(Path(cfg.latent_run), "latent")
    motions = cfg.motions or tuple(latent_cfg["motions"])
    fps = cfg.motion_fps if cfg.motions else latent_cfg["motion_fps"]
    lib = library_of(latent_cfg["robot"], motions, fps)
    check_latent_fits(latent_cfg, lib, cfg.latent_run)
    ae, ae_params = load_latent_run(Path(cfg.latent_run))
    return lib, ae, ae_params, latent_cfg


def training_segments(segments: Sequence[SegmentLike], cfg: Text2MotionRunConfig
                      ) -> tuple[list[SegmentLike], tuple[str, ...]]:
    """(segments of the training clips, held-out clip keys) under ``cfg``'s fold split."""
    if cfg.test_fold is None:
        return list(segments), ()
    _, test = train_test_clips([s.clip for s in segments], cfg.num_folds, cfg.test_fold,
                               cfg.split_seed)
    return [s for s in segments if s.clip not in set(test)], test


def _saved(state: T2MState) -> dict:
    return {"net": state.net, "ema": state.ema, "opt_state": state.opt_state,
            "stats": state.stats, "key": state.key, "step": state.step}


def _finite(tree: dict) -> bool:
    return bool(params_finite(tree["net"])) and bool(params_finite(tree["ema"]))


def train_text2motion(
    cfg: Text2MotionRunConfig, run_dir: Path, embedder: TextEmbedder,
    segments: Iterable[SegmentLike] | None = None, resume: bool = False, log: Log = print,
) -> T2MState:
    """Train (or continue) the generator in ``run_dir``; the final state.

    ``segments``: the caption segments (default: read from ``cfg.captions``).
    """
    run_dir = Path(run_dir)
    check_out_dir(run_dir, KIND, resume)
    cfg = dataclasses.replace(cfg, latent_run=str(Path(cfg.latent_run).resolve()),
                              captions=str(Path(cfg.captions).resolve()))
    if resume and (run_dir / "config.json").exists():
        saved = dataclasses.replace(config_from_dict(expect_kind(run_dir, KIND)),
                                    total_steps=cfg.total_steps, max_minutes=cfg.max_minutes)
        given = dataclasses.replace(cfg, model=dataclasses.replace(  # dims are derived
            cfg.model, latent_dim=saved.model.latent_dim, text_dim=saved.model.text_dim))
        cfg = resume_config(saved, given, config_to_dict, log)
    lib, ae, ae_params, _ = _latents(cfg)
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(
        cfg.model, latent_dim=ae.latent_dim, text_dim=int(embedder.dim)))
    check_config(cfg)
    segments = list(load_captions(Path(cfg.captions)).segments if segments is None
                    else segments)
    segments, held_clips = training_segments(segments, cfg)
    if held_clips:
        log(f"holding out fold {cfg.test_fold} of {cfg.num_folds} (split seed "
            f"{cfg.split_seed}): {len(held_clips)} clips")
    table, report = build_table(segments, lib, embedder, "train")
    if table is None:
        raise ValueError(f"{cfg.captions}: no captioned segment names a clip of the motion "
                         f"library ({', '.join(lib.clip_names[:5])}, ...); unmatched: "
                         f"{', '.join(report['unmatched'][:5]) or 'none'}")
    held_table, held_report = build_table(segments, lib, embedder, "eval")
    if report["unmatched"]:
        log(f"note: {len(report['unmatched'])} captioned clip(s) are not in the library, "
            f"skipped: {', '.join(report['unmatched'][:5])}")
    log(f"text2motion: {report['segments']} segments, {report['rows']} train captions, "
        f"{held_report['rows']} eval captions, {lib.num_frames} latent frames")
    latents = encode_library(ae, ae_params, lib)  # (N, L)
    stats = feature_stats(latents, 1e-3)
    trainer = make_train(cfg.model, cfg.train)
    data = Data(table, stats.standardize(latents))
    held = Data(held_table, data.latents) if held_table is not None else None
    t0 = time.time()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(cfg.seed), stats)
    ckpt_dir = (run_dir / "checkpoints").resolve()
    resumed = None
    if resume:
        restored = restore_newest(ckpt_dir, _saved(state), _finite, log, set_aside=True)
        if restored is not None:
            state = state.replace(**restored)
            log(f"resumed from step {int(state.step)}")
        resumed = int(state.step)
    run_dir.mkdir(parents=True, exist_ok=True)
    encoder = {"name": getattr(embedder, "name", type(embedder).__name__),
               "dim": int(embedder.dim)}
    extra = {"fps": lib.fps, "text_encoder": encoder,
             "data": {"train": report, "eval": held_report, "held_out_clips": list(held_clips)}}
    (run_dir / "config.json").write_text(json.dumps(config_to_dict(cfg, extra), indent=1))
    update = jax.jit(trainer.update, donate_argnums=(0,))
    held_out = jax.jit(trainer.held_out)
    held_key = jax.random.PRNGKey(cfg.seed + 1)
    per = cfg.train.steps_per_update
    first, total = int(state.step) // per, cfg.num_updates()
    options = ocp.CheckpointManagerOptions(max_to_keep=cfg.keep)
    with ocp.CheckpointManager(ckpt_dir, options=options) as mgr, RunLog(
            run_dir, "text2motion", total, first, resume, checkpoint_every=cfg.checkpoint_every,
            max_minutes=cfg.max_minutes, t0=t0, log=log, resumed_iteration=resumed) as run_log:
        for u in range(first, total):
            tu = time.time()
            new, metrics = update(state, data)
            if not _finite(_saved(new)):
                raise NonFiniteParams(f"text2motion parameters became non-finite at update {u}; "
                                      "newest checkpoint kept (try a lower --learning-rate)")
            state = new
            finished = time.time()
            h = float(held_out(state, held, held_key)) if held is not None else float("nan")
            run_log.log_update(metrics, iteration=int(state.step),
                               steps_per_iteration=cfg.train.batch_size, iterations=per,
                               started=tu, finished=finished, extra={"held_out": h},
                               shown=(("loss", "loss", ".4f"), ("held out", "held_out", ".4f")))
            if run_log.save_or_stop(mgr, u, int(state.step), _saved(state)):
                break
        mgr.wait_until_finished()
    if run_log.interrupted:
        raise KeyboardInterrupt
    return state


def load_text2motion_run(run_dir: Path) -> Text2MotionRun:
    """A text2motion run's newest checkpoint (EMA weights) and its latent run's autoencoder."""
    run_dir = Path(run_dir)
    d = expect_kind(run_dir, KIND)
    cfg = config_from_dict(d)
    latent_cfg = expect_kind(Path(cfg.latent_run), "latent")
    ae, ae_params = load_latent_run(Path(cfg.latent_run))
    trainer = make_train(cfg.model, cfg.train)
    stats = FeatureStats(mean=jnp.zeros(cfg.model.latent_dim), std=jnp.ones(cfg.model.latent_dim))
    template = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), stats)
    saved = restore_newest(run_dir / "checkpoints", _saved(template), _finite)
    if saved is None:
        raise FileNotFoundError(f"{run_dir}: no checkpoint (the text2motion run did not save)")
    return Text2MotionRun(cfg=cfg, net=saved["ema"], stats=saved["stats"],
                          step=int(saved["step"]), ae=ae, ae_params=ae_params,
                          latent_config=latent_cfg, text_dim=int(d["text_encoder"]["dim"]))


@dataclasses.dataclass(frozen=True, eq=False)
class Generated:
    """A generated motion: latents (T, L), decoded features (T, F), the clip, switch frames
    and, per switch, ``switch_jerk``'s report."""

    latents: np.ndarray
    features: np.ndarray
    clip: MotionClip
    switches: list[int]
    jerk: list[dict]


def generate(
    run: Text2MotionRun, embedder: TextEmbedder, prompts: Sequence[str],
    lengths: Sequence[int], key: jax.Array, guidance: float = 2.5,
    num_steps: int | None = None, name: str = "generated",
) -> Generated:
    """Latents for ``prompts`` (prompt p covering ``lengths[p]`` control steps), decoded into a
    kinematic clip at the control rate (``features_to_clip``: each latent's window, first frame
    kept, root integrated from the decoded velocities)."""
    if embedder.dim != run.text_dim:
        raise ValueError(f"text encoder gives {embedder.dim}-d embeddings, the run was trained "
                         f"on {run.text_dim}-d ones")
    texts = np.asarray(embedder.embed(list(prompts)), np.float32)
    sched = cosine_schedule(run.cfg.model.diffusion_steps)
    z_std, switches = generate_latents(run.cfg.model, run.net, sched, key, texts, lengths,
                                       guidance, num_steps)
    latents = np.asarray(run.stats.destandardize(jnp.asarray(z_std)))
    features = np.asarray(run.ae.preview(run.ae_params, jnp.asarray(latents))[:, 0])
    joints, bodies = run.latent_config["num_joints"], run.latent_config["num_bodies"]
    fps = float(run.latent_config["fps"])
    clip = features_to_clip(features, joints, bodies, fps, name)
    clip = dataclasses.replace(clip, source=f"text2motion {run.cfg.latent_run}",
                               text=" | ".join(prompts))
    q = features[:, feature_slices(joints, bodies)["joint_pos"]]
    return Generated(latents=latents, features=features, clip=clip, switches=switches,
                     jerk=[switch_jerk(q, fps, s) for s in switches])


def generate_single_windows(
    run: Text2MotionRun, embedder: TextEmbedder, prompts: Sequence[str], length: int,
    key: jax.Array, guidance: float = 2.5, num_steps: int | None = None, chunk: int = 64,
) -> list[MotionClip]:
    """One clip of ``length`` control steps (at most one window) per prompt, the windows
    sampled ``chunk`` prompts at a time: the distribution of ``generate`` for a one-window
    clip (no prefix), many prompts in few sampler calls (the evaluator's use)."""
    cfg = run.cfg.model
    if not 1 <= length <= cfg.window:
        raise ValueError(f"length {length}: must be in 1..{cfg.window} (one window)")
    if embedder.dim != run.text_dim:
        raise ValueError(f"text encoder gives {embedder.dim}-d embeddings, the run was trained "
                         f"on {run.text_dim}-d ones")
    texts = np.asarray(embedder.embed(list(prompts)), np.float32)
    sched = cosine_schedule(cfg.diffusion_steps)
    joints, bodies = run.latent_config["num_joints"], run.latent_config["num_bodies"]
    fps = float(run.latent_config["fps"])
    clips = []
    for start in range(0, len(prompts), chunk):
        rows = texts[start:start + chunk]
        pad = np.zeros((chunk - len(rows), rows.shape[1]), np.float32)  # one compiled shape
        shape = (chunk, cfg.window, cfg.latent_dim)
        z = _SAMPLE_WINDOW(cfg, run.net, sched, jax.random.fold_in(key, start),
                           jnp.asarray(np.concatenate([rows, pad])), jnp.zeros(shape),
                           jnp.zeros(shape[:2]), guidance, num_steps)[: len(rows), :length]
        feats = np.asarray(run.ae.preview(run.ae_params, run.stats.destandardize(z))[..., 0, :])
        for i, f in enumerate(feats):
            clip = features_to_clip(f, joints, bodies, fps, f"generated_{start + i}")
            clips.append(dataclasses.replace(clip, source=f"text2motion {run.cfg.latent_run}",
                                             text=prompts[start + i]))
    return clips


def default_embedder() -> TextEmbedder:
    """The project's text encoder (MiniLM, ``ghost_jax.conditioning.text``); its
    ``MissingTextDependency`` (an ImportError naming the install commands) without the extra."""
    from ghost_jax.conditioning.text import load_text_encoder

    return load_text_encoder()
