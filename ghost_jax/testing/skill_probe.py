"""A probe with ``SkillEnv``'s interface for the skill learner: a point in the plane.

The state is a point p (2,) that the action (a velocity, |a_k| ≤ 1) moves by ``0.1·a`` per
step; its skill frame is p itself, so a transition is (p, p′) (4,). Expert transitions walk a
ring of radius 1.5 counter-clockwise at the speed a unit action gives. The "foot force" is
``body_weight·(1 + |a|)``, so CaT's 1.5× body-weight constraint fires where |a| > 0.5.
Episodes time out after ``episode_steps``; a point that leaves the box |p_k| ≤ 3 terminates.
The latent is held and redrawn as in the skill env (``skills.latent``).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from ghost_jax.envs.config import TrackingParams
from ghost_jax.envs.obs_spec import ObsSpec, ObsTerm
from ghost_jax.envs.state import Observation
from ghost_jax.skills.latent import LatentState, init_latents, step_latents

STEP = 0.1
RING = 1.5


@dataclasses.dataclass(frozen=True)
class ProbeSkillConfig:
    latent_size: int = 3
    min_interval: int = 2
    max_interval: int = 5
    episode_steps: int = 12


@struct.dataclass
class ProbeLib:
    num_clips: int = struct.field(pytree_node=False, default=1)


@struct.dataclass
class ProbeSkillInfo:
    key: jax.Array
    z: jax.Array  # (d,)
    steps_left: jax.Array  # ()
    step: jax.Array  # () int32


@struct.dataclass
class ProbeSkillState:
    point: jax.Array  # (2,)
    obs: Observation
    info: ProbeSkillInfo
    frame: jax.Array  # (2,)
    step_frame: jax.Array  # (2,)
    termination: jax.Array
    truncation: jax.Array
    done: jax.Array
    final_critic_obs: jax.Array
    foot_force: jax.Array  # (2,)
    constraints: jax.Array  # (3,)
    redrawn: jax.Array
    metrics: dict[str, jax.Array]


@struct.dataclass
class SkillProbeEnv:
    lib: ProbeLib = ProbeLib()
    cfg: ProbeSkillConfig = struct.field(pytree_node=False, default=ProbeSkillConfig())
    body_weight: float = struct.field(pytree_node=False, default=100.0)
    control_dt: float = struct.field(pytree_node=False, default=0.02)

    @property
    def action_size(self) -> int:
        return 2

    @property
    def frame_size(self) -> int:
        return 2

    @property
    def actor_spec(self) -> ObsSpec:
        return ObsSpec((ObsTerm("point", 2),))

    @property
    def critic_spec(self) -> ObsSpec:
        return ObsSpec((ObsTerm("point", 2),))

    def expert_transitions(self, key: jax.Array, num: int) -> jax.Array:
        """(num, 4) ring transitions: (p, p + STEP·tangent)."""
        angle = jax.random.uniform(key, (num,), maxval=2 * jnp.pi)
        p = RING * jnp.stack([jnp.cos(angle), jnp.sin(angle)], axis=-1)
        tangent = jnp.stack([-jnp.sin(angle), jnp.cos(angle)], axis=-1)
        return jnp.concatenate([p, p + STEP * tangent], axis=-1)

    def reset(self, key: jax.Array, params: TrackingParams) -> ProbeSkillState:
        k_p, k_z, k_info = jax.random.split(key, 3)
        p = jax.random.uniform(k_p, (2,), minval=-1.0, maxval=1.0)
        lat = init_latents(k_z, 1, self.cfg.latent_size, self.cfg.min_interval,
                           self.cfg.max_interval)
        info = ProbeSkillInfo(k_info, lat.z[0], lat.steps_left[0], jnp.int32(0))
        zero = jnp.float32(0.0)
        return ProbeSkillState(p, Observation(p, p), info, p, p, zero, zero, zero, p,
                               jnp.zeros(2), jnp.zeros(3), jnp.float32(1.0),
                               {"foot_force/violation": zero, "episode/length": zero})

    def step(self, state: ProbeSkillState, action: jax.Array, params: TrackingParams
             ) -> ProbeSkillState:
        info = state.info
        key, k_z, k_reset = jax.random.split(info.key, 3)
        a = jnp.clip(action, -1.0, 1.0)
        p = state.point + STEP * a
        force = jnp.full((2,), self.body_weight * (1.0 + jnp.linalg.norm(a)))
        term = jnp.any(jnp.abs(p) > 3.0)
        step = info.step + 1
        trunc = (step >= self.cfg.episode_steps) & ~term
        done = term | trunc
        lat, redrawn = step_latents(LatentState(info.z[None], info.steps_left[None]), k_z,
                                    None, self.cfg.min_interval, self.cfg.max_interval)
        violation = force[0] / (1.5 * self.body_weight) - 1.0
        f32 = jnp.float32
        stepped = ProbeSkillState(
            p, Observation(p, p), ProbeSkillInfo(key, lat.z[0], lat.steps_left[0], step), p, p,
            term.astype(f32), trunc.astype(f32), done.astype(f32), p, force,
            jnp.stack([violation, -1.0, -1.0]), redrawn[0].astype(f32),
            {"foot_force/violation": (violation > 0).astype(f32),
             "episode/length": step.astype(f32)})
        fresh = self.reset(k_reset, params)
        keep = ("step_frame", "termination", "truncation", "done", "final_critic_obs",
                "foot_force", "constraints", "metrics")
        picked = jax.tree.map(lambda a, b: jnp.where(done, b, a), stepped, fresh)
        return picked.replace(**{k: getattr(stepped, k) for k in keep},
                              redrawn=jnp.maximum(stepped.redrawn, stepped.done))
