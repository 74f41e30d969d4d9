"""A probe environment with TrackingEnv's interface, where the right answer is known.

Every episode is one step long: the observation is a constant, the reward is
``1 - mean_j (a_j - target_j)²`` and the step terminates. A working PPO must drive the policy
mean to ``target`` and the value of the observation to the expected reward under the policy,
``1 - mean_j ((mean_j - target_j)² + σ_j²)`` (rejax-style probe, for the teacher's learner).

Options for the CaT path: ``constraint_limit`` gives the state CaT's three constraint columns,
``max_j |a_j| / limit − 1`` (> 0: violated) and two that never fire; ``continuing`` makes
episodes never end, so a soft done is the only cut in GAE's bootstrap.

``StudentProbeEnv`` is the student's probe: DAgger's interface (a motion-latent table, a
proprio history buffer) with fresh random observations every step, so a teacher that is a
known function of them is what a working distillation must reach.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
from flax import struct

from ghost_jax.envs.config import TrackingParams
from ghost_jax.envs.obs_spec import ObsSpec, ObsTerm
from ghost_jax.envs.state import Observation

if TYPE_CHECKING:
    from ghost_jax.teacher.train import TeacherConfig


@struct.dataclass
class ProbeLibrary:
    """Stands in for MotionLibrary: one 'clip' of ``length`` frames."""

    clip_length: jax.Array  # (1,)
    num_clips: int = struct.field(pytree_node=False, default=1)
    fps: float = struct.field(pytree_node=False, default=50.0)


@struct.dataclass
class ProbeState:
    obs: Observation
    reward: jax.Array
    termination: jax.Array
    truncation: jax.Array
    done: jax.Array
    final_critic_obs: jax.Array
    metrics: dict
    step_clip: jax.Array
    step_time: jax.Array
    constraints: jax.Array  # (3,) CaT columns, > 0 violated


@struct.dataclass
class ProbeEnv:
    target: jax.Array  # (A,)
    lib: ProbeLibrary
    obs_size: int = struct.field(pytree_node=False, default=2)
    constraint_limit: float = struct.field(pytree_node=False, default=float("inf"))
    continuing: bool = struct.field(pytree_node=False, default=False)

    @staticmethod
    def create(target: jax.Array, obs_size: int = 2, constraint_limit: float = float("inf"),
               continuing: bool = False) -> ProbeEnv:
        return ProbeEnv(jnp.asarray(target, jnp.float32), ProbeLibrary(jnp.array([100])),
                        obs_size, constraint_limit, continuing)

    @property
    def action_size(self) -> int:
        return int(self.target.shape[0])

    @property
    def actor_spec(self) -> ObsSpec:
        return ObsSpec((ObsTerm("constant", self.obs_size),))

    @property
    def critic_spec(self) -> ObsSpec:
        return self.actor_spec

    def start_bin(self, clip: jax.Array, t: jax.Array, num_bins: int) -> jax.Array:
        return jnp.zeros_like(clip)

    def _state(self, reward: jax.Array, done: jax.Array,
               constraints: jax.Array | None = None) -> ProbeState:
        obs = jnp.ones(self.obs_size)
        zero = jnp.float32(0.0)
        if constraints is None:
            constraints = jnp.full(3, -1.0)
        return ProbeState(Observation(obs, obs), reward, done, zero, done, obs,
                          {"episode/return": reward, "episode/length": done},
                          jnp.int32(0), zero, constraints)

    def reset(self, key: jax.Array, params: TrackingParams) -> ProbeState:
        return self._state(jnp.float32(0.0), jnp.float32(0.0))

    def constraint_values(self, action: jax.Array) -> jax.Array:
        """(..., A) -> (..., 3): ``max_j |a_j| / constraint_limit − 1``, then −1, −1."""
        first = jnp.max(jnp.abs(action), axis=-1) / self.constraint_limit - 1.0
        never = jnp.full_like(first, -1.0)
        return jnp.stack([first, never, never], axis=-1)

    def step(self, state: ProbeState, action: jax.Array, params: TrackingParams) -> ProbeState:
        reward = 1.0 - jnp.mean(jnp.square(action - self.target))
        done = jnp.float32(0.0 if self.continuing else 1.0)
        return self._state(reward, done, self.constraint_values(action))


@struct.dataclass
class StudentProbeLibrary:
    """One 'clip' of ``L`` frames, each with a motion latent (``latents``, built by the test)."""

    clip_length: jax.Array  # (1,) L
    clip_start: jax.Array  # (1,) 0
    num_clips: int = struct.field(pytree_node=False, default=1)
    fps: float = struct.field(pytree_node=False, default=50.0)


@struct.dataclass
class StudentProbeInfo:
    key: jax.Array
    clip: jax.Array  # () int32, always 0
    time: jax.Array  # () s: frame / fps, the frame whose latent the student reads
    history: jax.Array  # (H, P) proprio frames, newest first


@struct.dataclass
class StudentProbeState:
    obs: Observation
    reward: jax.Array
    termination: jax.Array
    done: jax.Array
    info: StudentProbeInfo


@struct.dataclass
class StudentProbeEnv:
    """DAgger's env interface with i.i.d. observations: every reset and step draws a frame
    ``f`` of the clip and a proprio history ``h`` (H, P) uniform in [-1, 1]; the teacher's
    actor observation is ``[h.flat, latents[f]]`` (H·P + D). Actions change nothing, so a
    student that sees the latent of ``f`` and ``h`` can match a teacher that is any function
    of them exactly.
    """

    latents: jax.Array  # (L, D) the latent of each frame
    lib: StudentProbeLibrary
    history_frames: int = struct.field(pytree_node=False, default=2)
    proprio_size: int = struct.field(pytree_node=False, default=3)
    action_size: int = struct.field(pytree_node=False, default=2)

    @staticmethod
    def create(latents: jax.Array, history_frames: int = 2, proprio_size: int = 3,
               action_size: int = 2) -> StudentProbeEnv:
        latents = jnp.asarray(latents, jnp.float32)
        lib = StudentProbeLibrary(jnp.array([latents.shape[0]]), jnp.array([0]))
        return StudentProbeEnv(latents, lib, history_frames, proprio_size, action_size)

    @property
    def actor_size(self) -> int:
        return self.history_frames * self.proprio_size + self.latents.shape[1]

    def _draw(self, key: jax.Array) -> StudentProbeState:
        key, k_frame, k_hist = jax.random.split(key, 3)
        frame = jax.random.randint(k_frame, (), 0, self.latents.shape[0])
        history = jax.random.uniform(k_hist, (self.history_frames, self.proprio_size),
                                     minval=-1.0, maxval=1.0)
        actor = jnp.concatenate([history.reshape(-1), self.latents[frame]])
        zero = jnp.float32(0.0)
        info = StudentProbeInfo(key, jnp.int32(0), frame / self.lib.fps, history)
        return StudentProbeState(Observation(actor, actor), zero, zero, zero, info)

    def reset(self, key: jax.Array, params: TrackingParams) -> StudentProbeState:
        return self._draw(key)

    def step(self, state: StudentProbeState, action: jax.Array,
             params: TrackingParams) -> StudentProbeState:
        return self._draw(state.info.key)


def probe_teacher_config(**changes: Any) -> TeacherConfig:
    """A teacher small enough to compile in seconds on the probe env: 16 envs × 4 steps,
    2 epochs × 2 minibatches, 3 iterations per update, 8-wide MLPs; ``changes`` replace
    fields."""
    from ghost_jax.nets.actor_critic import NetworkConfig
    from ghost_jax.teacher.train import TeacherConfig

    cfg = TeacherConfig(num_envs=16, rollout_steps=4, num_epochs=2, num_minibatches=2,
                        iterations_per_update=3, num_bins=1, normalize_obs=False,
                        network=NetworkConfig(kind="mlp", actor_hidden=(8,), critic_hidden=(8,)))
    return dataclasses.replace(cfg, **changes)
