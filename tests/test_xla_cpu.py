"""The XLA:CPU scheduler flag that ``import ghost_jax`` sets (see ghost_jax/__init__.py).

Two independent batched Cholesky factorisations of 64 matrices, after some elementwise work
so that they start on the pool's threads: on a 2-core machine with jaxlib 0.10.2 this program
hangs at 0% CPU under XLA's default (concurrency-optimised) schedule, and finishes in under a
second with the flag. Run in a fresh interpreter, with the flag stripped from the inherited
XLA_FLAGS, so that only the package import can set it.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import ghost_jax

PROGRAM = """
import ghost_jax
import jax, jax.numpy as jnp

@jax.jit
def two_factorisations(x):
    total = 0.0
    for i in range(2):
        a = jnp.sin(x * (i + 1.0))
        m = a @ jnp.swapaxes(a, -1, -2) + 35.0 * jnp.eye(35)
        total = total + jax.scipy.linalg.cho_factor(m)[0].sum()
    return total

x = jax.random.normal(jax.random.key(0), (64, 35, 35))
for _ in range(10):
    two_factorisations(x).block_until_ready()
print("finished")
"""


def _env_without_flag() -> dict[str, str]:
    env = dict(os.environ)
    flags = env.get("XLA_FLAGS", "").split()
    env["XLA_FLAGS"] = " ".join(
        f for f in flags if "xla_cpu_enable_concurrency_optimized_scheduler" not in f)
    env["JAX_PLATFORMS"] = "cpu"
    return env


def test_import_sets_the_scheduler_flag_before_jax_starts():
    env = _env_without_flag()
    out = subprocess.run(
        [sys.executable, "-c", "import ghost_jax, os; print(os.environ['XLA_FLAGS'])"],
        env=env, capture_output=True, text=True, timeout=60, check=True)
    assert ghost_jax.CPU_SCHEDULER_FLAG in out.stdout.split()
    assert env["XLA_FLAGS"] in out.stdout  # the caller's flags are kept


def test_a_user_setting_wins():
    env = _env_without_flag()
    env["XLA_FLAGS"] += " --xla_cpu_enable_concurrency_optimized_scheduler=true"
    out = subprocess.run(
        [sys.executable, "-c", "import ghost_jax, os; print(os.environ['XLA_FLAGS'])"],
        env=env, capture_output=True, text=True, timeout=60, check=True)
    assert ghost_jax.CPU_SCHEDULER_FLAG not in out.stdout.split()


def test_batched_factorisations_in_parallel_do_not_deadlock():
    try:
        out = subprocess.run([sys.executable, "-c", PROGRAM], env=_env_without_flag(),
                             capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail("two batched cho_factor calls hung on XLA:CPU (thread-pool deadlock)")
    assert out.returncode == 0, out.stderr[-2000:]
    assert "finished" in out.stdout
