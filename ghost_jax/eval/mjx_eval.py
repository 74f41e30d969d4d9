"""Evaluate a policy in MJX: every clip played once from its first frame, deterministically.

No domain randomisation, no observation or reset noise, no time-out: an episode ends at the
clip's end (success if nothing failed on the way, see ``metrics.episode_success``) or at the
first termination. Errors are averaged over the steps the robot was alive.

``Evaluator`` compiles that rollout once for a parameterised policy, optionally ahead of time
in a worker thread, so a training loop can evaluate every few updates without waiting for the
compile and reuse it for its final evaluation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.envs.config import default_params, eval_params
from ghost_jax.envs.state import EnvState
from ghost_jax.envs.tracking import TrackingEnv
from ghost_jax.eval.metrics import STEP_METRICS, episode_success
from ghost_jax.motion.library import MotionLibrary

Policy = Callable[[jax.Array], jax.Array]  # raw actor obs (N, A_obs) -> action (N, A)
# (batched env state (N,), control step () int32) -> action (N, A): policies that need more
# than the actor observation (a student reads latents and its proprio history from the state).
StatePolicy = Callable[[EnvState, jax.Array], jax.Array]


def evaluation_env(env: TrackingEnv) -> TrackingEnv:
    """``env`` without randomisation and with a time limit beyond every clip."""
    longest = float(np.max(np.asarray(env.lib.clip_length))) / env.lib.fps
    cfg = dataclasses.replace(env.cfg, domain_randomization=False,
                              episode_seconds=longest + 10.0)
    return env.replace(cfg=cfg)


def rollout_clips(env: TrackingEnv, policy: StatePolicy, key: jax.Array, num_steps: int) -> dict:
    """Play all C clips in parallel from frame 0 for ``num_steps`` control steps.

    Returns per-step records (T, C): the ``STEP_METRICS`` errors, done, termination, truncation.
    """
    num_clips = env.lib.num_clips
    params = eval_params(default_params(num_clips))
    clips = jnp.arange(num_clips, dtype=jnp.int32)
    state = jax.vmap(env.reset_at, in_axes=(0, None, 0, None))(
        jax.random.split(key, num_clips), params, clips, jnp.float32(0.0))

    def one(carry, _):
        state, t = carry
        nxt = jax.vmap(env.step, in_axes=(0, 0, None))(state, policy(state, t), params)
        rec = {k: nxt.metrics[k] for k in STEP_METRICS}
        rec.update(done=nxt.done, termination=nxt.termination, truncation=nxt.truncation)
        return (nxt, t + 1), rec

    _, records = jax.lax.scan(one, (state, jnp.int32(0)), None, length=num_steps)
    return records


def eval_steps(env: TrackingEnv) -> int:
    """Control steps that play every clip of ``env.lib`` to its end."""
    return int(np.max(np.asarray(env.lib.clip_length))) + 1


METRIC_KEYS = ("success", "e_mpjpe", "e_mpkpe", "e_mpkpe_local", "e_vel")
EVAL_KEYS = (*METRIC_KEYS, "completion")  # completion: where the clips' lengths are known


def summarize(records: dict, clip_names: tuple[str, ...],
              categories: tuple[str, ...] | None = None,
              clip_steps: tuple[int, ...] | None = None) -> dict:
    """Per-clip, per-category and overall success, E_mpjpe (rad), E_mpkpe (m, global and
    local), E_vel and, with ``clip_steps``, completion (the fraction of the clip played before
    the episode ended: a graded signal where success is still 0).

    Args:
      records: name -> (T, C) per-step arrays (``error/*``, ``termination``, ``truncation``,
        ``done``) of C clips played from their first frame.
      clip_names: (C,) names; categories: (C,) labels (``MotionLibrary.clip_categories``).
      clip_steps: (C,) control steps of each clip (``MotionLibrary.clip_control_steps``).

    Returns ``{"overall": {...}, "clips": {name: {...}}}`` and, with ``categories``,
    ``"per_category": {label: {...metric means, "clips": n}}``; every mean is over clips.
    """
    for what, labels in (("categories", categories), ("clip_steps", clip_steps)):
        if labels is not None and len(labels) != len(clip_names):
            raise ValueError(f"{len(labels)} {what} for {len(clip_names)} clips")
    if len(set(clip_names)) != len(clip_names):
        raise ValueError(f"clip names repeat in {clip_names}: results are keyed by name "
                         "(build_library makes them unique)")
    rec = {k: np.asarray(v) for k, v in records.items()}
    done = rec["done"] > 0
    num_steps = done.shape[0]
    first_done = np.where(done.any(0), done.argmax(0), num_steps - 1)
    per_clip = {}
    for c, name in enumerate(clip_names):
        alive = slice(0, first_done[c] + 1)
        mpkpe = rec["error/mpkpe"][alive, c]
        reached_end = bool(rec["truncation"][first_done[c], c] > 0)
        per_clip[name] = {
            "success": float(episode_success(mpkpe, rec["termination"][alive, c], reached_end)),
            "steps": int(first_done[c] + 1),
            "e_mpjpe": float(rec["error/mpjpe"][alive, c].mean()),
            "e_mpkpe": float(mpkpe.mean()),
            "e_mpkpe_local": float(rec["error/mpkpe_local"][alive, c].mean()),
            "e_vel": float(rec["error/vel"][alive, c].mean()),
        }
        if clip_steps is not None:
            per_clip[name]["completion"] = min((first_done[c] + 1) / clip_steps[c], 1.0)
    rows = list(per_clip.values())
    result = {"overall": _mean(rows), "clips": per_clip}
    if categories is not None:
        result["per_category"] = {
            cat: {**_mean([r for r, c in zip(rows, categories, strict=True) if c == cat]),
                  "clips": categories.count(cat)}
            for cat in dict.fromkeys(categories)
        }
    return result


def summarize_clips(records: dict, lib: MotionLibrary, control_dt: float) -> dict:
    """``summarize`` with the names, categories and control steps of ``lib``'s clips."""
    return summarize(records, lib.clip_names, lib.clip_categories,
                     lib.clip_control_steps(control_dt))


def _mean(rows: list[dict]) -> dict[str, float]:
    return {k: float(np.mean([r[k] for r in rows])) for k in EVAL_KEYS if k in rows[0]}


ParamPolicy = Callable[[Any, jax.Array], jax.Array]  # (params, raw actor obs (C, A_obs)) -> (C, A)


class Evaluator:
    """Every clip of ``env.lib`` played once by ``policy(params, obs)``; compiled once.

    ``start_compile(params)`` compiles for the shapes of ``params`` in a worker thread (the
    caller goes on, e.g. training); ``evaluator(params)`` waits for that compile (or jits on
    first use) and returns ``summarize``'s result. Parameters are fetched to the host first, so
    any sharding works.
    """

    def __init__(self, env: TrackingEnv, policy: ParamPolicy, key: jax.Array | None = None
                 ) -> None:
        self.env = evaluation_env(env)
        num_steps = eval_steps(self.env)
        key = jax.random.PRNGKey(0) if key is None else key

        def run(env: TrackingEnv, params: Any) -> dict:
            return rollout_clips(env, lambda state, _: policy(params, state.obs.actor), key,
                                 num_steps)

        self._jit = jax.jit(run)
        self._compiled: Future | None = None

    def start_compile(self, params: Any) -> None:
        """Compile for ``params``' shapes and dtypes in a background thread."""
        from ghost_jax.runs import compile_in_background

        self._compiled = compile_in_background(self._jit, self.env, jax.device_get(params))

    def __call__(self, params: Any) -> dict:
        params = jax.device_get(params)
        run = self._jit if self._compiled is None else self._compiled.result()
        return summarize_clips(run(self.env, params), self.env.lib, self.env.cfg.control_dt)


def evaluate(env: TrackingEnv, policy: Policy, key: jax.Array | None = None) -> dict:
    """Evaluate ``policy`` (of the actor observation) on every clip of ``env.lib``.

    See ``summarize`` for the result; policies that read the env state use ``rollout_clips``.
    """
    return Evaluator(env, lambda _, obs: policy(obs), key)(None)


def eval_row(result: dict | None) -> dict[str, float]:
    """``eval/<metric>`` scalars of a result's ``overall`` for metrics.csv / TensorBoard; NaN
    for every metric without a result (an update that was not evaluated)."""
    overall = result["overall"] if result is not None else {}
    return {f"eval/{k}": float(overall.get(k, np.nan)) for k in EVAL_KEYS}
