"""Tracking metrics, defined once and used by every evaluation (MJX and CPU MuJoCo).

Per step (all means over the K tracked bodies or the J joints):
  E_mpjpe       mean |q_ref - q| over joints, rad
  E_mpkpe       mean ||p_ref - p|| over tracked bodies, world frame, m
  E_mpkpe_local the same after subtracting each side's root position (root-relative), m
  E_vel         mean ||v_ref - v|| of tracked-body linear velocities, m/s
Per episode (one clip played from its first frame):
  success       no termination before the clip's end and E_mpkpe <= 0.5 m at every step
                (PHC's rule uses the mean body error; we apply it per step, which is stricter)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.envs.physics import RobotKinematics
from ghost_jax.motion.library import MotionFrame

FAIL_MPKPE = 0.5  # m
STEP_METRICS = ("error/mpjpe", "error/mpkpe", "error/mpkpe_local", "error/vel")


def step_metrics(robot: RobotKinematics, ref: MotionFrame, anchor: int) -> dict[str, jax.Array]:
    """The per-step errors above for one env (scalars)."""
    del anchor  # errors are global or root-relative, not anchor-relative
    body_err = jnp.linalg.norm(ref.body_pos - robot.body_pos, axis=-1)
    local_ref = ref.body_pos - ref.root_pos
    local_robot = robot.body_pos - robot.root_pos
    return {
        "error/mpjpe": jnp.mean(jnp.abs(ref.joint_pos - robot.joint_pos)),
        "error/mpkpe": jnp.mean(body_err),
        "error/mpkpe_local": jnp.mean(jnp.linalg.norm(local_ref - local_robot, axis=-1)),
        "error/vel": jnp.mean(jnp.linalg.norm(ref.body_lin_vel - robot.body_lin_vel, axis=-1)),
    }


def episode_success(mpkpe: np.ndarray, terminated: np.ndarray, reached_end: bool) -> bool:
    """Success of one episode from its per-step E_mpkpe (T,) and termination flags (T,)."""
    return bool(reached_end and not np.any(terminated) and np.all(mpkpe <= FAIL_MPKPE))
