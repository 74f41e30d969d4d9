"""Motion captions: time-segmented text descriptions of the clips, for text conditioning.

The shipped file ``ghost_jax/data/captions/captions.json`` (see the README beside it) holds,
for each clip keyed ``<dataset>/<category>/<stem>`` (g1_moves), ``builtin/<name>`` or
``gmt/<stem>``, its source, licence, frame rate and frame count, and contiguous segments
``[start_s, end_s]`` covering the clip, each with at least three ``train`` captions and a
disjoint set of at least two ``eval`` paraphrases (for evaluation only). ``load_captions``
validates all of it and maps the library's clip names (file stems) to those keys.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path

from ghost_jax.motion.clip import MotionClip

CAPTIONS_VERSION = 1
DEFAULT_CAPTIONS = Path(__file__).resolve().parent.parent / "data" / "captions" / "captions.json"
MIN_TRAIN = 3
MIN_EVAL = 2
# Segment bounds may differ from each other / the clip's end by this much (s): JSON rounding.
TIME_TOL = 1e-6
# The last segment must end within one frame (plus this) of the clip's last frame.
END_SLACK_FRAMES = 1.0
_REPEAT = re.compile(r"#\d+$")  # library.unique_names suffix of a repeated clip name


class CaptionError(ValueError):
    """A caption file is unusable, or a clip has no (unambiguous) captions. The message names
    the file, the clip and the field."""


@dataclasses.dataclass(frozen=True)
class CaptionSegment:
    """Captions of ``clip`` (its key) over ``[start_s, end_s]`` seconds."""

    clip: str
    start_s: float
    end_s: float
    train: tuple[str, ...]
    eval: tuple[str, ...]

    @property
    def duration(self) -> float:
        return self.end_s - self.start_s


@dataclasses.dataclass(frozen=True)
class CaptionedClip:
    """One clip's record: ``key``, data ``source``, ``licence``, ``fps`` and ``frames``."""

    key: str
    source: str
    licence: str
    fps: float
    frames: int

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.frames - 1) / self.fps

    @property
    def stem(self) -> str:
        """The library's name for the clip (file stem or built-in name)."""
        return self.key.rsplit("/", 1)[-1]


@dataclasses.dataclass(frozen=True)
class CaptionSet:
    """All clips' captions: ``clips`` (one record per clip) and ``segments`` (in file order)."""

    version: int
    clips: tuple[CaptionedClip, ...]
    segments: tuple[CaptionSegment, ...]

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(c.key for c in self.clips)

    def clip_key(self, name: str, source: str = "") -> str:
        """The key of the clip named ``name``: a key itself, or a library clip name (a file
        stem, maybe with a ``#k`` repeat suffix). ``source`` (the clip's path, or ``builtin``)
        settles a stem shared by several datasets (``squat``: built-in and GMT)."""
        if name in self.keys:
            return name
        stem = _REPEAT.sub("", name)
        found = [c.key for c in self.clips if c.stem == stem]
        if len(found) > 1 and source:
            found = [k for k in found if _source_matches(k, source)]
        if len(found) == 1:
            return found[0]
        if not found:
            raise CaptionError(f"no captions for clip '{name}'" + (f" ({source})" if source
                                                                   else ""))
        raise CaptionError(f"clip name '{name}' is ambiguous: {', '.join(found)}; pass its "
                           "key or its source")

    def for_clip(self, stem_or_key: str, source: str = "") -> tuple[CaptionSegment, ...]:
        """The segments of one clip, in time order (see ``clip_key`` for the name)."""
        key = self.clip_key(stem_or_key, source)
        return tuple(s for s in self.segments if s.clip == key)

    def clip(self, stem_or_key: str, source: str = "") -> CaptionedClip:
        """One clip's record (see ``clip_key`` for the name)."""
        key = self.clip_key(stem_or_key, source)
        return next(c for c in self.clips if c.key == key)


def keyed_clips(captions: CaptionSet, clips: Sequence[MotionClip]) -> list[MotionClip]:
    """``clips`` renamed to their caption keys (``clip_key`` of name and source), so that a
    segment's ``clip`` names its clip; CaptionError for a clip without captions."""
    return [dataclasses.replace(c, name=captions.clip_key(c.name, c.source)) for c in clips]


def _source_matches(key: str, source: str) -> bool:
    """Whether clip ``key`` (``dataset/.../stem``) describes the clip loaded from ``source``."""
    dataset, *folders, _ = key.split("/")
    if source == "builtin":
        return dataset == "builtin"
    parts = Path(source).parts
    return dataset != "builtin" and all(f in parts for f in (dataset, *folders))


