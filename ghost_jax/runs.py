"""Run directories, shared by every training loop (teacher, latent, student).

A run directory holds ``config.json`` (its ``kind``: teacher configs predate the key and are
recognised by their ``teacher`` section), ``checkpoints/`` (orbax), ``metrics.csv`` and
TensorBoard events in ``tb/``; :class:`ghost_jax.run_log.RunLog` writes the last two and draws
the console progress bar, so each loop keeps only its own logic.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from ghost_jax.motion.names import motion_stem

Log = Callable[[str], None]
C = TypeVar("C")


class NonFiniteParams(RuntimeError):
    """The network parameters became NaN/inf; the newest checkpoint is the last good one."""


class UnusableCheckpoints(RuntimeError):
    """A run has checkpoints, but none can be read or has finite parameters."""


# What orbax/tensorstore raise for a checkpoint whose files are damaged (truncated, overwritten,
# partly deleted); a restore skips such a checkpoint, and lets anything else (OOM, I/O) through.
DAMAGED = (ValueError, KeyError, TypeError, IndexError, EOFError, FileNotFoundError)


@jax.jit
def params_finite(params: Any) -> jax.Array:
    """() bool: every leaf of the parameter pytree is finite (training loops stop otherwise)."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(params)]))


def restore_newest(ckpt_dir: Path, tree: Any, valid: Callable[[Any], bool] | None = None,
                   log: Log = print, set_aside: bool = False, partial: bool = False
                   ) -> Any | None:
    """The newest usable checkpoint in ``ckpt_dir`` shaped like ``tree`` (None if there is none);
    ``restore_newest_step`` without the step."""
    found = restore_newest_step(ckpt_dir, tree, valid, log, set_aside, partial)
    return None if found is None else found[1]


def restore_newest_step(ckpt_dir: Path, tree: Any, valid: Callable[[Any], bool] | None = None,
                        log: Log = print, set_aside: bool = False,
                        partial: bool = False, numpy: bool = False) -> tuple[int, Any] | None:
    """(step, tree) of the newest usable checkpoint in ``ckpt_dir`` (None if there is none).

    ``tree`` holds arrays or ``jax.ShapeDtypeStruct``s (``jax.eval_shape``). Every leaf is
    restored onto this process's default device, whatever devices saved it (a run trained on a
    GPU loads on a CPU; data-parallel training re-shards after restoring).

    A checkpoint that cannot be read, or that ``valid`` rejects (e.g. non-finite parameters),
    is skipped with a note and the one before it is used. ``set_aside`` (for a resume, which
    will save again) moves skipped ones to ``<ckpt_dir>.skipped/`` so that new saves of those
    steps are not refused as older than them. Checkpoints that exist but none usable raise
    ``UnusableCheckpoints``. ``partial``: restore only the leaves ``tree`` names (a checkpoint
    may hold more, e.g. parts an older version saved). ``numpy``: as NumPy arrays, not on a
    device (with ``partial``, an export reads the actor out of a whole train state).
    """
    ckpt_dir = Path(ckpt_dir).resolve()
    if not ckpt_dir.is_dir():
        return None
    device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    if numpy:
        restore_args = jax.tree.map(lambda _: ocp.RestoreArgs(restore_type=np.ndarray), tree)
    else:
        restore_args = jax.tree.map(lambda x: ocp.ArrayRestoreArgs(
            sharding=device, global_shape=x.shape, dtype=x.dtype), tree)
    if partial or numpy:
        args = ocp.args.PyTreeRestore(tree, restore_args=restore_args, partial_restore=partial)
    else:
        args = ocp.args.StandardRestore(jax.tree.map(
            lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=device), tree))
    skipped: list[int] = []
    with ocp.CheckpointManager(ckpt_dir) as mgr:
        steps = sorted(mgr.all_steps(), reverse=True)
        restored = None
        for step in steps:
            try:
                candidate = mgr.restore(step, args=args)
            except DAMAGED as err:  # a damaged file; other errors (OOM, I/O) propagate
                why = f"unreadable ({type(err).__name__}: {str(err).splitlines()[0][:120]})"
            else:
                if valid is None or valid(candidate):
                    restored = (step, candidate)
                    break
                why = "non-finite parameters"
            log(f"note: checkpoint {step} in {ckpt_dir} skipped: {why}")
            skipped.append(step)
    if steps and restored is None:
        raise UnusableCheckpoints(f"{ckpt_dir}: none of the checkpoints {steps} is usable")
    if set_aside and jax.process_index() == 0:  # once, in a multi-process run
        aside = ckpt_dir.with_name(ckpt_dir.name + ".skipped")
        for step in skipped:
            aside.mkdir(exist_ok=True)
            target, n = aside / str(step), 1
            while target.exists():  # a step set aside before, saved again and damaged again
                target, n = aside / f"{step}.{n}", n + 1
            (ckpt_dir / str(step)).rename(target)
    return restored


def last_alive(candidates: Sequence[Any], ok: Callable[[Any], bool]) -> Any | None:
    """The first of ``candidates`` (newest first) whose arrays are not deleted (donated to a
    jitted update) and that ``ok`` accepts; None if none. An interrupted loop saves this one."""
    for tree in candidates:
        leaves = jax.tree.leaves(tree) if tree is not None else []
        alive = leaves and not any(getattr(x, "is_deleted", lambda: False)() for x in leaves)
        if alive and ok(tree):
            return tree
    return None


