"""What every benchmark record shares: the commit it ran at and the versions it ran with."""

from __future__ import annotations

import importlib.metadata as _md
import os
import subprocess
from pathlib import Path


def git_commit() -> str | None:
    """``$GHOST_JAX_COMMIT`` if set (device calls: their copy of .git can lag), else short HEAD."""
    if os.environ.get("GHOST_JAX_COMMIT"):
        return os.environ["GHOST_JAX_COMMIT"]
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
            cwd=Path(__file__).resolve().parent, timeout=10,
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def package_version(dist: str) -> str | None:
    """Installed version of a distribution, or None."""
    try:
        return _md.version(dist)
    except _md.PackageNotFoundError:
        return None
