"""Where the project's data files live, for an editable checkout and for an installed wheel."""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def robots_dir() -> Path:
    """The folder that holds one sub-folder per robot (``robots/g1/...``).

    An editable install reads the repository's top-level ``robots/``; a wheel carries the same
    files as ``ghost_jax/_robots``.
    """
    for candidate in (_PACKAGE_DIR / "_robots", _PACKAGE_DIR.parent / "robots"):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"no robots folder found next to {_PACKAGE_DIR}: reinstall ghost_jax (pip install -e .)"
    )
