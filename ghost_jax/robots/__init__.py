"""Robot specifications resolved by name from the MJCF (see spec.py)."""

from ghost_jax.robots.spec import RobotSpec, RobotSpecError, armature_gains, load_robot

__all__ = ["RobotSpec", "RobotSpecError", "armature_gains", "load_robot"]
