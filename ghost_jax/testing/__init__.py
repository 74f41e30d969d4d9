"""Test toolkit shipped with the package: probe environments for the learners."""

from ghost_jax.testing.probe_env import ProbeEnv

__all__ = ["ProbeEnv"]
