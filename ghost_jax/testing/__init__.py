"""Test toolkit shipped with the package: probe environments for the learners."""

from ghost_jax.testing.probe_env import ProbeEnv, probe_teacher_config

__all__ = ["ProbeEnv", "probe_teacher_config"]
