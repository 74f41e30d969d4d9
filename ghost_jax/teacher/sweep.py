"""A sweep of the teacher over traced hyperparameters and seeds, trained as one program.

Every member is a (seed, ``TeacherHyper``) pair; ``stack`` gives the members' hyperparameters a
leading axis and ``make_sweep`` vmaps ``Teacher.init`` / ``Teacher.update`` over it, so a grid
of M members compiles once and trains M × ``num_envs`` envs per step. Static settings (network
sizes, env counts, ``SamplerParams.horizon``) are the same for every member: a sweep over them
is separate runs.

``run_sweep`` drives it from a ``RunConfig``: a thin loop of vmapped updates, then each member
written as an ordinary teacher run directory (``config.json`` with the member's ``hyper`` and
seed, a checkpoint, ``metrics.csv``, ``eval.json``), so ``ghost-jax eval``, ``export``,
``play`` and ``train teacher --resume`` work on any member; ``sweep.json`` lists them all. A
member whose parameters turn non-finite keeps its last finite state (``diverged_at``).
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
from rich.progress import track

from ghost_jax import settings
from ghost_jax.eval.mjx_eval import eval_row
from ghost_jax.run_log import update_row
from ghost_jax.runs import Log, params_finite, write_eval
from ghost_jax.teacher import loop
from ghost_jax.teacher.train import Teacher, TeacherHyper, TrainState, make_train

T = TypeVar("T")


def grid(axes: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Every combination of ``axes`` (dotted key -> candidate values) as {key: value}."""
    keys = list(axes)
    for key in keys:
        if not isinstance(axes[key], list | tuple) or not axes[key]:
            raise ValueError(f"grid {key}: expected a non-empty list of values")
    return [dict(zip(keys, values, strict=True))
            for values in itertools.product(*(axes[k] for k in keys))]


def parse_grid(pairs: Sequence[str]) -> dict[str, list[Any]]:
    """``["ppo.lr=[1e-3,3e-4]", ...]``: each value a JSON list of candidates."""
    form = "KEY=[V1,V2,...] (a JSON list)"
    axes = settings.parse_pairs(pairs, form)
    for key, values in axes.items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"--grid {key}: expected {form}")
    return axes


def member_hyper(base: TeacherHyper, combo: Mapping[str, Any]) -> TeacherHyper:
    """``base`` with the dotted settings of one grid ``combo``."""
    return settings.from_dict(base, settings.nest(combo))


def stack(trees: Sequence[T]) -> T:
    """The pytrees ``trees`` as one with a leading member axis (M, ...). They must agree in
    their static fields (e.g. ``SamplerParams.horizon``), which a vmap cannot vary."""
    structure = jax.tree.structure(trees[0])
    for i, tree in enumerate(trees):
        if jax.tree.structure(tree) != structure:
            raise ValueError(f"sweep member {i} differs from member 0 in a static setting "
                             "(one that recompiles); sweep it as separate runs")
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


def member(tree: T, i: int) -> T:
    """Member ``i`` of a stacked pytree."""
    return jax.tree.map(lambda x: x[i], tree)


@dataclasses.dataclass(frozen=True, eq=False)
class Sweep:
    """vmapped ``init(keys (M,), hypers) -> TrainState`` and ``update(state, hypers) ->
    (state, metrics (M, iterations))``, jitted; ``keep_good(good, new)`` keeps each member's
    newest finite checkpoint parts and reports which members are finite (M,)."""

    init: Any
    update: Any
    keep_good: Any


def make_sweep(teacher: Teacher) -> Sweep:
    """The teacher's functions vmapped over members (env shared, not batched)."""
    init = jax.jit(jax.vmap(teacher.init, in_axes=(0, 0, None)))
    update = jax.jit(jax.vmap(teacher.update, in_axes=(0, 0, None)), donate_argnums=(0,))

    def keep_good(good: dict, new: TrainState) -> tuple[dict, jax.Array]:
        finite = jax.vmap(params_finite)(new.ppo.params)  # (M,)

        def pick(n: jax.Array, g: jax.Array) -> jax.Array:
            return jnp.where(finite.reshape((-1,) + (1,) * (n.ndim - 1)), n, g)

        return jax.tree.map(pick, loop.checkpoint_tree(new), good), finite

    return Sweep(init=init, update=update, keep_good=jax.jit(keep_good, donate_argnums=(0,)))


