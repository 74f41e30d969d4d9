"""Audio runs: the audio adapter trained against a latent run on paired music, in a run directory.

An audio run directory holds

* ``config.json``: ``{"kind": "audio", "adapter": AudioAdapter fields, "train":
  AdapterTrainConfig fields, "features": AudioFeatureConfig fields, "latent_run", "pairs",
  "seed", "held_out_fraction", "train_clips", "held_out_clips"}``;
* ``checkpoints/`` (orbax): the ``TrainState`` (adapter params with feature stats, optimiser
  state, step), every ``checkpoint_every`` updates; ``--resume`` continues from the newest;
* ``metrics.csv`` / ``tb/``: loss, both InfoNCE directions and in-batch accuracy per update;
* ``retrieval.json``: audio -> motion R@1/5/10 on the windows of the held-out clips (queries:
  every positive music variant's windows; gallery: the clips' motion windows) against chance,
  the same on as many training clips, and how often a window's positive music is closer to its
  motion than each kind of negative music of the same window.

Clips are held out whole (a seeded permutation of the clip names; ``held_out_fraction`` of
them, at least one), so no held-out window's motion or music was seen in training.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp

from ghost_jax.conditioning.audio.adapter import AudioAdapter, retrieval_recall
from ghost_jax.conditioning.audio.datasets import DancePair, read_manifest, synth_pairs
from ghost_jax.conditioning.audio.features import AudioFeatureConfig, audio_features
from ghost_jax.conditioning.audio.train import (
    AdapterTrainConfig,
    TrainState,
    embed_audio,
    init_state,
    make_sequences,
    make_update,
    make_windows,
)
from ghost_jax.conditioning.latent_run import check_latent_fits, library_of, load_latent_run
from ghost_jax.conditioning.motion_ae import encode_library
from ghost_jax.run_log import RunLog
from ghost_jax.runs import (
    Log,
    NonFiniteParams,
    check_out_dir,
    expect_kind,
    params_finite,
    read_run_config,
    restore_newest_step,
)

KIND = "audio"


@dataclasses.dataclass(frozen=True)
class AudioRunConfig:
    """What an audio run is made of (``config.json`` adds the clip split)."""

    width: int = 128
    layers: int = 6
    heads: int = 4
    train: AdapterTrainConfig = dataclasses.field(default_factory=AdapterTrainConfig)
    features: AudioFeatureConfig = dataclasses.field(default_factory=AudioFeatureConfig)
    held_out_fraction: float = 0.2
    seed: int = 0
    checkpoint_every: int = 5
    max_minutes: float | None = None
    cache_dir: str | None = None


def split_clips(names: list[str], fraction: float, seed: int) -> tuple[list[str], list[str]]:
    """(train, held-out) clip names: a seeded permutation, ``ceil(fraction * C)`` held out."""
    if not 0 < fraction < 1 or len(names) < 2:
        raise ValueError(f"need 0 < held_out_fraction < 1 and 2+ clips, got {fraction}, "
                         f"{len(names)} clips")
    order = np.random.default_rng(seed).permutation(sorted(names))
    n = max(1, math.ceil(fraction * len(names)))
    return sorted(order[n:].tolist()), sorted(order[:n].tolist())


class PairedSet:
    """Audio features and motion latents of every pair of a pairs folder (host arrays)."""

    def __init__(self, pairs: list[DancePair], latents: dict[str, np.ndarray],
                 cfg: AudioFeatureConfig, cache_dir: str | None) -> None:
        self.pairs = pairs
        self.latents = latents
        self.audio = [audio_features(p.music, cfg, cache_dir).features for p in pairs]


def clip_latents(latent_run: Path, motions: list[str], motion_fps: float | None
                 ) -> dict[str, np.ndarray]:
    """{motion file: (T, L) latents at the control rate} under the latent run's autoencoder."""
    config = read_run_config(latent_run)
    ae, params = load_latent_run(latent_run)
    lib = library_of(config["robot"], tuple(motions), motion_fps)
    check_latent_fits(config, lib, str(latent_run))
    z = np.asarray(encode_library(ae, params, lib))
    starts, lengths = np.asarray(lib.clip_start), np.asarray(lib.clip_length)
    return {m: z[s : s + n] for m, s, n in zip(motions, starts, lengths, strict=True)}


def _windows(data: PairedSet, clips: list[str], cfg: AdapterTrainConfig, fps: float,
             kinds: tuple[str, ...] = ("positive",)):
    idx = [i for i, p in enumerate(data.pairs) if p.name in clips and p.kind in kinds]
    ids = {c: k for k, c in enumerate(sorted(clips))}
    return idx, make_windows(
        [data.audio[i] for i in idx], [data.latents[str(data.pairs[i].motion)] for i in idx],
        [ids[data.pairs[i].name] for i in idx], round(cfg.window_s * fps),
        round(cfg.hop_s * fps), cfg.pool_frames, cfg.center)


