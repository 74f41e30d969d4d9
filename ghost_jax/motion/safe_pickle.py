"""A restricted unpickler for motion pickles: numpy arrays, numpy scalars and plain containers only.

A pickle is a program: loading one with :func:`pickle.load` may run any callable it names
(``os.system``, ``builtins.eval``, ``subprocess.Popen``...). :class:`RestrictedUnpickler` resolves
only the handful of globals that rebuild numpy arrays, dtypes and scalars (numpy 1.x and 2.x
module paths, pickle protocols 0-5) and raises :class:`MotionFormatError` for every other global
*before* anything is called, so a malicious payload never runs. Dicts, lists, tuples, strings,
bytes, numbers, booleans and ``None`` need no globals at all.

The callables that allocate from an argument are guarded too, so a few bytes cannot ask for
gigabytes: ``bytes``/``bytearray`` take only bytes or a string (never a length),
``numpy.ndarray`` may only be handed to numpy's ``_reconstruct`` (which pickles call with an
empty shape), and an array made there may not be larger than the pickle itself (every real
array's data is in the file).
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
        ("numpy", "dtype"): np.dtype,
        # protocols 0-2 store bytes as _codecs.encode(str, "latin1")
        ("_codecs", "encode"): codecs.encode,
        ("collections", "OrderedDict"): collections.OrderedDict,
        ("builtins", "set"): set,
        ("builtins", "frozenset"): frozenset,
        ("builtins", "complex"): complex,
    }
    for pkg in ("numpy.core", "numpy._core"):  # pickles name either, depending on the writer
        table[(f"{pkg}.multiarray", "scalar")] = _multiarray.scalar
        table[(f"{pkg}.numeric", "_frombuffer")] = _numeric._frombuffer  # protocol 5
    return table


_ALLOWED = _allowed()
_RECONSTRUCT = {(f"{pkg}.multiarray", "_reconstruct") for pkg in ("numpy.core", "numpy._core")}


class _Refused(Exception):
    """A guarded callable refused its arguments (reported as "refusing to unpickle ...")."""


class _NdarrayRef:
    """Stands for ``numpy.ndarray`` in a pickle: accepted by ``_reconstruct``, never called."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        raise _Refused("numpy.ndarray called directly (pickled arrays go through _reconstruct)")


def _no_length(kind: type) -> Any:
    """``kind`` (bytes or bytearray) of nothing, of bytes or of (str, encoding), as pickles store
    them (protocols 0-2 write empty bytes as ``bytes()``); never of a length."""

    def make(*args: Any) -> Any:
        if args and not isinstance(args[0], (bytes, str)):
            raise _Refused(f"{kind.__name__} of {type(args[0]).__name__}")
        return kind(*args)

    return make


_GUARDED = {
    ("builtins", "bytes"): _no_length(bytes),
    ("builtins", "bytearray"): _no_length(bytearray),
}


class RestrictedUnpickler(pickle.Unpickler):
    """``pickle.Unpickler`` whose ``find_class`` resolves only numpy array/scalar globals.

    Args:
      file: a binary file object.
      source: name used in error messages (usually the file path).
    """

    def __init__(
        self, file: io.BufferedIOBase, *, source: str = "<pickle>", max_bytes: int = 1 << 30
    ) -> None:
        super().__init__(file)
        self.source = source
        self.max_bytes = max_bytes  # largest array ``_reconstruct`` may allocate
        self._ndarray = _NdarrayRef()

    def _reconstruct(self, cls: Any, shape: Any, dtype: Any) -> np.ndarray:
        if cls is not self._ndarray:
            raise _Refused(f"_reconstruct of {cls!r} (only numpy.ndarray)")
        try:
            nbytes = int(np.prod(shape, dtype=np.float64)) * np.dtype(dtype).itemsize
        except Exception as err:
            raise _Refused(f"_reconstruct with shape {shape!r}, dtype {dtype!r}") from err
        if nbytes > self.max_bytes:
            raise _Refused(f"an array of {nbytes} bytes from a pickle of {self.max_bytes}")
        return _multiarray._reconstruct(np.ndarray, shape, dtype)

    def find_class(self, module: str, name: str) -> Any:
        # python-2 names (``__builtin__.set`` in protocols 0-2), mapped as pickle.Unpickler does
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        if (module, name) == ("numpy", "ndarray"):
            return self._ndarray
        if (module, name) in _RECONSTRUCT:
            return self._reconstruct
        if (module, name) in _GUARDED:
            return _GUARDED[(module, name)]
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
        return RestrictedUnpickler(io.BytesIO(data), source=source, max_bytes=len(data)).load()
    except MotionFormatError:
        raise
    except _Refused as err:
        raise MotionFormatError(f"{source}: refusing to unpickle {err}") from None
    except Exception as err:  # truncated / corrupt pickles raise many types
        raise MotionFormatError(
            f"{source}: not a readable pickle ({type(err).__name__}: {err})"
        ) from err


def safe_load(path: str | Path) -> Any:
    """Read and unpickle one file with :class:`RestrictedUnpickler`."""
    path = Path(path)
    return safe_loads(path.read_bytes(), source=str(path))