def check_out_dir(run_dir: Path, kind: str, resume: bool) -> None:
    """Refuse an ``--out`` that holds another kind of run, or, without ``resume``, a run that
    has checkpoints (training into it would mix two runs' checkpoints, config and logs)."""
    run_dir = Path(run_dir)
    if not (run_dir / "config.json").exists():
        return
    found = run_kind(read_run_config(run_dir))
    if found != kind:
        raise ValueError(f"{run_dir}: holds a {found} run; choose another --out")
    ckpt = run_dir / "checkpoints"
    if not resume and ckpt.is_dir() and any(ckpt.iterdir()):
        raise ValueError(f"{run_dir}: already holds a {kind} run: pass --resume to continue "
                         "it, or choose another --out")


def check_positive(allow_zero: bool = False, **values: float | None) -> None:
    """ValueError naming every setting that is not > 0 (>= 0 with ``allow_zero``; None: not
    set, allowed)."""
    bad = [f"{k} = {v}" for k, v in values.items()
           if v is not None and not (v >= 0 if allow_zero else v > 0)]
    if bad:
        raise ValueError(f"must be {'>=' if allow_zero else '>'} 0: {', '.join(bad)}")


def resume_differences(saved: Mapping[str, Any], given: Mapping[str, Any],
                       prefix: str = "") -> list[str]:
    """``key: run <saved>, given <given>`` for every setting (nested dicts by dotted key) where
    a resumed run's ``config.json`` differs from what the command asked for."""
    out = []
    for k in sorted(set(saved) | set(given)):
        a, b = saved.get(k), given.get(k)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += resume_differences(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}: run {json.dumps(a)}, given {json.dumps(b)}")
    return out


def resume_config(saved: C, given: C, to_dict: Callable[[C], dict], log: Log = print) -> C:
    """``saved`` (the run's config, the command's per-call settings applied), after noting
    where the command's settings differ from it (``resume_differences``)."""
    diffs = resume_differences(to_dict(saved), to_dict(given))
    if diffs:
        log("note: --resume continues with the run's config.json; where this command's "
            "settings (its flags or their defaults) differ, the run's are used: "
            + "; ".join(diffs))
    return saved


def read_run_config(run_dir: Path) -> dict:
    """``run_dir/config.json`` as a dict; a clear error when the directory is not a run."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: no such run directory")
    path = run_dir / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no config.json (not a run directory)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None


def run_kind(config: dict) -> str:
    """``teacher``, ``latent`` or ``student`` (teacher configs carry no ``kind`` key)."""
    if "kind" in config:
        return str(config["kind"])
    return "teacher" if "teacher" in config else "unknown"


def expect_kind(run_dir: Path, kind: str) -> dict:
    """The run's config, or a ValueError naming what the directory holds instead."""
    config = read_run_config(run_dir)
    found = run_kind(config)
    if found != kind:
        raise ValueError(f"{run_dir}: a {found} run, expected a {kind} run")
    return config


def compile_in_background(jitted: Any, *args: Any) -> Future:
    """Lower and compile ``jitted`` for the shapes and dtypes of ``args`` in a worker thread.

    Returns a future of the compiled function (call it with arrays of exactly those avals).
    XLA compiles release the GIL, so two programs compile at once while the caller goes on
    (compiles a second program, or trains).
    """
    specs = jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(np.shape(x), x.dtype, weak_type=getattr(x, "weak_type",
                                                                               False))
        if hasattr(x, "dtype") else x, args)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="compile")
    future = pool.submit(lambda: jitted.lower(*specs).compile())
    pool.shutdown(wait=False)
    return future


def file_tag(parts: Mapping[str, Any]) -> str:
    """``key<value>`` pairs joined by ``_``, in file-name characters (``friction_scale0.5``)."""
    text = "_".join(f"{k}{v:g}" if isinstance(v, float) else f"{k}{v}" for k, v in parts.items())
    return re.sub(r"[^A-Za-z0-9._+-]", "-", text)


def eval_file_name(motions: Sequence[str] = (), noise: float = 0.0) -> str:
    """``eval.json`` for the run's own clips without latent noise (what training writes and
    sim-to-sim compares with), else ``eval_<tag>.json`` (``eval_walk+2_noise0.2.json``), so an
    evaluation of other motions or under noise never replaces the run's result."""
    tag: dict[str, Any] = {}
    if motions:
        stem = motion_stem(Path(motions[0]))  # the clip's name
        tag[stem] = f"+{len(motions) - 1}" if len(motions) > 1 else ""
    if noise:
        tag["noise"] = float(noise)
    return f"eval_{file_tag(tag)}.json" if tag else "eval.json"


def write_eval(run_dir: Path, result: dict, iteration: int, env_steps: int,
               name: str = "eval.json", **extra: Any) -> dict:
    """Write an evaluation ``result`` (``mjx_eval.summarize`` format) as ``run_dir/name``
    (``eval_file_name``) with the run, its iteration and env steps (and ``extra`` fields);
    returns what it wrote."""
    result = {**result, "run": str(run_dir), "iteration": int(iteration),
              "env_steps": int(env_steps), **extra}
    (Path(run_dir) / name).write_text(json.dumps(result, indent=1))
    return result
