"""Exported policies: one self-describing ``.npz`` and a NumPy-only actor to run it.

``export_policy(run_dir, out)`` writes the file (needs JAX); ``load_policy_file(path)`` reads and
validates it and ``PolicyFile.policy()`` rebuilds the actor in NumPy, so deployment and CPU
MuJoCo playback need neither JAX nor flax for inference.
"""

from ghost_jax.export.numpy_policy import NumpyPolicy
from ghost_jax.export.policy_file import (
    FORMAT,
    VERSION,
    PolicyFile,
    PolicyFileError,
    build_policy_file,
    export_policy,
    load_policy_file,
    save_policy_file,
)

__all__ = [
    "FORMAT",
    "VERSION",
    "NumpyPolicy",
    "PolicyFile",
    "PolicyFileError",
    "build_policy_file",
    "export_policy",
    "load_policy_file",
    "save_policy_file",
]
