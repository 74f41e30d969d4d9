"""Caption segments of a captions file, through the project's loader where it exists.

``ghost_jax.motion.captions.load_captions(path).segments`` is the reader of the captions file
(schema ``{"version": 1, "clips": {key: {..., "segments": [{"start_s", "end_s", "train":
[...], "eval": [...]}]}}}``). Where that module is not installed, ``read_segments`` reads the
same schema itself, checking only what the generator needs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple


class Segment(NamedTuple):
    """One captioned span of a clip (the fields a ``SegmentLike`` needs)."""

    clip: str
    start_s: float
    end_s: float
    train: tuple[str, ...]
    eval: tuple[str, ...]


class CaptionsError(ValueError):
    """A captions file cannot be used; the message names the file and the entry."""


def read_segments(path: Path) -> list:
    """The segments of the captions file at ``path`` (``CaptionSegment``s or ``Segment``s)."""
    try:
        from ghost_jax.motion.captions import load_captions
    except ImportError:
        return _read_json(Path(path))
    return list(load_captions(path).segments)


def _read_json(path: Path) -> list[Segment]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such captions file")
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise CaptionsError(f"{path}: not valid JSON ({err})") from None
    clips = doc.get("clips") if isinstance(doc, dict) else None
    if not isinstance(clips, dict):
        raise CaptionsError(f"{path}: expected {{'version': 1, 'clips': {{...}}}}")
    out = []
    for key, entry in clips.items():
        for i, seg in enumerate(entry.get("segments", [])):
            try:
                start, end = float(seg["start_s"]), float(seg["end_s"])
                train = tuple(str(c) for c in seg["train"])
                held = tuple(str(c) for c in seg.get("eval", ()))
            except (KeyError, TypeError, ValueError) as err:
                raise CaptionsError(f"{path}: clips[{key!r}].segments[{i}]: {err!r}") from None
            if not end > start >= 0:
                raise CaptionsError(f"{path}: clips[{key!r}].segments[{i}]: need 0 <= start_s "
                                    f"< end_s, got {start}, {end}")
            out.append(Segment(key, start, end, train, held))
    return out
