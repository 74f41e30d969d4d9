"""An on-disk store of sentence embeddings, keyed by sha256 of model id and text.

Captions repeat (a motion library has many "a person walks forward"), so each distinct text is
encoded once: ``TextEncoder`` keeps an in-memory dict and, given an ``EmbeddingCache``, also
looks texts up on disk and writes new ones back. The file is one ``.npz`` with ``keys`` (N,)
hex digests and ``embeddings`` (N, D) float32; writes go to a temporary file renamed into
place, so a run killed while writing keeps the previous file whole.
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np


class EmbeddingCacheError(ValueError):
    """An embedding cache file is unreadable or holds arrays of the wrong shape."""


def cache_key(model_id: str, text: str) -> str:
    """sha256 hex digest of ``model_id``, a NUL, and ``text`` (UTF-8)."""
    return hashlib.sha256(f"{model_id}\0{text}".encode()).hexdigest()


class EmbeddingCache:
    """Embeddings of dimension ``dim`` stored at ``path`` (an ``.npz``; created on first flush).

    ``get(keys)`` returns what is stored, ``put(keys, rows)`` adds rows in memory, ``flush()``
    writes them out (a no-op when nothing changed).
    """

    def __init__(self, path: str | Path, dim: int | None = None):
        self.path = Path(path).expanduser()
        if self.path.suffix != ".npz":
            raise EmbeddingCacheError(f"embedding cache {self.path} must be an .npz file")
        self.dim = dim
        self._rows: dict[str, np.ndarray] = {}
        self._dirty = False
        if self.path.exists():
            self._load()

    def _load(self) -> None:
        try:
            with np.load(self.path, allow_pickle=False) as data:
                keys, rows = data["keys"], data["embeddings"]
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as err:
            raise EmbeddingCacheError(f"cannot read embedding cache {self.path}: {err}") from err
        if rows.ndim != 2 or keys.shape != (rows.shape[0],):
            raise EmbeddingCacheError(f"embedding cache {self.path}: keys {keys.shape} and "
                                      f"embeddings {rows.shape} do not pair up")
        self.check_dim(rows.shape[1])
        self._rows = {str(k): r for k, r in zip(keys, rows.astype(np.float32), strict=True)}

    def check_dim(self, dim: int) -> None:
        """Adopt ``dim`` as the row width if none is set yet, else refuse another width."""
        if self.dim is None:
            self.dim = int(dim)
        elif dim != self.dim:
            raise EmbeddingCacheError(
                f"embedding cache {self.path}: rows are {dim}-d, the encoder makes {self.dim}-d")

    def __len__(self) -> int:
        return len(self._rows)

    def __contains__(self, key: str) -> bool:
        return key in self._rows

    def get(self, keys: Iterable[str]) -> dict[str, np.ndarray]:
        """The stored rows (D,) of those ``keys`` that are present."""
        return {k: self._rows[k] for k in keys if k in self._rows}

    def put(self, keys: Iterable[str], rows: np.ndarray) -> None:
        """Store ``rows`` (N, D), one per key; written out by ``flush``."""
        keys = list(keys)
        rows = np.asarray(rows, dtype=np.float32)
        if rows.ndim != 2 or rows.shape[0] != len(keys):
            raise EmbeddingCacheError(f"put: {len(keys)} keys for rows of shape {rows.shape}")
        self.check_dim(rows.shape[1])
        for key, row in zip(keys, rows, strict=True):
            self._rows[key] = row.copy()
        self._dirty = self._dirty or bool(keys)

    def flush(self) -> None:
        """Write every row to ``path`` (atomically) if any was added since the last write."""
        if not self._dirty:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        keys = np.array(sorted(self._rows), dtype=np.str_)
        rows = np.stack([self._rows[k] for k in keys.tolist()]).astype(np.float32)
        tmp = self.path.with_name(f".{self.path.name}.tmp.npz")
        np.savez(tmp, keys=keys, embeddings=rows)
        os.replace(tmp, self.path)
        self._dirty = False
