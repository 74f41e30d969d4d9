"""Train the text-motion evaluator once on training captions; save and load it.

A saved evaluator is a directory: ``config.json`` (``kind: text_evaluator``, the encoder and
window configs, the training clips, the feature width) and ``params.npz`` (the flattened
parameters, ``/``-joined names, plus the feature mean and std).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import traverse_util

from ghost_jax.eval.text_motion.data import (
    DEFAULT_WINDOWS,
    WindowConfig,
    as_segments,
    captions_of,
    segment_windows,
)
from ghost_jax.eval.text_motion.model import (
    DEFAULT_ENCODER,
    DEFAULT_TRAIN,
    DualEncoder,
    EncoderConfig,
    TextMotionEvaluator,
    TrainConfig,
    make_train,
    make_train_data,
)
from ghost_jax.motion.clip import MotionClip
from ghost_jax.robots.spec import RobotSpec

KIND = "text_evaluator"
MIN_STD = 1e-2  # floor of the feature std (m, m/s, rad/s): constant features are not amplified
Embedder = Callable[[Sequence[str]], np.ndarray]
Log = Callable[[str], None]


def embed_texts(embedder: Any, texts: Sequence[str]) -> np.ndarray:
    """(N, D) float32 sentence embeddings from a callable or an object with ``.embed``."""
    fn = getattr(embedder, "embed", embedder)
    out = np.asarray(fn(list(texts)), np.float32)
    if out.ndim != 2 or out.shape[0] != len(texts):
        raise ValueError(f"the text embedder returned {out.shape} for {len(texts)} texts; "
                         "expected (N, D)")
    if not np.all(np.isfinite(out)):
        raise ValueError("the text embedder returned NaN or inf")
    return out


def fit_evaluator(features: np.ndarray, window_seg: np.ndarray, caption_emb: np.ndarray,
                  caption_seg: np.ndarray, train_clips: Sequence[str],
                  enc: EncoderConfig = DEFAULT_ENCODER, windows: WindowConfig = DEFAULT_WINDOWS,
                  cfg: TrainConfig = DEFAULT_TRAIN, log: Log = print
                  ) -> tuple[TextMotionEvaluator, list[dict[str, float]]]:
    """Train on (N, W, F) windows and (M, D) training-caption embeddings, each labelled with its
    segment id; returns the evaluator and one metrics row per ``cfg.log_every`` steps."""
    features = np.asarray(features, np.float32)
    if not np.all(np.isfinite(features)):
        raise ValueError("training windows hold NaN or inf")
    if caption_emb.shape[1] != enc.text_dim:
        raise ValueError(f"caption embeddings are {caption_emb.shape[1]}-d, the encoder expects "
                         f"{enc.text_dim} (EncoderConfig.text_dim)")
    mean = features.reshape(-1, features.shape[-1]).mean(0)
    std = np.maximum(features.reshape(-1, features.shape[-1]).std(0), MIN_STD)
    data = make_train_data((features - mean) / std, window_seg, caption_emb, caption_seg)
    init, run = make_train(enc, cfg)
    key_init, key_train = jax.random.split(jax.random.PRNGKey(cfg.seed))
    state = init(key_init, data)
    history = []
    for i in range(max(1, cfg.steps // cfg.log_every)):
        state, metrics = run(state, data, jax.random.fold_in(key_train, i))
        row = {"step": int(state.step), **{k: float(v) for k, v in metrics.items()}}
        if not np.isfinite(row["loss"]):
            raise FloatingPointError(f"evaluator training diverged at step {row['step']}")
        history.append(row)
        log(f"step {row['step']}: loss {row['loss']:.4f}, 1/tau {row['logit_scale']:.2f}")
    evaluator = TextMotionEvaluator(state.params, jnp.asarray(mean), jnp.asarray(std), enc,
                                    windows, tuple(sorted(set(train_clips))))
    return evaluator, history


def train_evaluator(spec: RobotSpec, clips: Sequence[MotionClip], segments: Sequence[Any],
                    embedder: Any, train_clips: Sequence[str],
                    enc: EncoderConfig = DEFAULT_ENCODER, windows: WindowConfig = DEFAULT_WINDOWS,
                    cfg: TrainConfig = DEFAULT_TRAIN, log: Log = print
                    ) -> tuple[TextMotionEvaluator, list[dict[str, float]]]:
    """Train on the TRAINING captions of the segments of ``train_clips`` only."""
    keep = set(train_clips)
    segs = tuple(s for s in as_segments(segments) if s.clip in keep)
    ws = segment_windows(spec, [c for c in clips if c.name in keep], segs, windows)
    texts, cap_seg = captions_of(segs, "train")
    log(f"evaluator data: {len(ws)} windows of {len(segs)} segments, {len(texts)} training "
        f"captions, {len(keep)} clips")
    return fit_evaluator(ws.features, ws.segment, embed_texts(embedder, texts), cap_seg,
                         sorted(keep), enc, windows, cfg, log)


def save_evaluator(evaluator: TextMotionEvaluator, path: Path, extra: dict | None = None) -> None:
    """Write ``path/config.json`` and ``path/params.npz`` (refuses a directory holding one)."""
    path = Path(path)
    if (path / "config.json").exists():
        raise ValueError(f"{path}: already holds a saved evaluator; choose another --out")
    path.mkdir(parents=True, exist_ok=True)
    flat = traverse_util.flatten_dict(jax.device_get(evaluator.params), sep="/")
    arrays = {f"params/{k}": np.asarray(v) for k, v in flat.items()}
    np.savez(path / "params.npz", feat_mean=np.asarray(evaluator.feat_mean),
             feat_std=np.asarray(evaluator.feat_std), **arrays)
    config = {"kind": KIND, "encoder": dataclasses.asdict(evaluator.encoder),
              "windows": dataclasses.asdict(evaluator.windows),
              "num_features": int(evaluator.feat_mean.shape[0]),
              "train_clips": list(evaluator.train_clips), **(extra or {})}
    (path / "config.json").write_text(json.dumps(config, indent=1))


def load_evaluator(path: Path) -> TextMotionEvaluator:
    """The evaluator saved by ``save_evaluator`` at ``path``."""
    from ghost_jax.runs import expect_kind

    config = expect_kind(Path(path), KIND)
    enc_dict = dict(config["encoder"])
    enc_dict["text_hidden"] = tuple(enc_dict["text_hidden"])
    enc = EncoderConfig(**enc_dict)
    windows = WindowConfig(**config["windows"])
    npz_path = Path(path) / "params.npz"
    if not npz_path.is_file():
        raise FileNotFoundError(f"{path}: no params.npz")
    with np.load(npz_path) as z:
        stored = {k: z[k] for k in z.files}
    f = int(config["num_features"])
    template = DualEncoder(enc).init(jax.random.PRNGKey(0), jnp.zeros((1, enc.text_dim)),
                                     jnp.zeros((1, windows.window, f)))
    want = traverse_util.flatten_dict(template, sep="/")
    got = {k[len("params/"):]: v for k, v in stored.items() if k.startswith("params/")}
    bad = sorted(k for k in want if k not in got or got[k].shape != want[k].shape)
    if bad or set(got) - set(want):
        raise ValueError(f"{npz_path}: parameters do not match the saved config "
                         f"(first mismatch: {(bad or sorted(set(got) - set(want)))[0]})")
    params = traverse_util.unflatten_dict({k: jnp.asarray(got[k]) for k in want}, sep="/")
    return TextMotionEvaluator(params, jnp.asarray(stored["feat_mean"]),
                               jnp.asarray(stored["feat_std"]), enc, windows,
                               tuple(config["train_clips"]))
