"""What every benchmark record shares: when, at which commit and by which command it ran, on
which device and with which versions, and how it is written."""

from __future__ import annotations

import datetime as _dt
import importlib.metadata as _md
import json
import os
import platform
import subprocess
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

# XLA settings that change what a benchmark measures; a record keeps those that were set.
XLA_ENV_VARS = ("XLA_FLAGS", "XLA_PYTHON_CLIENT_MEM_FRACTION", "JAX_DEFAULT_MATMUL_PRECISION")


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


def provenance(module: str, argv: Sequence[str]) -> dict[str, Any]:
    """``date``, ``commit`` and ``command`` (``python -m <module> <argv>``) of a record."""
    return {
        "date": _dt.date.today().isoformat(),
        "commit": git_commit(),
        "command": " ".join([f"python -m {module}", *argv]),
    }


def device_fields() -> dict[str, Any]:
    """``device`` (JAX's device kind, e.g. "NVIDIA H100 80GB HBM3"), ``platform`` and
    ``num_devices`` of the default backend."""
    import jax

    device = jax.devices()[0]
    return {
        "device": device.device_kind,
        "platform": device.platform,
        "num_devices": jax.device_count(),
    }


def versions(dists: Iterable[str]) -> dict[str, str | None]:
    """Python's and JAX's versions, then each distribution's (None: not installed)."""
    import jax

    return {
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": package_version("jaxlib"),
        **{d: package_version(d) for d in dists},
    }


def env_vars(names: Iterable[str] = XLA_ENV_VARS) -> dict[str, str]:
    """The environment variables of ``names`` that are set."""
    return {k: os.environ[k] for k in names if k in os.environ}


def write_record(path: Path, record: dict[str, Any]) -> None:
    """Write ``record`` as indented JSON, creating its folder. Benchmarks rewrite it after every
    row, so a cut run keeps what it measured; the file is renamed into place, so a run killed
    while writing leaves the previous version, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, path)