def run_sweep(cfg: loop.RunConfig, axes: Mapping[str, Sequence[Any]], seeds: int, out: Path,
              evaluate: bool = True, log: Log = print) -> dict[str, Any]:
    """Train the grid ``axes`` × ``seeds`` seeds (from ``cfg.seed``) of ``cfg`` into ``out``,
    then evaluate every member in MJX (unless not ``evaluate``); returns ``sweep.json``'s
    content (also written to ``out``)."""
    out = Path(out)
    if cfg.env.physics_impl != "jax" or cfg.devices != 1:
        raise ValueError("a sweep runs MJX-JAX on one device (--physics jax, --devices 1)")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(f"{out}: not empty (a sweep writes its members into a new or empty "
                         "directory); choose another --out")
    loop.check_run_config(cfg)
    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    members = [(combo, cfg.seed + s) for combo in grid(axes) for s in range(seeds)]
    hypers = [member_hyper(cfg.hyper, combo) for combo, _ in members]
    stacked = stack(hypers)  # static settings checked before anything compiles
    env = loop.build_env(cfg)
    teacher = make_train(cfg.teacher, env)
    cfg = dataclasses.replace(cfg, teacher=teacher.cfg)
    sweep = make_sweep(teacher)
    keys = jnp.stack([jax.random.PRNGKey(seed) for _, seed in members])
    t0 = time.time()
    good, rows, diverged_at = _train(sweep, keys, stacked, env, cfg, log)
    train_wall = time.time() - t0
    evaluator = loop.teacher_evaluator(env, teacher) if evaluate else None
    results = []
    for i, (combo, seed) in enumerate(members):
        run_dir = out / f"member_{i:03d}"
        tree = jax.device_get(member(good, i))
        result = (None if evaluator is None
                  else evaluator((tree["ppo"].params, tree["actor_norm"])))
        kept = rows[i][:diverged_at[i]]  # the rows of the updates its kept state has seen
        if kept and result is not None:  # its final evaluation, as a teacher run logs it
            kept[-1] = {**kept[-1], **eval_row(result)}
        _write_member(run_dir, dataclasses.replace(cfg, hyper=hypers[i], seed=seed), tree,
                      kept, result)
        results.append({"run_dir": run_dir.name, "seed": seed, "overrides": combo,
                        "diverged_at": diverged_at[i], "final": kept[-1] if kept else None,
                        "eval": None if result is None else result["overall"]})
    record = {"axes": {k: list(v) for k, v in axes.items()}, "seeds": seeds,
              "num_envs": cfg.teacher.num_envs, "updates": cfg.num_updates(),
              "env_steps_per_member": cfg.num_updates() * cfg.teacher.iterations_per_update
              * cfg.teacher.steps_per_iteration,
              "train_wall_s": train_wall, "wall_s": time.time() - t0, "members": results}
    (out / "sweep.json").write_text(json.dumps(record, indent=1, default=float))
    return record


def _train(sweep: Sweep, keys: jax.Array, stacked: TeacherHyper, env: Any,
           cfg: loop.RunConfig, log: Log) -> tuple[dict, list[list[dict]], list[int | None]]:
    """All ``cfg.num_updates()`` updates of every member: (each member's newest finite
    checkpoint parts, stacked; its metrics.csv rows; the update it diverged at, or None)."""
    t0 = time.time()
    state = sweep.init(keys, stacked, env)
    good = jax.tree.map(jnp.copy, loop.checkpoint_tree(state))  # update() donates state
    num = keys.shape[0]
    diverged_at: list[int | None] = [None] * num
    rows: list[list[dict[str, float]]] = [[] for _ in range(num)]
    for u in track(range(cfg.num_updates()), description=f"sweep of {num}"):
        started = time.time()
        state, metrics = sweep.update(state, stacked, env)
        good, finite = sweep.keep_good(good, state)
        finite, metrics = np.asarray(finite), jax.device_get(metrics)
        for i in np.flatnonzero(~finite):
            if diverged_at[i] is None:
                diverged_at[i] = u
                log(f"member {i}: parameters non-finite at update {u}; its last finite "
                    "state is kept")
        iteration = (u + 1) * cfg.teacher.iterations_per_update
        now = time.time()
        for i in range(num):
            rows[i].append(_row(metrics, i, iteration, cfg, now - t0, now - started))
    return good, rows, diverged_at


def _row(metrics: dict, i: int, iteration: int, cfg: loop.RunConfig, wall: float,
         update_s: float) -> dict[str, float]:
    """Member ``i``'s metrics.csv row of one update, with a teacher run's columns (``eval/*``
    NaN; ``steps_per_s`` the member's own env steps over the update's wall-clock)."""
    row = update_row({k: v[i] for k, v in metrics.items()}, iteration=iteration,
                     steps_per_iteration=cfg.teacher.steps_per_iteration,
                     iterations=cfg.teacher.iterations_per_update, update_s=update_s,
                     wall_s=wall, run_wall_s=wall)
    return {**row, **eval_row(None)}


def _write_member(run_dir: Path, cfg: loop.RunConfig, tree: dict,
                  rows: list[dict[str, float]], result: dict | None) -> None:
    """One member as a teacher run directory: config.json, a checkpoint, metrics.csv and
    (with a ``result``) eval.json."""
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text(json.dumps(loop.run_config_to_dict(cfg), indent=1))
    iteration = int(tree["iteration"])
    with ocp.CheckpointManager((run_dir / "checkpoints").resolve()) as mgr:
        mgr.save(iteration, args=ocp.args.StandardSave(tree))
        mgr.wait_until_finished()
    if rows:
        with (run_dir / "metrics.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, sorted(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    if result is not None:
        write_eval(run_dir, result, iteration, iteration * cfg.teacher.steps_per_iteration)
