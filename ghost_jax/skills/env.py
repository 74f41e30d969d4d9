"""The G1 skill environment (LaCoLoco's low level): the tracking env's robot without a reference.

``SkillEnv`` wraps a ``TrackingEnv`` and reuses its robot, physics step (``advance``), reference
state initialisation (``start_data``, from the motion library or, with probability
``1 − reference_start_prob``, the default pose) and observation builders; only the task
differs. The actor sees proprioception alone (gravity, gyro, joints, last action; no reference
targets); the critic adds the robot's privileged state (``robot_privileged_terms``). The skill
latent z (d,) on the unit sphere is part of the state, held for U{min..max_interval} control
steps and redrawn (and at every reset); a policy reads it from ``state.info.z``.

The env has no reward of its own: the learner scores each transition ``(state.frame,
next.step_frame)`` with the discriminator and encoder (``skills/train.py``). ``step_frame`` is
the skill frame the step reached, before any auto-reset; ``foot_force`` (2,) N and
``constraints`` (3,) (tracking's CaT columns) are the step's, for LaCoLoco's 1.5× body-weight
constraint. An episode fails when the anchor falls below ``min_anchor_height`` or tilts past
``max_tilt`` (or the physics turns NaN) and times out after ``episode_seconds``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from ghost_jax import math as gmath
from ghost_jax.envs import observations as O
from ghost_jax.envs.config import TrackingConfig, TrackingParams
from ghost_jax.envs.obs_spec import ObsSpec, ObsTerm
from ghost_jax.envs.physics import DomainSample, RobotKinematics, contact_summary, mjx
from ghost_jax.envs.physics import robot_kinematics as read_robot
from ghost_jax.envs.state import Observation
from ghost_jax.envs.tracking import TrackingEnv
from ghost_jax.motion.library import MotionLibrary, frame_at
from ghost_jax.skills.features import expert_transitions, robot_skill_frame, skill_frame_size
from ghost_jax.skills.latent import LatentState, init_latents, step_latents


class SkillEnvConfigError(ValueError):
    """A skill env config has a bad value."""


@dataclasses.dataclass(frozen=True)
class SkillEnvConfig:
    """Static settings of the skill task (the robot's are the wrapped ``TrackingConfig``'s).

    Attributes:
      latent_size: d of z ∈ S^(d−1) (LaCoLoco 7).
      min_interval, max_interval: z is held for U{min..max} control steps (ASE 1..150).
      reference_start_prob: a reset starts from a library frame with this probability, else
        from the default pose (LaCoLoco 0.5).
      min_anchor_height: m; the episode fails when the anchor body is lower.
      max_tilt: rad; the episode fails when the anchor's z axis tilts further from vertical.
    """

    latent_size: int = 7
    min_interval: int = 1
    max_interval: int = 150
    reference_start_prob: float = 0.5
    min_anchor_height: float = 0.5
    max_tilt: float = 1.0

    def __post_init__(self) -> None:
        if self.latent_size < 1 or not 1 <= self.min_interval <= self.max_interval:
            raise SkillEnvConfigError(
                f"need latent_size >= 1 and 1 <= min_interval <= max_interval, got "
                f"{self.latent_size}, {self.min_interval}, {self.max_interval}")
        if not 0.0 <= self.reference_start_prob <= 1.0:
            raise SkillEnvConfigError(
                f"reference_start_prob must lie in [0, 1], got {self.reference_start_prob}")


@struct.dataclass
class SkillInfo:
    """Per-env task state. z: the current latent, steps_left: control steps until redrawn."""

    key: jax.Array
    z: jax.Array  # (d,) unit vector
    steps_left: jax.Array  # () int32 >= 1
    clip: jax.Array  # () int32, the clip the episode started from
    start_time: jax.Array  # () s, its reference time
    step: jax.Array  # () int32, control steps since reset
    last_action: jax.Array  # (J,)
    history: jax.Array  # (H_buf, P) proprio frames, newest first
    domain: DomainSample
    next_push: jax.Array  # () s until the next push


@struct.dataclass
class SkillState:
    """One env after a step (booleans as float32 0/1; ``done = termination | truncation``)."""

    data: mjx.Data
    obs: Observation
    info: SkillInfo
    frame: jax.Array  # (S,) skill frame of the current state (after any auto-reset)
    step_frame: jax.Array  # (S,) skill frame the last step reached (before auto-reset)
    hand_pos: jax.Array  # (3,) world position of the hand site, before auto-reset
    termination: jax.Array
    truncation: jax.Array
    done: jax.Array
    final_critic_obs: jax.Array  # (C,) before auto-reset
    foot_force: jax.Array  # (2,) N, the step's per-foot normal force
    constraints: jax.Array  # (3,) the step's CaT columns (envs.config.CONSTRAINT_NAMES)
    redrawn: jax.Array  # () 1 where z was redrawn after this step (or the env reset)
    episode_length: jax.Array
    metrics: dict[str, jax.Array]


SKILL_METRICS = ("termination/fall", "termination/tilt", "termination/nan",
                 "foot_force/max_bw", "foot_force/violation", "anchor_height",
                 "episode/length")


def skill_actor_spec(history: int, num_joints: int) -> ObsSpec:
    """Proprioception only (``history`` stacked frames)."""
    terms = tuple(ObsTerm(n, s * history) for n, s in O.proprio_sizes(num_joints).items())
    return ObsSpec(terms, history=history, history_terms=O.PROPRIO_TERMS if history > 1 else ())


def skill_critic_spec(num_joints: int, num_tracked: int, nbody: int) -> ObsSpec:
    """Proprioception and ``robot_privileged_terms`` (no reference)."""
    sizes = dict(O.proprio_sizes(num_joints))
    sizes.update(lin_vel=3, root_height=1, body_pos=3 * num_tracked, body_ori=6 * num_tracked,
                 foot_force=2, domain=1 + nbody + 3 + 2 * num_joints)
    return ObsSpec(tuple(ObsTerm(n, s) for n, s in sizes.items()))


def actor_observation(spec: ObsSpec, history_frames: int, key: jax.Array,
                      noise: dict[str, jax.Array], robot: RobotKinematics,
                      default_joint_pos: jax.Array, last_action: jax.Array,
                      history: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The skill actor's observation (A,) and the pushed proprio history (H_buf, P).

    Noisy proprioception of ``robot`` (``noise``: ``TaskParams.obs_noise``) and, with
    ``history_frames`` H > 1, the newest H frames of the history. Shared by ``SkillEnv`` and
    CPU MuJoCo playback (``eval.skill_sim``).
    """
    proprio = O.proprio_terms(robot, default_joint_pos, last_action)
    noisy = O.add_noise(key, proprio, noise)
    history = O.push_history(history, O.flatten_proprio(noisy))
    parts = dict(noisy)
    if history_frames > 1:
        parts.update(O.history_terms(history[:history_frames], default_joint_pos.shape[-1]))
    return spec.concat(parts), history


