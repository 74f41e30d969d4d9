"""A probe environment with TrackingEnv's interface, where the right answer is known.

Every episode is one step long: the observation is a constant, the reward is
``1 - mean_j (a_j - target_j)²`` and the step terminates. A working PPO must drive the policy
mean to ``target`` and the value of the observation to the expected reward under the policy,
``1 - mean_j ((mean_j - target_j)² + σ_j²)`` (rejax-style probe, for the teacher's learner).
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


@struct.dataclass
class ProbeEnv:
    target: jax.Array  # (A,)
    lib: ProbeLibrary
    obs_size: int = struct.field(pytree_node=False, default=2)

    @staticmethod
    def create(target: jax.Array, obs_size: int = 2) -> ProbeEnv:
        return ProbeEnv(jnp.asarray(target, jnp.float32), ProbeLibrary(jnp.array([100])),
                        obs_size)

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

    def _state(self, reward: jax.Array, done: jax.Array) -> ProbeState:
        obs = jnp.ones(self.obs_size)
        zero = jnp.float32(0.0)
        return ProbeState(Observation(obs, obs), reward, done, zero, done, obs,
                          {"episode/return": reward, "episode/length": done},
                          jnp.int32(0), zero)

    def reset(self, key: jax.Array, params: TrackingParams) -> ProbeState:
        return self._state(jnp.float32(0.0), jnp.float32(0.0))

    def step(self, state: ProbeState, action: jax.Array, params: TrackingParams) -> ProbeState:
        reward = 1.0 - jnp.mean(jnp.square(action - self.target))
        return self._state(reward, jnp.float32(1.0))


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
