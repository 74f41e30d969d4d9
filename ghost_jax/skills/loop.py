"""The thin Python loop shared by skill and high-level-controller runs.

A run directory holds ``config.json`` (``kind`` plus everything needed to rebuild env and
networks), ``checkpoints/`` (orbax, the last ``keep`` saves), ``metrics.csv`` and TensorBoard
events (``RunLog``). Training into a directory that holds a run needs ``--resume``, which
restores the newest usable checkpoint (parameters, optimisers, normalisers, iteration, key;
envs restart from fresh resets) and continues with the run's own ``config.json`` (the call's
budget applies). Parameters that turn non-finite stop the run without saving them.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import orbax.checkpoint as ocp

from ghost_jax.run_log import RunLog
from ghost_jax.runs import (
    Log,
    NonFiniteParams,
    check_out_dir,
    check_positive,
    compile_in_background,
    restore_newest,
    resume_config,
)


def config_from_dict(template: Any, values: dict) -> Any:
    """``template`` (a frozen dataclass) with ``values`` as ``dataclasses.asdict`` wrote them:
    nested dataclasses rebuilt, lists back to tuples; keys it lacks keep the template's."""

    def leaf(x: Any) -> Any:
        return tuple(leaf(v) for v in x) if isinstance(x, list) else x

    updates = {}
    names = {f.name for f in dataclasses.fields(template)}
    for name, value in values.items():
        if name not in names:
            raise ValueError(f"config.json: unknown setting {name!r} of "
                             f"{type(template).__name__}")
        current = getattr(template, name)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            updates[name] = config_from_dict(current, value)
        else:
            updates[name] = leaf(value)
    return dataclasses.replace(template, **updates)


@dataclasses.dataclass(frozen=True, eq=False)
class LoopParts:
    """What the loop needs of a trainer.

    Attributes:
      init, update: the trainer's pure ``init(key, hyper, env)`` / ``update(state, hyper, env)``.
      checkpoint_tree: state -> the pytree a checkpoint keeps.
      params_finite: state -> () bool.
      steps_per_iteration, iterations_per_update: for the step counts in ``metrics.csv``.
      shown: (label, key, format) of the progress bar.
    """

    init: Callable[..., Any]
    update: Callable[..., tuple[Any, dict]]
    checkpoint_tree: Callable[[Any], dict]
    params_finite: Callable[[Any], jax.Array]
    steps_per_iteration: int
    iterations_per_update: int
    shown: tuple[tuple[str, str, str], ...]


@dataclasses.dataclass(frozen=True)
class Budget:
    """A call's schedule: total env steps, checkpoint cadence and wall-clock budget."""

    total_steps: int
    checkpoint_every: int = 5
    keep: int = 3
    max_minutes: float | None = None


def resumed_config(run_dir: Path, cfg: Any, resume: bool, kind: str,
                   to_dict: Callable[[Any], dict], from_dict: Callable[[dict], Any],
                   per_call: dict, log: Log = print) -> Any:
    """The config a call trains with: ``cfg``, or on ``--resume`` the run's own with the
    call's ``per_call`` settings applied (noting where the command differs)."""
    check_out_dir(run_dir, kind, resume)
    path = Path(run_dir) / "config.json"
    if resume and path.exists():
        saved = dataclasses.replace(from_dict(json.loads(path.read_text())), **per_call)
        return resume_config(saved, cfg, to_dict, log)
    return cfg


def call_config(run_dir: Path, cfg: Any, resume: bool, kind: str,
                to_dict: Callable[[Any], dict], from_dict: Callable[[dict], Any],
                log: Log = print) -> Any:
    """``resumed_config`` with this call's budget (``total_steps``, ``max_minutes``) applied,
    the budget fields checked positive (minutes may be 0)."""
    cfg = resumed_config(run_dir, cfg, resume, kind, to_dict, from_dict,
                         {"total_steps": cfg.total_steps, "max_minutes": cfg.max_minutes}, log)
    check_positive(steps=cfg.total_steps, checkpoint_every=cfg.checkpoint_every, keep=cfg.keep)
    check_positive(allow_zero=True, minutes=cfg.max_minutes)
    return cfg


def restore(ckpt_dir: Path, template: Any, parts: LoopParts, log: Log = print,
            set_aside: bool = False) -> Any | None:
    """The newest usable checkpoint merged into ``template`` (None if there is none)."""
    restored = restore_newest(
        ckpt_dir, parts.checkpoint_tree(template),
        valid=lambda t: bool(parts.params_finite(template.replace(**t))), log=log,
        set_aside=set_aside)
    return None if restored is None else template.replace(**restored)


def run_loop(run_dir: Path, kind: str, config_dict: dict, parts: LoopParts, env: Any,
             hyper: Any, seed: int, budget: Budget, resume: bool, log: Log = print) -> Any:
    """Train into ``run_dir`` (``config_dict`` becomes ``config.json``); returns the state."""
    run_dir = Path(run_dir)
    t0 = time.time()
    key = jax.random.PRNGKey(seed)
    update = jax.jit(parts.update, donate_argnums=(0,))
    compiling = compile_in_background(update, jax.eval_shape(parts.init, key, hyper, env),
                                      hyper, env)
    state = jax.jit(parts.init)(key, hyper, env)
    ckpt_dir = (run_dir / "checkpoints").resolve()
    resumed = None
    if resume:
        restored = restore(ckpt_dir, state, parts, log, set_aside=True)
        if restored is not None:
            state = restored
            log(f"resumed from iteration {int(state.iteration)}")
        resumed = int(state.iteration)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps({"kind": kind, **config_dict}, indent=1))
    update = compiling.result()
    per_update = parts.iterations_per_update
    total = max(1, -(-budget.total_steps // (parts.steps_per_iteration * per_update)))
    first = int(state.iteration) // per_update
    options = ocp.CheckpointManagerOptions(max_to_keep=budget.keep)
    with ocp.CheckpointManager(ckpt_dir, options=options) as mgr, RunLog(
            run_dir, kind, total, first, resume, checkpoint_every=budget.checkpoint_every,
            max_minutes=budget.max_minutes, t0=t0, log=log,
            resumed_iteration=resumed) as run_log:
        for u in range(first, total):
            tu = time.time()
            pending, metrics = update(state, hyper, env)
            if not bool(parts.params_finite(pending)):
                raise NonFiniteParams(
                    f"parameters became non-finite at update {u}; newest checkpoint kept")
            state = pending
            iteration = int(state.iteration)
            run_log.log_update(metrics, iteration=iteration,
                               steps_per_iteration=parts.steps_per_iteration,
                               iterations=per_update, started=tu, shown=parts.shown)
            if run_log.save_or_stop(mgr, u, iteration, parts.checkpoint_tree(state)):
                break
        mgr.wait_until_finished()
    if run_log.interrupted:
        raise KeyboardInterrupt
    return state