@struct.dataclass
class SkillEnv:
    """The skill task over ``tracking``'s robot and clips; see the module docstring."""

    tracking: TrackingEnv
    cfg: SkillEnvConfig = struct.field(pytree_node=False)
    actor_spec: ObsSpec = struct.field(pytree_node=False)
    critic_spec: ObsSpec = struct.field(pytree_node=False)
    hand_site: int = struct.field(pytree_node=False)
    default_root_height: float = struct.field(pytree_node=False)

    @property
    def action_size(self) -> int:
        return self.tracking.action_size

    @property
    def lib(self) -> MotionLibrary:
        return self.tracking.lib

    @property
    def body_weight(self) -> float:
        return self.tracking.body_weight

    @property
    def control_dt(self) -> float:
        return self.tracking.cfg.control_dt

    @property
    def frame_size(self) -> int:
        """S, the skill frame; a transition (s, s′) has 2S features."""
        return skill_frame_size(self.tracking.num_joints)

    def expert_transitions(self, key: jax.Array, num: int) -> jax.Array:
        """``num`` expert transitions (num, 2S) from the env's motion library."""
        return expert_transitions(self.lib, key, num, self.control_dt,
                                  self.tracking.default_joint_pos)

    # ----------------------------------------------------------------- reset
    def reset(self, key: jax.Array, params: TrackingParams) -> SkillState:
        """A new episode from a library state (or the default pose) with a fresh z."""
        te = self.tracking
        k_start, k_pick, k_noise, k_domain, k_push, k_obs, k_z, k_info = jax.random.split(key, 8)
        clip, t = te.sample_start(k_start, params)
        ref = frame_at(te.lib, clip, t)
        default = ref.replace(
            root_pos=ref.root_pos.at[2].set(self.default_root_height),
            root_quat=gmath.yaw_quat(ref.root_quat),
            root_lin_vel=jnp.zeros(3), root_ang_vel=jnp.zeros(3),
            joint_pos=te.default_joint_pos, joint_vel=jnp.zeros(te.num_joints))
        from_ref = jax.random.bernoulli(k_pick, self.cfg.reference_start_prob)
        ref = jax.tree.map(lambda a, b: jnp.where(from_ref, a, b), ref, default)
        data, domain, robot = te.start_data(k_noise, k_domain, params, ref)
        latent = init_latents(k_z, 1, self.cfg.latent_size, self.cfg.min_interval,
                              self.cfg.max_interval)
        proprio = O.flatten_proprio(
            O.proprio_terms(robot, te.default_joint_pos, jnp.zeros(te.num_joints)))
        info = SkillInfo(
            key=k_info, z=latent.z[0], steps_left=latent.steps_left[0], clip=clip,
            start_time=jnp.float32(t), step=jnp.int32(0), last_action=jnp.zeros(te.num_joints),
            history=jnp.tile(proprio, (te.cfg.buffer_frames, 1)), domain=domain,
            next_push=te._push_interval(k_push, params))
        obs, history = self._observe(k_obs, params, info, robot, jnp.zeros(2))
        frame = robot_skill_frame(robot, te.default_joint_pos)
        zero = jnp.float32(0.0)
        return SkillState(
            data=data, obs=obs, info=info.replace(history=history), frame=frame,
            step_frame=frame, hand_pos=self._hand(data), termination=zero, truncation=zero,
            done=zero, final_critic_obs=obs.critic, foot_force=jnp.zeros(2),
            constraints=jnp.zeros(3), redrawn=jnp.float32(1.0), episode_length=zero,
            metrics={n: zero for n in SKILL_METRICS})

    # ------------------------------------------------------------------ step
    def step(self, state: SkillState, action: jax.Array, params: TrackingParams) -> SkillState:
        """Apply ``action`` (J,) under ``state.info.z`` for one control period; the latent's
        hold counts down (redrawn when it runs out); auto-reset if the episode ended."""
        stepped, k_reset = self.advance(state, action, params)
        fresh = self.reset(k_reset, params)
        done = stepped.done > 0

        def pick(a: jax.Array, b: jax.Array) -> jax.Array:
            return jnp.where(done, b, a)

        return stepped.replace(
            data=stepped.data.where(done, fresh.data),
            obs=jax.tree.map(pick, stepped.obs, fresh.obs),
            info=jax.tree.map(pick, stepped.info, fresh.info),
            frame=pick(stepped.frame, fresh.frame),
            redrawn=jnp.maximum(stepped.redrawn, stepped.done),
            episode_length=jnp.where(done, 0.0, stepped.episode_length),
            metrics={**stepped.metrics, "episode/length": stepped.episode_length},
        )

    def advance(self, state: SkillState, action: jax.Array, params: TrackingParams
                ) -> tuple[SkillState, jax.Array]:
        """``step`` without the auto-reset: (the state the step reached, the reset's key)."""
        te, info = self.tracking, state.info
        action = jnp.clip(action, -te.cfg.action_clip, te.cfg.action_clip)
        key, k_push, k_obs, k_reset, k_z = jax.random.split(info.key, 5)
        data, ctrl, is_nan, next_push = te.advance(k_push, params, state.data, info.domain,
                                                   info.next_push, action)
        robot = read_robot(te.ids, data)
        foot_force, _ = contact_summary(te.ids, data)
        anchor = robot.body_pos[te.ids.anchor_index]
        up = gmath.rotate(jnp.array([0.0, 0.0, 1.0]), robot.body_quat[te.ids.anchor_index])
        causes = (anchor[2] < self.cfg.min_anchor_height,
                  up[2] < jnp.cos(self.cfg.max_tilt), is_nan)
        terminated = jnp.any(jnp.stack(causes))
        step = info.step + 1
        truncated = (step >= te.cfg.episode_steps) & ~terminated
        latent, redrawn = step_latents(LatentState(info.z[None], info.steps_left[None]), k_z,
                                       None, self.cfg.min_interval, self.cfg.max_interval)
        info = info.replace(key=key, step=step, next_push=next_push, last_action=action,
                            z=latent.z[0], steps_left=latent.steps_left[0])
        obs, history = self._observe(k_obs, params, info, robot, foot_force)
        frame = robot_skill_frame(robot, te.default_joint_pos)
        f32 = jnp.float32
        peak = jnp.max(foot_force) / self.body_weight
        constraints = te._constraints(params, data, ctrl, foot_force)
        metrics = {
            "termination/fall": causes[0].astype(f32), "termination/tilt": causes[1].astype(f32),
            "termination/nan": is_nan.astype(f32), "foot_force/max_bw": peak,
            "foot_force/violation": (constraints[0] > 0).astype(f32),
            "anchor_height": anchor[2], "episode/length": state.episode_length + 1.0,
        }
        stepped = SkillState(
            data=data, obs=obs, info=info.replace(history=history), frame=frame,
            step_frame=frame, hand_pos=self._hand(data), termination=terminated.astype(f32),
            truncation=truncated.astype(f32), done=(terminated | truncated).astype(f32),
            final_critic_obs=obs.critic, foot_force=foot_force, constraints=constraints,
            redrawn=redrawn[0].astype(f32), episode_length=state.episode_length + 1.0,
            metrics=metrics)
        return stepped, k_reset

    # --------------------------------------------------------------- helpers
    def _hand(self, data: mjx.Data) -> jax.Array:
        return jnp.asarray(data.site_xpos)[self.hand_site]

    def _observe(self, key: jax.Array, params: TrackingParams, info: SkillInfo,
                 robot: RobotKinematics, foot_force: jax.Array
                 ) -> tuple[Observation, jax.Array]:
        """Actor (noisy proprioception, its history) and critic observations of ``robot``."""
        te = self.tracking
        actor, history = actor_observation(self.actor_spec, te.cfg.history, key,
                                           params.task.obs_noise, robot, te.default_joint_pos,
                                           info.last_action, info.history)
        proprio = O.proprio_terms(robot, te.default_joint_pos, info.last_action)
        critic_parts = {**proprio, **O.robot_privileged_terms(
            robot, te.ids.anchor_index, foot_force, te.body_weight, info.domain)}
        return Observation(actor=actor, critic=self.critic_spec.concat(critic_parts)), history


