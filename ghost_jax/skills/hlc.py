"""The high-level controller's env: a task solved by steering a frozen skill policy at 10 Hz.

Each high-level step the controller's action a (d,) becomes the latent z = a/‖a‖ that the
frozen skill policy (its mean action) plays for ``llc_steps`` control steps (50 Hz / 10 Hz = 5).
``HlcEnv`` has the tracking env's interface (``reset`` / ``step`` over ``TrackingParams``,
``actor_spec`` / ``critic_spec``, ``lib``, ``start_bin``, ``constraints``), so the teacher's PPO
(``teacher.train.make_train``) trains it unchanged. Two tasks (``HlcConfig.task``):

* ``"reach"`` (LaCoLoco): bring the right palm to a 3-D target, reward
  ``exp(−‖p_hand − p*‖ / 0.1)`` (the non-squared distance). Targets are drawn at reset in the
  robot's start heading frame from a box that grows with a per-env curriculum level ℓ ∈ [0, 1]:
  ``box(ℓ) = easy + ℓ·(full − easy)``; an episode that ends with the palm within
  ``curriculum_tolerance`` (6 cm) of its target raises that env's level by
  ``curriculum_step``. The full box is LaCoLoco's (x ∈ [−1.7, 2] from a start at x = −2, so
  0.3 .. 4 m ahead; y ∈ [−1, 1]) with the heights scaled to the G1 (H1: z ∈ [1.0, 1.4] m).
* ``"heading"``: walk along a world heading at a commanded speed, reward
  ``0.7·exp(−(v* − v·d)²/0.25) + 0.3·exp(−‖v − (v·d)d‖²/0.25)``.

Observation (actor): the skill env's proprioception plus the task's command in the root's
heading frame (reach: target − root (3); heading: the direction (2) and the speed (1)); the
critic adds the skill env's privileged terms.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from brax.training.acme import running_statistics
from flax import struct

from ghost_jax import math as gmath
from ghost_jax.envs.config import TrackingParams
from ghost_jax.envs.obs_spec import ObsSpec, ObsTerm
from ghost_jax.envs.state import Observation
from ghost_jax.nets.actor_critic import ActorCritic
from ghost_jax.skills.encoder import normalize
from ghost_jax.skills.env import SkillEnv, SkillState
from ghost_jax.skills.policy import with_latent

TASKS = ("reach", "heading")
Box = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]


class HlcConfigError(ValueError):
    """A high-level controller config has a bad value."""


@dataclasses.dataclass(frozen=True)
class HlcConfig:
    """Static settings of the high-level task (see the module docstring)."""

    task: str = "reach"
    llc_steps: int = 5
    reach_scale: float = 0.1  # m, reward exp(−d / scale)
    full_box: Box = ((0.3, 4.0), (-1.0, 1.0), (0.7, 1.1))
    easy_box: Box = ((0.25, 0.45), (-0.4, -0.1), (0.8, 0.95))
    curriculum_tolerance: float = 0.06  # m
    curriculum_step: float = 0.05
    max_speed: float = 1.0  # m/s, heading task

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise HlcConfigError(f"task must be one of {TASKS}, got {self.task!r}")
        if self.llc_steps < 1 or self.reach_scale <= 0:
            raise HlcConfigError(f"need llc_steps >= 1 and reach_scale > 0, got "
                                 f"{self.llc_steps}, {self.reach_scale}")

    @property
    def command_size(self) -> int:
        return 3


@struct.dataclass
class HlcInfo:
    key: jax.Array
    target: jax.Array  # (3,) world palm target (reach)
    command: jax.Array  # (3,) heading task: world direction (2), speed (1)
    level: jax.Array  # () curriculum level in [0, 1]


@struct.dataclass
class HlcState:
    skill: SkillState
    info: HlcInfo
    obs: Observation
    reward: jax.Array
    termination: jax.Array
    truncation: jax.Array
    done: jax.Array
    final_critic_obs: jax.Array
    step_clip: jax.Array
    step_time: jax.Array
    constraints: jax.Array  # (3,) max over the low-level steps
    metrics: dict[str, jax.Array]


def box_at(level: jax.Array, easy: Box, full: Box) -> tuple[jax.Array, jax.Array]:
    """(lo (3,), hi (3,)) of the target box at curriculum level ``level``."""
    e, f = jnp.asarray(easy, jnp.float32), jnp.asarray(full, jnp.float32)
    box = e + jnp.clip(level, 0.0, 1.0) * (f - e)
    return box[:, 0], box[:, 1]


def heading_frame(quat: jax.Array) -> jax.Array:
    """The yaw part of a root quaternion (4,)."""
    return gmath.yaw_quat(quat)


def reach_target(key: jax.Array, root_pos: jax.Array, root_quat: jax.Array, level: jax.Array,
                 cfg: HlcConfig) -> jax.Array:
    """(3,) a world target: an offset from the box at ``level`` in the root's heading frame
    (x, y) at an absolute height z."""
    lo, hi = box_at(level, cfg.easy_box, cfg.full_box)
    offset = jax.random.uniform(key, (3,), minval=lo, maxval=hi)
    planar = gmath.rotate(offset.at[2].set(0.0), heading_frame(root_quat))
    return jnp.concatenate([root_pos[:2] + planar[:2], offset[2:]])


def reach_reward(hand: jax.Array, target: jax.Array, scale: float) -> tuple[jax.Array, jax.Array]:
    """(reward, distance m): ``exp(−‖hand − target‖ / scale)``."""
    dist = jnp.linalg.norm(hand - target)
    return jnp.exp(-dist / scale), dist


def heading_reward(lin_vel: jax.Array, command: jax.Array) -> jax.Array:
    """The heading task's reward from the world root velocity (3,) and command (3,)."""
    v, d, speed = lin_vel[:2], command[:2], command[2]
    along = jnp.dot(v, d)
    across = v - along * d
    return (0.7 * jnp.exp(-jnp.square(speed - along) / 0.25)
            + 0.3 * jnp.exp(-jnp.sum(jnp.square(across)) / 0.25))


