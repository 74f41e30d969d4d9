"""Half-precision storage of policy files: network weights as float16, computed in float32.

A policy file's network weights (``params/...``, ``student/...``, ``encoder/net/...``) make
up nearly all of its size; ``half_policy_file`` stores them as float16 and leaves everything a
rounding would shift (observation and proprio normalisers, the motion features' statistics,
robot arrays) as they were. Readers need nothing new: every NumPy network casts its weights to
float32 when it is built (``NumpyPolicy``, ``build_student``), so a half file is an ordinary
policy file whose weights happen to be rounded. The metadata says so (``weights_dtype``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ghost_jax.export.policy_file import PolicyFile, PolicyFileError, write_policy_npz

WEIGHT_PREFIXES = ("params/", "student/", "encoder/")
# inside those, arrays that stay as they are: normalisers and feature statistics
FULL_PRECISION = ("student/proprio_norm/", "encoder/stats/")
HALF_MAX = float(np.finfo(np.float16).max)


def is_weight(key: str) -> bool:
    """Whether array ``key`` of a policy file is a network weight stored in half precision."""
    return key.startswith(WEIGHT_PREFIXES) and not key.startswith(FULL_PRECISION)


def half_policy_file(src: str | os.PathLike, dst: str | os.PathLike) -> PolicyFile:
    """Write policy file ``src`` (teacher or student) to ``dst`` with float16 weights; the
    loaded ``dst``.

    Raises:
      PolicyFileError: ``src`` is not a valid policy file, or a weight exceeds float16's range
        (65504) and would become inf.
    """
    from ghost_jax.export.student_file import read_policy

    read_policy(src)  # every check of the source first: a bad file is reported as itself
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")[()]))
    for key, value in arrays.items():
        if is_weight(key) and value.size and float(np.max(np.abs(value))) > HALF_MAX:
            raise PolicyFileError(f"{src}: weight {key!r} reaches {np.max(np.abs(value)):.3g}, "
                                  f"beyond float16's range ({HALF_MAX:g})")
    arrays = {k: v.astype(np.float16) if is_weight(k) else v for k, v in arrays.items()}
    meta["weights_dtype"] = "float16"
    write_policy_npz(dst, meta, arrays)
    return read_policy(Path(dst))


__all__ = ["half_policy_file", "is_weight"]