def evaluate_retrieval(adapter: AudioAdapter, params, data: PairedSet, clips: list[str],
                       cfg: AdapterTrainConfig, fps: float) -> dict:
    """R@k of ``clips``' positive windows and positive-vs-negative accuracy (module docstring)."""
    kinds = tuple(sorted({p.kind for p in data.pairs}))
    idx, (windows, origin) = _windows(data, clips, cfg, fps, kinds)
    u = embed_audio(adapter, params, windows.audio, cfg)
    m = np.asarray(windows.motion)
    kind_of = [data.pairs[idx[o.pair]].kind for o in origin]
    gallery: dict[tuple[int, int], int] = {}
    for w, o in enumerate(origin):
        gallery.setdefault((o.clip, o.start), w)
    rows = sorted(gallery.values())
    pos = {g: r for r, g in enumerate(rows)}
    queries = [w for w, k in enumerate(kind_of) if k == "positive"]
    targets = np.array([pos[gallery[(origin[w].clip, origin[w].start)]] for w in queries])
    out = {"clips": len(clips), "queries": len(queries), "gallery": len(rows),
           **retrieval_recall(u[queries], m[rows], targets)}
    own = {(origin[w].clip, origin[w].start): float(u[w] @ m[w]) for w in queries}
    for kind in kinds:
        if kind == "positive":
            continue
        wins = [w for w, k in enumerate(kind_of) if k == kind]
        if wins:
            out[f"pos_beats_{kind}"] = float(np.mean(
                [own[(origin[w].clip, origin[w].start)] > float(u[w] @ m[w]) for w in wins]))
    return out


def config_dict(cfg: AudioRunConfig, adapter: AudioAdapter, latent_run: Path, pairs: Path,
                train_clips: list[str], held_out: list[str]) -> dict:
    """``config.json`` of an audio run (JSON types only)."""
    d = {"kind": KIND, "adapter": dataclasses.asdict(adapter),
         "train": dataclasses.asdict(cfg.train), "features": dataclasses.asdict(cfg.features),
         "latent_run": str(Path(latent_run).resolve()), "pairs": str(Path(pairs).resolve()),
         "seed": cfg.seed, "held_out_fraction": cfg.held_out_fraction,
         "train_clips": train_clips, "held_out_clips": held_out}
    return json.loads(json.dumps(d))


