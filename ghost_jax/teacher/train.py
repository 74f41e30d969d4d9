"""PPO teacher: rollout, GAE and minibatch SGD as one XLA program.

``make_train(cfg, env)`` returns a ``Teacher`` of pure functions:

* ``init(key, hyper) -> TrainState``: network, optimiser, normalisers, sampler and envs;
* ``update(state, hyper) -> (state, metrics)``: ``cfg.iterations_per_update`` PPO iterations in
  one ``lax.scan`` (the Python loop in ``teacher/loop.py`` calls it between logs/checkpoints);
* ``train(key, hyper, num_updates) -> (state, metrics)``: init plus ``num_updates`` updates, a
  single pure function, so ``jax.vmap(train, in_axes=(0, None, None))`` runs several seeds
  and ``in_axes=(None, 0, None)`` sweeps traced hyperparameters in one call.

The env is an argument of every compiled function (a pytree), never a baked-in constant.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Literal

import jax
import jax.numpy as jnp
from brax.training.acme import running_statistics
from flax import struct

from ghost_jax import runs
from ghost_jax.envs.config import TaskParams, TrackingParams
from ghost_jax.envs.obs_spec import ObsSpec
from ghost_jax.envs.state import EnvState
from ghost_jax.envs.tracking import TrackingEnv
from ghost_jax.nets.actor_critic import ActorCritic, NetworkConfig, act, make_actor_critic
from ghost_jax.nets.moe import ConditionGroup
from ghost_jax.rl.gae import compute_gae
from ghost_jax.rl.ppo_loss import (
    PPOHyper,
    PPOLossConfig,
    PPOTrainState,
    init_train_state,
    make_optimizer,
    sgd_step,
)
from ghost_jax.rl.types import Transition, make_ppo_batch
from ghost_jax.teacher import adaptive_sampling as sampling
from ghost_jax.teacher import cat as cat_lib

NormState = running_statistics.RunningStatisticsState


@dataclasses.dataclass(frozen=True)
class TeacherConfig:
    """Static settings of teacher training (a change recompiles).

    Attributes:
      num_envs: parallel environments.
      rollout_steps: control steps per env per iteration (RoboGhost: 24).
      num_epochs, num_minibatches: SGD passes over each rollout (RoboGhost: 5 × 4).
      iterations_per_update: PPO iterations per compiled call (between logs and checkpoints).
      network: actor-critic; empty ``dmoe`` groups come from ``network.dmoe_layout``
        (default: reference joints / reference anchor).
      loss: static PPO switches.
      num_bins: start bins per clip for causal adaptive sampling (1 disables it).
      normalize_obs: running mean/std normalisation of actor and critic observations.
      cat: Constraints as Terminations on the env's ``constraints`` (foot force, joint
        velocity, torque): reward scaled by (1 - δ) and δ used as a soft done in GAE.
    """

    num_envs: int = 4096
    rollout_steps: int = 24
    num_epochs: int = 5
    num_minibatches: int = 4
    iterations_per_update: int = 10
    network: NetworkConfig = NetworkConfig()
    loss: PPOLossConfig = PPOLossConfig()
    num_bins: int = 20
    normalize_obs: bool = True
    cat: bool = False

    @property
    def steps_per_iteration(self) -> int:
        return self.num_envs * self.rollout_steps


@struct.dataclass
class TeacherHyper:
    """Every traced hyperparameter of a run: PPO's, the sampler's, CaT's and the task's
    (``TaskParams``: rewards, terminations, randomisation, noise). ``RunConfig.hyper`` holds a
    run's (``--hyper KEY=VALUE`` sets them); a stack of them with a leading axis sweeps as one
    ``vmap`` (``teacher/sweep.py``)."""

    ppo: PPOHyper = PPOHyper()
    sampler: sampling.SamplerParams = sampling.SamplerParams()
    task: TaskParams = TaskParams()
    # CaT: p_max of each constraint ramps linearly from 0 to cat_p_final over cat_ramp_steps
    # env steps (LaCoLoco: 0.1 over 30k steps of a 4096-env batch, here counted per env).
    cat_p_final: tuple[float, float, float] = (0.1, 0.1, 0.1)
    cat_ramp_steps: float = 30_000.0
    cat_tau: float = 0.95


@struct.dataclass
class TrainState:
    ppo: PPOTrainState
    actor_norm: NormState
    critic_norm: NormState
    sampler: sampling.SamplerState  # the start distribution follows from it (``env_params``)
    env_state: EnvState  # (N,) batched
    cat: cat_lib.CaTState
    key: jax.Array
    iteration: jax.Array  # () int32


@dataclasses.dataclass(frozen=True, eq=False)
class Teacher:
    cfg: TeacherConfig
    network: ActorCritic
    init: Callable[..., TrainState]
    update: Callable[..., tuple[TrainState, dict]]
    train: Callable[..., tuple[TrainState, dict]]
    policy: Callable[..., jax.Array]  # (params, actor_norm, obs (N, A_obs)) -> mean (N, A)
    env_params: Callable[..., TrackingParams]  # (env, sampler, hyper) -> what the env reads


DmoeLayout = Literal["reference", "perform"]

# Named ΔMoE layouts: ordered (group name, actor-observation terms) pairs; the proprioceptive
# terms are never in a group, so expert 1 always sees proprioception only and each later
# expert adds one group. "reference": reference joints, then the reference anchor.
# "perform" (RoboPerform's proprioception ⊂ + content ⊂ + style): content is *what* the
# motion is (the reference pose: anchor position/orientation and joint positions of the
# future frames), style is *how* it is performed (the reference joint velocities: tempo and
# accents, whose minima are the kinematic beats that music aligns to). Which physical
# signals the paper puts in c1..c3 is not published (method cards, section B).
DMOE_LAYOUTS: dict[str, tuple[tuple[str, tuple[str, ...]], ...]] = {
    "reference": (("reference_joints", ("ref_joint_pos", "ref_joint_vel")),
                  ("reference_anchor", ("ref_anchor_pos", "ref_anchor_ori"))),
    "perform": (("content", ("ref_anchor_pos", "ref_anchor_ori", "ref_joint_pos")),
                ("style", ("ref_joint_vel",))),
}


def spec_groups(spec: ObsSpec, layout: DmoeLayout = "reference") -> tuple[ConditionGroup, ...]:
    """ΔMoE condition groups of ``layout`` (``DMOE_LAYOUTS``) over the actor ObsSpec ``spec``.

    Terms the spec lacks (``ref_anchor_pos`` without ``actor_anchor_pos``) are left out.

    Raises:
      ValueError: an unknown layout, or a group none of whose terms is in ``spec``.
    """
    if layout not in DMOE_LAYOUTS:
        raise ValueError(f"unknown ΔMoE layout {layout!r}; known: {sorted(DMOE_LAYOUTS)}")
    s = spec.slices()
    groups = []
    for name, terms in DMOE_LAYOUTS[layout]:
        ranges = tuple((s[n].start, s[n].stop) for n in terms if n in s)
        if not ranges:
            raise ValueError(f"ΔMoE layout {layout!r}: group {name!r} has none of its terms "
                             f"{list(terms)} in the actor observation {list(s)}")
        groups.append(ConditionGroup(name, ranges))
    return tuple(groups)


def dmoe_groups(env: TrackingEnv, layout: DmoeLayout = "reference"
                ) -> tuple[ConditionGroup, ...]:
    """ΔMoE condition groups of ``layout`` over ``env``'s actor observation (``spec_groups``):
    by default c1 reference joints, c2 reference anchor (expert 1 sees proprioception only,
    expert 2 adds c1, expert 3 adds c2)."""
    return spec_groups(env.actor_spec, layout)


def resolve_network(cfg: NetworkConfig, env: TrackingEnv) -> NetworkConfig:
    if cfg.kind == "dmoe" and not cfg.condition_groups:
        return dataclasses.replace(cfg, condition_groups=dmoe_groups(env, cfg.dmoe_layout))
    return cfg


def _strong(x) -> jax.Array:
    x = jnp.asarray(x)
    return jax.lax.convert_element_type(x, x.dtype)


def _normalize(norm: NormState, x: jax.Array, enabled: bool) -> jax.Array:
    return running_statistics.normalize(x, norm) if enabled else x


def make_train(cfg: TeacherConfig, env: TrackingEnv) -> Teacher:
    """Build the teacher's pure training functions for ``env`` (see module docstring)."""
    if cfg.num_envs % cfg.num_minibatches:
        raise ValueError(f"num_envs {cfg.num_envs} must divide into {cfg.num_minibatches} "
                         "minibatches")
    net_cfg = resolve_network(cfg.network, env)
    network = make_actor_critic(net_cfg, env.actor_spec.size, env.critic_spec.size,
                                env.action_size)
    optimizer = make_optimizer(cfg.loss)
    norm_on = cfg.normalize_obs
    # Any env with TrackingEnv's interface works (ghost_jax.testing.ProbeEnv for tests).
    v_reset = jax.vmap(lambda e, k, p: e.reset(k, p), in_axes=(None, 0, None))
    v_step = jax.vmap(lambda e, s, a, p: e.step(s, a, p), in_axes=(None, 0, 0, None))

    def env_params(env: TrackingEnv, sampler: sampling.SamplerState,
                   hyper: TeacherHyper) -> TrackingParams:
        """The env's traced parameters in training: ``hyper.task`` and the start distribution
        the sampler gives (clips (C,), bins (C, K)). Derived, never stored: a checkpoint keeps
        the sampler, the run's config the hyperparameters."""
        return TrackingParams(start_clip_probs=sampling.clip_probs(sampler, hyper.sampler),
                              start_bin_probs=sampling.start_probs(sampler, hyper.sampler),
                              task=hyper.task)

    def init(key: jax.Array, hyper: TeacherHyper, env: TrackingEnv) -> TrainState:
        key_net, key_env, key_state = jax.random.split(key, 3)
        params = network.init(key_net)
        sampler = sampling.init_sampler(env.lib.clip_length, cfg.num_bins)
        env_state = v_reset(env, jax.random.split(key_env, cfg.num_envs),
                            env_params(env, sampler, hyper))
        state = TrainState(
            ppo=init_train_state(params, optimizer, hyper.ppo),
            actor_norm=running_statistics.init_state(jnp.zeros(env.actor_spec.size)),
            critic_norm=running_statistics.init_state(jnp.zeros(env.critic_spec.size)),
            sampler=sampler,
            env_state=env_state,
            cat=cat_lib.init_cat(3),
            key=key_state,
            iteration=jnp.int32(0),
        )
        # Python-float defaults arrive weakly typed; update() returns strong types. Make them
        # strong here so the second call of update() does not retrace.
        return jax.tree.map(_strong, state)

    def policy(params, actor_norm: NormState, obs: jax.Array) -> jax.Array:
        """Deterministic teacher action (the mean) for raw actor observations."""
        mean, _ = network.actor_apply(params, _normalize(actor_norm, obs, norm_on))
        return mean

    def rollout(state: TrainState, hyper: TeacherHyper, env: TrackingEnv):
        """``rollout_steps`` env steps: (env_state, cat, Transition (T, N), metrics, ends, key)."""
        params = state.ppo.params
        tracking_params = env_params(env, state.sampler, hyper)
        # Per-env steps so far, for the CaT schedule.
        steps_done = (state.iteration * cfg.rollout_steps).astype(jnp.float32)

        def one_step(carry, key):
            env_state, cat_state = carry
            obs = _normalize(state.actor_norm, env_state.obs.actor, norm_on)
            critic_obs = _normalize(state.critic_norm, env_state.obs.critic, norm_on)
            out = act(network, params, key, obs)
            nxt = v_step(env, env_state, out.action, tracking_params)
            final = _normalize(state.critic_norm, nxt.final_critic_obs, norm_on)
            reward, soft_done = nxt.reward, jnp.zeros_like(nxt.reward)
            if cfg.cat:
                p_max = cat_lib.p_max_schedule(steps_done, jnp.asarray(hyper.cat_p_final),
                                               hyper.cat_ramp_steps)
                cat_state, soft_done = cat_lib.cat_update(cat_state, nxt.constraints, p_max,
                                                          hyper.cat_tau)
                reward = cat_lib.cat_reward(reward, soft_done)
            tr = Transition(
                obs=env_state.obs.actor, critic_obs=env_state.obs.critic, action=out.action,
                log_prob=out.log_prob, action_mean=out.mean, action_log_std=out.log_std,
                value=network.critic_apply(params, critic_obs),
                next_value=network.critic_apply(params, final),
                reward=reward, termination=nxt.termination, truncation=nxt.truncation,
                soft_done=soft_done,
            )
            ends = dict(done=nxt.done, termination=nxt.termination, clip=nxt.step_clip,
                        time=nxt.step_time)
            return (nxt, cat_state), (tr, nxt.metrics, ends)

        keys = jax.random.split(state.key, cfg.rollout_steps + 1)
        (env_state, cat_state), (traj, metrics, ends) = jax.lax.scan(
            one_step, (state.env_state, state.cat), keys[1:])
        return env_state, cat_state, traj, metrics, ends, keys[0]

    def iteration(state: TrainState, hyper: TeacherHyper, env: TrackingEnv):
        env_state, cat_state, traj, env_metrics, ends, key = rollout(state, hyper, env)
        adv, ret = compute_gae(traj.reward, traj.value, traj.next_value, traj.termination,
                               traj.soft_done, traj.truncation, hyper.ppo.gamma, hyper.ppo.lam)
        # Observations are normalised with the statistics the rollout acted with.
        traj_n = traj.replace(
            obs=_normalize(state.actor_norm, traj.obs, norm_on),
            critic_obs=_normalize(state.critic_norm, traj.critic_obs, norm_on),
        )
        batch = make_ppo_batch(traj_n, adv, ret)
        key, key_sgd = jax.random.split(key)

        def epoch(ppo_state, k):
            perm = jax.random.permutation(k, batch.obs.shape[0])
            shuffled = jax.tree.map(lambda x: x[perm].reshape(cfg.num_minibatches, -1,
                                                              *x.shape[1:]), batch)
            return jax.lax.scan(
                lambda s, mb: sgd_step(s, mb, hyper.ppo, optimizer, network, cfg.loss),
                ppo_state, shuffled)

        ppo_state, sgd_metrics = jax.lax.scan(epoch, state.ppo,
                                              jax.random.split(key_sgd, cfg.num_epochs))
        actor_norm, critic_norm = state.actor_norm, state.critic_norm
        if norm_on:
            actor_norm = running_statistics.update(actor_norm, traj.obs)
            critic_norm = running_statistics.update(critic_norm, traj.critic_obs)

        ended = ends["done"] > 0
        bins = env.start_bin(ends["clip"], ends["time"], cfg.num_bins)
        sampler = sampling.update(state.sampler, ends["clip"].reshape(-1), bins.reshape(-1),
                                  (ends["termination"] > 0).reshape(-1), hyper.sampler,
                                  ended=ended.reshape(-1))
        new_state = TrainState(ppo_state, actor_norm, critic_norm, sampler, env_state,
                               cat_state, key, state.iteration + 1)
        metrics = _iteration_metrics(env_metrics, ends, sgd_metrics, sampler, traj)
        if cfg.cat:
            metrics["cat/mean_delta"] = jnp.mean(traj.soft_done)
            metrics["cat/max_delta"] = jnp.max(traj.soft_done)
        return new_state, metrics

    def update(state: TrainState, hyper: TeacherHyper, env: TrackingEnv):
        return jax.lax.scan(lambda s, _: iteration(s, hyper, env), state, None,
                            length=cfg.iterations_per_update)

    def train(key: jax.Array, hyper: TeacherHyper, env: TrackingEnv, num_updates: int):
        state = init(key, hyper, env)
        return jax.lax.scan(lambda s, _: update(s, hyper, env), state, None, length=num_updates)

    return Teacher(cfg=dataclasses.replace(cfg, network=net_cfg), network=network, init=init,
                   update=update, train=train, policy=policy, env_params=env_params)


