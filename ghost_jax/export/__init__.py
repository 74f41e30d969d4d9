"""Exported policies: one self-describing ``.npz`` and a NumPy-only actor to run it.

``export_policy(run_dir, out)`` writes the file (needs JAX); ``load_policy_file(path)`` reads and
validates it and ``PolicyFile.policy()`` rebuilds the actor in NumPy, so deployment and CPU
MuJoCo playback need neither JAX nor flax for inference. ``export_student(run_dir, out)``
writes a distilled student the same way (a ``StudentFile``: the teacher's file plus the
student, its motion encoder and proprio layout); ``read_policy(path)`` loads either kind.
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
from ghost_jax.export.student_file import (
    StudentFile,
    build_student_file,
    export_student,
    library_latents,
    load_student_file,
    policy_kind,
    read_policy,
    save_student_file,
)

__all__ = [
    "FORMAT",
    "VERSION",
    "NumpyPolicy",
    "PolicyFile",
    "PolicyFileError",
    "StudentFile",
    "build_policy_file",
    "build_student_file",
    "export_policy",
    "export_student",
    "library_latents",
    "load_policy_file",
    "load_student_file",
    "policy_kind",
    "read_policy",
    "save_policy_file",
    "save_student_file",
]
