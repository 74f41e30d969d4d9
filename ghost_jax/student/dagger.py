"""DAgger distillation of the teacher into a student that never sees the explicit reference.

The student acts from a motion latent (the conditioning encoder's output at the reference's
current frame) and its proprioceptive history, the newest ``StudentConfig.history`` frames of
the env's proprio buffer (RoboGhost: 15; the env keeps ``max(teacher history, student
history)`` frames, the teacher's actor observation stacks only its own); every state it visits
is labelled with the teacher's deterministic action, and it is trained on that data
(RoboGhost: on each rollout only, 5 epochs × 4 minibatches). Early on the teacher can act
instead with probability β (a linear β-mixture schedule). Diffusion students denoise actions
with DDIM from per-env noise seeds kept in the state, so their actions are deterministic given
the seed.

Proprio normalisation: the student sees ``(proprio − mean) / std`` with brax's running
statistics (``running_statistics``, as the teacher normalises its observations), kept in
``StudentState.proprio_norm`` (checkpointed, exported). Each iteration updates them from the
rollout's proprio *before* the SGD epochs and then trains on the rollout normalised with the
updated statistics, so the parameters and the statistics saved together are the pair the
parameters were fitted with (a DAgger label does not depend on the acting policy, so unlike PPO
nothing asks for the rollout's own statistics); the next rollout acts with that pair. Without
it joint velocities (std up to ~3) swamp gravity (~0.1). The latent is not normalised: the
motion AE's KL term keeps its posterior means near unit scale (measured per dimension with the
default AE: std 0.37–1.7, |mean| < 0.4 on the built-in clips; std 0.7–1.3 on one dance clip),
it passes through its own ``LatentMLP`` first, and the latent-noise σ of the robustness sweep
stays in the AE's units.

Content + style (RoboPerform, ``StudentConfig.style_source="latent"``): the latents may be
``StudentLatents(content, style)``, both (N_frames, ·) in library order and indexed alike; the
content goes through ``LatentMLP`` into the condition as above, the style is injected in every
AdaLN block with strength α (``style_strength``; ``act(..., alpha)`` overrides it, α = 0 is
the content-only student). A plain latent array is its own style (the motion latent: the space
the audio adapter is aligned to), so DAgger needs no music; at deploy the song's adapter
latents take its place (``cli.perform``).

``make_dagger(cfg, env, teacher_policy)`` returns pure ``init`` / ``update`` / ``act``; latents
(N_frames, L) in library order, the env and the teacher's parameters are arguments of every
compiled function (never constants baked into the program), so one compile serves any teacher
of the same shapes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import optax
from brax.training.acme import running_statistics
from flax import struct

from ghost_jax.envs.config import TaskParams, default_params
from ghost_jax.envs.state import EnvState
from ghost_jax.envs.tracking import TrackingEnv
from ghost_jax.student.denoiser import DiffusionStudent
from ghost_jax.student.losses import diffusion_loss, mlp_student_loss
from ghost_jax.student.mlp_student import MLPStudent
from ghost_jax.student.sampler import ddim_sample
from ghost_jax.student.schedule import cosine_schedule

# (teacher params pytree, raw actor obs (N, O)) -> deterministic action (N, A)
TeacherPolicy = Callable[[Any, jax.Array], jax.Array]
NormState = running_statistics.RunningStatisticsState


@dataclasses.dataclass(frozen=True)
class StudentConfig:
    """Static settings of student distillation.

    Attributes:
      kind: ``diffusion`` (AdaLN MLP denoiser, x0-prediction, DDIM) or ``mlp`` (baseline).
      history: proprio frames the student reads, newest first (RoboGhost: 15); the env keeps
        at least this many (``TrackingConfig.with_buffer``), the teacher's actor its own.
      normalize_proprio: running mean/std normalisation of the proprio history (off: the
        statistics stay the identity, mean 0 and std 1).
      width, depth: denoiser size (RoboGhost: 256 × 4; up to 16 layers).
      diffusion_steps: T of the cosine schedule; ddim_steps: k at inference (2).
      beta_start, beta_iterations: teacher acts with probability β, linearly 0 after that.
      latent_noise: std of Gaussian noise added to the latents the student sees (robustness).
      style_source: the style condition (RoboPerform's content + style student, diffusion
        only): ``"none"`` (content only, RoboGhost) or ``"latent"``: a per-frame style latent
        injected in every AdaLN block with strength α. In DAgger it is the motion latent of the
        frame (the space the audio adapter is aligned to) unless ``StudentLatents`` bring
        their own; at deploy it is the audio adapter's latent of the music.
      style_strength: α in training (and the default at inference).
      content: the content latent is seen (False: zeros, the "without content" ablation).
    """

    kind: Literal["diffusion", "mlp"] = "diffusion"
    history: int = 15
    normalize_proprio: bool = True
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
    style_source: Literal["none", "latent"] = "none"
    style_strength: float = 1.0
    content: bool = True

    def __post_init__(self) -> None:
        if self.style_source not in ("none", "latent"):
            raise ValueError(f"style_source {self.style_source!r}: expected 'none' or 'latent'")
        if self.kind == "mlp" and (self.style_source != "none" or not self.content):
            raise ValueError("the MLP student has no style input: style_source 'latent' and "
                             "content=False need kind 'diffusion'")
        if not self.content and self.style_source == "none":
            raise ValueError("content=False leaves a content-only student nothing to act on: "
                             "give it a style (style_source 'latent')")

    @property
    def styled(self) -> bool:
        return self.style_source != "none"


class StudentLatents(NamedTuple):
    """Per-frame conditions of a content + style student, in library order (or per env):
    content (..., L) text or motion latents, style (..., S) audio (or motion) latents."""

    content: jax.Array
    style: jax.Array


Latents = jax.Array | StudentLatents  # content only, or content + style


def student_latents(cfg: StudentConfig, latents: Latents) -> Latents:
    """What the student of ``cfg`` conditions on: the content array for a content-only student;
    ``StudentLatents`` for a styled one (a plain array is its own style: ``style_source``),
    the content zeroed when ``cfg.content`` is off.

    Raises:
      ValueError: style latents for a content-only student.
    """
    if not cfg.styled:
        if isinstance(latents, StudentLatents):
            raise ValueError("style latents given to a content-only student (style_source "
                             "'none')")
        return latents
    if not isinstance(latents, StudentLatents):
        latents = StudentLatents(latents, latents)
    if not cfg.content:
        latents = latents._replace(content=jnp.zeros_like(latents.content))
    return latents


@struct.dataclass
class StudentState:
    params: dict
    opt_state: optax.OptState
    proprio_norm: NormState  # running statistics of the (H·P,) proprio history
    env_state: EnvState  # (N,) batched
    seeds: jax.Array  # (N, 2) per-env noise seeds of the DDIM sampler
    key: jax.Array
    iteration: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class Dagger:
    cfg: StudentConfig
    init: Callable
    update: Callable
    # (params, proprio_norm, latent (N, L) or StudentLatents, raw proprio (N, H·P), seeds (N, 2),
    #  step, alpha=None) -> (N, A)
    act: Callable


def student_inputs(env: TrackingEnv, state: EnvState, latents: Latents,
                   history: int) -> tuple[Latents, jax.Array]:
    """(latent (N, L), raw proprio (N, H·P)) of batched env states: no explicit reference.

    The latent is the one of the reference frame at the env's current time (of each field,
    when ``latents`` are ``StudentLatents``); proprio is the
    newest ``history`` = H frames of the env's proprioceptive buffer ``info.history``
    (N, H_buf, P): gravity, gyro, joints, velocities, last action, newest frame first.

    Raises:
      ValueError: the env keeps fewer than H frames (build it with
        ``TrackingConfig.with_buffer(H)``).
    """
    lib = env.lib
    frame = jnp.clip(jnp.round(state.info.time * lib.fps).astype(jnp.int32), 0,
                     lib.clip_length[state.info.clip] - 1)
    latent = jax.tree.map(lambda z: z[lib.clip_start[state.info.clip] + frame], latents)
    buffer = state.info.history
    if buffer.shape[-2] < history:
        raise ValueError(f"the env keeps {buffer.shape[-2]} proprio frames, the student reads "
                         f"{history}: build it with TrackingConfig.with_buffer({history})")
    return latent, buffer[:, :history].reshape(buffer.shape[0], -1)


def _split_like(key: jax.Array, tree: Any) -> Any:
    """One key per leaf of ``tree``, in its structure (``key`` itself for a single leaf)."""
    leaves, treedef = jax.tree.flatten(tree)
    if len(leaves) == 1:
        return jax.tree.unflatten(treedef, [key])
    return jax.tree.unflatten(treedef, list(jax.random.split(key, len(leaves))))


def init_proprio_norm(size: int) -> NormState:
    """Identity running statistics (mean 0, std 1, count 0) of (size,) proprio; strongly typed,
    as a checkpoint restores them, so a resumed state matches the compiled update."""
    norm = running_statistics.init_state(jnp.zeros(size))
    return norm.replace(std_eps=jnp.float32(norm.std_eps))


# Floor of the proprio std (the motion AE's feature floor): with β = 0 the zero-initialised
# student acts 0 throughout the first rollout, so every last-action feature is exactly 0 there;
# brax's default floor (1e-6) would then scale the next rollout's actions of about 0.02 to 2e4.
PROPRIO_STD_FLOOR = 1e-2


def update_proprio_norm(norm: NormState, proprio: jax.Array) -> NormState:
    """``norm`` with a batch of raw proprio (M, H·P) added (Welford; brax's ``update``), each
    feature's std at least ``PROPRIO_STD_FLOOR``."""
    return running_statistics.update(norm, proprio, std_min_value=PROPRIO_STD_FLOOR)


def normalize_proprio(norm: NormState, proprio: jax.Array) -> jax.Array:
    """``(proprio − mean) / std`` of raw proprio (..., H·P), as every student path applies it."""
    return running_statistics.normalize(proprio, norm)


def make_dagger(cfg: StudentConfig, env: TrackingEnv, teacher_policy: TeacherPolicy,
                task: TaskParams | None = None) -> Dagger:
    """Pure DAgger functions for ``env`` labelled by ``teacher_policy`` (see module docstring).

    ``task``: the env's traced task parameters (the teacher run's ``hyper.task``, so the student
    distils in the task its teacher trained in); None: ``TaskParams()``.
    """
    action_size = env.action_size
    sched = cosine_schedule(cfg.diffusion_steps)
    if cfg.kind == "diffusion":
        net = DiffusionStudent(action_size, width=cfg.width, depth=cfg.depth,
                               style_strength=cfg.style_strength)
    else:
        net = MLPStudent(action_size, hidden=cfg.mlp_hidden)
    optimizer = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm),
                            optax.adamw(cfg.learning_rate))
    v_reset = jax.vmap(lambda e, k, p: e.reset(k, p), in_axes=(None, 0, None))
    v_step = jax.vmap(lambda e, s, a, p: e.step(s, a, p), in_axes=(None, 0, 0, None))

    def apply(p, x_t, t, cond, alpha=None):
        """The denoiser on cond = (latent (content only) or StudentLatents, proprio)."""
        lat, pro = cond
        if isinstance(lat, StudentLatents):
            return net.apply(p, x_t, t, lat.content, pro, lat.style, alpha)
        return net.apply(p, x_t, t, lat, pro)

    def act(params, norm: NormState, latent, proprio, seeds, step, alpha=None):
        """Actions (N, A) of raw proprio (N, H·P), normalised with ``norm`` here; ``alpha``
        overrides the style strength of a styled student."""
        proprio = normalize_proprio(norm, proprio)
        latent = student_latents(cfg, latent)
        if cfg.kind == "mlp":
            return net.apply(params, latent, proprio)

        def model(x_t, t, cond):
            return apply(params, x_t, t, cond, alpha)

        def one(seed, lat, pro):
            key = jax.random.fold_in(seed, step)
            return ddim_sample(model, sched, key, (lat, pro), (action_size,), cfg.ddim_steps)

        return jax.vmap(one)(seeds, latent, proprio)

    def init(key: jax.Array, env: TrackingEnv, latents: Latents) -> StudentState:
        k_net, k_env, k_seed, k_state = jax.random.split(key, 4)
        params = default_params(env.lib.num_clips, task=task)
        env_state = v_reset(env, jax.random.split(k_env, cfg.num_envs), params)
        latent, proprio = student_inputs(env, env_state, student_latents(cfg, latents),
                                         cfg.history)
        first = jax.tree.map(lambda z: z[:1], latent)
        if cfg.kind == "mlp":
            net_params = net.init(k_net, first, proprio[:1])
        else:
            net_params = net.init(k_net, jnp.zeros((1, action_size)), jnp.zeros((1,), jnp.int32),
                                  *((first.content, proprio[:1], first.style)
                                    if cfg.styled else (first, proprio[:1])))
        norm = init_proprio_norm(proprio.shape[-1])
        return StudentState(params=net_params, opt_state=optimizer.init(net_params),
                            proprio_norm=norm, env_state=env_state,
                            seeds=jax.random.split(k_seed, cfg.num_envs), key=k_state,
                            iteration=jnp.int32(0))

    def loss_fn(net_params, key, latent, proprio, label):
        """Distillation loss of a minibatch; ``proprio`` (B, H·P) already normalised."""
        if cfg.kind == "mlp":
            return mlp_student_loss(net_params, lambda p, c: net.apply(p, *c), (latent, proprio),
                                    label)

        return diffusion_loss(net_params, apply, sched, key, (latent, proprio), label)

    def iteration(state: StudentState, env: TrackingEnv, latents: Latents, teacher: Any):
        latents = student_latents(cfg, latents)
        env_params = default_params(env.lib.num_clips, task=task)
        frac = jnp.clip(state.iteration / max(cfg.beta_iterations, 1), 0.0, 1.0)
        beta = cfg.beta_start * (1.0 - frac) if cfg.beta_iterations else 0.0

        def one_step(carry, key):
            env_state, t = carry
            k_mix, k_noise = jax.random.split(key)
            latent, proprio = student_inputs(env, env_state, latents, cfg.history)
            latent = jax.tree.map(
                lambda z, k: z + cfg.latent_noise * jax.random.normal(k, z.shape), latent,
                _split_like(k_noise, latent))
            label = teacher_policy(teacher, env_state.obs.actor)
            student = act(state.params, state.proprio_norm, latent, proprio, state.seeds,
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
        flat = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]),
                            {k: data[k] for k in ("latent", "proprio", "label")})
        # Statistics first, then SGD on the rollout normalised with them (module docstring).
        norm = state.proprio_norm
        if cfg.normalize_proprio:
            norm = update_proprio_norm(norm, flat["proprio"])
        flat["proprio"] = normalize_proprio(norm, flat["proprio"])

        def epoch(carry, k):
            params, opt_state = carry
            k_perm, k_mb = jax.random.split(k)
            perm = jax.random.permutation(k_perm, flat["label"].shape[0])
            mbs = jax.tree.map(lambda x: x[perm].reshape(cfg.num_minibatches, -1, *x.shape[1:]),
                               flat)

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
        new = state.replace(params=params, opt_state=opt_state, proprio_norm=norm,
                            env_state=env_state, key=key, iteration=state.iteration + 1)
        return new, metrics

    def update(state: StudentState, env: TrackingEnv, latents: Latents, teacher: Any):
        """``iterations_per_update`` DAgger iterations labelled by ``teacher`` (its params)."""
        return jax.lax.scan(lambda s, _: iteration(s, env, latents, teacher), state, None,
                            length=cfg.iterations_per_update)

    return Dagger(cfg=cfg, init=init, update=update, act=act)