def train_audio(cfg: AudioRunConfig, latent_run: Path, pairs_dir: Path, run_dir: Path,
                resume: bool = False, log: Log = print) -> tuple[AudioAdapter, TrainState, dict]:
    """Train the adapter into ``run_dir`` and evaluate it; returns (adapter, state, retrieval)."""
    run_dir = Path(run_dir)
    check_out_dir(run_dir, KIND, resume)
    manifest = read_manifest(pairs_dir)
    pairs = synth_pairs(pairs_dir, kinds=("positive", *manifest["config"]["negatives"]))
    motions = list(dict.fromkeys(str(p.motion) for p in pairs))
    latents = clip_latents(latent_run, motions, manifest.get("motion_fps"))
    fps = float(read_run_config(latent_run)["fps"])
    if not np.isclose(fps, cfg.features.fps):
        raise ValueError(f"{latent_run}: latents at {fps} fps, audio features at "
                         f"{cfg.features.fps}")
    log(f"audio features of {len(pairs)} files (cache: {cfg.cache_dir})")
    data = PairedSet(pairs, latents, cfg.features, cfg.cache_dir)
    train_clips, held_out = split_clips(sorted({p.name for p in pairs}),
                                        cfg.held_out_fraction, cfg.seed)
    idx = [i for i, p in enumerate(data.pairs) if p.name in train_clips and p.kind == "positive"]
    ids = {c: k for k, c in enumerate(train_clips)}
    windows = make_sequences([data.audio[i] for i in idx],
                             [data.latents[str(data.pairs[i].motion)] for i in idx],
                             [ids[data.pairs[i].name] for i in idx],
                             round(cfg.train.window_s * fps), cfg.train.crop_stride)
    latent_dim = next(iter(latents.values())).shape[-1]
    adapter = AudioAdapter(num_features=cfg.features.num_features, latent_dim=latent_dim,
                           width=cfg.width, layers=cfg.layers, heads=cfg.heads,
                           chunk=round(cfg.train.window_s * fps))
    log(f"{len(train_clips)} training clips ({windows.starts.shape[0]} crops), held out: "
        f"{', '.join(held_out)}")
    key_init, key_train = jax.random.split(jax.random.PRNGKey(cfg.seed))
    state = init_state(adapter, cfg.train, windows, key_init)
    ckpt_dir = (run_dir / "checkpoints").resolve()
    if resume:
        found = restore_newest_step(ckpt_dir, state, lambda s: bool(params_finite(s.params)),
                                    log, set_aside=True)
        if found is not None:
            state = found[1]
            log(f"resumed from step {int(state.step)}")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(
        config_dict(cfg, adapter, latent_run, pairs_dir, train_clips, held_out), indent=1))
    update = make_update(adapter, cfg.train, windows)
    per = cfg.train.steps_per_update
    total = -(-cfg.train.steps // per)
    first = int(state.step) // per
    t0 = time.time()
    with ocp.CheckpointManager(ckpt_dir) as mgr, RunLog(
            run_dir, "audio", total, first, resume, checkpoint_every=cfg.checkpoint_every,
            max_minutes=cfg.max_minutes, t0=t0, log=log,
            resumed_iteration=int(state.step) if resume else None) as run_log:
        for u in range(first, total):
            tu = time.time()
            new, metrics = update(state, jax.random.fold_in(key_train, u))
            if not bool(params_finite(new.params)):
                raise NonFiniteParams(f"adapter parameters became non-finite at update {u}; "
                                      "newest checkpoint kept")
            state = new
            run_log.log_update(metrics, iteration=int(state.step),
                               steps_per_iteration=cfg.train.batch_size, iterations=per,
                               started=tu, shown=(("loss", "loss", ".3f"),
                                                  ("acc", "accuracy", ".2f")))
            if run_log.save_or_stop(mgr, u, int(state.step), state):
                break
        mgr.wait_until_finished()
    if run_log.interrupted:
        raise KeyboardInterrupt
    result = write_retrieval(run_dir, adapter, state, data, cfg.train, fps, train_clips,
                             held_out, pairs_dir)
    return adapter, state, result


def write_retrieval(run_dir: Path, adapter: AudioAdapter, state: TrainState, data: PairedSet,
                    cfg: AdapterTrainConfig, fps: float, train_clips: list[str],
                    held_out: list[str], pairs_dir: Path) -> dict:
    """Evaluate held-out clips and as many training clips; write ``retrieval.json``."""
    result = {"step": int(state.step), "pairs": str(Path(pairs_dir).resolve()),
              "held_out": evaluate_retrieval(adapter, state.params, data, held_out, cfg, fps),
              "train_subset": evaluate_retrieval(adapter, state.params, data,
                                                 train_clips[: len(held_out)], cfg, fps)}
    (Path(run_dir) / "retrieval.json").write_text(json.dumps(result, indent=1))
    return result


def evaluate_run(run_dir: Path, pairs_dir: Path | None = None, cache_dir: str | None = None
                 ) -> dict:
    """Re-evaluate an audio run's newest checkpoint (on ``pairs_dir``, default the run's pairs:
    the same clip names) and rewrite its ``retrieval.json``."""
    adapter, state, config = load_audio_run(run_dir)
    pairs_dir = Path(pairs_dir if pairs_dir is not None else config["pairs"])
    data = run_paired_set(config, pairs_dir, cache_dir)
    fcfg = AudioFeatureConfig(**config["features"])
    return write_retrieval(run_dir, adapter, state, data, AdapterTrainConfig(**config["train"]),
                           fcfg.fps, config["train_clips"], config["held_out_clips"], pairs_dir)


def run_paired_set(config: dict, pairs_dir: Path, cache_dir: str | None = None) -> PairedSet:
    """The pairs of ``pairs_dir`` under an audio run's ``config`` (its latent run and
    feature settings); they must hold the run's clips."""
    manifest = read_manifest(pairs_dir)
    pairs = synth_pairs(pairs_dir, kinds=("positive", *manifest["config"]["negatives"]))
    missing = set(config["train_clips"] + config["held_out_clips"]) - {p.name for p in pairs}
    if missing:
        raise ValueError(f"{pairs_dir}: lacks the run's clips {', '.join(sorted(missing))}")
    motions = list(dict.fromkeys(str(p.motion) for p in pairs))
    latent_run = Path(config["latent_run"])
    latents = clip_latents(latent_run, motions, manifest.get("motion_fps"))
    return PairedSet(pairs, latents, AudioFeatureConfig(**config["features"]), cache_dir)


def load_audio_run(run_dir: Path) -> tuple[AudioAdapter, TrainState, dict]:
    """The adapter, newest train state and config of an audio run directory."""
    config = expect_kind(run_dir, KIND)
    adapter = AudioAdapter(**config["adapter"])
    tcfg = AdapterTrainConfig(**config["train"])
    fcfg = AudioFeatureConfig(**config["features"])
    w = round(tcfg.window_s * fcfg.fps)
    dummy = make_windows([np.zeros((w, adapter.num_features))],
                         [np.zeros((w, adapter.latent_dim))], [0], w, w, tcfg.pool_frames,
                         tcfg.center)[0]
    template = init_state(adapter, tcfg, dummy, jax.random.PRNGKey(0))
    found = restore_newest_step(Path(run_dir) / "checkpoints", template)
    if found is None:
        raise FileNotFoundError(f"{run_dir}: no checkpoints (the audio run did not save)")
    return adapter, found[1], config