def make_skill_env(tracking: TrackingEnv, default_qpos: jax.Array, hand_site: int,
                   cfg: SkillEnvConfig = SkillEnvConfig()) -> SkillEnv:
    """The skill env over ``tracking``'s robot; ``default_qpos`` (nq,) is the robot's default
    pose (its root height starts default-pose resets), ``hand_site`` the site the reach task
    reads (the right palm)."""
    ids, t_cfg = tracking.ids, tracking.cfg
    nbody = int(tracking.model.nbody)
    return SkillEnv(
        tracking=tracking, cfg=cfg,
        actor_spec=skill_actor_spec(t_cfg.history, tracking.num_joints),
        critic_spec=skill_critic_spec(tracking.num_joints, len(ids.tracked_body_ids), nbody),
        hand_site=int(hand_site), default_root_height=float(default_qpos[2]))


def build_skill_env(robot: str = "g1", motions: tuple[str, ...] = (),
                    motion_fps: float | None = None,
                    tracking_cfg: TrackingConfig | None = None,
                    cfg: SkillEnvConfig = SkillEnvConfig(), num_envs: int | None = None
                    ) -> SkillEnv:
    """The skill env of ``robot`` on ``motions`` (the built-in clips when empty)."""
    from ghost_jax.envs.tracking import make_tracking_env
    from ghost_jax.motion.library import DEFAULT_FPS, build_library, load_clips
    from ghost_jax.robots import load_robot

    spec = load_robot(robot)
    clips = load_clips(spec, motions, motion_fps)
    tracking = make_tracking_env(spec, build_library(clips, spec, DEFAULT_FPS),
                                 tracking_cfg or TrackingConfig(), num_envs=num_envs)
    return make_skill_env(tracking, jnp.asarray(spec.default_qpos), int(spec.palm_site_ids[1]),
                          cfg)