def task_obs(task: str, root_pos: jax.Array, root_quat: jax.Array, target: jax.Array,
             command: jax.Array) -> jax.Array:
    """(3,) the command in the root's heading frame."""
    yaw = heading_frame(root_quat)
    if task == "reach":
        return gmath.inv_rotate(target - root_pos, yaw)
    direction = gmath.inv_rotate(jnp.concatenate([command[:2], jnp.zeros(1)]), yaw)[:2]
    return jnp.concatenate([direction, command[2:]])


@struct.dataclass
class HlcEnv:
    """The high-level task over ``skill`` steered through a frozen skill policy."""

    skill: SkillEnv
    llc_params: Any
    llc_norm: running_statistics.RunningStatisticsState
    llc_network: ActorCritic = struct.field(pytree_node=False)
    llc_normalize: bool = struct.field(pytree_node=False)
    cfg: HlcConfig = struct.field(pytree_node=False)
    actor_spec: ObsSpec = struct.field(pytree_node=False)
    critic_spec: ObsSpec = struct.field(pytree_node=False)

    @property
    def action_size(self) -> int:
        return self.skill.cfg.latent_size

    @property
    def lib(self):
        return self.skill.lib

    def start_bin(self, clip: jax.Array, t: jax.Array, num_bins: int) -> jax.Array:
        return self.skill.tracking.start_bin(clip, t, num_bins)

    def llc_action(self, obs: jax.Array, z: jax.Array) -> jax.Array:
        """The frozen skill policy's mean action for one env's raw obs (O,) and z (d,)."""
        if self.llc_normalize:
            obs = running_statistics.normalize(obs, self.llc_norm)
        mean, _ = self.llc_network.actor_apply(self.llc_params, with_latent(obs, z)[None])
        return mean[0]

    def reset(self, key: jax.Array, params: TrackingParams, level: jax.Array | None = None
              ) -> HlcState:
        k_skill, k_target, k_dir, k_speed, k_info = jax.random.split(key, 5)
        skill = self.skill.reset(k_skill, params)
        level = jnp.float32(0.0) if level is None else level
        root_pos, root_quat = skill.data.qpos[:3], skill.data.qpos[3:7]
        angle = jax.random.uniform(k_dir, (), minval=-jnp.pi, maxval=jnp.pi)
        speed = jax.random.uniform(k_speed, (), maxval=self.cfg.max_speed)
        info = HlcInfo(k_info, reach_target(k_target, root_pos, root_quat, level, self.cfg),
                       jnp.stack([jnp.cos(angle), jnp.sin(angle), speed]), level)
        obs = self._observe(skill, info)
        zero = jnp.float32(0.0)
        names = ("reach/error_cm", "reach/level", "episode/reach_error_cm",
                 "episode/reach_success", "heading/reward", "foot_force/violation",
                 "foot_force/max_bw", "episode/length")
        return HlcState(skill, info, obs, zero, zero, zero, zero, obs.critic, skill.info.clip,
                        skill.info.start_time, jnp.zeros(3), {n: zero for n in names})

    def step(self, state: HlcState, action: jax.Array, params: TrackingParams) -> HlcState:
        """Play z = a/‖a‖ for ``llc_steps`` control steps (frozen once the episode ends)."""
        z = normalize(action)

        def low_level(carry: tuple[SkillState, jax.Array], _: None):
            s, ended = carry
            s_in = s.replace(info=s.info.replace(z=z))
            nxt, _ = self.skill.advance(s_in, self.llc_action(s_in.obs.actor, z), params)
            nxt = jax.tree.map(lambda a, b: jnp.where(ended, a, b), s, nxt)
            return (nxt, ended | (nxt.done > 0)), (nxt.constraints, nxt.metrics)

        (skill, _), (constraints, llc_metrics) = jax.lax.scan(
            low_level, (state.skill, jnp.asarray(False)), None, length=self.cfg.llc_steps)
        info = state.info
        reach, dist = reach_reward(skill.hand_pos, info.target, self.cfg.reach_scale)
        heading = heading_reward(skill.data.qvel[:3], info.command)
        reward = reach if self.cfg.task == "reach" else heading
        done = skill.done > 0
        success = done & (skill.termination == 0) & (dist < self.cfg.curriculum_tolerance)
        level = jnp.clip(info.level + jnp.where(success, self.cfg.curriculum_step, 0.0), 0, 1)
        obs = self._observe(skill, info)
        f32 = jnp.float32
        metrics = {
            "reach/error_cm": 100.0 * dist, "reach/level": info.level,
            "episode/reach_error_cm": 100.0 * dist, "episode/reach_success": success.astype(f32),
            "heading/reward": heading,
            "foot_force/violation": jnp.mean(llc_metrics["foot_force/violation"]),
            "foot_force/max_bw": jnp.max(llc_metrics["foot_force/max_bw"]),
            "episode/length": skill.episode_length,
        }
        stepped = HlcState(skill, info, obs, reward, skill.termination, skill.truncation,
                           skill.done, obs.critic, skill.info.clip, skill.info.start_time,
                           jnp.max(constraints, axis=0), metrics)
        key, k_reset = jax.random.split(info.key)
        stepped = stepped.replace(info=info.replace(key=key))
        fresh = self.reset(k_reset, params, level)
        picked = jax.tree.map(lambda a, b: jnp.where(done, b, a), stepped, fresh)
        return stepped.replace(skill=self._skill_where(done, skill, fresh.skill),
                               info=picked.info, obs=picked.obs)

    def _skill_where(self, done: jax.Array, a: SkillState, b: SkillState) -> SkillState:
        """``b`` where ``done`` else ``a`` (the physics data through ``Data.where``)."""
        rest = jax.tree.map(lambda x, y: jnp.where(done, y, x), a.replace(data=None),
                            b.replace(data=None))
        return rest.replace(data=a.data.where(done, b.data))

    def _observe(self, skill: SkillState, info: HlcInfo) -> Observation:
        command = task_obs(self.cfg.task, skill.data.qpos[:3], skill.data.qpos[3:7],
                           info.target, info.command)
        return Observation(actor=jnp.concatenate([skill.obs.actor, command]),
                           critic=jnp.concatenate([skill.obs.critic, command]))


def make_hlc_env(skill: SkillEnv, network: ActorCritic, params: Any,
                 actor_norm: running_statistics.RunningStatisticsState, normalize_obs: bool,
                 cfg: HlcConfig = HlcConfig()) -> HlcEnv:
    """The high-level env over ``skill`` and a trained skill policy (``network``, its
    ``params`` and actor normaliser)."""
    command = ObsTerm("command", cfg.command_size)
    actor = ObsSpec((*skill.actor_spec.terms, command), skill.actor_spec.history,
                    skill.actor_spec.history_terms)
    critic = ObsSpec((*skill.critic_spec.terms, command))
    return HlcEnv(skill, params, actor_norm, network, normalize_obs, cfg, actor, critic)
