"""The whole text-to-motion evaluation: split by clip, train (or check) the evaluator, generate
for held-out paraphrases, and measure (definitions in ``metrics``).

Protocol (``run_protocol``):
  1. The captioned clips are split into ``num_folds`` folds by clip (``motion.splits``);
     fold ``test_fold`` is held out. The evaluator trains on the TRAINING captions of the other
     folds' segments; a given evaluator that saw any held-out clip is refused.
  2. Queries: every EVAL caption of every held-out segment that has a real window.
  3. Generation: ``generate(texts, num_frames)`` is asked ``samples_per_text`` motions per
     query, ``num_frames`` frames at the evaluator's frame rate; the middle window of each is
     labelled with the query's segment.
  4. Retrieval: each query against the generated gallery; a window is a hit for a query iff it
     was generated for a caption of the query's segment. Beside it, the chance level of that
     gallery, and the real-vs-real ceiling: the same queries against a gallery of REAL held-out
     windows with the same number of windows per segment (evenly spread over the segment;
     identical chance level), and against all real held-out windows.
  5. FID, KID (bootstrap 95 % intervals) of generated vs all held-out real embeddings; the FID
     between two clip-disjoint halves of the real windows as the real-vs-real floor.
     ``data.fid_full_rank`` is false when a set has no more windows than embedding dimensions
     (FID's covariances are then rank-deficient: compare such FIDs only at equal sizes).
  6. Diversity (real and generated), multimodality (generated), foot skating and jerk of real
     and generated windows (evaluator-free).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ghost_jax.eval.text_motion import metrics as M
from ghost_jax.eval.text_motion.data import (
    DEFAULT_WINDOWS,
    Segment,
    WindowConfig,
    WindowSet,
    as_segments,
    captions_of,
    clip_windows,
    segment_windows,
)
from ghost_jax.eval.text_motion.model import (
    DEFAULT_ENCODER,
    DEFAULT_TRAIN,
    EncoderConfig,
    TextMotionEvaluator,
    TrainConfig,
)
from ghost_jax.eval.text_motion.training import Log, embed_texts, train_evaluator
from ghost_jax.motion.clip import MotionClip
from ghost_jax.motion.splits import check_disjoint, train_test_clips
from ghost_jax.robots.spec import RobotSpec

# generate(texts, num_frames) -> one MotionClip per text (joint space, any fps) lasting at least
# num_frames frames at the evaluator's frame rate (``WindowConfig.fps``).
GenerateFn = Callable[[list[str], int], list[MotionClip]]


@dataclasses.dataclass(frozen=True)
class ProtocolConfig:
    """Settings of one evaluation (static)."""

    num_folds: int = 5
    test_fold: int = 0
    split_seed: int = 0
    samples_per_text: int = 3
    """Generated motions per query caption (multimodality needs >= 2)."""
    ks: tuple[int, ...] = (1, 2, 3)
    num_boot: int = 200
    kid_subset: int = 1000
    contact_height: float = M.CONTACT_HEIGHT
    skate_speed: float = M.SKATE_SPEED


def _recall(sim: np.ndarray, positives: np.ndarray, ks: Sequence[int]) -> dict[str, Any]:
    return {"recall": M.recall_at_k(sim, positives, ks),
            "chance": M.chance_recall_at_k(positives, ks),
            "gallery": int(positives.shape[1])}


def _matched_real(real: WindowSet, gen_segment: np.ndarray) -> np.ndarray:
    """Indices of real windows with the per-segment counts of ``gen_segment``, evenly spread."""
    idx = np.empty(len(gen_segment), np.int64)
    for s in np.unique(gen_segment):
        slots = np.flatnonzero(gen_segment == s)
        pool = np.flatnonzero(real.segment == s)
        idx[slots] = pool[np.round(np.linspace(0, len(pool) - 1, len(slots))).astype(np.int64)]
    return idx


def _physics(ws: WindowSet, cfg: ProtocolConfig) -> dict[str, float]:
    """Foot skating and jerk pooled over windows (each window's frames stay together)."""
    n, w = ws.feet_pos.shape[:2]
    feet = ws.feet_pos.transpose(1, 0, 2, 3).reshape(w, -1, 3)
    bodies = ws.body_pos.transpose(1, 0, 2, 3).reshape(w, -1, 3)
    return {**M.foot_skating(feet, ws.fps, cfg.contact_height, cfg.skate_speed),
            **M.jerk(bodies, ws.fps), "windows": n}


def _real_split_fid(real: WindowSet, emb: np.ndarray) -> float | None:
    """FID between the real windows of alternate held-out clips (None with one clip)."""
    clips = np.array([real.segments[s].clip for s in real.segment])
    names = sorted(set(clips))
    if len(names) < 2:
        return None
    half = np.isin(clips, names[::2])
    if min(half.sum(), (~half).sum()) < 2:
        return None
    return M.fid(emb[half], emb[~half])


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def run_protocol(spec: RobotSpec, clips: Sequence[MotionClip], segments: Sequence[Any],
                 embedder: Any, generate: GenerateFn, cfg: ProtocolConfig | None = None,
                 evaluator: TextMotionEvaluator | None = None,
                 enc: EncoderConfig = DEFAULT_ENCODER, windows: WindowConfig = DEFAULT_WINDOWS,
                 train: TrainConfig = DEFAULT_TRAIN, log: Log = print) -> dict[str, Any]:
    """Run the protocol of the module docstring; returns a JSON-able dict (NaN → None)."""
    cfg = ProtocolConfig() if cfg is None else cfg
    if cfg.samples_per_text < 1:
        raise ValueError(f"samples_per_text must be >= 1, got {cfg.samples_per_text}")
    segs = as_segments(segments)
    train_clips, test_clips = train_test_clips([s.clip for s in segs], cfg.num_folds,
                                               cfg.test_fold, cfg.split_seed)
    check_disjoint(train_clips, test_clips)
    if evaluator is None:
        evaluator, _ = train_evaluator(spec, clips, segs, embedder, train_clips, enc, windows,
                                       train, log)
    leaked = sorted(set(evaluator.train_clips) & set(test_clips))
    if leaked:
        raise ValueError(f"the evaluator was trained on held-out clips {leaked[:3]}: use "
                         "another fold or retrain it")
    windows = evaluator.windows
    test = tuple(s for s in segs if s.clip in set(test_clips))
    real = segment_windows(spec, clips, test, windows)
    texts, q_seg = captions_of(test, "eval")
    has_window = np.isin(q_seg, real.segment)
    texts, q_seg = [t for t, h in zip(texts, has_window, strict=True) if h], q_seg[has_window]
    if not texts:
        raise ValueError("no held-out segment has both a real window and an eval caption")
    log(f"held out: {len(test_clips)} clips, {len(test)} segments, {len(real)} real windows, "
        f"{len(texts)} eval captions")

    q_emb = evaluator.embed_text(embed_texts(embedder, texts))
    real_emb = evaluator.embed_motion(real.features)

    gen_texts = [t for t in texts for _ in range(cfg.samples_per_text)]
    gen_seg = np.repeat(q_seg, cfg.samples_per_text)
    gen_text_id = np.repeat(np.arange(len(texts)), cfg.samples_per_text)
    generated = generate(gen_texts, windows.window)
    if len(generated) != len(gen_texts):
        raise ValueError(f"generate returned {len(generated)} clips for {len(gen_texts)} texts")
    gen = clip_windows(spec, generated, gen_seg, test, windows)
    gen_emb = evaluator.embed_motion(gen.features)
    matched = _matched_real(real, gen_seg)

    def positives(gallery_seg: np.ndarray) -> np.ndarray:
        return q_seg[:, None] == gallery_seg[None, :]

    ks = cfg.ks
    result = {
        "data": {"train_clips": len(train_clips), "test_clips": list(test_clips),
                 "test_segments": len(test), "queries": len(texts), "real_windows": len(real),
                 "generated": len(gen), "window_frames": windows.window, "fps": windows.fps,
                 "embed_dim": int(gen_emb.shape[1]),
                 # FID's covariances have full rank only with more windows than dimensions.
                 "fid_full_rank": bool(min(len(gen), len(real)) > gen_emb.shape[1])},
        "retrieval": {
            "generated": _recall(q_emb @ gen_emb.T, positives(gen_seg), ks),
            "real_matched": _recall(q_emb @ real_emb[matched].T, positives(real.segment[matched]),
                                    ks),
            "real_all": _recall(q_emb @ real_emb.T, positives(real.segment), ks),
        },
        "fid": M.bootstrap(M.fid, real_emb, gen_emb, cfg.num_boot),
        "kid": M.bootstrap(lambda x, y: M.kid(x, y, subset_size=cfg.kid_subset), real_emb,
                           gen_emb, cfg.num_boot),
        "fid_real_split": _real_split_fid(real, real_emb),
        "diversity": {"real": M.diversity(real_emb), "generated": M.diversity(gen_emb)},
        "multimodality": (M.multimodality(gen_emb, gen_text_id) if cfg.samples_per_text >= 2
                          else None),
        "physics": {"real": _physics(real, cfg), "generated": _physics(gen, cfg)},
        "config": {**dataclasses.asdict(cfg), "windows": dataclasses.asdict(windows)},
    }
    return _jsonable(result)


def real_motion_generator(clips: Sequence[MotionClip], segments: Sequence[Any], fps: float
                          ) -> GenerateFn:
    """A reference ``generate``: for a text that is a caption (train or eval) of a segment, the
    real motion around that segment's centre, ``num_frames`` frames at ``fps`` long. Runs the
    generation path of the protocol on real motion (its retrieval should reach the ceiling).
    Deterministic: every sample of a text is the same window, so its multimodality is 0."""
    by_name = {c.name: c for c in clips}
    lookup: dict[str, Segment] = {}
    for seg in as_segments(segments):
        for text in (*seg.train, *seg.eval):
            lookup.setdefault(text, seg)

    def generate(texts: list[str], num_frames: int) -> list[MotionClip]:
        out = []
        for text in texts:
            if text not in lookup:
                raise ValueError(f"real_motion_generator: no segment has the caption {text!r}")
            seg = lookup[text]
            clip = by_name[seg.clip]
            half = 0.5 * (num_frames - 1) / fps
            n_src = math.ceil(2 * half * clip.fps) + 2
            mid = round(0.5 * (seg.start_s + seg.end_s) * clip.fps)
            lo = min(max(mid - n_src // 2, 0), max(clip.num_frames - n_src, 0))
            sl = slice(lo, lo + n_src)
            out.append(dataclasses.replace(clip, name=f"{clip.name}@{lo}",
                                           root_pos=clip.root_pos[sl], root_quat=clip.root_quat[sl],
                                           joint_pos=clip.joint_pos[sl], text=text))
        return out

    return generate
