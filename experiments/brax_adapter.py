"""Our G1 tracking env behind brax's ``Env`` interface, for brax's PPO (``bench_ppo.py``).

``BraxTrackingEnv`` is one env: ``reset(rng)`` and ``step(state, action)`` call our
``TrackingEnv.reset`` / ``TrackingEnv.step`` with fixed ``TrackingParams`` and return a brax
``State`` whose

* ``pipeline_state`` is our whole ``EnvState`` (MJX data, task info, ...),
* ``obs`` is ``{"state": actor obs, "privileged_state": critic obs}`` (brax's asymmetric
  actor-critic keys, ``policy_obs_key`` / ``value_obs_key`` of ``make_ppo_networks``),
* ``reward`` / ``done`` are ours (``done = termination | truncation``),
* ``info`` holds what brax's PPO reads when it does *not* wrap the env: ``truncation`` (GAE
  masks time-outs with it), ``time_out`` (for ``bootstrap_on_timeout``), ``episode_done`` and
  ``episode_metrics`` (collected by ``acting.generate_unroll``; only logged when
  ``log_training_metrics``).

``make_brax_env`` batches it with brax's own ``VmapWrapper``. Train it with
``ppo.train(..., wrap_env=False)``: our env auto-resets finished episodes inside ``step`` (a
fresh sampled start state, time-outs kept apart in ``truncation``), so brax's
``EpisodeWrapper`` + ``AutoResetWrapper`` must not be stacked on top. The auto-reset wrapper
would replace our fresh start state by its cached first state wherever ``done`` is set, and
the episode wrapper would add a second time limit. With ``wrap_env=False`` brax's
``train()`` uses the env exactly as given. It resets it once with a batch of keys
(``pmap(env.reset)`` over (devices, N) keys) and then only calls ``step``, so the batching
has to come from ``VmapWrapper``.

Unlike ours, where the env and its params are arguments of the compiled program, brax closes
over the env object. The MJX model and motion library arrays therefore become constants of
brax's compiled ``training_epoch``.
"""

from __future__ import annotations

from typing import Any

import jax
from brax.envs.base import Env, State
from brax.envs.wrappers.training import VmapWrapper

from ghost_jax.envs.config import TrackingParams
from ghost_jax.envs.state import EnvState
from ghost_jax.envs.tracking import TrackingEnv

POLICY_OBS_KEY = "state"
VALUE_OBS_KEY = "privileged_state"


class BraxTrackingEnv(Env):
    """One ``TrackingEnv`` as a brax ``Env`` with fixed task parameters (see module doc)."""

    def __init__(self, env: TrackingEnv, params: TrackingParams) -> None:
        self._env = env
        self._params = params

    @property
    def tracking_env(self) -> TrackingEnv:
        """The wrapped tracking env."""
        return self._env

    def reset(self, rng: jax.Array) -> State:
        """A fresh episode from ``rng`` (one env: ``rng`` is a single key)."""
        return _to_brax(self._env.reset(rng, self._params))

    def step(self, state: State, action: jax.Array) -> State:
        """One control step; finished episodes are reset inside our ``step``."""
        return _to_brax(self._env.step(state.pipeline_state, action, self._params))

    @property
    def observation_size(self) -> dict[str, tuple[int, ...]]:
        return {POLICY_OBS_KEY: (int(self._env.actor_spec.size),),
                VALUE_OBS_KEY: (int(self._env.critic_spec.size),)}

    @property
    def action_size(self) -> int:
        return int(self._env.action_size)

    @property
    def backend(self) -> str:
        return "mjx"


def _to_brax(s: EnvState) -> State:
    info: dict[str, Any] = {
        "truncation": s.truncation,
        "time_out": s.truncation,
        "episode_done": s.done,
        "episode_metrics": {},
    }
    return State(
        pipeline_state=s,
        obs={POLICY_OBS_KEY: s.obs.actor, VALUE_OBS_KEY: s.obs.critic},
        reward=s.reward,
        done=s.done,
        metrics={},
        info=info,
    )


def make_brax_env(env: TrackingEnv, params: TrackingParams) -> VmapWrapper:
    """The batched brax env for ``ppo.train(environment=..., wrap_env=False)``.

    ``reset`` takes a batch of keys (N, 2) and ``step`` batched states and actions (N, A).
    """
    return VmapWrapper(BraxTrackingEnv(env, params))


__all__ = ["POLICY_OBS_KEY", "VALUE_OBS_KEY", "BraxTrackingEnv", "make_brax_env"]
