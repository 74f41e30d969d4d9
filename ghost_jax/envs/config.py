"""Tracking-task configuration: static ``TrackingConfig`` apart from traced ``TrackingParams``.

``TrackingConfig`` fixes shapes and control flow (a change recompiles). ``TrackingParams`` is a
pytree of floats read inside jit (the start distribution and ``TaskParams``), so a sweep over
reward scales or randomisation ranges is a ``vmap`` over params with one compiled program.
Defaults follow BeyondMimic (see README).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct


@dataclasses.dataclass(frozen=True)
class TrackingConfig:
    """Static settings of the G1 tracking task.

    Attributes:
      control_dt: policy period, s (50 Hz). Must be a multiple of the model's timestep.
      episode_seconds: time-out, s.
      future_steps: reference frames the actor sees, in control steps ahead (1 = next step).
      history: stacked proprioceptive frames in the actor observation (1 = current only).
      proprio_buffer: proprioceptive frames the env keeps in ``info.history`` (newest first);
        None: ``history``. The actor sees the first ``history`` of them, so a longer buffer
        leaves the actor observation as it is and lets a student read more frames (the
        student loop builds its env with ``with_buffer(StudentConfig.history)``).
      actor_anchor_pos: give the actor the reference anchor position (needs state estimation).
      domain_randomization: sample friction, masses, CoM and gains per episode; push the robot.
      refresh_kinematics: recompute body poses/velocities after the physics substeps so that
        observations and rewards see the current state (else they lag one substep).
      action_clip: actions are clipped to ±action_clip before use (PD targets stay within
        q0 ± action_clip·s, and the action-rate penalty stays bounded).
      reward_dt_scale: the step reward is ``control_dt · Σ terms`` (Isaac Lab's convention,
        which BeyondMimic trains with): returns are then O(1–10), the scale that rsl_rl's
        PPO constants (absolute value clip 0.2, gradient-norm clip 1.0) are tuned for. The
        ``reward/*`` metrics stay the unscaled terms.
      physics_impl: "jax" (MJX-JAX, any device) or "warp" (MJX-Warp, needs ``warp-lang``;
        written for NVIDIA GPUs). Same model, task and observations.
      warp_contact_slack: MJX-Warp keeps one contact pool for the whole batch and a constraint
        budget per env; both are this factor times the MJX-JAX model's static contact and row
        counts (every contact MJX-JAX could see fits).
    """

    control_dt: float = 0.02
    episode_seconds: float = 10.0
    future_steps: tuple[int, ...] = (1, 2, 5)
    history: int = 1
    proprio_buffer: int | None = None
    actor_anchor_pos: bool = True
    domain_randomization: bool = True
    refresh_kinematics: bool = True
    action_clip: float = 5.0
    reward_dt_scale: bool = True
    physics_impl: str = "jax"
    warp_contact_slack: float = 1.5

    def __post_init__(self) -> None:
        if self.physics_impl not in ("jax", "warp"):
            raise ValueError(f"physics_impl must be 'jax' or 'warp', not {self.physics_impl!r}")
        if self.proprio_buffer is not None and self.proprio_buffer < self.history:
            raise ValueError(f"proprio_buffer {self.proprio_buffer} < history {self.history}: "
                             "the buffer must hold the actor's history frames")

    @property
    def episode_steps(self) -> int:
        return round(self.episode_seconds / self.control_dt)

    @property
    def buffer_frames(self) -> int:
        """H_buf, the rows of ``info.history``: ``proprio_buffer`` or else ``history``."""
        return self.history if self.proprio_buffer is None else self.proprio_buffer

    def with_buffer(self, frames: int) -> TrackingConfig:
        """This config with a proprio buffer of at least ``frames`` (the actor unchanged)."""
        if frames <= self.buffer_frames:
            return self
        return dataclasses.replace(self, proprio_buffer=frames)


@struct.dataclass
class RewardParams:
    """Each tracking term is ``weight * exp(-err / sigma**2)``; penalties are ``weight * cost``."""

    anchor_pos_sigma: float = 0.3
    anchor_pos_weight: float = 0.5
    anchor_ori_sigma: float = 0.4
    anchor_ori_weight: float = 0.5
    body_pos_sigma: float = 0.3
    body_pos_weight: float = 1.0
    body_ori_sigma: float = 0.4
    body_ori_weight: float = 1.0
    body_lin_vel_sigma: float = 1.0
    body_lin_vel_weight: float = 1.0
    body_ang_vel_sigma: float = 3.14
    body_ang_vel_weight: float = 1.0
    joint_pos_sigma: float = 0.5
    joint_pos_weight: float = 0.5
    action_rate_weight: float = -0.1
    joint_limit_weight: float = -10.0
    joint_limit_soft_fraction: float = 0.9
    undesired_contact_weight: float = -0.1


@struct.dataclass
class TerminationParams:
    """Thresholds; an episode terminates when any is exceeded (or the physics state is NaN)."""

    anchor_height: float = 0.25  # m, |z_ref - z| of the anchor body
    anchor_gravity_z: float = 0.8  # |g_ref,z - g_z| of gravity in the anchor frame
    end_effector_height: float = 0.25  # m, any end effector's |z_ref - z|
    # m, mean world-frame ||p_ref - p|| over the tracked bodies (PHC's training termination; the
    # success rule's threshold, so training ends episodes where evaluation would fail them)
    body_pos_error: float = 0.5


@struct.dataclass
class ConstraintParams:
    """Limits of the CaT constraints (``EnvState.constraints``, positive = violated)."""

    foot_force_factor: float = 1.5  # foot normal force <= factor x body weight
    joint_velocity_limit: float = 20.0  # rad/s, every joint
    torque_fraction: float = 1.0  # demanded PD torque <= fraction x actuator limit


CONSTRAINT_NAMES = ("foot_force", "joint_velocity", "torque")


@struct.dataclass
class RandomizationParams:
    """Uniform ranges (lo, hi); used only where ``TrackingConfig.domain_randomization``."""

    friction: tuple[float, float] = (0.3, 1.6)  # foot-floor sliding friction
    mass_scale: tuple[float, float] = (0.9, 1.1)  # every link, inertia scaled alike
    torso_com_offset: tuple[float, float, float] = (0.025, 0.05, 0.05)  # ±, m (x, y, z)
    kp_scale: tuple[float, float] = (0.9, 1.1)
    kd_scale: tuple[float, float] = (0.9, 1.1)
    push_interval: tuple[float, float] = (1.0, 3.0)  # s between pushes
    push_lin_vel: tuple[float, float, float] = (0.5, 0.5, 0.2)  # ± root velocity kick, m/s
    push_ang_vel: tuple[float, float, float] = (0.52, 0.52, 0.78)  # ± rad/s


@struct.dataclass
class ResetParams:
    """Reference state initialisation noise (uniform ±) and the start distribution."""

    root_pos: tuple[float, float, float] = (0.05, 0.05, 0.01)
    root_rot: float = 0.1  # rad about a random axis
    root_lin_vel: float = 0.2
    root_ang_vel: float = 0.2
    joint_pos: float = 0.1


@struct.dataclass
class TaskParams:
    """The task's traced parameters: rewards, terminations, CaT limits, randomisation ranges,
    reset noise and observation noise (what a sweep varies; ``TeacherHyper.task``).

    ``obs_noise`` maps actor observation term names to a uniform noise half-width.
    """

    reward: RewardParams = RewardParams()
    termination: TerminationParams = TerminationParams()
    constraints: ConstraintParams = ConstraintParams()
    randomization: RandomizationParams = RandomizationParams()
    reset: ResetParams = ResetParams()
    obs_noise: dict = struct.field(
        default_factory=lambda: {
            "gravity": 0.05,
            "ang_vel": 0.2,
            "joint_pos": 0.01,
            "joint_vel": 0.5,
            # BeyondMimic uses 0.25 m; at half the 0.5 m success tolerance the actor could not
            # see its own drift, so the default is a state estimator's 0.1 m
            "ref_anchor_pos": 0.1,
            "ref_anchor_ori": 0.05,
        }
    )


@struct.dataclass
class TrackingParams:
    """All traced parameters of the env (a pytree: vmap over it to sweep).

    ``start_clip_probs`` (C,) and ``start_bin_probs`` (C, K) are the start-state distribution:
    a reset draws a clip, then one of K equal time bins of it, then a uniform time inside. The
    teacher's adaptive sampler rewrites them between iterations; ``default_params`` makes them
    uniform. ``task``: everything else (``TaskParams``).
    """

    start_clip_probs: jax.Array
    start_bin_probs: jax.Array
    task: TaskParams = TaskParams()


def default_params(num_clips: int, num_bins: int = 1,
                   task: TaskParams | None = None) -> TrackingParams:
    """A uniform start distribution over ``num_clips`` clips of ``num_bins`` bins, with ``task``
    (default: ``TaskParams()``, BeyondMimic-style)."""
    return TrackingParams(
        start_clip_probs=jnp.full((num_clips,), 1.0 / num_clips),
        start_bin_probs=jnp.full((num_clips, num_bins), 1.0 / num_bins),
        task=TaskParams() if task is None else task,
    )


def eval_params(params: TrackingParams) -> TrackingParams:
    """The same task without observation noise or reset noise (for evaluation)."""
    task = params.task.replace(
        obs_noise={k: 0.0 for k in params.task.obs_noise},
        reset=ResetParams(
            root_pos=(0.0, 0.0, 0.0), root_rot=0.0, root_lin_vel=0.0, root_ang_vel=0.0,
            joint_pos=0.0,
        ),
    )
    return params.replace(task=task)
