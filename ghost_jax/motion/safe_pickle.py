"""A restricted unpickler for motion pickles: numpy arrays, numpy scalars and plain containers only.

A pickle is a program: loading one with :func:`pickle.load` may run any callable it names
(``os.system``, ``builtins.eval``, ``subprocess.Popen``...). :class:`RestrictedUnpickler` resolves
only the handful of globals that rebuild numpy arrays, dtypes and scalars (numpy 1.x and 2.x
module paths, pickle protocols 0-5) and raises :class:`MotionFormatError` for every other global
*before* anything is called, so a malicious payload never runs. Dicts, lists, tuples, strings,
bytes, numbers, booleans and ``None`` need no globals at all.
"""

from __future__ import annotations

import _compat_pickle
import codecs
import collections
import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from ghost_jax.motion.clip import MotionFormatError

try:  # numpy >= 2
    from numpy._core import multiarray as _multiarray
    from numpy._core import numeric as _numeric
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core import multiarray as _multiarray  # type: ignore[no-redef]
    from numpy.core import numeric as _numeric  # type: ignore[no-redef]


def _allowed() -> dict[tuple[str, str], Any]:
    """(module, name) -> the object it resolves to. Built from the objects, never by import."""
    table: dict[tuple[str, str], Any] = {
        ("numpy", "ndarray"): np.ndarray,
        ("numpy", "dtype"): np.dtype,
        # protocols 0-2 store bytes as _codecs.encode(str, "latin1")
        ("_codecs", "encode"): codecs.encode,
        ("collections", "OrderedDict"): collections.OrderedDict,
        ("builtins", "set"): set,
        ("builtins", "frozenset"): frozenset,
        ("builtins", "complex"): complex,
        ("builtins", "bytearray"): bytearray,
    }
    for pkg in ("numpy.core", "numpy._core"):  # pickles name either, depending on the writer
        table[(f"{pkg}.multiarray", "_reconstruct")] = _multiarray._reconstruct
        table[(f"{pkg}.multiarray", "scalar")] = _multiarray.scalar
        table[(f"{pkg}.numeric", "_frombuffer")] = _numeric._frombuffer  # protocol 5
    return table


_ALLOWED = _allowed()


class RestrictedUnpickler(pickle.Unpickler):
    """``pickle.Unpickler`` whose ``find_class`` resolves only numpy array/scalar globals.

    Args:
      file: a binary file object.
      source: name used in error messages (usually the file path).
    """

    def __init__(self, file: io.BufferedIOBase, *, source: str = "<pickle>") -> None:
        super().__init__(file)
        self.source = source

    def find_class(self, module: str, name: str) -> Any:
        # python-2 names (``__builtin__.set`` in protocols 0-2), mapped as pickle.Unpickler does
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            hint = ""
            if module.startswith("joblib"):
                hint = " (joblib array wrappers are not supported: re-save the dict with pickle)"
            raise MotionFormatError(
                f"{self.source}: refusing to unpickle {module}.{name}: only numpy arrays and "
                f"plain containers are allowed{hint}"
            ) from None

    def persistent_load(self, pid: Any) -> Any:
        raise MotionFormatError(f"{self.source}: refusing persistent id {pid!r} in pickle")


def safe_loads(data: bytes, *, source: str = "<bytes>") -> Any:
    """Unpickle ``data`` with :class:`RestrictedUnpickler`; any failure is a MotionFormatError."""
    try:
        return RestrictedUnpickler(io.BytesIO(data), source=source).load()
    except MotionFormatError:
        raise
    except Exception as err:  # truncated / corrupt pickles raise many types
        raise MotionFormatError(
            f"{source}: not a readable pickle ({type(err).__name__}: {err})"
        ) from err


def safe_load(path: str | Path) -> Any:
    """Read and unpickle one file with :class:`RestrictedUnpickler`."""
    path = Path(path)
    return safe_loads(path.read_bytes(), source=str(path))
