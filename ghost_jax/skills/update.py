"""The skill reward (discriminator + encoder, each through CaT) and their update step.

Per transition x = (s, s′) (N, X) with latent z (N, d) and CaT termination probability δ (N,)
(LaCoLoco: one hard constraint, every foot's contact force ≤ 1.5× body weight, with
p_max = 0.1·min(env_steps/30 000, 1)):

    r = w_D·cat(r_D, δ) + w_E·cat(r_E, δ),   cat(r, δ) = r·(1 − δ) for r > 0 (else r)

(``ghost_jax.teacher.cat.cat_reward``; LaCoLoco's r_D and r_E are both ≥ 0, so both are scaled
by 1 − δ). ``SkillLearner.update`` takes one optax step of the discriminator (expert vs. agent, the
agent half mixed with as many replayed agent samples) and one of the encoder (on the agent
transitions and their latents). ``SkillLearner.store`` puts a rollout's agent transitions into
the replay buffer: call it once per rollout, after that rollout's mini-epochs (ASE's
``_store_replay_amp_obs``), not per minibatch, or each sample is stored once per minibatch.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import chex
import jax
import jax.numpy as jnp
import optax
from flax import struct

from ghost_jax.skills.disc_common import Discriminator, Metrics, Params
from ghost_jax.skills.encoder import VmfEncoder
from ghost_jax.skills.replay import ReplayBuffer, init_replay, replay_insert, replay_sample
from ghost_jax.teacher.cat import (
    CaTState,
    cat_reward,
    cat_update,
    foot_force_violation,
    p_max_schedule,
)


class SkillUpdateConfigError(ValueError):
    """A skill reward / update config has a bad value."""


@dataclasses.dataclass(frozen=True)
class SkillRewardConfig:
    """Weights of the two rewards and LaCoLoco's foot-force constraint.

    Attributes:
      disc_weight, enc_weight: w_D, w_E (0.5 each in ASE / LaCoLoco).
      force_factor: allowed multiple of the body weight per foot.
      p_final, p_ramp_steps: p_max = p_final·min(env_steps / p_ramp_steps, 1).
      cat_tau: Polyak factor of CaT's running max (logged only: the constraint is hard).
    """

    disc_weight: float = 0.5
    enc_weight: float = 0.5
    force_factor: float = 1.5
    p_final: float = 0.1
    p_ramp_steps: float = 30_000.0
    cat_tau: float = 0.95

    def __post_init__(self) -> None:
        if self.force_factor <= 0 or self.p_ramp_steps <= 0 or not 0 <= self.p_final <= 1:
            raise SkillUpdateConfigError(
                f"need force_factor > 0, p_ramp_steps > 0, 0 <= p_final <= 1; got "
                f"{self.force_factor}, {self.p_ramp_steps}, {self.p_final}")


def foot_force_termination(state: CaTState, forces: jax.Array, body_weight: float,
                           env_steps: jax.Array | float, cfg: SkillRewardConfig
                           ) -> tuple[CaTState, jax.Array]:
    """CaT's δ (N,) for the hard foot-force constraint; ``forces`` (N, F) or (N, F, 3), N.

    ``env_steps`` counts per-env steps so far (the p_max ramp); ``state`` has F columns.
    """
    violations = foot_force_violation(forces, body_weight, cfg.force_factor)
    p_max = p_max_schedule(env_steps, cfg.p_final, cfg.p_ramp_steps)
    return cat_update(state, violations, p_max, cfg.cat_tau, hard=True)


def skill_reward(disc: Discriminator, disc_params: Params, encoder: VmfEncoder,
                 enc_params: Params, x: jax.Array, z: jax.Array, delta: jax.Array,
                 key: jax.Array, cfg: SkillRewardConfig) -> tuple[jax.Array, Metrics]:
    """The policy reward (N,) and its parts for transitions x (N, X), latents z (N, d), δ (N,)."""
    chex.assert_rank([x, z, delta], [2, 2, 1])
    chex.assert_equal_shape_prefix([x, z, delta], 1)
    r_disc = cat_reward(disc.reward(disc_params, x, key), delta)
    r_enc = cat_reward(encoder.reward(enc_params, x, z), delta)
    total = cfg.disc_weight * r_disc + cfg.enc_weight * r_enc
    chex.assert_shape(total, delta.shape)
    return total, {"reward_disc": r_disc, "reward_enc": r_enc, "cat_delta": delta}


@dataclasses.dataclass(frozen=True)
class SkillUpdateConfig:
    """Optimisers and replay of the discriminator / encoder update.

    Attributes:
      disc_lr, enc_lr: Adam learning rates (DRAIL 1e-4 to 2e-4).
      max_grad_norm: global-norm clip of each gradient.
      use_replay: mix replayed agent samples into the discriminator's agent half.
      replay_capacity, replay_keep_prob: the ring buffer (ASE: 200 000, 0.01).
    """

    disc_lr: float = 1e-4
    enc_lr: float = 1e-4
    max_grad_norm: float = 1.0
    use_replay: bool = True
    replay_capacity: int = 200_000
    replay_keep_prob: float = 0.01

    def __post_init__(self) -> None:
        if min(self.disc_lr, self.enc_lr, self.max_grad_norm) <= 0:
            raise SkillUpdateConfigError("learning rates and max_grad_norm must be > 0")
        if self.replay_capacity < 1 or not 0 <= self.replay_keep_prob <= 1:
            raise SkillUpdateConfigError(
                f"need replay_capacity >= 1 and 0 <= keep_prob <= 1, got "
                f"{self.replay_capacity}, {self.replay_keep_prob}")


@struct.dataclass
class SkillLearnerState:
    """Discriminator and encoder parameters, optimiser states and the agent replay."""

    disc_params: Params
    disc_opt_state: optax.OptState
    enc_params: Params
    enc_opt_state: optax.OptState
    replay: ReplayBuffer
    step: jax.Array  # () int32


@dataclasses.dataclass(frozen=True, eq=False)
class SkillLearner:
    """Pure, jittable functions of the learner (hashable by identity).

    Attributes:
      init: ``key -> state``.
      update: ``(state, expert (B_e, X), agent (B, X), z (B, d), key) -> (state, metrics)``.
      store: ``(state, agent (N, X), key) -> state``, the rollout into the replay buffer
        (a no-op without replay).
    """

    init: Callable[[jax.Array], SkillLearnerState]
    update: Callable[[SkillLearnerState, jax.Array, jax.Array, jax.Array, jax.Array],
                     tuple[SkillLearnerState, Metrics]]
    store: Callable[[SkillLearnerState, jax.Array, jax.Array], SkillLearnerState]


def make_skill_learner(disc: Discriminator, encoder: VmfEncoder, cfg: SkillUpdateConfig
                       ) -> SkillLearner:
    """The discriminator + encoder learner (their inputs must have the same width X)."""
    if disc.input_size != encoder.input_size:
        raise SkillUpdateConfigError(
            f"discriminator and encoder inputs differ: {disc.input_size} vs "
            f"{encoder.input_size}")
    width = disc.input_size
    disc_opt = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.disc_lr))
    enc_opt = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.enc_lr))

    def init(key: jax.Array) -> SkillLearnerState:
        key_disc, key_enc = jax.random.split(key)
        disc_params, enc_params = disc.init(key_disc), encoder.init(key_enc)
        capacity = cfg.replay_capacity if cfg.use_replay else 1
        return SkillLearnerState(disc_params, disc_opt.init(disc_params), enc_params,
                                 enc_opt.init(enc_params), init_replay(capacity, width),
                                 jnp.zeros((), jnp.int32))

    def update(state: SkillLearnerState, expert: jax.Array, agent: jax.Array, z: jax.Array,
               key: jax.Array) -> tuple[SkillLearnerState, Metrics]:
        chex.assert_rank([expert, agent, z], 2)
        chex.assert_axis_dimension(expert, 1, width)
        chex.assert_axis_dimension(agent, 1, width)
        chex.assert_axis_dimension(z, 1, encoder.config.latent_size)
        chex.assert_equal_shape_prefix([agent, z], 1)
        key_replay, key_disc = jax.random.split(key)
        agent_half = agent
        if cfg.use_replay:
            replayed = replay_sample(state.replay, key_replay, agent.shape[0], agent)
            agent_half = jnp.concatenate([agent, replayed], axis=0)
        (_, disc_metrics), disc_grad = jax.value_and_grad(disc.loss, has_aux=True)(
            state.disc_params, expert, agent_half, key_disc)
        disc_updates, disc_opt_state = disc_opt.update(disc_grad, state.disc_opt_state,
                                                       state.disc_params)
        (_, enc_metrics), enc_grad = jax.value_and_grad(encoder.loss, has_aux=True)(
            state.enc_params, agent, z)
        enc_updates, enc_opt_state = enc_opt.update(enc_grad, state.enc_opt_state,
                                                    state.enc_params)
        new_state = SkillLearnerState(
            optax.apply_updates(state.disc_params, disc_updates), disc_opt_state,
            optax.apply_updates(state.enc_params, enc_updates), enc_opt_state, state.replay,
            state.step + 1)
        metrics = {**{f"disc/{k}": v for k, v in disc_metrics.items()},
                   **{f"enc/{k}": v for k, v in enc_metrics.items()},
                   "disc/grad_norm": optax.global_norm(disc_grad),
                   "enc/grad_norm": optax.global_norm(enc_grad)}
        return new_state, metrics

    def store(state: SkillLearnerState, agent: jax.Array, key: jax.Array) -> SkillLearnerState:
        chex.assert_rank(agent, 2)
        chex.assert_axis_dimension(agent, 1, width)
        if not cfg.use_replay:
            return state
        return state.replace(replay=replay_insert(state.replay, agent, key,
                                                  cfg.replay_keep_prob))

    return SkillLearner(init, update, store)
