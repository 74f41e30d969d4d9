"""DAgger distillation of the teacher into a student that never sees the explicit reference.

The student acts from a motion latent (the conditioning encoder's output at the reference's
current frame) and its proprioceptive history; every state it visits is labelled with the
teacher's deterministic action, and it is trained on that data (RoboGhost: on each rollout
only, 5 epochs × 4 minibatches). Early on the teacher can act instead with probability β
(a linear β-mixture schedule). Diffusion students denoise actions with DDIM from per-env noise
seeds kept in the state, so their actions are deterministic given the seed.

``make_dagger(cfg, env, teacher_policy)`` returns pure ``init`` / ``update`` / ``act``; latents
(N_frames, L) in library order, the env and the teacher's parameters are arguments of every
compiled function (never constants baked into the program), so one compile serves any teacher
of the same shapes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Literal

import jax
import jax.numpy as jnp
import optax
from flax import struct

from ghost_jax.envs.tracking import EnvState, TrackingEnv
from ghost_jax.student.denoiser import DiffusionStudent
from ghost_jax.student.losses import diffusion_loss, mlp_student_loss
from ghost_jax.student.mlp_student import MLPStudent
from ghost_jax.student.sampler import ddim_sample
from ghost_jax.student.schedule import cosine_schedule

# (teacher params pytree, raw actor obs (N, O)) -> deterministic action (N, A)
TeacherPolicy = Callable[[Any, jax.Array], jax.Array]


@dataclasses.dataclass(frozen=True)
class StudentConfig:
    """Static settings of student distillation.

    Attributes:
      kind: ``diffusion`` (AdaLN MLP denoiser, x0-prediction, DDIM) or ``mlp`` (baseline).
      width, depth: denoiser size (RoboGhost: 256 × 4; up to 16 layers).
      diffusion_steps: T of the cosine schedule; ddim_steps: k at inference (2).
      beta_start, beta_iterations: teacher acts with probability β, linearly 0 after that.
      latent_noise: std of Gaussian noise added to the latents the student sees (robustness).
    """

    kind: Literal["diffusion", "mlp"] = "diffusion"
    num_envs: int = 4096
    rollout_steps: int = 24
    num_epochs: int = 5
    num_minibatches: int = 4
    iterations_per_update: int = 10
    width: int = 256
    depth: int = 4
    mlp_hidden: tuple[int, ...] = (512, 256, 128)
    diffusion_steps: int = 50
    ddim_steps: int = 2
    learning_rate: float = 1e-4
    max_grad_norm: float = 1.0
    beta_start: float = 0.0
    beta_iterations: int = 0
    latent_noise: float = 0.0


@struct.dataclass
class StudentState:
    params: dict
    opt_state: optax.OptState
    env_state: EnvState  # (N,) batched
    seeds: jax.Array  # (N, 2) per-env noise seeds of the DDIM sampler
    key: jax.Array
    iteration: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class Dagger:
    cfg: StudentConfig
    init: Callable
    update: Callable
    act: Callable  # (params, latent (N, L), proprio (N, P), seeds (N, 2), step) -> (N, A)


def student_inputs(env: TrackingEnv, state: EnvState, latents: jax.Array) -> tuple:
    """(latent (N, L), proprio (N, H·P)) of batched env states: no explicit reference.

    The latent is the one of the reference frame at the env's current time; proprio is the
    env's proprioceptive history (gravity, gyro, joints, velocities, last action; newest first).
    """
    lib = env.lib
    frame = jnp.clip(jnp.round(state.info.time * lib.fps).astype(jnp.int32), 0,
                     lib.clip_length[state.info.clip] - 1)
    latent = latents[lib.clip_start[state.info.clip] + frame]
    proprio = state.info.history.reshape(state.info.history.shape[0], -1)
    return latent, proprio


def make_dagger(cfg: StudentConfig, env: TrackingEnv, teacher_policy: TeacherPolicy) -> Dagger:
    """Pure DAgger functions for ``env`` labelled by ``teacher_policy`` (see module docstring)."""
    action_size = env.action_size
    sched = cosine_schedule(cfg.diffusion_steps)
    if cfg.kind == "diffusion":
        net = DiffusionStudent(action_size, width=cfg.width, depth=cfg.depth)
    else:
        net = MLPStudent(action_size, hidden=cfg.mlp_hidden)
    optimizer = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm),
                            optax.adamw(cfg.learning_rate))
    v_reset = jax.vmap(lambda e, k, p: e.reset(k, p), in_axes=(None, 0, None))
    v_step = jax.vmap(lambda e, s, a, p: e.step(s, a, p), in_axes=(None, 0, 0, None))
    from ghost_jax.envs.config import default_params

    def act(params, latent, proprio, seeds, step):
        if cfg.kind == "mlp":
            return net.apply(params, latent, proprio)

        def model(x_t, t, cond):
            return net.apply(params, x_t, t, cond[0], cond[1])

        def one(seed, lat, pro):
            key = jax.random.fold_in(seed, step)
            return ddim_sample(model, sched, key, (lat, pro), (action_size,), cfg.ddim_steps)

        return jax.vmap(one)(seeds, latent, proprio)

    def init(key: jax.Array, env: TrackingEnv, latents: jax.Array) -> StudentState:
        k_net, k_env, k_seed, k_state = jax.random.split(key, 4)
        params = default_params(env.lib.num_clips)
        env_state = v_reset(env, jax.random.split(k_env, cfg.num_envs), params)
        latent, proprio = student_inputs(env, env_state, latents)
        if cfg.kind == "mlp":
            net_params = net.init(k_net, latent[:1], proprio[:1])
        else:
            net_params = net.init(k_net, jnp.zeros((1, action_size)), jnp.zeros((1,), jnp.int32),
                                  latent[:1], proprio[:1])
        return StudentState(net_params, optimizer.init(net_params), env_state,
                            jax.random.split(k_seed, cfg.num_envs), k_state, jnp.int32(0))

    def loss_fn(net_params, key, latent, proprio, label):
        if cfg.kind == "mlp":
            return mlp_student_loss(net_params, lambda p, c: net.apply(p, *c), (latent, proprio),
                                    label)

        def apply(p, x_t, t, c):
            return net.apply(p, x_t, t, c[0], c[1])

        return diffusion_loss(net_params, apply, sched, key, (latent, proprio), label)

    def iteration(state: StudentState, env: TrackingEnv, latents: jax.Array, teacher: Any):
        env_params = default_params(env.lib.num_clips)
        frac = jnp.clip(state.iteration / max(cfg.beta_iterations, 1), 0.0, 1.0)
        beta = cfg.beta_start * (1.0 - frac) if cfg.beta_iterations else 0.0

        def one_step(carry, key):
            env_state, t = carry
            k_mix, k_noise = jax.random.split(key)
            latent, proprio = student_inputs(env, env_state, latents)
            latent = latent + cfg.latent_noise * jax.random.normal(k_noise, latent.shape)
            label = teacher_policy(teacher, env_state.obs.actor)
            student = act(state.params, latent, proprio, state.seeds,
                          state.iteration * cfg.rollout_steps + t)
            use_teacher = jax.random.uniform(k_mix, (cfg.num_envs, 1)) < beta
            nxt = v_step(env, env_state, jnp.where(use_teacher, label, student), env_params)
            record = dict(latent=latent, proprio=proprio, label=label,
                          action_mse=jnp.mean(jnp.square(student - label)),
                          reward=nxt.reward, done=nxt.done, termination=nxt.termination)
            return (nxt, t + 1), record

        key, k_roll, k_sgd = jax.random.split(state.key, 3)
        (env_state, _), data = jax.lax.scan(one_step, (state.env_state, jnp.int32(0)),
                                            jax.random.split(k_roll, cfg.rollout_steps))
        flat = {k: data[k].reshape(-1, *data[k].shape[2:]) for k in ("latent", "proprio",
                                                                       "label")}

        def epoch(carry, k):
            params, opt_state = carry
            k_perm, k_mb = jax.random.split(k)
            perm = jax.random.permutation(k_perm, flat["label"].shape[0])
            mbs = {n: x[perm].reshape(cfg.num_minibatches, -1, *x.shape[1:])
                   for n, x in flat.items()}

            def sgd(carry, xs):
                params, opt_state = carry
                mb, kk = xs
                loss, grads = jax.value_and_grad(loss_fn)(params, kk, mb["latent"],
                                                          mb["proprio"], mb["label"])
                updates, opt_state = optimizer.update(grads, opt_state, params)
                return (optax.apply_updates(params, updates), opt_state), loss

            return jax.lax.scan(sgd, (params, opt_state),
                                (mbs, jax.random.split(k_mb, cfg.num_minibatches)))

        (params, opt_state), losses = jax.lax.scan(epoch, (state.params, state.opt_state),
                                                   jax.random.split(k_sgd, cfg.num_epochs))
        done = data["done"]
        metrics = {
            "student/loss": jnp.mean(losses),
            "student/action_mse": jnp.mean(data["action_mse"]),
            "student/beta": jnp.asarray(beta, jnp.float32),
            "train/reward": jnp.mean(data["reward"]),
            "episode/failure_rate": jnp.sum(data["termination"]) / jnp.maximum(done.sum(), 1.0),
        }
        new = StudentState(params, opt_state, env_state, state.seeds, key, state.iteration + 1)
        return new, metrics

    def update(state: StudentState, env: TrackingEnv, latents: jax.Array, teacher: Any):
        """``iterations_per_update`` DAgger iterations labelled by ``teacher`` (its params)."""
        return jax.lax.scan(lambda s, _: iteration(s, env, latents, teacher), state, None,
                            length=cfg.iterations_per_update)

    return Dagger(cfg=cfg, init=init, update=update, act=act)
