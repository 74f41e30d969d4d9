"""Policies shipped with the package, each a policy file with its provenance beside it.

Every ``<name>.npz`` in this folder that has a ``<name>.json`` is a shipped policy: the npz is
an ordinary exported policy file (``ghost_jax.export``), the JSON says where it came from
(commit, data, command, card, figures). ``ghost-jax play NAME`` and ``ghost-jax eval NAME --sim
mujoco`` take them by name; on a fresh clone they need nothing outside the repository.
"""

from __future__ import annotations

import json
from pathlib import Path

_DIR = Path(__file__).resolve().parent


def shipped_policies() -> dict[str, Path]:
    """Name -> policy file of every shipped policy."""
    return {p.stem: p for p in sorted(_DIR.glob("*.npz")) if p.with_suffix(".json").is_file()}


def provenance(name: str) -> dict:
    """The provenance record of shipped policy ``name``."""
    return json.loads(_path(name).with_suffix(".json").read_text())


def resolve(name_or_path: str | Path) -> Path:
    """``name_or_path`` itself where it exists, else the shipped policy of that name; neither is
    a ``FileNotFoundError`` that lists the shipped names."""
    path = Path(name_or_path)
    if path.exists():
        return path
    return _path(str(name_or_path))


def _path(name: str) -> Path:
    shipped = shipped_policies()
    if name not in shipped:
        raise FileNotFoundError(f"{name}: no such policy file or run directory, and no shipped "
                                f"policy of that name (shipped: {', '.join(shipped) or 'none'})")
    return shipped[name]