def _iteration_metrics(env_metrics: dict, ends: dict, sgd_metrics: dict,
                       sampler: sampling.SamplerState, traj: Transition) -> dict:
    """Scalars of one iteration: env terms averaged over steps, episodes over their ends."""
    done = ends["done"]
    n_done = jnp.maximum(done.sum(), 1.0)
    out = {}
    for name, x in env_metrics.items():
        if name.startswith("episode/"):
            out[name] = jnp.sum(x * done) / n_done
        else:
            out[f"env/{name}"] = jnp.mean(x)
    out["episode/count"] = done.sum()
    out["episode/failure_rate"] = jnp.sum(ends["termination"]) / n_done
    out["train/reward"] = jnp.mean(traj.reward)
    for name, x in sgd_metrics.items():
        if x.ndim == 2:  # (epochs, minibatches) scalars
            out[f"ppo/{name}"] = jnp.mean(x)
    for name, x in sampling.sampler_metrics(sampler).items():
        if x.ndim == 0:
            out[f"sampler/{name}"] = x
    return out


def params_finite(state: TrainState) -> jax.Array:
    """True when every network parameter is finite (the loop stops otherwise)."""
    return runs.params_finite(state.ppo.params)


__all__ = ["Teacher", "TeacherConfig", "TeacherHyper", "TrainState", "make_train",
           "params_finite"]