def load_captions(path: Path | None = None) -> CaptionSet:
    """Read and validate a caption file (default: the shipped ``captions.json``)."""
    path = Path(path) if path is not None else DEFAULT_CAPTIONS
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CaptionError(f"{path}: no such caption file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CaptionError(f"{path}: not valid JSON: {err}") from None
    if not isinstance(raw, dict):
        raise CaptionError(f"{path}: expected a JSON object at the top level")
    if raw.get("version") != CAPTIONS_VERSION:
        raise CaptionError(f"{path}: unknown captions version {raw.get('version')!r} "
                           f"(this reader knows {CAPTIONS_VERSION})")
    entries = raw.get("clips")
    if not isinstance(entries, dict) or not entries:
        raise CaptionError(f"{path}: 'clips' must be a non-empty object of clip records")
    clips, segments = [], []
    for key, entry in entries.items():
        clip = _parse_clip(path, key, entry)
        clips.append(clip)
        segments.extend(_parse_segments(path, clip, entry.get("segments")))
    _check_split(path, segments)
    return CaptionSet(CAPTIONS_VERSION, tuple(clips), tuple(segments))


def _parse_clip(path: Path, key: str, entry) -> CaptionedClip:
    where = f"{path}: clip '{key}'"
    if not isinstance(entry, dict):
        raise CaptionError(f"{where}: expected an object")
    parts = key.split("/")
    if len(parts) < 2 or not all(parts):
        raise CaptionError(f"{where}: key must be '<dataset>/[<category>/]<stem>'")
    for field in ("source", "licence"):
        if not isinstance(entry.get(field), str) or not entry[field].strip():
            raise CaptionError(f"{where}: '{field}' must be a non-empty string")
    fps, frames = entry.get("fps"), entry.get("frames")
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not (
            math.isfinite(fps) and fps > 0):
        raise CaptionError(f"{where}: 'fps' must be a positive number, got {fps!r}")
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 2:
        raise CaptionError(f"{where}: 'frames' must be an integer >= 2, got {frames!r}")
    return CaptionedClip(key, entry["source"], entry["licence"], float(fps), frames)


def _parse_segments(path: Path, clip: CaptionedClip, raw) -> list[CaptionSegment]:
    where = f"{path}: clip '{clip.key}'"
    if not isinstance(raw, list) or not raw:
        raise CaptionError(f"{where}: 'segments' must be a non-empty list")
    out: list[CaptionSegment] = []
    for i, seg in enumerate(raw):
        at = f"{where} segment {i}"
        if not isinstance(seg, dict):
            raise CaptionError(f"{at}: expected an object")
        start, end = (_seconds(seg.get(f), f"{at}: '{f}'") for f in ("start_s", "end_s"))
        expected = out[-1].end_s if out else 0.0
        if abs(start - expected) > TIME_TOL:
            what = "overlaps the previous one" if start < expected else "leaves a gap"
            raise CaptionError(f"{at}: 'start_s' {start:g} {what} (expected {expected:g}); "
                               "segments must be contiguous and in order")
        if end <= start:
            raise CaptionError(f"{at}: 'end_s' {end:g} is not after 'start_s' {start:g}")
        if end > clip.duration + TIME_TOL:
            raise CaptionError(f"{at}: 'end_s' {end:g} is past the clip's end "
                               f"({clip.frames} frames at {clip.fps:g} fps = "
                               f"{clip.duration:.4f} s)")
        train = _captions(seg.get("train"), f"{at}: 'train'", MIN_TRAIN)
        evals = _captions(seg.get("eval"), f"{at}: 'eval'", MIN_EVAL)
        both = {_norm(c) for c in train} & {_norm(c) for c in evals}
        if both:
            raise CaptionError(f"{at}: caption in both 'train' and 'eval': {sorted(both)[0]!r}")
        out.append(CaptionSegment(clip.key, start, end, train, evals))
    slack = END_SLACK_FRAMES / clip.fps + TIME_TOL
    if out[-1].end_s < clip.duration - slack:
        raise CaptionError(f"{where}: segments end at {out[-1].end_s:g} s, before the clip's "
                           f"end ({clip.duration:.4f} s)")
    return out


def _seconds(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise CaptionError(f"{where} must be a finite number of seconds, got {value!r}")
    if value < 0:
        raise CaptionError(f"{where} must not be negative, got {value!r}")
    return float(value)


def _norm(text: str) -> str:
    """A caption compared for sameness: lower case, single spaces, no final punctuation."""
    return " ".join(text.lower().split()).rstrip(".!?")


def _captions(value, where: str, minimum: int) -> tuple[str, ...]:
    if not isinstance(value, list):
        raise CaptionError(f"{where} must be a list of strings")
    for c in value:
        if not isinstance(c, str) or not c.strip():
            raise CaptionError(f"{where} holds an empty or non-string caption: {c!r}")
    distinct = {_norm(c) for c in value}
    if len(distinct) < len(value):
        raise CaptionError(f"{where} repeats a caption")
    if len(value) < minimum:
        raise CaptionError(f"{where} has {len(value)} caption(s); at least {minimum} needed")
    return tuple(c.strip() for c in value)


def _check_split(path: Path, segments: list[CaptionSegment]) -> None:
    """No caption may be an eval caption anywhere and a train caption anywhere else."""
    train = {_norm(c): s.clip for s in segments for c in s.train}
    for s in segments:
        for c in s.eval:
            if _norm(c) in train:
                raise CaptionError(f"{path}: clip '{s.clip}': eval caption {c!r} is also a "
                                   f"train caption of '{train[_norm(c)]}'")


__all__ = ["CAPTIONS_VERSION", "DEFAULT_CAPTIONS", "CaptionError", "CaptionSegment",
           "CaptionSet", "CaptionedClip", "load_captions"]
