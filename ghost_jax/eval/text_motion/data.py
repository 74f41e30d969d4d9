"""Caption segments and the motion windows of a set of segments.

A caption segment is ``(clip, start_s, end_s, train, eval)``: a clip name, a time range in
seconds, the captions the evaluator may train on and held-out paraphrases for evaluation.
Any object with those attributes (or a 5-tuple in that order) is accepted.

Splits are by clip, never by window or segment (``ghost_jax.motion.splits``): every window
and caption of a clip lands in the same fold, so a held-out fold shares no frame with the
training folds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ghost_jax.eval.text_motion.features import (
    ClipBodies,
    center_window,
    clip_bodies,
    frame_features,
    window_starts,
)
from ghost_jax.motion.captions import CaptionSegment
from ghost_jax.motion.clip import MotionClip
from ghost_jax.robots.spec import RobotSpec


class CaptionError(ValueError):
    """A caption segment is malformed or names a clip that is not given."""


# One segment type across the project: the captions loader's (clip key, start_s, end_s, train
# captions, eval paraphrases).
Segment = CaptionSegment


def as_segment(obj: Any) -> Segment:
    """A ``Segment`` from a duck-typed segment object or a 5-tuple."""
    if isinstance(obj, tuple) and not hasattr(obj, "start_s"):
        if len(obj) != 5:
            raise CaptionError(f"a caption segment tuple needs 5 fields, got {len(obj)}: {obj!r}")
        clip, start, end, train, ev = obj
    else:
        clip, start, end = obj.clip, obj.start_s, obj.end_s
        train, ev = obj.train, obj.eval
    clip = getattr(clip, "name", clip)
    seg = Segment(str(clip), float(start), float(end), tuple(train), tuple(ev))
    if not (np.isfinite(seg.start_s) and np.isfinite(seg.end_s) and seg.end_s > seg.start_s >= 0):
        raise CaptionError(f"segment of clip {seg.clip!r}: need 0 <= start_s < end_s, got "
                           f"{seg.start_s}..{seg.end_s}")
    return seg


def as_segments(objs: Iterable[Any]) -> tuple[Segment, ...]:
    return tuple(as_segment(o) for o in objs)


@dataclasses.dataclass(frozen=True)
class WindowConfig:
    """How motion becomes fixed-length windows: frame rate (Hz), window and stride (s)."""

    fps: float = 30.0
    window_s: float = 2.0
    stride_s: float = 0.5

    @property
    def window(self) -> int:
        return round(self.window_s * self.fps)

    @property
    def stride(self) -> int:
        return max(1, round(self.stride_s * self.fps))


DEFAULT_WINDOWS = WindowConfig()


@dataclasses.dataclass(frozen=True)
class WindowSet:
    """N motion windows of W frames with what they came from.

    Attributes:
      features: (N, W, F) float32 evaluator features (``features.frame_features``).
      body_pos: (N, W, K, 3) key-body positions (world, m), for jerk.
      feet_pos: (N, W, 2, 3) sole-site positions (world, m), for foot skating.
      segment: (N,) int index into ``segments`` of each window.
      segments: the caption segments.
      fps: frame rate of the windows.
    """

    features: np.ndarray
    body_pos: np.ndarray
    feet_pos: np.ndarray
    segment: np.ndarray
    segments: tuple[Segment, ...]
    fps: float

    def __len__(self) -> int:
        return int(self.features.shape[0])

    def take(self, idx: np.ndarray) -> WindowSet:
        return dataclasses.replace(self, features=self.features[idx], body_pos=self.body_pos[idx],
                                   feet_pos=self.feet_pos[idx], segment=self.segment[idx])


def _stack(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]], seg_ids: list[int],
           segments: tuple[Segment, ...], fps: float) -> WindowSet:
    if not parts:
        raise CaptionError("no motion window: every clip is shorter than one window")
    f, b, ft = (np.stack(x) for x in zip(*parts, strict=True))
    return WindowSet(f, b, ft, np.asarray(seg_ids, np.int64), segments, fps)


def _slice(bodies: ClipBodies, feats: np.ndarray, start: int, window: int):
    sl = slice(start, start + window)
    return feats[sl], bodies.body_pos[sl], bodies.feet_pos[sl]


def segment_windows(spec: RobotSpec, clips: Sequence[MotionClip], segments: Sequence[Segment],
                    cfg: WindowConfig) -> WindowSet:
    """All windows of every segment (``features.window_starts`` at ``cfg.stride``).

    A segment whose clip is shorter than one window has no window (it is left out of every
    metric; ``WindowSet.segment`` says which segments have windows)."""
    by_name = {c.name: c for c in clips}
    missing = sorted({s.clip for s in segments} - set(by_name))
    if missing:
        raise CaptionError(f"caption segments name clips that are not given: {missing[:5]}")
    model = spec.mj_model()
    cache: dict[str, tuple[ClipBodies, np.ndarray]] = {}
    parts, seg_ids = [], []
    for i, seg in enumerate(segments):
        if seg.clip not in cache:
            bodies = clip_bodies(spec, by_name[seg.clip], cfg.fps, model)
            cache[seg.clip] = (bodies, frame_features(bodies))
        bodies, feats = cache[seg.clip]
        lo = int(np.ceil(seg.start_s * cfg.fps - 1e-6))
        hi = int(np.floor(seg.end_s * cfg.fps + 1e-6))
        for start in window_starts(bodies.num_frames, cfg.window, lo, hi, cfg.stride):
            parts.append(_slice(bodies, feats, int(start), cfg.window))
            seg_ids.append(i)
    return _stack(parts, seg_ids, tuple(segments), cfg.fps)


def clip_windows(spec: RobotSpec, clips: Sequence[MotionClip], segment_ids: Sequence[int],
                 segments: tuple[Segment, ...], cfg: WindowConfig) -> WindowSet:
    """The middle window of each clip (a generated motion), labelled with ``segment_ids``."""
    model = spec.mj_model()
    parts = []
    for clip in clips:
        bodies = clip_bodies(spec, clip, cfg.fps, model)
        feats = frame_features(bodies)
        center_window(feats, cfg.window, clip.source)  # raises when the clip is too short
        parts.append(_slice(bodies, feats, (bodies.num_frames - cfg.window) // 2, cfg.window))
    return _stack(parts, list(segment_ids), segments, cfg.fps)


def captions_of(segments: Sequence[Segment], which: str) -> tuple[list[str], np.ndarray]:
    """(texts, (n,) segment index of each) of the ``train`` or ``eval`` captions."""
    if which not in ("train", "eval"):
        raise ValueError(f"which must be 'train' or 'eval', got {which!r}")
    texts, ids = [], []
    for i, seg in enumerate(segments):
        for text in getattr(seg, which):
            texts.append(text)
            ids.append(i)
    return texts, np.asarray(ids, np.int64)
