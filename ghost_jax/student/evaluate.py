"""Evaluate a student in MJX with the shared metrics, optionally with noisy latents.

``mjx_eval.evaluate`` plays a policy of the actor observation; a student acts from the env
state instead (the latent at the reference's current frame, its proprio history normalised
with the run's running statistics as in training, a per-env DDIM seed and the step). This
module plays every clip once from its first frame through ``mjx_eval.rollout_clips``
(``evaluation_env``: no randomisation, no noise, no time-out) with that *state* policy, and
scores the records with ``mjx_eval.summarize``: per-clip and overall success, E_mpjpe, E_mpkpe
(global and local), E_vel.

Latent noise: σ·N(0, I) is added to every latent the student sees, drawn afresh at every
step. σ is traced, so a sweep over σ compiles the rollout once.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp

from ghost_jax.envs.state import EnvState
from ghost_jax.envs.tracking import TrackingEnv
from ghost_jax.eval.mjx_eval import (
    StatePolicy,
    eval_steps,
    evaluation_env,
    rollout_clips,
    summarize_clips,
)
from ghost_jax.student.dagger import Dagger, NormState, student_inputs

NOISE_SIGMAS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)


def student_policy(
    env: TrackingEnv, dagger: Dagger, params: dict, norm: NormState, latents: jax.Array,
    seeds: jax.Array, noise: jax.Array | float = 0.0, key: jax.Array | None = None,
) -> StatePolicy:
    """The student as a state policy.

    Args:
      env: the env whose library ``latents`` index (its proprio buffer holds at least the
        student's ``dagger.cfg.history`` frames).
      dagger: the student's ``Dagger`` (``act`` and the history length).
      params: the student's parameters; norm: its proprio running statistics.
      latents: (N_frames, L) latents of ``env.lib`` in library order (``StudentLatents`` of
        content and style for a styled student; a plain array is its own style).
      seeds: (N, 2) per-env DDIM noise seeds (one per batched env state).
      noise: σ of the Gaussian noise added to the latents (0: none).
      key: the noise's key (step t draws with ``fold_in(key, t)``); needed when σ may be > 0.
    """
    key = jax.random.PRNGKey(0) if key is None else key

    def policy(state: EnvState, step: jax.Array) -> jax.Array:
        latent, proprio = student_inputs(env, state, latents, dagger.cfg.history)
        k = jax.random.fold_in(key, step)
        latent = jax.tree.map(lambda z: z + noise * jax.random.normal(k, z.shape), latent)
        return dagger.act(params, norm, latent, proprio, seeds, step)

    return policy


def _student_records(
    env: TrackingEnv, dagger: Dagger, params: dict, norm: NormState, latents: jax.Array,
    noise: jax.Array, key: jax.Array, num_steps: int,
) -> dict:
    k_reset, k_seed, k_noise = jax.random.split(key, 3)
    seeds = jax.random.split(k_seed, env.lib.num_clips)  # (C, 2)
    policy = student_policy(env, dagger, params, norm, latents, seeds, noise, k_noise)
    return rollout_clips(env, policy, k_reset, num_steps)


_run = jax.jit(_student_records, static_argnames=("dagger", "num_steps"))


def _evaluate(
    env: TrackingEnv, dagger: Dagger, params: dict, norm: NormState, latents: jax.Array,
    sigmas: Sequence[float], key: jax.Array | None,
) -> list[dict]:
    env = evaluation_env(env)
    num_steps = eval_steps(env)
    key = jax.random.PRNGKey(0) if key is None else key
    return [summarize_clips(_run(env, dagger, params, norm, latents, jnp.float32(s), key,
                                 num_steps=num_steps), env.lib, env.cfg.control_dt)
            for s in sigmas]


def evaluate_student(
    env: TrackingEnv, dagger: Dagger, params: dict, norm: NormState, latents: jax.Array,
    noise: float = 0.0, key: jax.Array | None = None,
) -> dict:
    """Every clip of ``env.lib`` played once; ``mjx_eval.summarize``'s result.

    Args:
      env: the env (evaluated through ``mjx_eval.evaluation_env``).
      dagger: the student's ``Dagger``; params, norm: its parameters and proprio statistics
        (``StudentRun.params`` / ``.proprio_norm``).
      latents: (N_frames, L) latents of ``env.lib``.
      noise: σ of the latent noise.
      key: reset, DDIM seeds and latent noise (PRNGKey(0) when None).
    """
    return _evaluate(env, dagger, params, norm, latents, (noise,), key)[0]


def noise_sweep(
    env: TrackingEnv, dagger: Dagger, params: dict, norm: NormState, latents: jax.Array,
    sigmas: Sequence[float] = NOISE_SIGMAS, key: jax.Array | None = None,
) -> dict:
    """``evaluate_student`` at every σ in ``sigmas`` (one compile).

    Returns ``{"sigmas": [...], "results": [{"sigma", "overall", "clips"}, ...]}`` with
    ``overall`` / ``clips`` as in ``mjx_eval.summarize`` (success, e_mpjpe, e_mpkpe, ...).
    """
    results = _evaluate(env, dagger, params, norm, latents, sigmas, key)
    return {"sigmas": [float(s) for s in sigmas],
            "results": [{"sigma": float(s), **r} for s, r in zip(sigmas, results, strict=True)]}
