"""Reference motions: formats, validation, the built-in set and the jittable library."""

from ghost_jax.motion.clip import MotionClip, MotionFormatError

__all__ = ["MotionClip", "MotionFormatError"]
