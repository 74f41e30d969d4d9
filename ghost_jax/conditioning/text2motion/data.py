"""Caption–latent pairs: captioned clip segments matched to a latent library, cropped under jit.

A caption segment is any object with ``clip`` (a key such as ``g1_moves/dance/<stem>``,
``builtin/<name>`` or ``gmt/<stem>``), ``start_s``, ``end_s`` and ``train`` / ``eval`` caption
lists (``ghost_jax.motion.captions.CaptionSegment`` or a NamedTuple alike). A key names a clip
of the motion library when its ``/``-separated parts end the clip's path parts (the folders of
its source file, then its stem; ``builtin/<name>`` for generated clips).

``build_table`` turns the segments that name a library clip into a ``SegmentTable``: global
frame ranges of each segment and its clip, and one (segment, caption embedding) row per
caption. ``sample_windows`` draws a batch of (caption embedding, latent window, known-prefix
mask) under jit:

* a row p uniformly; its segment s = [lo_s, hi_s) in clip [lo_c, hi_c) (global frames);
* a prefix length k: 0, or with probability ``prefix_prob`` uniform in 1..max_prefix;
* a window start a uniform in [max(lo_s − k, lo_c), max(hi_s − T, ·)], so the frames after
  the prefix lie in the segment (the prefix may reach back into the motion before it: the
  transitions a continuation sees); frames past the clip's end repeat its last latent.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Protocol

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from ghost_jax.motion.library import MotionLibrary
from ghost_jax.motion.names import motion_stem


class SegmentLike(Protocol):
    """What a caption segment needs to offer (duck-typed)."""

    clip: str
    start_s: float
    end_s: float
    train: Sequence[str]


class TextEmbedder(Protocol):
    """A sentence encoder: ``embed(texts) -> (N, dim)`` float32, unit-norm rows."""

    @property
    def dim(self) -> int: ...

    def embed(self, texts: list[str]) -> np.ndarray: ...


@struct.dataclass
class SegmentTable:
    """Frame ranges of S segments (global library frames) and P caption rows.

    seg_lo, seg_hi: (S,) int32 segment frames [lo, hi); clip_lo, clip_hi: (S,) int32 frames of
    the segment's clip; row_segment: (P,) int32 segment of each caption; row_text: (P, D)
    float32 caption embeddings.
    """

    seg_lo: jax.Array
    seg_hi: jax.Array
    clip_lo: jax.Array
    clip_hi: jax.Array
    row_segment: jax.Array
    row_text: jax.Array

    @property
    def num_rows(self) -> int:
        return int(self.row_text.shape[0])


def clip_key_parts(lib: MotionLibrary) -> list[tuple[str, ...]]:
    """(C,) each clip's path parts: source folders then stem; ``("builtin", name)``."""
    out = []
    for name, source in zip(lib.clip_names, lib.clip_sources, strict=True):
        if source == "builtin":
            out.append(("builtin", name.split("#")[0]))
        else:
            path = Path(source)
            out.append((*path.parent.parts, motion_stem(path)))
    return out


def find_clip(key: str, parts: Sequence[tuple[str, ...]]) -> int | None:
    """The index of the one clip whose parts end with ``key``'s (None: no clip; ValueError:
    several)."""
    want = tuple(p for p in key.split("/") if p)
    hits = [i for i, p in enumerate(parts) if want and p[-len(want):] == want]
    if len(hits) > 1:
        raise ValueError(f"caption clip {key!r} matches {len(hits)} library clips; give more "
                         "of its path")
    return hits[0] if hits else None


def build_table(
    segments: Iterable[SegmentLike], lib: MotionLibrary, embedder: TextEmbedder,
    field: str = "train",
) -> tuple[SegmentTable | None, dict]:
    """The table of the segments that name a clip of ``lib``, with ``field`` captions embedded.

    Returns ``(table, report)``; table is None when no segment matched or none has a caption
    in ``field``. ``report``: ``segments`` and ``rows`` used, ``unmatched`` (sorted clip keys
    not in the library), ``empty`` (segments with no frame inside their clip).
    """
    parts = clip_key_parts(lib)
    starts, lengths = np.asarray(lib.clip_start), np.asarray(lib.clip_length)
    ranges, texts, row_seg, unmatched, empty = [], [], [], set(), 0
    for seg in segments:
        clip = find_clip(seg.clip, parts)
        if clip is None:
            unmatched.add(seg.clip)
            continue
        captions = [c for c in getattr(seg, field, ()) if c.strip()]
        n = int(lengths[clip])
        lo = min(max(round(seg.start_s * lib.fps), 0), n)
        hi = min(max(round(seg.end_s * lib.fps), 0), n)
        if hi <= lo:
            empty += 1
            continue
        if not captions:
            continue
        s0 = int(starts[clip])
        row_seg += [len(ranges)] * len(captions)
        ranges.append((s0 + lo, s0 + hi, s0, s0 + n))
        texts += captions
    report = {"segments": len(ranges), "rows": len(texts), "unmatched": sorted(unmatched),
              "empty": empty}
    if not texts:
        return None, report
    emb = np.asarray(embedder.embed(texts), np.float32)
    if emb.shape != (len(texts), embedder.dim) or not np.all(np.isfinite(emb)):
        raise ValueError(f"text embedder returned {emb.shape} (finite: "
                         f"{bool(np.all(np.isfinite(emb)))}), expected ({len(texts)}, "
                         f"{embedder.dim}) finite")
    r = np.asarray(ranges, np.int32)
    table = SegmentTable(seg_lo=jnp.asarray(r[:, 0]), seg_hi=jnp.asarray(r[:, 1]),
                         clip_lo=jnp.asarray(r[:, 2]), clip_hi=jnp.asarray(r[:, 3]),
                         row_segment=jnp.asarray(row_seg, jnp.int32), row_text=jnp.asarray(emb))
    return table, report


def sample_windows(
    key: jax.Array, table: SegmentTable, latents: jax.Array, batch: int, window: int,
    max_prefix: int, prefix_prob: float,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """A batch of (text (B, D), x0 (B, T, L), prefix mask (B, T) float) from ``latents (N, L)``.

    See the module docstring for how rows, prefixes and window starts are drawn.
    """
    key_row, key_on, key_len, key_start = jax.random.split(key, 4)
    row = jax.random.randint(key_row, (batch,), 0, table.num_rows)
    seg = table.row_segment[row]
    on = jax.random.uniform(key_on, (batch,)) < prefix_prob
    k = jnp.where(on, jax.random.randint(key_len, (batch,), 1, max(max_prefix, 1) + 1), 0)
    k = k if max_prefix > 0 else jnp.zeros_like(k)
    lo = jnp.maximum(table.seg_lo[seg] - k, table.clip_lo[seg])
    hi = jnp.maximum(table.seg_hi[seg] - window, lo)
    start = lo + jnp.floor(jax.random.uniform(key_start, (batch,)) * (hi - lo + 1)).astype(
        jnp.int32)
    idx = jnp.minimum(start[:, None] + jnp.arange(window), table.clip_hi[seg][:, None] - 1)
    mask = (jnp.arange(window)[None, :] < k[:, None]).astype(jnp.float32)
    return table.row_text[row], latents[idx], mask
