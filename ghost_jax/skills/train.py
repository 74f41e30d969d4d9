"""Skill (low-level) training: PPO on the discriminator + encoder reward, as one XLA program.

``make_train(cfg, env)`` returns a ``SkillTrainer`` of pure functions (the teacher's layout):

* ``init(key, hyper, env) -> SkillTrainState``: networks, optimisers, normalisers, replay, envs;
* ``update(state, hyper, env) -> (state, metrics)``: ``cfg.iterations_per_update`` iterations
  in one ``lax.scan`` (``skills/run.py`` calls it between logs and checkpoints);
* ``train(key, hyper, env, num_updates)``: init plus updates, one pure function.

One iteration: a rollout of ``rollout_steps`` where env i acts stochastically with ASE's
ε-greedy probability (else its mean action); each step's transition x = (s, s′) is scored

    r = w_D·cat(r_D(x̂), δ) + w_E·cat(r_E(x̂, z), δ)            (``update.skill_reward``)

with x̂ the normalised features and δ CaT's hard foot-force termination probability (foot force
> 1.5× body weight; δ = 0 with ``cat`` off), which is also GAE's soft done. Then
``num_epochs × num_minibatches`` steps, each one PPO step with ASE's diversity loss
(``skill_sgd_step``) and one discriminator + encoder step (``SkillLearner.update``) on the
minibatch's transitions against as many fresh expert transitions; the rollout then enters the
replay (normalised as it was scored). The env is any with ``SkillEnv``'s interface
(``ghost_jax.testing.skill_probe.SkillProbeEnv`` for tests).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from brax.training.acme import running_statistics
from flax import struct

from ghost_jax import runs
from ghost_jax.envs.config import TaskParams, TrackingParams, default_params
from ghost_jax.nets.actor_critic import ActorCritic, act, log_prob
from ghost_jax.rl.gae import compute_gae
from ghost_jax.rl.ppo_loss import (
    PPOHyper,
    PPOLossConfig,
    PPOTrainState,
    init_train_state,
    make_optimizer,
)
from ghost_jax.rl.types import Transition, make_ppo_batch
from ghost_jax.skills.discriminators import make_discriminator
from ghost_jax.skills.drail import DrailConfig
from ghost_jax.skills.encoder import EncoderConfig, make_encoder
from ghost_jax.skills.features import (
    RunningNorm,
    init_norm,
    normalize_features,
    update_norm,
)
from ghost_jax.skills.gan import GanConfig
from ghost_jax.skills.latent import (
    epsilon_greedy_actions,
    sample_latents,
    stochastic_action_probs,
)
from ghost_jax.skills.policy import SkillNetworkConfig, make_skill_actor_critic, with_latent
from ghost_jax.skills.ppo import skill_sgd_step
from ghost_jax.skills.update import (
    SkillLearnerState,
    SkillRewardConfig,
    SkillUpdateConfig,
    foot_force_termination,
    make_skill_learner,
    skill_reward,
)
from ghost_jax.teacher import cat as cat_lib

NormState = running_statistics.RunningStatisticsState
DISCRIMINATORS = ("drail", "gan")


class SkillTrainConfigError(ValueError):
    """A skill training config does not fit itself or the env."""


@dataclasses.dataclass(frozen=True)
class SkillTrainConfig:
    """Static settings of skill training (LaCoLoco / ASE defaults; a change recompiles).

    Attributes:
      num_envs, rollout_steps: the rollout (ASE: horizon 32).
      num_epochs, num_minibatches: SGD passes over a rollout (ASE: 6 mini-epochs).
      iterations_per_update: iterations per compiled call.
      network: the style actor-critic.
      discriminator: ``"drail"`` (diffusion) or ``"gan"``; ``drail`` / ``gan`` their configs.
      encoder, reward, update: the vMF encoder, the reward weights and CaT limit, and the
        discriminator / encoder optimisers and replay.
      loss: static PPO switches (ASE: constant learning rate, no adaptive KL).
      cat: CaT's hard foot-force constraint on both rewards and as GAE's soft done.
      diversity_coef: weight of ASE's diversity loss.
      disc_batch: agent transitions per discriminator step (and as many expert ones; ASE's
        AMP minibatch 4096), at most a PPO minibatch.
      epsilon_greedy: ASE's per-env stochastic / mean action split.
      normalize_obs: running mean / std of actor and critic observations.
    """

    num_envs: int = 4096
    rollout_steps: int = 32
    num_epochs: int = 6
    num_minibatches: int = 8
    iterations_per_update: int = 10
    network: SkillNetworkConfig = dataclasses.field(default_factory=SkillNetworkConfig)
    discriminator: str = "drail"
    drail: DrailConfig = dataclasses.field(default_factory=DrailConfig)
    gan: GanConfig = dataclasses.field(default_factory=GanConfig)
    encoder: EncoderConfig = dataclasses.field(default_factory=EncoderConfig)
    reward: SkillRewardConfig = dataclasses.field(default_factory=SkillRewardConfig)
    update: SkillUpdateConfig = dataclasses.field(default_factory=SkillUpdateConfig)
    loss: PPOLossConfig = PPOLossConfig(adaptive_kl=False)
    cat: bool = True
    diversity_coef: float = 0.01
    disc_batch: int = 4096
    epsilon_greedy: bool = True
    normalize_obs: bool = True

    def __post_init__(self) -> None:
        if self.discriminator not in DISCRIMINATORS:
            raise SkillTrainConfigError(
                f"discriminator must be one of {DISCRIMINATORS}, got {self.discriminator!r}")
        runs.check_positive(num_envs=self.num_envs, rollout_steps=self.rollout_steps,
                            num_epochs=self.num_epochs, num_minibatches=self.num_minibatches,
                            iterations_per_update=self.iterations_per_update,
                            disc_batch=self.disc_batch)
        if (self.num_envs * self.rollout_steps) % self.num_minibatches:
            raise SkillTrainConfigError(
                f"num_envs x rollout_steps = {self.num_envs * self.rollout_steps} does not split "
                f"into {self.num_minibatches} minibatches")
        if self.network.latent_size != self.encoder.latent_size:
            raise SkillTrainConfigError(
                f"policy latent {self.network.latent_size} != encoder latent "
                f"{self.encoder.latent_size}")

    @property
    def steps_per_iteration(self) -> int:
        return self.num_envs * self.rollout_steps

    @property
    def disc_config(self) -> DrailConfig | GanConfig:
        return self.drail if self.discriminator == "drail" else self.gan


@struct.dataclass
class SkillHyper:
    """Traced hyperparameters: PPO's (ASE: lr 2e-5, critic coefficient 5) and the task's."""

    ppo: PPOHyper = PPOHyper(lr=2e-5, value_coef=5.0, entropy_coef=0.0)
    task: TaskParams = TaskParams()


@struct.dataclass
class SkillTrainState:
    ppo: PPOTrainState
    actor_norm: NormState
    critic_norm: NormState
    feature_norm: RunningNorm
    learner: SkillLearnerState
    cat: cat_lib.CaTState
    env_state: Any  # (N,) batched env states
    key: jax.Array
    iteration: jax.Array  # () int32


@dataclasses.dataclass(frozen=True, eq=False)
class SkillTrainer:
    cfg: SkillTrainConfig
    network: ActorCritic
    init: Callable[..., SkillTrainState]
    update: Callable[..., tuple[SkillTrainState, dict]]
    train: Callable[..., tuple[SkillTrainState, dict]]
    # (params, actor_norm, obs (N, O), z (N, d)) -> mean action (N, A)
    policy: Callable[..., jax.Array]
    env_params: Callable[..., TrackingParams]  # (env, hyper) -> what the env reads


def _normalize(norm: NormState, x: jax.Array, enabled: bool) -> jax.Array:
    return running_statistics.normalize(x, norm) if enabled else x


def _strong(x) -> jax.Array:
    x = jnp.asarray(x)
    return jax.lax.convert_element_type(x, x.dtype)


def make_train(cfg: SkillTrainConfig, env: Any) -> SkillTrainer:
    """Build the pure skill-training functions for ``env`` (see the module docstring)."""
    d = cfg.network.latent_size
    if env.cfg.latent_size != d:
        raise SkillTrainConfigError(f"env latent {env.cfg.latent_size} != policy latent {d}")
    width = 2 * env.frame_size
    network = make_skill_actor_critic(cfg.network, env.actor_spec.size, env.critic_spec.size,
                                      env.action_size)
    disc = make_discriminator(cfg.disc_config, width)
    encoder = make_encoder(cfg.encoder, width)
    learner = make_skill_learner(disc, encoder, cfg.update)
    optimizer = make_optimizer(cfg.loss)
    norm_on = cfg.normalize_obs
    mb_size = cfg.steps_per_iteration // cfg.num_minibatches
    disc_n = min(cfg.disc_batch, mb_size)
    v_reset = jax.vmap(lambda e, k, p: e.reset(k, p), in_axes=(None, 0, None))
    v_step = jax.vmap(lambda e, s, a, p: e.step(s, a, p), in_axes=(None, 0, 0, None))

    def env_params(env: Any, hyper: SkillHyper) -> TrackingParams:
        return default_params(env.lib.num_clips, 1, hyper.task)

    def init(key: jax.Array, hyper: SkillHyper, env: Any) -> SkillTrainState:
        key_net, key_learner, key_env, key_state = jax.random.split(key, 4)
        params = network.init(key_net)
        state = SkillTrainState(
            ppo=init_train_state(params, optimizer, hyper.ppo),
            actor_norm=running_statistics.init_state(jnp.zeros(env.actor_spec.size)),
            critic_norm=running_statistics.init_state(jnp.zeros(env.critic_spec.size)),
            feature_norm=init_norm(width),
            learner=learner.init(key_learner),
            cat=cat_lib.init_cat(2),
            env_state=v_reset(env, jax.random.split(key_env, cfg.num_envs),
                              env_params(env, hyper)),
            key=key_state, iteration=jnp.int32(0))
        return jax.tree.map(_strong, state)

    def policy(params, actor_norm: NormState, obs: jax.Array, z: jax.Array) -> jax.Array:
        """The deterministic skill action (the mean) for raw observations and latents."""
        mean, _ = network.actor_apply(params, with_latent(_normalize(actor_norm, obs, norm_on),
                                                          z))
        return mean

    def rollout(state: SkillTrainState, hyper: SkillHyper, env: Any):
        params, lstate = state.ppo.params, state.learner
        task_params = env_params(env, hyper)
        probs = stochastic_action_probs(cfg.num_envs)
        steps_done = (state.iteration * cfg.rollout_steps).astype(jnp.float32)

        def one_step(carry, key):
            env_state, cat_state = carry
            k_act, k_eps, k_reward = jax.random.split(key, 3)
            z = env_state.info.z
            obs = with_latent(_normalize(state.actor_norm, env_state.obs.actor, norm_on), z)
            critic_obs = with_latent(
                _normalize(state.critic_norm, env_state.obs.critic, norm_on), z)
            out = act(network, params, k_act, obs)
            action, logp = out.action, out.log_prob
            if cfg.epsilon_greedy:
                action, _ = epsilon_greedy_actions(k_eps, probs, out.action, out.mean)
                logp = log_prob(out.mean, out.log_std, action)
            nxt = v_step(env, env_state, action, task_params)
            x = jnp.concatenate([env_state.frame, nxt.step_frame], axis=-1)
            delta = jnp.zeros_like(nxt.done)
            if cfg.cat:
                cat_state, delta = foot_force_termination(cat_state, nxt.foot_force,
                                                          env.body_weight, steps_done,
                                                          cfg.reward)
            reward, parts = skill_reward(disc, lstate.disc_params, encoder, lstate.enc_params,
                                         normalize_features(state.feature_norm, x), z, delta,
                                         k_reward, cfg.reward)
            final = with_latent(_normalize(state.critic_norm, nxt.final_critic_obs, norm_on), z)
            tr = Transition(
                obs=obs, critic_obs=critic_obs, action=action, log_prob=logp,
                action_mean=out.mean, action_log_std=out.log_std,
                value=network.critic_apply(params, critic_obs),
                next_value=network.critic_apply(params, final), reward=reward,
                termination=nxt.termination, truncation=nxt.truncation, soft_done=delta)
            side = dict(x=x, z=z, raw_obs=env_state.obs.actor, raw_critic=env_state.obs.critic,
                        done=nxt.done, termination=nxt.termination, **parts,
                        metrics=nxt.metrics)
            return (nxt, cat_state), (tr, side)

        keys = jax.random.split(state.key, cfg.rollout_steps + 1)
        (env_state, cat_state), (traj, side) = jax.lax.scan(
            one_step, (state.env_state, state.cat), keys[1:])
        return env_state, cat_state, traj, side, keys[0]

    def iteration(state: SkillTrainState, hyper: SkillHyper, env: Any):
        env_state, cat_state, traj, side, key = rollout(state, hyper, env)
        adv, ret = compute_gae(traj.reward, traj.value, traj.next_value, traj.termination,
                               traj.soft_done, traj.truncation, hyper.ppo.gamma, hyper.ppo.lam)
        batch = make_ppo_batch(traj, adv, ret)
        key, k_expert, k_sgd, k_store, k_div = jax.random.split(key, 5)
        x = side["x"].reshape(-1, width)
        z = side["z"].reshape(-1, d)
        feature_norm = update_norm(update_norm(state.feature_norm, x),
                                   env.expert_transitions(k_expert, disc_n))
        x_n = normalize_features(feature_norm, x)

        def minibatch(carry, inp):
            ppo_state, lstate = carry
            (mb, mb_x, mb_z), k = inp
            k_div, k_exp, k_disc = jax.random.split(k, 3)
            ppo_state, ppo_metrics = skill_sgd_step(ppo_state, mb, hyper.ppo, optimizer,
                                                    network, k_div, d, cfg.diversity_coef,
                                                    cfg.loss)
            expert = normalize_features(feature_norm, env.expert_transitions(k_exp, disc_n))
            lstate, l_metrics = learner.update(lstate, expert, mb_x[:disc_n], mb_z[:disc_n],
                                               k_disc)
            return (ppo_state, lstate), {**ppo_metrics, **l_metrics}

        def epoch(carry, k):
            k_perm, k_mb = jax.random.split(k)
            perm = jax.random.permutation(k_perm, x.shape[0])
            shuffled = jax.tree.map(
                lambda a: a[perm].reshape(cfg.num_minibatches, -1, *a.shape[1:]),
                (batch, x_n, z))
            return jax.lax.scan(minibatch, carry,
                                (shuffled, jax.random.split(k_mb, cfg.num_minibatches)))

        (ppo_state, lstate), sgd_metrics = jax.lax.scan(
            epoch, (state.ppo, state.learner), jax.random.split(k_sgd, cfg.num_epochs))
        lstate = learner.store(lstate, x_n, k_store)
        actor_norm, critic_norm = state.actor_norm, state.critic_norm
        if norm_on:
            actor_norm = running_statistics.update(actor_norm, side["raw_obs"])
            critic_norm = running_statistics.update(critic_norm, side["raw_critic"])
        new_state = SkillTrainState(ppo_state, actor_norm, critic_norm, feature_norm, lstate,
                                    cat_state, env_state, key, state.iteration + 1)
        metrics = iteration_metrics(side, sgd_metrics, traj, env.control_dt)
        metrics["skills/action_diversity"] = action_diversity(network, ppo_state.params,
                                                              batch.obs[:disc_n], d, k_div)
        return new_state, metrics

    def update(state: SkillTrainState, hyper: SkillHyper, env: Any):
        return jax.lax.scan(lambda s, _: iteration(s, hyper, env), state, None,
                            length=cfg.iterations_per_update)

    def train(key: jax.Array, hyper: SkillHyper, env: Any, num_updates: int):
        state = init(key, hyper, env)
        return jax.lax.scan(lambda s, _: update(s, hyper, env), state, None, length=num_updates)

    return SkillTrainer(cfg, network, init, update, train, policy, env_params)


def action_diversity(network: ActorCritic, params: Any, obs_z: jax.Array, latent_size: int,
                     key: jax.Array) -> jax.Array:
    """Mean squared gap between the actor's means under each sample's z and a fresh z′ on the
    same observations ``obs_z`` (B, O + d): how much the skills differ (0: z is ignored)."""
    obs = obs_z[:, :-latent_size]
    other = sample_latents(key, obs.shape[0], latent_size)
    mu, _ = network.actor_apply(params, obs_z)
    mu_other, _ = network.actor_apply(params, with_latent(obs, other))
    return jnp.mean(jnp.square(mu - mu_other))


def reward_smoothness(reward: jax.Array, done: jax.Array) -> jax.Array:
    """Mean |r_{t+1} − r_t| over consecutive steps (T, N) of one episode (no done at t)."""
    same = 1.0 - done[:-1]
    jumps = jnp.abs(reward[1:] - reward[:-1]) * same
    return jnp.sum(jumps) / jnp.maximum(jnp.sum(same), 1.0)


def iteration_metrics(side: dict, sgd_metrics: dict, traj: Transition, control_dt: float
                      ) -> dict[str, jax.Array]:
    """Scalars of one iteration: rewards, CaT, foot-force violations, episodes, SGD."""
    done = side["done"]
    n_done = jnp.maximum(jnp.sum(done), 1.0)
    out = {
        "train/reward": jnp.mean(traj.reward),
        "reward/disc": jnp.mean(side["reward_disc"]),
        "reward/enc": jnp.mean(side["reward_enc"]),
        "reward/disc_smoothness": reward_smoothness(side["reward_disc"], done),
        "cat/mean_delta": jnp.mean(side["cat_delta"]),
        "episode/count": jnp.sum(done),
        "episode/failure_rate": jnp.sum(side["termination"]) / n_done,
    }
    for name, v in side["metrics"].items():
        if name.startswith("episode/"):
            out[name] = jnp.sum(v * done) / n_done
        else:
            out[f"env/{name}"] = jnp.mean(v)
    if "foot_force/violation" in side["metrics"]:
        rate = jnp.mean(side["metrics"]["foot_force/violation"])
        out["foot_force/violations_per_min"] = rate * 60.0 / control_dt
    for name, v in sgd_metrics.items():
        if v.ndim == 2:  # (epochs, minibatches)
            out[name if "/" in name else f"ppo/{name}"] = jnp.mean(v)
    return out


def params_finite(state: SkillTrainState) -> jax.Array:
    """True when the policy, discriminator and encoder parameters are all finite."""
    return runs.params_finite((state.ppo.params, state.learner.disc_params,
                               state.learner.enc_params))


def checkpoint_tree(state: SkillTrainState) -> dict:
    """What a checkpoint keeps (env states restart from fresh resets)."""
    return {"ppo": state.ppo, "actor_norm": state.actor_norm, "critic_norm": state.critic_norm,
            "feature_norm": state.feature_norm, "learner": state.learner, "cat": state.cat,
            "key": state.key, "iteration": state.iteration}
