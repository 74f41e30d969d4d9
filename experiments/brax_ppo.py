"""The brax side of the PPO-throughput benchmark (``experiments/bench_ppo.py``).

``time_brax`` trains brax 0.14.2's PPO (``brax.training.agents.ppo.train``) on our G1
tracking env (through ``experiments/brax_adapter.py``) with arguments that make one brax
training step one of our teacher's PPO iterations (``brax_ppo_kwargs``) and networks of our
sizes (``brax_network_kwargs``), and times its steady-state epochs.
"""

from __future__ import annotations

import functools
import itertools
import statistics
import time
from collections.abc import Sequence
from typing import Any

import jax
import numpy as np


def ensure_brax_jax_compat() -> bool:
    """Give jax ``device_put_replicated`` back where it was removed; True if patched.

    brax 0.14.2's ``ppo.train`` calls ``jax.device_put_replicated`` once, to put the initial
    training state on the devices of its ``pmap``; newer jax (0.10) removed it. The stand-in
    stacks one copy per device along a new leading axis sharded over those devices, which is
    what a ``pmap`` takes.
    """
    if hasattr(jax, "device_put_replicated"):
        return False

    def device_put_replicated(x: Any, devices: Sequence[Any]) -> Any:
        mesh = jax.sharding.Mesh(np.array(devices), ("i",))
        sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("i"))
        return jax.tree.map(
            lambda a: jax.device_put(np.stack([np.asarray(a)] * len(devices)), sharding), x)

    jax.device_put_replicated = device_put_replicated  # type: ignore[attr-defined]
    return True


def brax_ppo_kwargs(num_envs: int, iterations: int, epochs: int, seed: int,
                    num_eval_envs: int, episode_length: int) -> dict[str, Any]:
    """``brax.training.agents.ppo.train`` arguments matching one iteration of our teacher.

    One brax training step = ``batch_size · num_minibatches / num_envs`` = 1 unroll of 24
    steps of N envs (N·24 env steps), then ``num_updates_per_batch`` = 5 passes of 4
    minibatches of N/4 length-24 trajectories each. That is our 5 epochs × 4 minibatches of
    N·24/4 transitions. The hyperparameters are our ``PPOHyper`` / ``PPOLossConfig``
    defaults. ``num_timesteps`` gives ``epochs`` epochs of ``iterations`` steps.
    """
    from ghost_jax.rl.ppo_loss import PPOHyper, PPOLossConfig

    h, lc = PPOHyper(), PPOLossConfig()
    return {
        "num_timesteps": epochs * iterations * num_envs * 24,
        "wrap_env": False,
        "num_envs": num_envs,
        # Unused for training with wrap_env=False; brax's Evaluator needs an int.
        "episode_length": episode_length,
        "unroll_length": 24,
        "batch_size": num_envs // 4,
        "num_minibatches": 4,
        "num_updates_per_batch": 5,
        "normalize_observations": True,
        "learning_rate": float(h.lr),
        "entropy_cost": float(h.entropy_coef),
        "discounting": float(h.gamma),
        "gae_lambda": float(h.lam),
        "clipping_epsilon": float(h.clip_eps),
        "clipping_epsilon_value": float(h.value_clip_eps) if lc.clip_value else None,
        "vf_loss_coefficient": float(h.value_coef),
        "max_grad_norm": float(lc.max_grad_norm),
        "normalize_advantage": bool(lc.normalize_advantages),
        "learning_rate_schedule": "ADAPTIVE_KL" if lc.adaptive_kl else None,
        "desired_kl": float(h.desired_kl),
        "learning_rate_schedule_min_lr": float(h.lr_min),
        "learning_rate_schedule_max_lr": float(h.lr_max),
        "bootstrap_on_timeout": True,
        "num_evals": epochs + 1,
        "run_evals": False,
        "num_eval_envs": num_eval_envs,
        "seed": seed,
    }


def brax_network_kwargs(hidden: tuple[int, ...]) -> dict[str, Any]:
    """``make_ppo_networks`` arguments: our sizes, ELU, asymmetric obs keys, and a
    state-independent learnable log-std Gaussian without tanh (as our policy)."""
    from experiments.brax_adapter import POLICY_OBS_KEY, VALUE_OBS_KEY

    return {
        "policy_hidden_layer_sizes": hidden,
        "value_hidden_layer_sizes": hidden,
        "activation": "elu",
        "policy_obs_key": POLICY_OBS_KEY,
        "value_obs_key": VALUE_OBS_KEY,
        "distribution_type": "normal",
        "noise_std_type": "log",
        "init_noise_std": 1.0,
        "state_dependent_std": False,
    }


def time_brax(env: Any, num_envs: int, iterations: int, repeats: int, seed: int,
              num_eval_envs: int, hidden: tuple[int, ...]) -> dict[str, Any]:
    """Run brax's ``ppo.train`` for ``repeats + 1`` epochs of k steps; time them (one row of
    ``bench_ppo``'s report; actor and critic MLPs of widths ``hidden``)."""
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo
    from flax import linen

    from experiments.brax_adapter import make_brax_env
    from ghost_jax.envs.config import default_params
    from ghost_jax.teacher.train import TeacherConfig

    ensure_brax_jax_compat()
    params = default_params(env.lib.num_clips, TeacherConfig().num_bins)
    benv = make_brax_env(env, params)
    net_kwargs = brax_network_kwargs(hidden)
    net_kwargs["activation"] = linen.elu
    factory = functools.partial(ppo_networks.make_ppo_networks, **net_kwargs)
    epochs = repeats + 1
    kwargs = brax_ppo_kwargs(num_envs, iterations, epochs, seed, num_eval_envs,
                             int(env.cfg.episode_steps))
    progress: list[tuple[float, int, float]] = []

    def progress_fn(step: int, metrics: dict[str, Any]) -> None:
        progress.append((time.perf_counter(), int(step), float(metrics["training/walltime"])))

    t0 = time.perf_counter()
    _, out_params, _ = ppo.train(environment=benv, network_factory=factory,
                                 progress_fn=progress_fn, **kwargs)
    total_s = time.perf_counter() - t0
    if len(progress) != epochs:
        raise RuntimeError(f"brax reported {len(progress)} epochs, expected {epochs}")
    cumulative = [w for _, _, w in progress]
    walls = [cumulative[0]] + [b - a for a, b in itertools.pairwise(cumulative)]
    median = statistics.median(walls[1:])
    steps_per_epoch = iterations * num_envs * 24
    if progress[-1][1] != epochs * steps_per_epoch:
        raise RuntimeError(f"brax ran {progress[-1][1]} env steps, expected "
                           f"{epochs * steps_per_epoch}")
    row = {
        "impl": "brax", "network": "mlp", "num_envs": num_envs,
        "steps_per_s": steps_per_epoch / median,
        "compile_s": walls[0] - median,
        "iterations_timed": iterations * repeats,
        "iterations_per_call": iterations,
        "timed_calls": repeats,
        "median_call_s": median,
        "wall_s": walls[1:],
        "first_call_s": walls[0],
        "setup_s": progress[0][0] - t0 - walls[0],
        "train_total_s": total_s,
        "network_params": int(sum(x.size for x in jax.tree.leaves(out_params[1:]))),
    }
    del out_params
    return row
