"""The tracking environment's state pytrees: observations, per-env task state, one env's step.

Shapes are per env (``jax.vmap`` adds the batch axis): A / C actor / critic observation sizes
(``TrackingEnv.actor_spec`` / ``critic_spec``), J joints, P proprio frame size.
"""

from __future__ import annotations

import jax
from flax import struct

from ghost_jax.envs.physics import DomainSample, mjx


@struct.dataclass
class Observation:
    actor: jax.Array  # (A,) see TrackingEnv.actor_spec
    critic: jax.Array  # (C,) see TrackingEnv.critic_spec


@struct.dataclass
class TrackingInfo:
    """Per-env task state. time: reference time of the current state, s."""

    key: jax.Array
    clip: jax.Array  # () int32
    time: jax.Array  # () float32
    start_time: jax.Array  # () float32, reference time at reset, s
    step: jax.Array  # () int32, control steps since reset
    last_action: jax.Array  # (J,)
    history: jax.Array  # (H_buf, P) proprio frames, newest first (cfg.buffer_frames)
    domain: DomainSample
    next_push: jax.Array  # () s until the next push


@struct.dataclass
class EnvState:
    """One env after a step. ``done = termination | truncation`` (booleans as float32 0/1)."""

    data: mjx.Data
    obs: Observation
    reward: jax.Array
    termination: jax.Array
    truncation: jax.Array
    done: jax.Array
    final_critic_obs: jax.Array  # (C,) before auto-reset; equals obs.critic unless done
    info: TrackingInfo
    metrics: dict[str, jax.Array]
    episode_return: jax.Array  # running sum of the current episode
    episode_length: jax.Array
    step_clip: jax.Array  # () int32 clip of the step just taken (before any auto-reset)
    step_time: jax.Array  # () reference time of the step just taken, s
    constraints: jax.Array  # (3,) CaT constraints of the step, > 0 = violated (CONSTRAINT_NAMES)
