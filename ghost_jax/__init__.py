"""ghost_jax: JAX/MJX whole-body control of the Unitree G1 from text, audio and motion latents.

Importing the package appends ``--xla_cpu_enable_concurrency_optimized_scheduler=false`` to
``XLA_FLAGS`` (unless ``XLA_FLAGS`` already sets that option), before JAX starts its CPU
backend. Why: jaxlib 0.10's LAPACK kernels split a batched factorisation over XLA:CPU's
intra-op thread pool and block until the parts are done. MJX's step runs two such
factorisations that do not depend on each other (the Newton solver's and implicitfast's
``cho_factor``), and XLA's concurrency-optimised schedule starts both at once; with as many of
them as pool threads (two on a 2-core machine), every thread waits and the program hangs at
0% CPU (seen from 64 vmapped envs up; ``tests/test_xla_cpu.py`` has a 12-line reproducer).
The flag only changes the order XLA:CPU schedules independent ops in; GPU programs ignore it
(jaxlib 0.11.2 and its CUDA plugin know the option, so XLA_FLAGS stays valid there).
Set the option yourself in ``XLA_FLAGS`` to override it, and import ghost_jax before any JAX
computation for it to take effect.
"""

import os as _os

CPU_SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
_flags = _os.environ.get("XLA_FLAGS", "")
if "xla_cpu_enable_concurrency_optimized_scheduler" not in _flags:
    _os.environ["XLA_FLAGS"] = f"{_flags} {CPU_SCHEDULER_FLAG}".strip()
del _flags

__version__ = "0.1.0"
