"""The G1 motion-tracking environment: pure ``reset`` / ``step`` over typed pytrees.

``TrackingEnv`` is itself a pytree (MJX model and motion library as leaves, configuration
static), so a compiled training program takes it as an argument instead of baking megabytes of
motion data into the executable. One env is one robot: ``jax.vmap`` over keys and states gives
thousands. ``step`` auto-resets finished episodes and keeps time-outs (``truncation``) apart
from failures (``termination``); ``final_critic_obs`` is the critic observation *before* the
reset, so a learner can bootstrap on time-outs.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from ghost_jax import math as gmath
from ghost_jax.envs import observations as O
from ghost_jax.envs.config import CONSTRAINT_NAMES, TrackingConfig, TrackingParams
from ghost_jax.envs.obs_spec import ObsSpec
from ghost_jax.envs.physics import (
    DomainSample,
    PhysicsIds,
    RobotKinematics,
    contact_summary,
    identity_domain,
    make_physics,
    mjx,
    physics_ids,
    physics_step,
    randomized_model,
    refresh_kinematics,
    robot_kinematics,
    sample_domain,
    tracking_model,
)
from ghost_jax.envs.rewards import (
    PENALTY_TERMS,
    TRACKING_TERMS,
    RelativeReference,
    penalty_terms,
    relative_reference,
    termination_causes,
    tracking_errors,
    tracking_reward_terms,
)
from ghost_jax.envs.state import EnvState, Observation, TrackingInfo
from ghost_jax.eval.metrics import STEP_METRICS, step_metrics
from ghost_jax.motion.library import (
    CLIP_END_TOL,
    MotionFrame,
    MotionLibrary,
    bin_edges,
    frame_at,
)
from ghost_jax.robots.spec import RobotSpec


@struct.dataclass
class TrackingEnv:
    """G1 tracking task. Build with ``make_tracking_env``; see module docstring."""

    model: mjx.Model
    base_data: mjx.Data
    lib: MotionLibrary
    default_joint_pos: jax.Array  # (J,) q0
    action_scale: jax.Array  # (J,) s in q* = q0 + s·a
    joint_range: jax.Array  # (J, 2)
    kp: jax.Array  # (J,) nominal PD gains and actuator torque limits (for CaT)
    kd: jax.Array
    torque_limit: jax.Array
    cfg: TrackingConfig = struct.field(pytree_node=False)
    ids: PhysicsIds = struct.field(pytree_node=False)
    actor_spec: ObsSpec = struct.field(pytree_node=False)
    critic_spec: ObsSpec = struct.field(pytree_node=False)
    substeps: int = struct.field(pytree_node=False)
    body_weight: float = struct.field(pytree_node=False)  # N

    @property
    def action_size(self) -> int:
        return int(self.default_joint_pos.shape[0])

    @property
    def num_joints(self) -> int:
        return self.action_size

    # ----------------------------------------------------------------- reset
    def sample_start(self, key: jax.Array, params: TrackingParams) -> tuple[jax.Array, jax.Array]:
        """(clip, time) from the start distribution in ``params`` (clip, then bin, then time)."""
        k_clip, k_bin, k_time = jax.random.split(key, 3)
        clip = jax.random.choice(k_clip, self.lib.num_clips, p=params.start_clip_probs)
        num_bins = params.start_bin_probs.shape[-1]
        b = jax.random.choice(k_bin, num_bins, p=params.start_bin_probs[clip])
        u = jax.random.uniform(k_time)
        # Bin b holds frames [⌈b·L/K⌉, ⌈(b+1)·L/K⌉) of a clip of L frames (bin_edges, the
        # sampler's; see start_bin); the last reachable start leaves one control step of motion.
        lo, hi = bin_edges(self.lib.clip_length[clip], num_bins)
        t = (lo[b] + u * (hi[b] - lo[b])) / self.lib.fps
        latest = jnp.maximum(self.lib.clip_duration(clip) - self.cfg.control_dt, 0.0)
        return clip.astype(jnp.int32), jnp.minimum(t, latest)

    def start_bin(self, clip: jax.Array, t: jax.Array, num_bins: int) -> jax.Array:
        """The start bin (of ``num_bins``) that holds the frame at reference time ``t`` of
        ``clip``: bin k holds frames [⌈k·L/K⌉, ⌈(k+1)·L/K⌉) (``bin_edges``, the sampler's), so a
        failure lands in a bin that holds frames, also in a clip of fewer than K frames."""
        length = self.lib.clip_length[clip]
        frame = jnp.clip(jnp.floor(t * self.lib.fps).astype(jnp.int32), 0, length - 1)
        return jnp.clip(frame * num_bins // length, 0, num_bins - 1)

    def reset(self, key: jax.Array, params: TrackingParams) -> EnvState:
        """A new episode from a sampled reference state (with reset noise and DR)."""
        k_start, k_rest = jax.random.split(key)
        clip, t = self.sample_start(k_start, params)
        return self.reset_at(k_rest, params, clip, t)

    def reset_at(
        self, key: jax.Array, params: TrackingParams, clip: jax.Array, t: jax.Array
    ) -> EnvState:
        """A new episode at reference ``clip``, time ``t`` seconds."""
        k_noise, k_domain, k_push, k_obs, k_info = jax.random.split(key, 5)
        ref = frame_at(self.lib, clip, t)
        data, domain, robot = self.start_data(k_noise, k_domain, params, ref)
        proprio = O.flatten_proprio(
            O.proprio_terms(robot, self.default_joint_pos, jnp.zeros(self.num_joints))
        )
        info = TrackingInfo(
            key=k_info,
            clip=clip,
            time=jnp.float32(t),
            start_time=jnp.float32(t),
            step=jnp.int32(0),
            last_action=jnp.zeros(self.num_joints),
            history=jnp.tile(proprio, (self.cfg.buffer_frames, 1)),
            domain=domain,
            next_push=self._push_interval(k_push, params),
        )
        rel = relative_reference(robot, ref, self.ids.anchor_index)
        obs, history = self._observe(k_obs, params, info, robot, rel, jnp.zeros(2))
        info = info.replace(history=history)
        zero = jnp.float32(0.0)
        return EnvState(
            data=data, obs=obs, reward=zero, termination=zero, truncation=zero, done=zero,
            final_critic_obs=obs.critic, info=info, metrics=self._zero_metrics(),
            episode_return=zero, episode_length=zero, step_clip=clip, step_time=info.time,
            constraints=jnp.zeros(len(CONSTRAINT_NAMES)),
        )

    def start_data(self, k_noise: jax.Array, k_domain: jax.Array, params: TrackingParams,
                   ref: MotionFrame) -> tuple[mjx.Data, DomainSample, RobotKinematics]:
        """The physics state of a reference state ``ref`` with reset noise, the episode's
        domain sample, and the robot read from it (reference state initialisation, shared with
        the skill env)."""
        p = params.task.reset
        kn = jax.random.split(k_noise, 6)

        def sym(k: jax.Array, half: jax.Array | float, shape: tuple) -> jax.Array:
            return jnp.asarray(half) * jax.random.uniform(k, shape, minval=-1.0, maxval=1.0)

        axis = gmath.normalize(jax.random.normal(kn[1], (3,)))
        angle = sym(kn[2], p.root_rot, ())
        dq = jnp.concatenate([jnp.cos(angle / 2)[None], jnp.sin(angle / 2) * axis])
        root_quat = gmath.normalize(gmath.quat_mul(dq, ref.root_quat))
        joint_pos = jnp.clip(
            ref.joint_pos + sym(kn[3], p.joint_pos, (self.num_joints,)),
            self.joint_range[:, 0], self.joint_range[:, 1],
        )
        qpos = jnp.concatenate([ref.root_pos + sym(kn[0], jnp.asarray(p.root_pos), (3,)),
                                root_quat, joint_pos])
        ang_local = gmath.inv_rotate(ref.root_ang_vel, root_quat)
        qvel = jnp.concatenate([
            ref.root_lin_vel + sym(kn[4], p.root_lin_vel, (3,)),
            ang_local + sym(kn[5], p.root_ang_vel, (3,)),
            ref.joint_vel,
        ])
        if self.cfg.domain_randomization:
            domain = sample_domain(k_domain, self.model, self.num_joints, params.task.randomization)
        else:
            domain = identity_domain(self.model, self.num_joints, self.ids.nominal_friction)
        model = self._model(domain)
        data = self.base_data.replace(qpos=qpos, qvel=qvel, ctrl=joint_pos)
        data = refresh_kinematics(model, data)
        return data, domain, robot_kinematics(self.ids, data)

    # ------------------------------------------------------------------ step
    def step(self, state: EnvState, action: jax.Array, params: TrackingParams) -> EnvState:
        """Apply ``action`` (J,) for one control period; auto-reset if the episode ended."""
        info = state.info
        action = jnp.clip(action, -self.cfg.action_clip, self.cfg.action_clip)
        key, k_push, k_obs, k_reset = jax.random.split(info.key, 4)
        data, ctrl, is_nan, next_push = self.advance(k_push, params, state.data, info.domain,
                                                     info.next_push, action)

        # from the step count, not a running float32 sum (that drifts, and a clip could end a
        # control step late): the MuJoCo runner's rule
        step = info.step + 1
        t = info.start_time + step.astype(jnp.float32) * self.cfg.control_dt
        info = info.replace(key=key, time=t, step=step, next_push=next_push)
        ref = frame_at(self.lib, info.clip, t)
        robot = robot_kinematics(self.ids, data)
        anchor = self.ids.anchor_index
        rel = relative_reference(robot, ref, anchor)
        errors = tracking_errors(robot, ref, rel, anchor)
        foot_force, undesired = contact_summary(self.ids, data)
        terms = tracking_reward_terms(errors, params.task.reward)
        terms.update(
            penalty_terms(action, info.last_action, robot.joint_pos, self.joint_range,
                          undesired, params.task.reward)
        )
        scale = self.cfg.control_dt if self.cfg.reward_dt_scale else 1.0
        reward = jnp.where(is_nan, 0.0, scale * sum(terms.values()))

        causes = (*termination_causes(robot, ref, self.ids, params.task.termination), is_nan)
        terminated = jnp.any(jnp.stack(causes))
        clip_over = t >= self.lib.clip_duration(info.clip) - CLIP_END_TOL
        truncated = ((info.step >= self.cfg.episode_steps) | clip_over) & ~terminated
        done = terminated | truncated

        info = info.replace(last_action=action)
        obs, history = self._observe(k_obs, params, info, robot, rel, foot_force)
        info = info.replace(history=history)
        metrics = {f"reward/{k}": v for k, v in terms.items()}
        metrics.update(step_metrics(robot, ref, anchor))
        metrics.update({n: c.astype(jnp.float32) for n, c in zip(TERMINATION_METRICS, causes,
                                                                 strict=True)})
        metrics["clip_finished"] = clip_over.astype(jnp.float32)
        f32 = jnp.float32
        stepped = EnvState(
            data=data, obs=obs, reward=reward, termination=terminated.astype(f32),
            truncation=truncated.astype(f32), done=done.astype(f32),
            final_critic_obs=obs.critic, info=info, metrics=metrics,
            episode_return=state.episode_return + reward,
            episode_length=state.episode_length + 1.0,
            step_clip=info.clip, step_time=t,
            constraints=self._constraints(params, data, ctrl, foot_force),
        )
        fresh = self.reset(k_reset, params)
        return self._auto_reset(stepped, fresh)

    def advance(self, k_push: jax.Array, params: TrackingParams, data: mjx.Data,
                domain: DomainSample, next_push: jax.Array, action: jax.Array
                ) -> tuple[mjx.Data, jax.Array, jax.Array, jax.Array]:
        """One control period of physics under the (clipped) ``action`` (J,): the push timer,
        the PD targets held for the substeps, refreshed kinematics and the NaN guard.

        Returns ``(data, ctrl (J,) PD targets, is_nan (), next_push ())``; a NaN state is zeroed
        (the caller's auto-reset replaces it). Shared with the skill env.
        """
        model = self._model(domain)
        data, next_push = self._maybe_push(k_push, params, data, next_push)
        ctrl = self.default_joint_pos + self.action_scale * action
        data = physics_step(model, data, ctrl, self.substeps)
        if self.cfg.refresh_kinematics:
            data = refresh_kinematics(model, data)
        is_nan = ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)))
        # a NaN env continues from zeros until this step's auto-reset replaces it (Data.where
        # leaves MJX-Warp's batch-wide contact pool alone)
        data = data.where(is_nan, jax.tree.map(jnp.zeros_like, data))
        return data, ctrl, is_nan, next_push

    # --------------------------------------------------------------- helpers
    def _auto_reset(self, stepped: EnvState, fresh: EnvState) -> EnvState:
        """Where done: continue from ``fresh`` but keep this step's outputs for the learner."""
        done = stepped.done > 0

        def pick(a: jax.Array, b: jax.Array) -> jax.Array:
            return jnp.where(done, b, a)

        return stepped.replace(
            data=stepped.data.where(done, fresh.data),
            obs=jax.tree.map(pick, stepped.obs, fresh.obs),
            info=jax.tree.map(pick, stepped.info, fresh.info),
            episode_return=jnp.where(done, 0.0, stepped.episode_return),
            episode_length=jnp.where(done, 0.0, stepped.episode_length),
            metrics={
                **stepped.metrics,
                "episode/return": stepped.episode_return,
                "episode/length": stepped.episode_length,
            },
        )

    def _constraints(self, params: TrackingParams, data: mjx.Data, ctrl: jax.Array,
                     foot_force: jax.Array) -> jax.Array:
        """CaT constraints (3,), each normalised so that > 0 is a violation.

        foot force / (factor·weight) - 1; max |q̇| / limit - 1; max demanded PD torque
        |kp (q* - q) - kd q̇| / (fraction·τmax) - 1, with q* the target as MuJoCo applies it
        (clamped to the actuator's control range, the joint range).
        """
        c = params.task.constraints
        q, qd = data.qpos[self.ids.qpos_adr], data.qvel[self.ids.dof_adr]
        target = jnp.clip(ctrl, self.joint_range[:, 0], self.joint_range[:, 1])
        torque = jnp.abs(self.kp * (target - q) - self.kd * qd) / (c.torque_fraction *
                                                                   self.torque_limit)
        return jnp.stack([
            jnp.max(foot_force) / (c.foot_force_factor * self.body_weight) - 1.0,
            jnp.max(jnp.abs(qd)) / c.joint_velocity_limit - 1.0,
            jnp.max(torque) - 1.0,
        ])

    def _model(self, domain: DomainSample) -> mjx.Model:
        if not self.cfg.domain_randomization:
            return self.model
        return randomized_model(self.model, self.ids, domain)

    def _push_interval(self, key: jax.Array, params: TrackingParams) -> jax.Array:
        lo, hi = params.task.randomization.push_interval
        return jax.random.uniform(key, (), minval=lo, maxval=hi)

    def _maybe_push(
        self, key: jax.Array, params: TrackingParams, data: mjx.Data, next_push: jax.Array
    ) -> tuple[mjx.Data, jax.Array]:
        """Kick the root velocity when the push timer runs out (only with DR on)."""
        if not self.cfg.domain_randomization:
            return data, next_push
        k_kick, k_next = jax.random.split(key)
        p = params.task.randomization
        half = jnp.concatenate([jnp.asarray(p.push_lin_vel), jnp.asarray(p.push_ang_vel)])
        kick = half * jax.random.uniform(k_kick, (6,), minval=-1.0, maxval=1.0)
        due = next_push <= 0.0
        qvel = data.qvel.at[:6].add(jnp.where(due, kick, 0.0))
        next_push = jnp.where(due, self._push_interval(k_next, params), next_push)
        return data.replace(qvel=qvel), next_push - self.cfg.control_dt

    def _observe(
        self, key: jax.Array, params: TrackingParams, info: TrackingInfo,
        robot: RobotKinematics, rel: RelativeReference, foot_force: jax.Array,
    ) -> tuple[Observation, jax.Array]:
        """Actor and critic observations of the state ``robot`` at ``info.time``.

        ``rel`` is the reference at that time carried to the robot anchor; ``foot_force`` (2,)
        the feet's normal forces (both already computed by the caller for the reward).
        """
        anchor = self.ids.anchor_index
        offsets = jnp.asarray(self.cfg.future_steps, jnp.float32) * self.cfg.control_dt
        future = frame_at(self.lib, info.clip, info.time + offsets)
        proprio = O.proprio_terms(robot, self.default_joint_pos, info.last_action)
        reference = O.reference_terms(robot, future, anchor, with_anchor_pos=True)
        noisy = O.add_noise(key, {**proprio, **reference}, params.task.obs_noise)
        history = O.push_history(info.history, O.flatten_proprio(noisy))
        actor_parts = dict(noisy)
        if self.cfg.history > 1:  # the actor's H of the buffer's H_buf frames
            actor_parts.update(O.history_terms(history[: self.cfg.history], self.num_joints))
        critic_parts = {**proprio, **reference}
        critic_parts.update(
            O.privileged_terms(robot, rel, anchor, foot_force, self.body_weight, info.domain)
        )
        actor = self.actor_spec.concat(actor_parts)
        critic = self.critic_spec.concat(critic_parts)
        return Observation(actor=actor, critic=critic), history

    def _zero_metrics(self) -> dict[str, jax.Array]:
        """Every per-step metric at 0 (a reset state has the same pytree as a stepped one)."""
        names = [f"reward/{n}" for n in (*TRACKING_TERMS, *PENALTY_TERMS)]
        names += [*STEP_METRICS, *TERMINATION_METRICS, "clip_finished"]
        names += ["episode/return", "episode/length"]
        return {n: jnp.float32(0.0) for n in names}


TERMINATION_METRICS = (
    "termination/anchor_height",
    "termination/anchor_orientation",
    "termination/end_effector_height",
    "termination/body_position",
    "termination/nan",
)


def make_tracking_env(
    spec: RobotSpec, lib: MotionLibrary, cfg: TrackingConfig = TrackingConfig(),
    num_envs: int | None = None,
) -> TrackingEnv:
    """Build the env for ``spec``'s robot tracking the clips of ``lib``.

    ``num_envs``: the batch the env will be vmapped over (all vmap axes together). MJX-Warp
    (``cfg.physics_impl="warp"``) needs it, to size its batch-wide contact pool; MJX-JAX
    ignores it.
    """
    mj_model = tracking_model(spec)
    substeps = round(cfg.control_dt / mj_model.opt.timestep)
    if not np.isclose(substeps * mj_model.opt.timestep, cfg.control_dt):
        raise ValueError(
            f"control_dt {cfg.control_dt} is not a multiple of the timestep {mj_model.opt.timestep}"
        )
    model, base_data = make_physics(mj_model, cfg.physics_impl, num_envs,
                                    cfg.warp_contact_slack)
    ids = physics_ids(spec, mj_model)
    nbody = mj_model.nbody
    return TrackingEnv(
        model=model,
        base_data=base_data,
        lib=lib,
        default_joint_pos=jnp.asarray(spec.default_joint_pos, jnp.float32),
        action_scale=jnp.asarray(spec.action_scale, jnp.float32),
        joint_range=jnp.asarray(spec.joint_range, jnp.float32),
        kp=jnp.asarray(spec.kp, jnp.float32),
        kd=jnp.asarray(spec.kd, jnp.float32),
        torque_limit=jnp.asarray(spec.torque_limit, jnp.float32),
        cfg=cfg,
        ids=ids,
        actor_spec=O.actor_spec(cfg, spec.num_joints),
        critic_spec=O.critic_spec(cfg, spec.num_joints, len(spec.tracked_bodies), nbody),
        substeps=substeps,
        body_weight=float(spec.total_mass * 9.81),
    )


__all__ = ["EnvState", "Observation", "TrackingEnv", "TrackingInfo", "make_tracking_env"]
